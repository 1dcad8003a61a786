//! The Kinect v1 noise model (DESIGN.md, "The simulated Kinect").
//!
//! Applied to an ideal render in this order: lateral jitter of about one
//! pixel at depth edges; holes where the IR projector, 7.5 cm to the
//! camera's right, cannot see the surface (the shadow of discontinuities);
//! axial Gaussian noise and disparity quantisation to 1/8 px; the range
//! limits; random dropouts and dropouts at grazing incidence.
//!
//! The axial model of Nguyen, Izadi and Lovell (2012), `sigma(z) = 0.0012 +
//! 0.0019 (z - 0.4)^2` m, was measured on the sensor's output, which already
//! includes quantisation. So the Gaussian added before quantising has the
//! variance `sigma^2 - q^2 / 12` (q the quantisation step at z), and the
//! output's spread matches the model.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::render::{IdealFrame, NO_FACE};
use stairway_plugin::{DepthImage, PinholeCamera};

/// Parameters of the simulated Kinect's errors. Every field has a default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    /// Apply any noise at all. Default `true`.
    pub enabled: bool,
    /// Focal length of the IR camera for disparity \[px\]. Default `580`.
    pub disparity_focal_px: f64,
    /// Projector-to-camera baseline \[m\]. Default `0.075`.
    pub baseline_m: f64,
    /// Disparity steps per pixel. Default `8` (1/8 px).
    pub subpixel_steps: f64,
    /// Axial noise: constant term \[m\]. Default `0.0012`.
    pub sigma_base_m: f64,
    /// Axial noise: quadratic coefficient \[1/m\]. Default `0.0019`.
    pub sigma_quadratic_per_m: f64,
    /// Axial noise: depth of the quadratic's minimum \[m\]. Default `0.4`.
    pub sigma_offset_m: f64,
    /// No readings nearer than this \[m\]. Default `0.5`.
    pub min_range_m: f64,
    /// No readings farther than this \[m\]. Default `4.5`.
    pub max_range_m: f64,
    /// Probability that a pixel at a depth edge takes a neighbour's depth
    /// (lateral noise of about one pixel). Default `0.5`.
    pub edge_jitter_probability: f64,
    /// A jump of more than this fraction of the depth to a neighbour makes an
    /// edge. Default `0.04`.
    pub edge_jump_ratio: f64,
    /// Holes in the projector's shadow. Default `true`.
    pub shadows: bool,
    /// Fraction of pixels lost at random. Default `0.002`.
    pub dropout_rate: f64,
    /// Incidence angle from the surface normal where grazing dropouts begin \[deg\]. Default `84`.
    pub grazing_start_deg: f64,
    /// Incidence angle where every reading is lost \[deg\]. Default `89`.
    pub grazing_end_deg: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            disparity_focal_px: 580.0,
            baseline_m: 0.075,
            subpixel_steps: 8.0,
            sigma_base_m: 0.0012,
            sigma_quadratic_per_m: 0.0019,
            sigma_offset_m: 0.4,
            min_range_m: 0.5,
            max_range_m: 4.5,
            edge_jitter_probability: 0.5,
            edge_jump_ratio: 0.04,
            shadows: true,
            dropout_rate: 0.002,
            grazing_start_deg: 84.0,
            grazing_end_deg: 89.0,
        }
    }
}

impl NoiseConfig {
    /// No noise at all: the ideal depth, within the range limits only if `clip`.
    pub fn off() -> Self {
        Self { enabled: false, ..Self::default() }
    }

    /// The model's standard deviation of depth at `z` \[m\].
    pub fn sigma_m(&self, z: f64) -> f64 {
        self.sigma_base_m + self.sigma_quadratic_per_m * (z - self.sigma_offset_m).powi(2)
    }

    /// The depth quantisation step at `z` \[m\]: `z^2 / (f b steps)`.
    pub fn quantisation_step_m(&self, z: f64) -> f64 {
        z * z / (self.disparity_focal_px * self.baseline_m * self.subpixel_steps)
    }

    /// Turns an ideal render into what the sensor reports, into `out`.
    pub fn apply(&self, ideal: &IdealFrame, camera: &PinholeCamera, rng: &mut impl Rng, out: &mut DepthImage) {
        let data = out.data_mut();
        data.copy_from_slice(&ideal.depth_m);
        if !self.enabled {
            return;
        }
        let (w, h) = (ideal.width as usize, ideal.height as usize);
        if self.edge_jitter_probability > 0.0 {
            self.jitter_edges(ideal, rng, data);
        }
        if self.shadows {
            self.cast_shadows(camera, data, w, h);
        }
        let grazing = [self.grazing_start_deg, self.grazing_end_deg].map(|deg| deg.to_radians().cos().powi(2) as f32);
        // Depth of each disparity step, so quantising costs one division, not three.
        let fb_steps = self.disparity_focal_px * self.baseline_m * self.subpixel_steps;
        let max_step = (fb_steps / self.min_range_m.max(0.05)).ceil().min(1e6) as usize + 2;
        let depth_of_step: Vec<f32> =
            (0..max_step).map(|n| if n == 0 { 0.0 } else { (fb_steps / n as f64) as f32 }).collect();
        let (inv_fx, inv_fy) = ((1.0 / camera.fx) as f32, (1.0 / camera.fy) as f32);
        let (cx, cy) = (camera.cx as f32, camera.cy as f32);
        for v in 0..h {
            let ray_y = (v as f32 - cy) * inv_fy;
            for u in 0..w {
                let k = v * w + u;
                if data[k] <= 0.0 {
                    continue;
                }
                let cos2_incidence = match ideal.face[k] {
                    NO_FACE => 1.0,
                    f => {
                        let ray = nalgebra::Vector3::new((u as f32 - cx) * inv_fx, ray_y, 1.0);
                        ideal.normals_in_camera[f as usize].dot(&ray).powi(2) / ray.norm_squared()
                    }
                };
                data[k] = self.measure(data[k], cos2_incidence, grazing, &depth_of_step, rng);
            }
        }
    }

    /// One reading of a surface at depth `z` \[m\], seen at an incidence whose
    /// squared cosine is `cos2_incidence`; `grazing` holds the squared cosines
    /// where grazing dropouts begin and where they take every reading.
    fn measure(
        &self,
        z: f32,
        cos2_incidence: f32,
        grazing: [f32; 2],
        depth_of_step: &[f32],
        rng: &mut impl Rng,
    ) -> f32 {
        let lost = if cos2_incidence < grazing[0] {
            self.dropout_rate as f32 + (grazing[0] - cos2_incidence) / (grazing[0] - grazing[1]).max(1e-9)
        } else {
            self.dropout_rate as f32
        };
        if lost > 0.0 && rng.random::<f32>() < lost {
            return 0.0;
        }
        let (sigma, q) = (self.sigma_m(f64::from(z)) as f32, self.quantisation_step_m(f64::from(z)) as f32);
        let sigma_before = (sigma * sigma - q * q / 12.0).max(0.09 * sigma * sigma).sqrt();
        let gauss: f32 = rng.sample(StandardNormal);
        let noisy = z + sigma_before * gauss;
        let fb_steps = (self.disparity_focal_px * self.baseline_m * self.subpixel_steps) as f32;
        // Round to the nearest disparity step by truncation (positive values).
        let step = (fb_steps / noisy.max(1e-3) + 0.5) as usize;
        let measured = f64::from(depth_of_step.get(step).copied().unwrap_or(0.0));
        if measured < self.min_range_m || measured > self.max_range_m {
            0.0
        } else {
            measured as f32
        }
    }

    /// At a depth edge, a pixel takes the depth of a random 4-neighbour.
    fn jitter_edges(&self, ideal: &IdealFrame, rng: &mut impl Rng, data: &mut [f32]) {
        let (w, h) = (ideal.width as usize, ideal.height as usize);
        let z = &ideal.depth_m;
        let ratio = self.edge_jump_ratio as f32;
        let probability = self.edge_jitter_probability as f32;
        for v in 1..h.saturating_sub(1) {
            let row = v * w;
            for u in 1..w.saturating_sub(1) {
                let k = row + u;
                let here = z[k];
                let (lo, hi) = [z[k - 1], z[k + 1], z[k - w], z[k + w]]
                    .iter()
                    .fold((here, here), |(lo, hi), &n| (lo.min(n), hi.max(n)));
                // An edge: some neighbour differs by more than `ratio` of the larger depth.
                if hi - lo <= ratio * hi || rng.random::<f32>() >= probability {
                    continue;
                }
                let neighbours = [k - 1, k + 1, k - w, k + w];
                data[k] = z[neighbours[rng.random_range(0..4)]];
            }
        }
    }

    /// Removes readings the projector cannot light: along each row, a point
    /// whose projector column lies right of one already claimed by a pixel
    /// further right is hidden from the projector.
    fn cast_shadows(&self, camera: &PinholeCamera, data: &mut [f32], w: usize, h: usize) {
        let fb = (camera.fx * self.baseline_m) as f32;
        for v in 0..h {
            let row = &mut data[v * w..(v + 1) * w];
            let mut claimed = f32::INFINITY;
            for u in (0..w).rev() {
                let z = row[u];
                if z <= 0.0 {
                    continue;
                }
                let projector_column = u as f32 - fb / z;
                if projector_column > claimed + 0.5 {
                    row[u] = 0.0;
                } else {
                    claimed = claimed.min(projector_column);
                }
            }
        }
    }
}
