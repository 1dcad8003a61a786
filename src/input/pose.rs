//! Poses looked up by time: linear interpolation of position and spherical
//! interpolation of rotation between the two samples around a stamp.

use nalgebra::{Isometry3, Translation3};

/// A pose with its time stamp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedPose {
    /// Time stamp \[s\].
    pub stamp_s: f64,
    /// The camera's optical frame in the reference frame.
    pub pose: Isometry3<f64>,
}

/// Samples further than this from a stamp are not extrapolated \[s\].
pub const MAX_EXTRAPOLATION_S: f64 = 0.02;

/// The pose at `stamp_s` from samples sorted by time; `None` before the
/// first or after the last (beyond [`MAX_EXTRAPOLATION_S`]) or when the
/// samples around it are further apart than `max_gap_s`.
pub fn interpolate(samples: &[StampedPose], stamp_s: f64, max_gap_s: f64) -> Option<Isometry3<f64>> {
    if !stamp_s.is_finite() || samples.is_empty() {
        return None;
    }
    let i = samples.partition_point(|p| p.stamp_s <= stamp_s);
    let near = |p: &StampedPose| ((p.stamp_s - stamp_s).abs() <= MAX_EXTRAPOLATION_S).then_some(p.pose);
    match (i.checked_sub(1).map(|k| &samples[k]), samples.get(i)) {
        (Some(a), Some(b)) => {
            let gap = b.stamp_s - a.stamp_s;
            if gap > max_gap_s {
                return near(a).or_else(|| near(b));
            }
            let t = if gap > 0.0 { (stamp_s - a.stamp_s) / gap } else { 0.0 };
            // At a sample's own stamp, that sample exactly (a blend rounds).
            Some(if t == 0.0 { a.pose } else { blend(&a.pose, &b.pose, t) })
        }
        (Some(a), None) => near(a),
        (None, Some(b)) => near(b),
        (None, None) => None,
    }
}

/// The pose a fraction `t` of the way from `a` to `b`.
pub fn blend(a: &Isometry3<f64>, b: &Isometry3<f64>, t: f64) -> Isometry3<f64> {
    let p = a.translation.vector.lerp(&b.translation.vector, t);
    let r = a.rotation.try_slerp(&b.rotation, t, 1e-9).unwrap_or(a.rotation);
    Isometry3::from_parts(Translation3::from(p), r)
}

#[cfg(test)]
mod tests {
    use nalgebra::{UnitQuaternion, Vector3};

    use super::*;

    #[test]
    fn halfway_is_halfway_and_outside_is_none() {
        let a = Isometry3::identity();
        let b = Isometry3::from_parts(
            Translation3::new(2.0, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0),
        );
        let samples = [StampedPose { stamp_s: 1.0, pose: a }, StampedPose { stamp_s: 2.0, pose: b }];
        let mid = interpolate(&samples, 1.5, 1.0).unwrap();
        assert!((mid.translation.vector.x - 1.0).abs() < 1e-12);
        assert!((mid.rotation.angle() - 0.5).abs() < 1e-12);
        assert!(interpolate(&samples, 0.5, 1.0).is_none());
        assert!(interpolate(&samples, 2.01, 1.0).is_some());
        assert!(interpolate(&samples, 2.5, 1.0).is_none());
        assert!(interpolate(&samples, 1.5, 0.5).is_none(), "a gap wider than allowed");
        assert!(interpolate(&samples, f64::NAN, 1.0).is_none());
    }
}
