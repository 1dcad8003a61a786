//! Stairway live on Zenoh.
//!
//! - [`node`]: the plugin as a node. It subscribes to a robot's depth
//!   images, camera info and TF as ROS 2 CDR on the keys that
//!   `zenoh-bridge-ros2dds` uses, runs the mapper, and publishes what it
//!   finds under `stairway/<robot-id>/` (JSON), plus ROS 2 occupancy grids
//!   and markers on bridge-style keys.
//! - [`fleet`]: merges the stairways of several robots into one fleet map.
//! - [`player`]: plays a recording into Zenoh, each topic on its own key.
//!
//! All robots of a fleet are assumed to share one map frame (the `map`
//! of a multi-robot SLAM, or one prior map every robot localises in):
//! stairways are merged by where they are, with no frame alignment.

//! The parts that touch the network (the node, the player, the session,
//! the fleet's service) need the `zenoh` feature (on by default); the
//! schemas, the fleet's fusion, the snapshots and the ROS messages out do not.

pub mod fleet;
pub mod keys;
#[cfg(feature = "zenoh")]
pub mod node;
#[cfg(feature = "zenoh")]
pub mod player;
pub mod rmw_zenoh;
#[cfg(feature = "zenoh")]
pub mod ros_link;
pub mod ros_out;
pub mod schema;
#[cfg(feature = "zenoh")]
pub mod session;
pub mod snapshot;
