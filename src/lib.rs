//! Stairway, the application: recordings in, the pipeline, results out.
//! The algorithms live in `stairway-plugin` (detection, modeling, maps) and
//! `stairway-costmap` (robots, verdicts, planning); the simulated world and
//! its ground truth in `stairway-sim`. The modules follow the data:
//!
//! - [`input`]: TUM folders, rosbag2/MCAP recordings, TF, PCD clouds, and
//!   simulated sweeps, all as [`input::InputFrame`]s;
//! - [`pipeline`]: the frame loop and the pose gate;
//! - [`report`]: the JSON schema of `report.json` and of the node's stairways;
//! - [`output`]: `results.mcap`, floor maps, pictures and simulated recordings;
//! - [`engine`]: `stairway run`'s three threads: input, detection, and the
//!   pipeline with its outputs;
//! - [`eval`]: Table I's evaluation against a simulation's ground truth;
//! - [`explore`]: closed-loop exploration of a simulated building;
//! - [`live`]: Zenoh: the node, the fleet merger, the player;
//! - [`ros`]: ROS 2 messages in CDR and the rosbag2 writer;
//! - [`fuzz`]: the fuzz targets of every decoder of outside bytes.

pub mod engine;
pub mod eval;
pub mod explore;
pub mod fuzz;
pub mod input;
pub mod live;
pub mod output;
pub mod pipeline;
pub mod report;
pub mod ros;
