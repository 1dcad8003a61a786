//! Robot trajectories: teleoperated-style sweeps that look at each stairway
//! (and each view) from several headings and distances, and plain driving
//! along a building's routes.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::free_space::FreeSpace;

/// A robot's pose on a floor: `base_link` in the map, z up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BasePose {
    /// Position \[m\].
    pub x: f64,
    /// Position \[m\].
    pub y: f64,
    /// Elevation of the floor it stands on \[m\].
    pub z: f64,
    /// Heading \[rad\].
    pub yaw: f64,
}

impl BasePose {
    /// `map_from_base` as an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, self.z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw),
        )
    }
}

/// Where the depth camera sits on the robot. Every field has a default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MountConfig {
    /// Height of the optical centre above the floor \[m\]. Default `0.45`
    /// (PackBot-like; a TurtleBot's is about `0.3`).
    pub height_m: f64,
    /// Downward tilt of the optical axis \[deg\]. Default `0`: level, so that
    /// the upper steps of an ascending flight stay in view.
    pub tilt_deg: f64,
    /// Forward offset from `base_link` \[m\]. Default `0.1`.
    pub forward_m: f64,
    /// Amplitude of the body's rocking in pitch and roll, which the
    /// odometry does not report \[deg\]. Default `0`.
    pub body_sway_deg: f64,
    /// Period of the rocking in pitch (roll's is 1.37 times as long, so
    /// the two never lock) \[s\]. Default `1.5`.
    pub body_sway_period_s: f64,
}

impl Default for MountConfig {
    fn default() -> Self {
        Self { height_m: 0.45, tilt_deg: 0.0, forward_m: 0.1, body_sway_deg: 0.0, body_sway_period_s: 1.5 }
    }
}

impl MountConfig {
    /// `base_from_camera`: the camera's optical frame (z forward, x right,
    /// y down) in `base_link` (x forward, y left, z up).
    pub fn base_from_camera(&self) -> Isometry3<f64> {
        let optical = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ));
        let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), self.tilt_deg.to_radians());
        Isometry3::from_parts(
            Translation3::new(self.forward_m, 0.0, self.height_m),
            UnitQuaternion::from_rotation_matrix(&(tilt * optical)),
        )
    }

    /// The body's rocking at time `t_s`, about `base_link`'s origin on the floor.
    pub fn body_sway(&self, t_s: f64) -> Isometry3<f64> {
        let period = self.body_sway_period_s;
        if self.body_sway_deg == 0.0 || !self.body_sway_deg.is_finite() || !period.is_finite() || period <= 0.0 {
            return Isometry3::identity();
        }
        let phase = std::f64::consts::TAU * t_s / self.body_sway_period_s;
        let amplitude = self.body_sway_deg.to_radians();
        let pitch = amplitude * phase.sin();
        let roll = amplitude * (phase / 1.37 + 1.0).sin();
        Isometry3::rotation(Vector3::new(roll, pitch, 0.0))
    }
}

/// How the robot moves. Every field has a default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Driving speed \[m/s\]. Default `0.4`.
    pub speed_m_s: f64,
    /// Turning speed \[deg/s\]. Default `40`.
    pub turn_rate_deg_s: f64,
    /// Camera frame rate \[Hz\]. Default `30`.
    pub frame_rate_hz: f64,
    /// Headings of the approaches, from the stairway's axis \[deg\]. Default `[-45, -20, 0, 20, 45]`.
    pub sweep_headings_deg: Vec<f64>,
    /// Closest approach to the foot of a stairway \[m\]. Default `1.0`.
    pub near_m: f64,
    /// Closest approach to the head of a stairway, from the floor above
    /// \[m\]. Default `0.5`: a camera 0.5 m high must come within about
    /// 0.8 m of the head of a 32 deg flight to see past its top nosing.
    pub head_near_m: f64,
    /// Farthest start of an approach \[m\]. Default `5.0`.
    pub far_m: f64,
    /// Amplitude of the operator's side-to-side panning \[deg\]. Default `6`.
    pub sway_deg: f64,
    /// Period of the panning \[s\]. Default `4`.
    pub sway_period_s: f64,
    /// Robot radius for keeping off walls \[m\]. Default `0.3`.
    pub robot_radius_m: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            speed_m_s: 0.4,
            turn_rate_deg_s: 40.0,
            frame_rate_hz: 30.0,
            sweep_headings_deg: vec![-45.0, -20.0, 0.0, 20.0, 45.0],
            near_m: 1.0,
            head_near_m: 0.5,
            far_m: 5.0,
            sway_deg: 6.0,
            sway_period_s: 4.0,
            robot_radius_m: 0.3,
        }
    }
}

/// Something to sweep the camera over: a point on the floor, looked at from
/// around the direction `from_rad` (pointing from the target to the robot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepTarget {
    /// Where the approaches end, near the target \[m\].
    pub anchor: [f64; 2],
    /// The point the camera looks at \[m\].
    pub look_at: [f64; 2],
    /// Direction from the target towards the approaching robot \[rad\].
    pub from_rad: f64,
    /// Closest approach \[m\].
    pub near_m: f64,
}

/// A keyframe the robot passes: position, heading, and whether it keeps
/// looking at a point while driving there.
#[derive(Clone, Copy, Debug)]
struct Keyframe {
    p: [f64; 2],
    look_at: Option<[f64; 2]>,
}

/// Keyframes of the approaches to each target, joined by free routes.
pub fn sweep_keyframes(targets: &[SweepTarget], free: &FreeSpace, config: &TrajectoryConfig) -> Vec<[f64; 4]> {
    let mut keys: Vec<Keyframe> = Vec::new();
    for target in targets {
        for heading in &config.sweep_headings_deg {
            let Some((far, near)) = approach(target, heading.to_radians(), free, config) else {
                continue;
            };
            if let Some(last) = keys.last().map(|k| k.p) {
                match free.route(last, far) {
                    Some(route) => keys.extend(route[1..].iter().map(|&p| Keyframe { p, look_at: None })),
                    None => continue,
                }
            } else {
                keys.push(Keyframe { p: far, look_at: Some(target.look_at) });
            }
            if let Some(k) = keys.last_mut() {
                k.look_at = Some(target.look_at);
            }
            keys.push(Keyframe { p: near, look_at: Some(target.look_at) });
        }
    }
    orient(&keys)
}

/// Keyframes that drive along a route, facing the direction of travel.
pub fn route_keyframes(waypoints: &[[f64; 2]]) -> Vec<[f64; 4]> {
    orient(&waypoints.iter().map(|&p| Keyframe { p, look_at: None }).collect::<Vec<_>>())
}

/// `[x, y, yaw, looking]` per keyframe: looking keyframes face their point,
/// others the direction of travel.
fn orient(keys: &[Keyframe]) -> Vec<[f64; 4]> {
    let mut out = Vec::with_capacity(keys.len());
    for (i, k) in keys.iter().enumerate() {
        let yaw = match k.look_at {
            Some(t) => (t[1] - k.p[1]).atan2(t[0] - k.p[0]),
            None => {
                let (a, b) = if i + 1 < keys.len() {
                    (k.p, keys[i + 1].p)
                } else if i > 0 {
                    (keys[i - 1].p, k.p)
                } else {
                    (k.p, k.p)
                };
                (b[1] - a[1]).atan2(b[0] - a[0])
            }
        };
        out.push([k.p[0], k.p[1], yaw, f64::from(u8::from(k.look_at.is_some()))]);
    }
    out
}

/// The shortest approach driven \[m\]: a robot that is set down looks along
/// at least this much of its way in.
const MIN_APPROACH_M: f64 = 2.0;

/// The start and end of one approach at `heading` off the target's axis, as
/// far out as free space allows (at least [`MIN_APPROACH_M`] of driving), or `None`.
fn approach(
    target: &SweepTarget,
    heading: f64,
    free: &FreeSpace,
    config: &TrajectoryConfig,
) -> Option<([f64; 2], [f64; 2])> {
    let dir = [(target.from_rad + heading).cos(), (target.from_rad + heading).sin()];
    let at = |d: f64| [target.anchor[0] + dir[0] * d, target.anchor[1] + dir[1] * d];
    let mut near = target.near_m;
    while !free.is_free(at(near)) {
        near += 0.1;
        if near > target.near_m + 1.0 {
            return None;
        }
    }
    let mut far = config.far_m.max(near + MIN_APPROACH_M);
    while far > near + MIN_APPROACH_M && !free.segment_free(at(near), at(far)) {
        far -= 0.1;
    }
    free.segment_free(at(near), at(far)).then(|| (at(far), at(near)))
}

/// Samples base poses at the frame rate along keyframes `[x, y, yaw, _]`,
/// moving and turning at the configured speeds, with the operator's panning.
pub fn sample(keys: &[[f64; 4]], floor_z: f64, config: &TrajectoryConfig) -> Vec<BasePose> {
    let dt = 1.0 / config.frame_rate_hz;
    let turn = config.turn_rate_deg_s.to_radians();
    let mut out = Vec::new();
    let mut t = 0.0;
    for pair in keys.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let dyaw = wrap(b[2] - a[2]);
        let distance = (b[0] - a[0]).hypot(b[1] - a[1]);
        let duration = (distance / config.speed_m_s).max(dyaw.abs() / turn).max(dt);
        let steps = (duration / dt).round().max(1.0) as usize;
        for k in 0..steps {
            let s = k as f64 / steps as f64;
            let sway = config.sway_deg.to_radians() * (std::f64::consts::TAU * t / config.sway_period_s).sin();
            out.push(BasePose {
                x: a[0] + s * (b[0] - a[0]),
                y: a[1] + s * (b[1] - a[1]),
                z: floor_z,
                yaw: wrap(a[2] + s * dyaw + sway),
            });
            t += dt;
        }
    }
    if let Some(last) = keys.last() {
        out.push(BasePose { x: last[0], y: last[1], z: floor_z, yaw: last[2] });
    }
    out
}

pub use stairway_plugin::angle::wrap;

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn camera_looks_forward_and_down() {
        let mount = MountConfig { tilt_deg: 30.0, ..MountConfig::default() };
        let axis = mount.base_from_camera().rotation * Vector3::z();
        assert!(axis.x > 0.8 && axis.z < -0.45 && axis.y.abs() < 1e-12, "{axis:?}");
        let right = mount.base_from_camera().rotation * Vector3::x();
        assert!((right - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        let origin = mount.base_from_camera() * Point3::origin();
        assert!((origin.z - 0.45).abs() < 1e-12);
    }
}
