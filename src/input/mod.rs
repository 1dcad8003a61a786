//! What comes into the pipeline: depth frames with their intrinsics and
//! camera poses, from TUM folders ([`tum`]), rosbag2/MCAP recordings
//! ([`bag`], with the TF tree of [`tf`]), organized point clouds ([`pcd`]),
//! or a simulated sweep ([`simulated`]).

pub mod bag;
pub mod mcap_reader;
pub mod pcd;
pub mod pose;
pub mod simulated;
pub mod tf;
pub mod tum;

use nalgebra::Isometry3;
use stairway_plugin::{DepthImage, PinholeCamera};

/// One frame from a recording.
pub struct InputFrame {
    /// Time stamp \[s\].
    pub stamp_s: f64,
    /// The depth image.
    pub depth: DepthImage,
    /// Its intrinsics.
    pub camera: PinholeCamera,
    /// The camera pose at the stamp (`frame_id` from the optical frame), if known.
    pub pose: Option<Isometry3<f64>>,
}

/// A frame that could not be used, with the reason's key for `skipped`.
#[derive(Debug)]
pub struct FrameSkip {
    /// Key in the report's `skipped` (`no_pose`, `bad_image`, ...).
    pub reason: &'static str,
    /// What was wrong, for the log.
    pub detail: String,
}
