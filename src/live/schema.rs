//! The JSON a node and the fleet publish. Each type is one message's
//! schema; the README shows an example of each.
//!
//! | key | type |
//! |---|---|
//! | `stairway/<id>/stairways` | `[`[`StairwayReport`]`]` (the report's array) |
//! | `stairway/<id>/portals` | `[`[`Portal`]`]` |
//! | `stairway/<id>/verdicts` | [`Verdicts`] |
//! | `stairway/<id>/status` | [`Status`] |
//! | `stairway/<id>/state` (queryable) | [`NodeState`] |
//! | `stairway/fleet/stairways` | `[`[`FleetStairway`]`]` |
//! | `stairway/fleet/state` (queryable) | [`FleetState`] |

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use stairway_plugin::Portal;

pub use crate::report::StairwayReport;

/// A node's counters and rates (`stairway/<id>/status`, once a second).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// The node's robot id.
    pub robot_id: String,
    /// Its robot profile's name.
    pub robot: String,
    /// Seconds since the node started.
    pub uptime_s: f64,
    /// Depth messages received.
    pub frames_in: u64,
    /// Depth messages dropped unprocessed because a newer one came first.
    pub frames_dropped: u64,
    /// Frames fed to the mapper.
    pub frames_processed: u64,
    /// Frames with a detection.
    pub detections: u64,
    /// Frames or messages skipped, by reason (`bad_image`, `no_pose`, `bad_camera_info`, ...).
    pub skipped: BTreeMap<String, u64>,
    /// Depth messages per second received, over the last status period.
    pub input_hz: f64,
    /// Frames per second processed, over the last status period.
    pub processed_hz: f64,
    /// Time from a depth message's arrival to its stairway update's
    /// publication, over the last 1000 updates \[ms\].
    pub latency_ms: Latency,
    /// Stairways this robot reports.
    pub stairways: usize,
    /// Stairways learnt from the fleet that this robot has not seen.
    pub fleet_stairways: usize,
    /// The last few skip and error messages.
    pub log: Vec<String>,
}

/// Median and 99th percentile \[ms\].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Samples.
    pub samples: usize,
}

/// Where a stairway in a robot's graph comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// This robot's own model.
    Own,
    /// The fleet map (seen by other robots only).
    Fleet,
}

/// One stairway as this robot costs it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VerdictEntry {
    /// The robot's stairway id (`own`) or the fleet's (`fleet`).
    pub stairway: usize,
    /// Where the model comes from.
    pub source: Source,
    /// Floor elevation at its foot \[m\].
    pub bottom_z_m: f64,
    /// Floor elevation at its head \[m\].
    pub top_z_m: f64,
    /// Whether the robot's planner may use it.
    pub ok: bool,
    /// Failed or uncertain checks, in words with margins.
    pub reasons: Vec<String>,
    /// Probability of being within every limit (`null` when unknown).
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub probability: f64,
    /// Cost of the traversal, when usable.
    pub cost: Option<f64>,
}

/// `stairway/<id>/verdicts`: every stairway the robot knows, costed with
/// its own limits, and the floors it can reach over them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Verdicts {
    /// The robot id.
    pub robot_id: String,
    /// The robot profile's name.
    pub robot: String,
    /// Own and fleet stairways.
    pub verdicts: Vec<VerdictEntry>,
    /// Floor elevations of the robot's floor graph \[m\] (its own floors
    /// first, then those only fleet stairways lead to).
    pub floors_m: Vec<f64>,
    /// The floors (indices into `floors_m`) reachable from the lowest one
    /// over usable stairways.
    pub reachable_floors: Vec<usize>,
}

/// `stairway/<id>/state`: everything, for a late joiner.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NodeState {
    /// The robot id.
    pub robot_id: String,
    /// The map frame of every position.
    pub frame_id: String,
    /// The robot's floors \[m\].
    pub floors_m: Vec<f64>,
    /// The report's stairway array.
    pub stairways: Vec<StairwayReport>,
    /// Portals.
    pub portals: Vec<Portal>,
    /// Verdicts, with fleet stairways.
    pub verdicts: Verdicts,
    /// Counters.
    pub status: Status,
}

/// A robot's part in a fleet stairway.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Contributor {
    /// The robot id.
    pub robot_id: String,
    /// The robot's id for the stairway.
    pub stairway: usize,
    /// Its observations.
    pub observations: usize,
    /// When the fleet last heard of it, Unix time \[s\].
    pub last_seen_s: f64,
}

/// One stairway of the fleet map: the robots' estimates fused.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FleetStairway {
    /// The fused model, in the report's layout; `id` is the fleet's id.
    #[serde(flatten)]
    pub model: StairwayReport,
    /// Who saw it, and when last.
    pub robots: Vec<Contributor>,
}

/// `stairway/fleet/state`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FleetState {
    /// The fleet map.
    pub stairways: Vec<FleetStairway>,
    /// Robots heard from, with when last \[Unix s\].
    pub robots: BTreeMap<String, f64>,
    /// Updates merged.
    pub updates: u64,
    /// Updates refused, by reason.
    pub refused: BTreeMap<String, u64>,
}
