//! Integration tests: one binary, one module per topic.

// A test fails by panicking; helpers unwrap as tests do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

pub use common::scratch;

mod buildings;
mod detect;
mod explore;
mod fuzz;
mod model;
mod octomap;
mod pipeline;
mod plan;
mod real_data;
mod rmw_zenoh;
mod ros_msgs;
mod rosbag;
mod run;
mod sim;
mod sim_recording;
mod zenoh;
mod zenoh_security;
