//! Wheel odometry: the robot's own, drifting belief of its pose.
//!
//! Each frame's true motion, taken in the robot's frame, is corrupted before
//! it is integrated: a systematic scale error (wheel radius), and zero-mean
//! noise on forward, lateral and heading increments whose variance grows
//! with the distance driven (a random walk). So the position error of
//! straight driving grows like `scale_error * d` plus `translation_noise *
//! sqrt(d)`, and heading noise bends it further. The odometry starts with a
//! small error of its own (where the robot believes it started), so no
//! published pose is the true one.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::trajectory::{wrap, BasePose};

/// Odometry error model. Every field has a default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    /// Systematic error of distance driven (fraction). Default `0.005`.
    pub scale_error: f64,
    /// Standard deviation of position noise after one metre \[m/sqrt(m)\]. Default `0.01`.
    pub translation_noise_m_per_sqrt_m: f64,
    /// Standard deviation of heading noise after one metre \[deg/sqrt(m)\]. Default `0.3`.
    pub heading_noise_deg_per_sqrt_m: f64,
    /// Heading noise from turning on the spot \[deg per sqrt(rad) turned\]. Default `0.2`.
    pub turn_noise_deg_per_sqrt_rad: f64,
    /// Standard deviation of the starting position error \[m\]. Default `0.005`.
    pub initial_error_m: f64,
    /// Standard deviation of the starting heading error \[deg\]. Default `0.1`.
    pub initial_error_deg: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            scale_error: 0.005,
            translation_noise_m_per_sqrt_m: 0.01,
            heading_noise_deg_per_sqrt_m: 0.3,
            turn_noise_deg_per_sqrt_rad: 0.2,
            initial_error_m: 0.005,
            initial_error_deg: 0.1,
        }
    }
}

impl OdometryConfig {
    /// No drift at all (still with the initial error, if any).
    pub fn perfect() -> Self {
        Self {
            scale_error: 0.0,
            translation_noise_m_per_sqrt_m: 0.0,
            heading_noise_deg_per_sqrt_m: 0.0,
            turn_noise_deg_per_sqrt_rad: 0.0,
            ..Self::default()
        }
    }

    /// The odometry poses for a sequence of true poses.
    pub fn integrate(&self, truth: &[BasePose], rng: &mut impl Rng) -> Vec<BasePose> {
        let Some(first) = truth.first() else {
            return Vec::new();
        };
        let mut pose = self.start(first, rng);
        let mut out = Vec::with_capacity(truth.len());
        out.push(pose);
        for pair in truth.windows(2) {
            pose = self.advance(&pose, &pair[0], &pair[1], rng);
            out.push(pose);
        }
        out
    }

    /// Where the robot believes it starts, at true pose `first`.
    pub fn start(&self, first: &BasePose, rng: &mut impl Rng) -> BasePose {
        let mut normal = || rng.sample::<f64, _>(StandardNormal);
        BasePose {
            x: first.x + self.initial_error_m * normal(),
            y: first.y + self.initial_error_m * normal(),
            z: first.z,
            yaw: wrap(first.yaw + self.initial_error_deg.to_radians() * normal()),
        }
    }

    /// The odometry pose after the true motion from `a` to `b`, from `pose`.
    pub fn advance(&self, pose: &BasePose, a: &BasePose, b: &BasePose, rng: &mut impl Rng) -> BasePose {
        let mut normal = || rng.sample::<f64, _>(StandardNormal);
        let (c, s) = (a.yaw.cos(), a.yaw.sin());
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let forward = c * dx + s * dy;
        let lateral = -s * dx + c * dy;
        let turn = wrap(b.yaw - a.yaw);
        let distance = forward.hypot(lateral);
        let sd = self.translation_noise_m_per_sqrt_m * distance.sqrt();
        let forward = forward * (1.0 + self.scale_error) + sd * normal();
        let lateral = lateral * (1.0 + self.scale_error) + sd * normal();
        let heading_sd = self.heading_noise_deg_per_sqrt_m.to_radians() * distance.sqrt()
            + self.turn_noise_deg_per_sqrt_rad.to_radians() * turn.abs().sqrt();
        let turn = turn + heading_sd * normal();
        let (c, s) = (pose.yaw.cos(), pose.yaw.sin());
        BasePose {
            x: pose.x + c * forward - s * lateral,
            y: pose.y + s * forward + c * lateral,
            z: b.z,
            yaw: wrap(pose.yaw + turn),
        }
    }
}
