//! Depth images in metres, with 0 or NaN meaning "no reading".

use nalgebra::{Isometry3, Point3};

use crate::camera::PinholeCamera;

/// Why a depth buffer was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DepthError {
    /// The buffer does not hold `width * height` samples.
    #[error("depth buffer holds {len} samples, but {width} x {height} needs {expected}")]
    Size {
        /// Image width \[px\].
        width: u32,
        /// Image height \[px\].
        height: u32,
        /// Samples given.
        len: usize,
        /// Samples needed.
        expected: usize,
    },
}

/// A dense depth image: row-major, camera-frame z in metres per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    width: u32,
    height: u32,
    data: Vec<f32>,
}

impl DepthImage {
    /// Wraps a row-major buffer of depths \[m\]; refuses a buffer of the wrong size.
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Result<Self, DepthError> {
        let expected = width as usize * height as usize;
        if data.len() != expected {
            return Err(DepthError::Size { width, height, len: data.len(), expected });
        }
        Ok(Self { width, height, data })
    }

    /// An image with every pixel "no reading".
    pub fn empty(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![0.0; width as usize * height as usize] }
    }

    /// An image whose pixel `(u, v)` is `f(u, v)` \[m\].
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> f32) -> Self {
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for v in 0..height {
            for u in 0..width {
                data.push(f(u, v));
            }
        }
        Self { width, height, data }
    }

    /// Converts 16-bit depth with `units_per_m` counts per metre (1000 for
    /// millimetres, 5000 for TUM RGB-D); 0 stays "no reading".
    pub fn from_u16(width: u32, height: u32, raw: &[u16], units_per_m: f32) -> Result<Self, DepthError> {
        let data = raw.iter().map(|&d| f32::from(d) / units_per_m).collect();
        Self::new(width, height, data)
    }

    /// Image width \[px\].
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height \[px\].
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The row-major samples \[m\].
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The row-major samples \[m\], writable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Depth at `(u, v)` \[m\], or `None` outside the image or where there is no
    /// valid reading (0, negative, NaN or infinite).
    pub fn get(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let z = self.data[v as usize * self.width as usize + u as usize];
        is_valid(z).then_some(z)
    }

    /// Every `stride`-th pixel in each direction with a valid reading: its
    /// depth, and the point it saw placed by `map_from_camera`.
    pub fn map_points<'a>(
        &'a self,
        camera: &'a PinholeCamera,
        map_from_camera: &'a Isometry3<f64>,
        stride: u32,
    ) -> impl Iterator<Item = (f32, Point3<f64>)> + 'a {
        let s = stride.max(1) as usize;
        (0..self.height).step_by(s).flat_map(move |v| {
            (0..self.width).step_by(s).filter_map(move |u| {
                let z = self.get(u, v)?;
                Some((z, map_from_camera * camera.back_project(f64::from(u), f64::from(v), f64::from(z))))
            })
        })
    }

    /// Number of pixels with a valid reading.
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|z| is_valid(**z)).count()
    }

    /// Converts to 16-bit counts with `units_per_m` per metre; invalid or
    /// out-of-range depths become 0.
    pub fn to_u16(&self, units_per_m: f32) -> Vec<u16> {
        self.data
            .iter()
            .map(|&z| {
                let counts = (z * units_per_m).round();
                if is_valid(z) && counts >= 1.0 && counts <= f32::from(u16::MAX) {
                    counts as u16
                } else {
                    0
                }
            })
            .collect()
    }
}

/// A depth sample is a reading when it is finite and positive.
pub fn is_valid(z: f32) -> bool {
    z.is_finite() && z > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_size_is_an_error() {
        assert!(DepthImage::new(4, 4, vec![1.0; 15]).is_err());
    }

    #[test]
    fn u16_round_trip_keeps_holes() {
        let image = DepthImage::new(3, 1, vec![1.2344, 0.0, f32::NAN]).unwrap();
        let raw = image.to_u16(5000.0);
        assert_eq!(raw, vec![6172, 0, 0]);
        let back = DepthImage::from_u16(3, 1, &raw, 5000.0).unwrap();
        assert!((back.get(0, 0).unwrap() - 1.2344).abs() < 1e-4);
        assert_eq!(back.get(1, 0), None);
    }
}
