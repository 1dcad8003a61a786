//! Integration tests: one binary, one module per topic.

mod buildings;
mod sim;
mod sim_recording;
