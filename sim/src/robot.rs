//! A robot driven live, one control step at a time, rather than along a
//! trajectory planned ahead: its true pose moves as commanded, its wheel
//! odometry drifts from it, and its camera renders the building from the
//! true pose. On a stair flight the body rides the flight: its floor height
//! follows the flight and it pitches with it.

use nalgebra::{Isometry3, Vector3};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use stairway_plugin::{DepthImage, PinholeCamera};

use crate::noise::NoiseConfig;
use crate::odometry::OdometryConfig;
use crate::render::{IdealFrame, Renderer};
use crate::trajectory::{wrap, BasePose, MountConfig};

/// A simulated robot: where it is, where it believes it is, and its camera.
#[derive(Debug)]
pub struct LiveRobot {
    truth: BasePose,
    odom: BasePose,
    pitch_rad: f64,
    odometry: OdometryConfig,
    mount: MountConfig,
    base_from_camera: Isometry3<f64>,
    rng: Pcg64Mcg,
    seed: u64,
    frames: u64,
    time_s: f64,
    distance_m: f64,
    ideal: IdealFrame,
}

impl LiveRobot {
    /// A robot standing at `start`, its odometry starting with its own small error.
    pub fn new(start: BasePose, mount: MountConfig, odometry: OdometryConfig, seed: u64) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x0D0_0E72);
        let odom = odometry.start(&start, &mut rng);
        let base_from_camera = mount.base_from_camera();
        Self {
            truth: start,
            odom,
            pitch_rad: 0.0,
            odometry,
            mount,
            base_from_camera,
            rng,
            seed,
            frames: 0,
            time_s: 0.0,
            distance_m: 0.0,
            ideal: IdealFrame::default(),
        }
    }

    /// The true pose.
    pub fn truth(&self) -> BasePose {
        self.truth
    }

    /// The pose the odometry believes.
    pub fn odom(&self) -> BasePose {
        self.odom
    }

    /// Simulated time since the start \[s\].
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Distance driven, flights along their slope \[m\].
    pub fn distance_m(&self) -> f64 {
        self.distance_m
    }

    /// Moves by `forward_m` along the heading and turns by `turn_rad`, in
    /// `dt_s`; the floor under it rises by `rise_m` (on a flight) and the body
    /// pitches to `pitch_rad` (nose up positive). The odometry integrates the
    /// true motion with its errors; its height is the true one (a robot
    /// knows which floor it climbed to, not where on it it is).
    pub fn step(&mut self, forward_m: f64, turn_rad: f64, rise_m: f64, pitch_rad: f64, dt_s: f64) {
        let before = self.truth;
        let yaw = wrap(before.yaw + turn_rad);
        let (c, s) = (before.yaw.cos(), before.yaw.sin());
        self.truth = BasePose { x: before.x + c * forward_m, y: before.y + s * forward_m, z: before.z + rise_m, yaw };
        self.odom = self.odometry.advance(&self.odom, &before, &self.truth, &mut self.rng);
        self.pitch_rad = pitch_rad;
        self.time_s += dt_s.max(0.0);
        self.distance_m += forward_m.abs().hypot(rise_m);
    }

    /// Places the robot at `pose` without driving there (carried); the
    /// odometry is told the same motion, with its errors.
    pub fn carry_to(&mut self, pose: BasePose) {
        let before = self.truth;
        self.truth = pose;
        self.odom = self.odometry.advance(&self.odom, &before, &pose, &mut self.rng);
        self.pitch_rad = 0.0;
    }

    /// The true camera pose, with the body's pitch on a flight and its sway.
    pub fn camera_truth(&self) -> Isometry3<f64> {
        let pitch = Isometry3::rotation(Vector3::new(0.0, -self.pitch_rad, 0.0));
        self.truth.isometry() * pitch * self.mount.body_sway(self.time_s) * self.base_from_camera
    }

    /// The camera pose the robot believes: odometry, and the pitch its IMU reads.
    pub fn camera_odom(&self) -> Isometry3<f64> {
        let pitch = Isometry3::rotation(Vector3::new(0.0, -self.pitch_rad, 0.0));
        self.odom.isometry() * pitch * self.base_from_camera
    }

    /// Renders the depth frame the camera sees now, with the sensor's errors.
    pub fn render(&mut self, renderer: &Renderer, camera: &PinholeCamera, noise: &NoiseConfig) -> DepthImage {
        renderer.render(camera, &self.camera_truth(), &mut self.ideal);
        let mut depth = DepthImage::empty(camera.width, camera.height);
        let mut rng = Pcg64Mcg::seed_from_u64(self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ self.frames);
        noise.apply(&self.ideal, camera, &mut rng, &mut depth);
        self.frames += 1;
        depth
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_odometry_drifts_from_the_truth_and_the_camera_rides_the_pose() {
        let start = BasePose { x: 1.0, y: 2.0, z: 0.0, yaw: 0.0 };
        let mut robot = LiveRobot::new(start, MountConfig::default(), OdometryConfig::default(), 3);
        for _ in 0..300 {
            robot.step(0.02, 0.002, 0.0, 0.0, 0.05);
        }
        let (t, o) = (robot.truth(), robot.odom());
        assert!((robot.distance_m() - 6.0).abs() < 1e-9 && (robot.time_s() - 15.0).abs() < 1e-9);
        let error = (t.x - o.x).hypot(t.y - o.y);
        assert!(error > 1e-4 && error < 0.2, "drift {error}");
        let camera = robot.camera_truth().translation.vector;
        assert!((camera.z - MountConfig::default().height_m).abs() < 1e-9);
        // On a flight, nose up: the camera's optical axis (z) points up the slope.
        robot.step(0.1, 0.0, 0.07, 0.6, 0.1);
        let axis = robot.camera_truth().rotation * Vector3::z();
        assert!(axis.z > 0.5, "{axis:?}");
        assert!((robot.truth().z - 0.07).abs() < 1e-12 && (robot.odom().z - 0.07).abs() < 1e-12);
    }
}
