//! The gate every frame passes before the mapper, in `stairway run` and in
//! the node alike: frames whose pose cannot be right are skipped, and every
//! skip is counted by reason.

use std::collections::{BTreeMap, VecDeque};

use nalgebra::Isometry3;
use stairway_plugin::MapperError;

use crate::input::FrameSkip;

/// Refuses frames whose pose cannot be right: a stamp not after the last
/// accepted one (time going backwards, or a repeat), or a camera that
/// moved faster than [`PoseGate::max_speed_m_s`] since it (a teleport, a
/// relocalisation jump). The frame after a jump is judged against the
/// jumped pose, so a robot that really was moved carries on after one
/// skipped frame; a model never takes a frame from the wrong place.
#[derive(Clone, Debug)]
pub struct PoseGate {
    /// Fastest believable camera motion \[m/s\]. Default 3 (a running robot).
    pub max_speed_m_s: f64,
    /// Motion allowed whatever the time step \[m\]. Default 0.3.
    pub slack_m: f64,
    last: Option<(f64, nalgebra::Vector3<f64>)>,
}

impl Default for PoseGate {
    fn default() -> Self {
        Self { max_speed_m_s: 3.0, slack_m: 0.3, last: None }
    }
}

impl PoseGate {
    /// Checks the frame at `stamp_s` with camera pose `pose`.
    pub fn check(&mut self, stamp_s: f64, pose: &Isometry3<f64>) -> Result<(), FrameSkip> {
        let at = pose.translation.vector;
        let Some((t0, p0)) = self.last else {
            self.last = Some((stamp_s, at));
            return Ok(());
        };
        if stamp_s.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
            return Err(FrameSkip {
                reason: "time_backwards",
                detail: format!("frame at {stamp_s:.3} s: not after the last frame at {t0:.3} s"),
            });
        }
        self.last = Some((stamp_s, at));
        let moved = (at - p0).norm();
        let allowed = self.max_speed_m_s * (stamp_s - t0) + self.slack_m;
        if moved > allowed {
            return Err(FrameSkip {
                reason: "pose_jump",
                detail: format!(
                    "frame at {stamp_s:.3} s: the camera moved {moved:.2} m in {:.3} s (at most {allowed:.2} m believable)",
                    stamp_s - t0
                ),
            });
        }
        Ok(())
    }
}

/// The skip of a frame the mapper refused, by its error.
pub fn mapper_skip(stamp_s: f64, e: &MapperError) -> FrameSkip {
    let reason = match e {
        MapperError::Pose => "bad_pose",
        MapperError::NoDepth => "no_depth",
        _ => "bad_image",
    };
    FrameSkip { reason, detail: format!("frame at {stamp_s:.3} s: {e}") }
}

/// Skipped frames counted by reason, with the details of a few: the
/// latest [`SkipLog::LINES`] of them, or the first, as chosen.
#[derive(Clone, Debug, Default)]
pub struct SkipLog {
    /// Frames skipped, by reason (the report's and the status's `skipped`).
    pub counts: BTreeMap<String, u64>,
    /// The details kept.
    pub lines: VecDeque<String>,
    keep_latest: bool,
}

impl SkipLog {
    /// How many details are kept: enough to show what went wrong, bounded
    /// however long a run or a node goes on.
    pub const LINES: usize = 20;

    /// A log that keeps the first [`Self::LINES`] details (a run over a
    /// recording: what went wrong first).
    pub fn keeping_first() -> Self {
        Self::default()
    }

    /// A log that keeps the latest [`Self::LINES`] details (a live node: what
    /// goes wrong now).
    pub fn keeping_latest() -> Self {
        Self { keep_latest: true, ..Self::default() }
    }

    /// Counts `skip`; returns how many of its reason there are now.
    pub fn record(&mut self, skip: FrameSkip) -> u64 {
        let n = self.counts.entry(skip.reason.to_owned()).or_default();
        *n += 1;
        let n = *n;
        if self.lines.len() < Self::LINES {
            self.lines.push_back(skip.detail);
        } else if self.keep_latest {
            self.lines.pop_front();
            self.lines.push_back(skip.detail);
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    use super::*;

    fn at(x: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity())
    }

    #[test]
    fn the_gate_refuses_time_going_back_and_teleports_and_follows_a_real_move() {
        let mut gate = PoseGate::default();
        assert!(gate.check(1.0, &at(0.0)).is_ok(), "the first frame sets the reference");
        assert!(gate.check(1.1, &at(0.2)).is_ok(), "2 m/s is believable");
        assert_eq!(gate.check(1.1, &at(0.2)).map_err(|s| s.reason), Err("time_backwards"), "a repeated stamp");
        assert_eq!(gate.check(1.05, &at(0.2)).map_err(|s| s.reason), Err("time_backwards"));
        assert_eq!(gate.check(f64::NAN, &at(0.2)).map_err(|s| s.reason), Err("time_backwards"), "NaN is not after");
        // 3 m/s for 0.1 s plus 0.3 m of slack: 0.6 m allowed, 10 m is a jump.
        assert_eq!(gate.check(1.2, &at(10.2)).map_err(|s| s.reason), Err("pose_jump"));
        // The frame after a jump is judged from the jumped pose.
        assert!(gate.check(1.3, &at(10.3)).is_ok(), "a robot that really was moved carries on");
        assert!(gate.check(1.4, &at(10.3 + 0.59)).is_ok(), "just within 3 m/s and the slack");
        assert_eq!(gate.check(1.5, &at(10.89 + 0.61)).map_err(|s| s.reason), Err("pose_jump"), "just beyond it");
    }

    #[test]
    fn the_skip_log_counts_every_skip_and_keeps_the_first_or_the_latest_details() {
        let skip =
            |k: usize| FrameSkip { reason: if k % 2 == 0 { "no_pose" } else { "bad_image" }, detail: k.to_string() };
        let (mut first, mut latest) = (SkipLog::keeping_first(), SkipLog::keeping_latest());
        for k in 0..50 {
            first.record(skip(k));
            latest.record(skip(k));
        }
        for log in [&first, &latest] {
            assert_eq!(log.counts.get("no_pose"), Some(&25));
            assert_eq!(log.counts.get("bad_image"), Some(&25));
            assert_eq!(log.lines.len(), SkipLog::LINES);
        }
        assert_eq!(first.lines.front().map(String::as_str), Some("0"));
        assert_eq!(first.lines.back().map(String::as_str), Some("19"));
        assert_eq!(latest.lines.front().map(String::as_str), Some("30"));
        assert_eq!(latest.lines.back().map(String::as_str), Some("49"));
    }

    #[test]
    fn mapper_errors_become_their_reasons() {
        assert_eq!(mapper_skip(1.0, &MapperError::Pose).reason, "bad_pose");
        assert_eq!(mapper_skip(1.0, &MapperError::NoDepth).reason, "no_depth");
    }
}
