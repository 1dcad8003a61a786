//! A 2.5D elevation grid: per cell a height estimate and its variance,
//! fused from depth frames the way ANYbotics' `elevation_mapping` does.
//!
//! Each depth pixel (every `pixel_stride`-th) becomes a height measurement
//! in its cell with the variance of a Kinect reading projected on the
//! vertical: `sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2` m along the ray
//! (Nguyen, Izadi, Lovell 2012), times the ray's vertical component, plus
//! a lateral term of one pixel's footprint times the ray's horizontal
//! component. A measurement within `mahalanobis_gate` of the cell's
//! estimate is fused by a Kalman update; one above it replaces the
//! estimate (something now stands there); one below it is an outlier and
//! is skipped. Points higher than `max_height_above_camera_m` over the
//! camera are dropped (ceilings), as `elevation_mapping`'s height filter does.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::grid::GridGeometry;
use crate::camera::PinholeCamera;
use crate::depth::{is_valid, DepthImage};

/// How depth frames are fused.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ElevationConfig {
    /// Take every n-th pixel in each direction. Default `4` (160 x 120
    /// readings of a 640 x 480 frame: at 3 m, one per 1.6 cm, three or more per 5 cm cell).
    pub pixel_stride: u32,
    /// Readings farther than this are not fused \[m\]. Default `4.5`.
    pub max_range_m: f64,
    /// Points higher than this above the camera are dropped \[m\]. Default `0.3`.
    pub max_height_above_camera_m: f64,
    /// Mahalanobis distance beyond which a measurement is not fused. Default `2.5`.
    pub mahalanobis_gate: f64,
    /// Lower bound of a cell's variance \[m^2\]. Default `1e-6`.
    pub min_variance_m2: f64,
}

impl Default for ElevationConfig {
    fn default() -> Self {
        Self {
            pixel_stride: 4,
            max_range_m: 4.5,
            max_height_above_camera_m: 0.3,
            mahalanobis_gate: 2.5,
            min_variance_m2: 1e-6,
        }
    }
}

/// What one fusion did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FusionCounts {
    /// Measurements fused by a Kalman update or taken into an empty cell.
    pub fused: usize,
    /// Measurements above the gate that replaced a cell's estimate.
    pub replaced: usize,
    /// Measurements below the gate, skipped.
    pub outliers: usize,
    /// Pixels outside the grid, too far, or above the height filter.
    pub dropped: usize,
}

/// Heights with variances on a fixed grid; NaN height means unknown.
#[derive(Clone, Debug, PartialEq)]
pub struct ElevationMap {
    geometry: GridGeometry,
    config: ElevationConfig,
    height_m: Vec<f32>,
    variance_m2: Vec<f32>,
}

/// The Kinect v1's axial noise at depth `z` \[m\].
pub fn kinect_sigma_m(z: f64) -> f64 {
    0.0012 + 0.0019 * (z - 0.4).powi(2)
}

impl ElevationMap {
    /// An empty map over `geometry`.
    pub fn new(geometry: GridGeometry, config: ElevationConfig) -> Self {
        let n = geometry.len();
        Self { geometry, config, height_m: vec![f32::NAN; n], variance_m2: vec![f32::INFINITY; n] }
    }

    /// Where the grid lies.
    pub fn geometry(&self) -> GridGeometry {
        self.geometry
    }

    /// Height of a cell (row-major), `None` when unknown.
    pub fn height(&self, index: usize) -> Option<f64> {
        self.height_m.get(index).filter(|h| h.is_finite()).map(|&h| f64::from(h))
    }

    /// Variance of a cell's height \[m^2\], infinite when unknown.
    pub fn variance(&self, index: usize) -> f64 {
        self.variance_m2.get(index).map_or(f64::INFINITY, |&v| f64::from(v))
    }

    /// Fuses one depth frame seen from `map_from_camera`.
    pub fn fuse(
        &mut self,
        depth: &DepthImage,
        camera: &PinholeCamera,
        map_from_camera: &Isometry3<f64>,
    ) -> FusionCounts {
        let mut counts = FusionCounts::default();
        let s = self.config.pixel_stride.max(1) as usize;
        let t = map_from_camera.translation.vector;
        // The rotation as a matrix, once: two quaternion products per pixel cost a third of the fusion.
        let rot = *map_from_camera.rotation.to_rotation_matrix().matrix();
        let pixel_angle = 1.0 / camera.fx;
        for v in (0..depth.height()).step_by(s) {
            for u in (0..depth.width()).step_by(s) {
                let Some(z) = depth.get(u, v).filter(|&z| is_valid(z)).map(f64::from) else {
                    continue;
                };
                let ray = camera.ray(f64::from(u), f64::from(v));
                let turned = rot * ray;
                let p = turned * z + t;
                let norm = ray.norm();
                let range = norm * z;
                let cell = self.geometry.cell_of([p.x, p.y]);
                let (Some(cell), true, true) =
                    (cell, range <= self.config.max_range_m, p.z <= t.z + self.config.max_height_above_camera_m)
                else {
                    counts.dropped += 1;
                    continue;
                };
                // The vertical component of the unit viewing ray.
                let dir_z = turned.z / norm;
                let axial = kinect_sigma_m(z) * dir_z.abs();
                let lateral = range * pixel_angle * (1.0 - dir_z * dir_z).sqrt();
                let var = (axial * axial + lateral * lateral).max(self.config.min_variance_m2);
                self.update(self.geometry.index(cell), p.z, var, &mut counts);
            }
        }
        counts
    }

    fn update(&mut self, i: usize, h: f64, var: f64, counts: &mut FusionCounts) {
        let (mu, sigma2) = (f64::from(self.height_m[i]), f64::from(self.variance_m2[i]));
        if !mu.is_finite() {
            self.height_m[i] = h as f32;
            self.variance_m2[i] = var as f32;
            counts.fused += 1;
            return;
        }
        let d = (h - mu) / (sigma2 + var).sqrt();
        if d.abs() <= self.config.mahalanobis_gate {
            self.height_m[i] = ((var * mu + sigma2 * h) / (sigma2 + var)) as f32;
            self.variance_m2[i] = ((sigma2 * var) / (sigma2 + var)).max(self.config.min_variance_m2) as f32;
            counts.fused += 1;
        } else if d > 0.0 {
            self.height_m[i] = h as f32;
            self.variance_m2[i] = var as f32;
            counts.replaced += 1;
        } else {
            counts.outliers += 1;
        }
    }

    /// The step layer: per cell, the largest height difference to a known
    /// 8-neighbour \[m\]; NaN where the cell is unknown.
    pub fn step_layer(&self) -> Vec<f32> {
        let g = self.geometry;
        (0..g.len())
            .map(|i| {
                let h = self.height_m[i];
                if !h.is_finite() {
                    return f32::NAN;
                }
                g.neighbours(i)
                    .map(|(j, _)| j)
                    .filter_map(|j| Some((self.height_m[j] - h).abs()).filter(|d| d.is_finite()))
                    .fold(0.0, f32::max)
            })
            .collect()
    }

    /// The slope layer: per cell, the surface's inclination from central
    /// differences over known neighbours \[deg\]; NaN where unknown.
    pub fn slope_layer(&self) -> Vec<f32> {
        let g = self.geometry;
        let res = g.resolution_m as f32;
        let at = |c: isize, r: isize| {
            let inside = c >= 0 && r >= 0 && (c as usize) < g.cols && (r as usize) < g.rows;
            inside.then(|| self.height_m[r as usize * g.cols + c as usize]).filter(|h| h.is_finite())
        };
        (0..g.len())
            .map(|i| {
                let (c, r) = ((i % g.cols) as isize, (i / g.cols) as isize);
                let Some(h) = at(c, r) else {
                    return f32::NAN;
                };
                let diff = |a: Option<f32>, b: Option<f32>| match (a, b) {
                    (Some(a), Some(b)) => (a - b) / (2.0 * res),
                    (Some(a), None) => (a - h) / res,
                    (None, Some(b)) => (h - b) / res,
                    (None, None) => 0.0,
                };
                let gx = diff(at(c + 1, r), at(c - 1, r));
                let gy = diff(at(c, r + 1), at(c, r - 1));
                gx.hypot(gy).atan().to_degrees()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    use super::*;

    /// A camera 1 m up looking straight down at a floor with a 20 cm step at x > 0.
    fn frame(noise: f32) -> (DepthImage, PinholeCamera, Isometry3<f64>) {
        let camera = PinholeCamera::kinect_v1();
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let pose = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), down);
        let depth = DepthImage::from_fn(640, 480, |u, v| {
            let ray = camera.ray(f64::from(u), f64::from(v));
            let x_at_1m = ray.x;
            let z = if x_at_1m > 0.0 { 0.8 } else { 1.0 };
            z as f32 + noise * (((u * 7 + v * 13) % 11) as f32 / 10.0 - 0.5)
        });
        (depth, camera, pose)
    }

    #[test]
    fn a_step_shows_in_heights_and_in_the_step_layer() {
        let g = GridGeometry::covering([-0.5, -0.4, 0.5, 0.4], 0.05);
        let mut map = ElevationMap::new(g, ElevationConfig::default());
        let (depth, camera, pose) = frame(0.004);
        for _ in 0..5 {
            map.fuse(&depth, &camera, &pose);
        }
        let low = g.index(g.cell_of([-0.2, 0.0]).unwrap());
        let high = g.index(g.cell_of([0.2, 0.0]).unwrap());
        assert!(map.height(low).unwrap().abs() < 0.005, "{:?}", map.height(low));
        assert!((map.height(high).unwrap() - 0.2).abs() < 0.005, "{:?}", map.height(high));
        assert!(map.variance(low) < 1e-5);
        let steps = map.step_layer();
        let edge = g.index(g.cell_of([0.01, 0.0]).unwrap());
        assert!(steps[edge] > 0.15 && steps[low] < 0.02, "{} {}", steps[edge], steps[low]);
        let slopes = map.slope_layer();
        assert!(slopes[low] < 10.0 && slopes[edge] > 45.0, "{} {}", slopes[low], slopes[edge]);
    }

    #[test]
    fn a_higher_reading_replaces_and_a_lower_one_is_an_outlier() {
        let g = GridGeometry::covering([0.0, 0.0, 1.0, 1.0], 0.5);
        let mut map = ElevationMap::new(g, ElevationConfig::default());
        let mut c = FusionCounts::default();
        map.update(0, 0.0, 1e-4, &mut c);
        map.update(0, 0.005, 1e-4, &mut c);
        assert!((map.height(0).unwrap() - 0.0025).abs() < 1e-6 && c.fused == 2);
        map.update(0, -0.3, 1e-4, &mut c);
        assert_eq!(c.outliers, 1);
        map.update(0, 0.5, 1e-4, &mut c);
        assert_eq!((c.replaced, map.height(0)), (1, Some(0.5f32 as f64)));
    }
}
