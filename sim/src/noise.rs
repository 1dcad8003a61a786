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

use rand::{Rng, SeedableRng};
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
        self.drop_at_grazing_incidence(ideal, camera, rng, data);
        self.drop_at_random(rng, data);
        self.perturb_and_quantise(rng, data);
    }

    /// Loses readings of surfaces seen at grazing incidence: none up to
    /// `grazing_start_deg` from the normal, then a chance rising linearly to
    /// every one at `grazing_end_deg`.
    fn drop_at_grazing_incidence(
        &self,
        ideal: &IdealFrame,
        camera: &PinholeCamera,
        rng: &mut impl Rng,
        data: &mut [f32],
    ) {
        let [start, end] =
            [self.grazing_start_deg, self.grazing_end_deg].map(|deg| deg.to_radians().cos().powi(2) as f32);
        let (inv_fx, inv_fy) = ((1.0 / camera.fx) as f32, (1.0 / camera.fy) as f32);
        let (cx, cy) = (camera.cx as f32, camera.cy as f32);
        let w = ideal.width as usize;
        for (v, (row, faces)) in data.chunks_mut(w).zip(ideal.face.chunks(w)).enumerate() {
            let ray_y = (v as f32 - cy) * inv_fy;
            for (u, (z, &face)) in row.iter_mut().zip(faces).enumerate() {
                if face == NO_FACE || *z <= 0.0 {
                    continue;
                }
                let ray = nalgebra::Vector3::new((u as f32 - cx) * inv_fx, ray_y, 1.0);
                let (dot, norm2) = (ideal.normals_in_camera[face as usize].dot(&ray), ray.norm_squared());
                // The squared cosine of the incidence is dot^2 / norm2: no division unless it grazes.
                if dot * dot >= start * norm2 {
                    continue;
                }
                let lost = (start - dot * dot / norm2) / (start - end).max(1e-9);
                if rng.random::<f32>() < lost {
                    *z = 0.0;
                }
            }
        }
    }

    /// Loses each reading with the chance `dropout_rate`, independently. The
    /// gaps between lost pixels are drawn (geometric), not a number per pixel.
    fn drop_at_random(&self, rng: &mut impl Rng, data: &mut [f32]) {
        let p = self.dropout_rate;
        if p.is_nan() || p <= 0.0 {
            return;
        }
        if p >= 1.0 {
            data.fill(0.0);
            return;
        }
        let log_keep = (-p).ln_1p();
        let n = data.len();
        // The readings kept before the next lost one: floor(ln U / ln(1 - p)), U in (0, 1].
        let mut gap = || ((1.0 - rng.random::<f64>()).ln() / log_keep).min(n as f64) as usize;
        let mut k = gap();
        while k < n {
            data[k] = 0.0;
            k = k.saturating_add(1 + gap());
        }
    }

    /// Adds the axial Gaussian noise to every reading, rounds it to the
    /// nearest disparity step and applies the range limits. The Gaussians are
    /// drawn a block at a time, so that the arithmetic runs in SIMD lanes.
    fn perturb_and_quantise(&self, rng: &mut impl Rng, data: &mut [f32]) {
        /// Pixels whose Gaussians are drawn at once (16 KiB on the stack).
        const BLOCK: usize = 4096;
        const TWO_22: f32 = 4_194_304.0;
        const TWO_23: f32 = 8_388_608.0;
        let fb_steps = (self.disparity_focal_px * self.baseline_m * self.subpixel_steps) as f32;
        let inv_fb_steps = 1.0 / fb_steps;
        let (base, quadratic, offset) =
            (self.sigma_base_m as f32, self.sigma_quadratic_per_m as f32, self.sigma_offset_m as f32);
        let (min_range, max_range) = (self.min_range_m as f32, self.max_range_m as f32);
        let mut gauss = [0f32; BLOCK];
        // A generator of its own, seeded from the caller's, keeps its state in registers.
        let mut draws = rand_pcg::Pcg64Mcg::from_rng(rng);
        for block in data.chunks_mut(BLOCK) {
            let gauss = &mut gauss[..block.len()];
            for g in gauss.iter_mut() {
                *g = draws.sample(StandardNormal);
            }
            for (z, &g) in block.iter_mut().zip(gauss.iter()) {
                let depth = *z;
                let sigma = base + quadratic * (depth - offset) * (depth - offset);
                let q = depth * depth * inv_fb_steps;
                // The model's spread includes quantisation: add what is left of it before rounding.
                let sigma_before = (sigma * sigma - q * q * (1.0 / 12.0)).max(0.09 * sigma * sigma).sqrt();
                let noisy = (depth + sigma_before * g).max(1e-3);
                // The nearest disparity step: adding and taking away 2^23 rounds a value under 2^22
                // to an integer in any SIMD lane (`round` and saturating casts do not vectorise).
                let step = ((fb_steps / noisy).min(TWO_22) + TWO_23) - TWO_23;
                let measured = fb_steps / step.max(1.0);
                let keep = depth > 0.0 && step >= 1.0 && measured >= min_range && measured <= max_range;
                *z = if keep { measured } else { 0.0 };
            }
        }
    }

    /// At a depth edge, a pixel takes the depth of a random 4-neighbour.
    fn jitter_edges(&self, ideal: &IdealFrame, rng: &mut impl Rng, data: &mut [f32]) {
        let (w, h) = (ideal.width as usize, ideal.height as usize);
        if w < 3 || h < 3 {
            return;
        }
        let z = &ideal.depth_m;
        let ratio = self.edge_jump_ratio as f32;
        // One draw a pixel at an edge: the top 30 bits against the chance, the low 2 the neighbour.
        let threshold = (self.edge_jitter_probability.clamp(0.0, 1.0) * f64::from(1u32 << 30)) as u32;
        let mut edge = vec![false; w - 2];
        for v in 1..h - 1 {
            let (up, row, down) = (&z[(v - 1) * w..v * w], &z[v * w..(v + 1) * w], &z[(v + 1) * w..(v + 2) * w]);
            // Comparisons, not `f32::min`, so that the loop runs in SIMD lanes (depths are never NaN here).
            let (min, max) = (|a: f32, b: f32| if a < b { a } else { b }, |a: f32, b: f32| if a > b { a } else { b });
            for ((((e, &here), (&left, &right)), &above), &below) in edge
                .iter_mut()
                .zip(&row[1..w - 1])
                .zip(row[..w - 2].iter().zip(&row[2..]))
                .zip(&up[1..w - 1])
                .zip(&down[1..w - 1])
            {
                let lo = min(min(min(here, left), min(right, above)), below);
                let hi = max(max(max(here, left), max(right, above)), below);
                // An edge: some neighbour differs by more than `ratio` of the larger depth.
                *e = hi - lo > ratio * hi;
            }
            for u in edge.iter().enumerate().filter(|(_, &e)| e).map(|(u, _)| u + 1) {
                let draw = rng.random::<u32>();
                if draw >> 2 >= threshold {
                    continue;
                }
                let k = v * w + u;
                data[k] = z[[k - 1, k + 1, k - w, k + w][(draw & 3) as usize]];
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
