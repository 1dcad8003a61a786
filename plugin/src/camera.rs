//! Pinhole camera intrinsics in the ROS optical-frame convention
//! (z forward, x right, y down; pixel centres at integer coordinates).

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Why a set of intrinsics was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    /// The image has no pixels or is absurdly large.
    #[error("image size {width} x {height} is not usable (each side must be 1..=16384 px)")]
    Size {
        /// Image width \[px\].
        width: u32,
        /// Image height \[px\].
        height: u32,
    },
    /// A focal length that is not a positive, finite, plausible number.
    #[error("focal length {name} = {value} is not usable (must be finite, > 0 and < 100 x the image size)")]
    Focal {
        /// `fx` or `fy`.
        name: &'static str,
        /// The value given \[px\].
        value: f64,
    },
    /// A principal point that is not finite or lies far outside the image.
    #[error("principal point {name} = {value} is not usable (must be finite and near the image)")]
    Principal {
        /// `cx` or `cy`.
        name: &'static str,
        /// The value given \[px\].
        value: f64,
    },
}

/// Intrinsics of an undistorted pinhole depth camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinholeCamera {
    /// Image width \[px\].
    pub width: u32,
    /// Image height \[px\].
    pub height: u32,
    /// Horizontal focal length \[px\].
    pub fx: f64,
    /// Vertical focal length \[px\].
    pub fy: f64,
    /// Principal point, column \[px\].
    pub cx: f64,
    /// Principal point, row \[px\].
    pub cy: f64,
}

impl PinholeCamera {
    /// Checked constructor: refuses zero, negative, non-finite or absurd values.
    pub fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self, CameraError> {
        let camera = Self { width, height, fx, fy, cx, cy };
        camera.validate()?;
        Ok(camera)
    }

    /// The Microsoft Kinect v1 depth camera: 640 x 480, focal length 580 px.
    pub fn kinect_v1() -> Self {
        Self { width: 640, height: 480, fx: 580.0, fy: 580.0, cx: 319.5, cy: 239.5 }
    }

    /// Checks the intrinsics as [`PinholeCamera::new`] does.
    pub fn validate(&self) -> Result<(), CameraError> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 || w > 16384 || h > 16384 {
            return Err(CameraError::Size { width: w, height: h });
        }
        let size = f64::from(w.max(h));
        for (name, value) in [("fx", self.fx), ("fy", self.fy)] {
            if !(value.is_finite() && value > 0.0 && value < 100.0 * size) {
                return Err(CameraError::Focal { name, value });
            }
        }
        for (name, value, side) in [("cx", self.cx, f64::from(w)), ("cy", self.cy, f64::from(h))] {
            if !(value.is_finite() && value > -side && value < 2.0 * side) {
                return Err(CameraError::Principal { name, value });
            }
        }
        Ok(())
    }

    /// The ray through pixel `(u, v)`, scaled so that its z is 1: a point at
    /// depth `z` on it is `ray * z`.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// The camera-frame point seen at pixel `(u, v)` with depth `z` \[m\].
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::from(self.ray(u, v) * z)
    }

    /// The pixel a camera-frame point projects to, or `None` behind the camera.
    pub fn project(&self, point_in_camera: &Point3<f64>) -> Option<(f64, f64)> {
        (point_in_camera.z > 1e-9).then(|| {
            let u = self.fx * point_in_camera.x / point_in_camera.z + self.cx;
            let v = self.fy * point_in_camera.y / point_in_camera.z + self.cy;
            (u, v)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_inverts_back_project() {
        let camera = PinholeCamera::kinect_v1();
        let point = camera.back_project(100.25, 400.5, 2.5);
        let (u, v) = camera.project(&point).unwrap();
        assert!((u - 100.25).abs() < 1e-9 && (v - 400.5).abs() < 1e-9);
    }

    #[test]
    fn bad_intrinsics_are_refused() {
        assert!(PinholeCamera::new(640, 480, 0.0, 580.0, 320.0, 240.0).is_err());
        assert!(PinholeCamera::new(640, 480, -1.0, 580.0, 320.0, 240.0).is_err());
        assert!(PinholeCamera::new(640, 480, f64::NAN, 580.0, 320.0, 240.0).is_err());
        assert!(PinholeCamera::new(640, 480, 1e9, 580.0, 320.0, 240.0).is_err());
        assert!(PinholeCamera::new(0, 480, 580.0, 580.0, 320.0, 240.0).is_err());
        assert!(PinholeCamera::new(640, 480, 580.0, 580.0, f64::INFINITY, 240.0).is_err());
        assert!(PinholeCamera::new(640, 480, 580.0, 580.0, 319.5, 239.5).is_ok());
    }
}
