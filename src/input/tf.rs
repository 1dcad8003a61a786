//! A TF tree from `/tf` and `/tf_static`, looked up by time with
//! interpolation between samples.

use std::collections::HashMap;

use nalgebra::{Isometry3, Quaternion as NaQuaternion, Translation3, UnitQuaternion};

use super::pose::StampedPose;
use crate::input::pose::interpolate;
use crate::ros::msgs::{Odometry, TransformStamped};

/// Dynamic transforms further apart than this are not interpolated \[s\].
pub const MAX_GAP_S: f64 = 1.0;

#[derive(Clone, Debug, Default)]
struct Link {
    parent: String,
    samples: Vec<StampedPose>,
}

/// Every transform seen, by child frame.
#[derive(Clone, Debug, Default)]
pub struct TfBuffer {
    dynamic: HashMap<String, Link>,
    fixed: HashMap<String, (String, Isometry3<f64>)>,
    latest_s: f64,
}

/// `parent_from_child` of a transform message, if it is finite and its rotation is not zero.
pub fn isometry(t: &crate::ros::msgs::Transform) -> Option<Isometry3<f64>> {
    let (p, q) = (t.translation, t.rotation);
    let q = NaQuaternion::new(q.w, q.x, q.y, q.z);
    let finite = [p.x, p.y, p.z, q.w, q.i, q.j, q.k].iter().all(|v| v.is_finite());
    (finite && q.norm() > 1e-6)
        .then(|| Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), UnitQuaternion::from_quaternion(q)))
}

impl TfBuffer {
    /// Adds the transforms of one `TFMessage`; `is_static` for `/tf_static`.
    /// Returns how many were unusable (non-finite, or a frame its own parent).
    pub fn add(&mut self, transforms: &[TransformStamped], is_static: bool) -> usize {
        let mut bad = 0;
        for t in transforms {
            let (parent, child) = (t.header.frame_id.trim_start_matches('/'), t.child_frame_id.trim_start_matches('/'));
            let Some(pose) = isometry(&t.transform).filter(|_| parent != child && !child.is_empty()) else {
                bad += 1;
                continue;
            };
            if is_static {
                self.fixed.insert(child.to_owned(), (parent.to_owned(), pose));
            } else {
                self.push(parent, child, t.header.stamp.seconds(), pose);
            }
        }
        bad
    }

    /// Adds an odometry message as the dynamic transform `header.frame_id` -> `child_frame_id`.
    pub fn add_odometry(&mut self, odom: &Odometry) -> bool {
        let p = odom.pose.pose;
        let t = crate::ros::msgs::Transform { translation: p.position, rotation: p.orientation };
        let (parent, child) =
            (odom.header.frame_id.trim_start_matches('/'), odom.child_frame_id.trim_start_matches('/'));
        match isometry(&t).filter(|_| parent != child && !child.is_empty()) {
            Some(pose) => {
                self.push(parent, child, odom.header.stamp.seconds(), pose);
                true
            }
            None => false,
        }
    }

    /// Adds a fixed transform (a camera mount given on the command line).
    pub fn add_fixed(&mut self, parent: &str, child: &str, parent_from_child: Isometry3<f64>) {
        self.fixed.insert(child.to_owned(), (parent.to_owned(), parent_from_child));
    }

    fn push(&mut self, parent: &str, child: &str, stamp_s: f64, pose: Isometry3<f64>) {
        let link = self
            .dynamic
            .entry(child.to_owned())
            .or_insert_with(|| Link { parent: parent.to_owned(), samples: Vec::new() });
        link.parent = parent.to_owned();
        let at = link.samples.partition_point(|s| s.stamp_s <= stamp_s);
        link.samples.insert(at, StampedPose { stamp_s, pose });
        self.latest_s = self.latest_s.max(stamp_s);
    }

    /// Forgets dynamic samples older than `stamp_s`, keeping each link's
    /// newest one older than it (so a lookup at `stamp_s` still
    /// interpolates): a live buffer stays bounded, as tf2's 10 s cache.
    pub fn forget_before(&mut self, stamp_s: f64) {
        for link in self.dynamic.values_mut() {
            let older = link.samples.partition_point(|s| s.stamp_s < stamp_s);
            if older > 1 {
                link.samples.drain(..older - 1);
            }
        }
    }

    /// Dynamic samples held, over all links.
    pub fn sample_count(&self) -> usize {
        self.dynamic.values().map(|l| l.samples.len()).sum()
    }

    /// The newest dynamic stamp seen \[s\].
    pub fn latest_s(&self) -> f64 {
        self.latest_s
    }

    /// `root_from_frame` at `stamp_s`, walking up from `frame` to `root`.
    pub fn lookup(&self, root: &str, frame: &str, stamp_s: f64) -> Option<Isometry3<f64>> {
        let mut pose = Isometry3::identity();
        let mut at = frame.trim_start_matches('/').to_owned();
        for _ in 0..64 {
            if at == root {
                return Some(pose);
            }
            let (parent, parent_from_at) = if let Some((p, fixed)) = self.fixed.get(&at) {
                (p.clone(), *fixed)
            } else {
                let link = self.dynamic.get(&at)?;
                (link.parent.clone(), interpolate(&link.samples, stamp_s, MAX_GAP_S)?)
            };
            pose = parent_from_at * pose;
            at = parent;
        }
        None
    }

    /// The root a camera pose is looked up from: `map` if `frame`'s chain
    /// reaches it, else `odom`; `None` while it reaches neither.
    pub fn root_of(&self, frame: &str) -> Option<&'static str> {
        ["map", "odom"].into_iter().find(|r| self.reaches(r, frame))
    }

    /// Whether `frame`'s chain reaches `root` (at any time).
    pub fn reaches(&self, root: &str, frame: &str) -> bool {
        let mut at = frame.trim_start_matches('/').to_owned();
        for _ in 0..64 {
            if at == root {
                return true;
            }
            match self.fixed.get(&at).map(|(p, _)| p).or_else(|| self.dynamic.get(&at).map(|l| &l.parent)) {
                Some(p) => at = p.clone(),
                None => return false,
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::ros::msgs::{Header, Quaternion, Time, Transform, Vector3 as V3};

    fn ts(parent: &str, child: &str, t: f64, x: f64, yaw: f64) -> TransformStamped {
        TransformStamped {
            header: Header { stamp: Time::from_seconds(t), frame_id: parent.into() },
            child_frame_id: child.into(),
            transform: Transform {
                translation: V3 { x, y: 0.0, z: 0.0 },
                rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw).into(),
            },
        }
    }

    #[test]
    fn a_chain_with_a_static_mount_interpolates() {
        let mut tf = TfBuffer::default();
        tf.add(&[ts("odom", "base_link", 1.0, 0.0, 0.0), ts("odom", "base_link", 2.0, 1.0, 0.2)], false);
        tf.add(&[ts("base_link", "camera", 0.0, 0.5, 0.0)], true);
        let p = tf.lookup("odom", "camera", 1.5).unwrap();
        let expected = Isometry3::from_parts(
            Translation3::new(0.5, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1),
        ) * Isometry3::translation(0.5, 0.0, 0.0);
        assert!((p.translation.vector - expected.translation.vector).norm() < 1e-9);
        assert!(p.rotation.angle_to(&expected.rotation) < 1e-9);
        assert!(tf.reaches("odom", "camera") && !tf.reaches("map", "camera"));
        assert!(tf.lookup("odom", "camera", 5.0).is_none(), "no extrapolation");
        assert!(tf.lookup("map", "camera", 1.5).is_none());
    }

    #[test]
    fn bad_transforms_are_counted_not_kept() {
        let mut tf = TfBuffer::default();
        let mut nan = ts("odom", "base", 1.0, f64::NAN, 0.0);
        assert_eq!(tf.add(std::slice::from_ref(&nan), false), 1);
        nan.transform.translation.x = 0.0;
        nan.transform.rotation = Quaternion::default();
        assert_eq!(tf.add(&[nan, ts("a", "a", 1.0, 0.0, 0.0)], false), 2);
        assert!(!tf.reaches("odom", "base"));
    }
}
