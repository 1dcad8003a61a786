//! Stairway, the application: the command line, the simulated depth camera,
//! recordings in and results out. The algorithms live in `stairway-plugin`
//! (detection, modeling, maps) and `stairway-costmap` (robots, verdicts,
//! planning); this crate is the glue around them.

pub mod building;
pub mod demo;
pub mod eval;
pub mod floor_picture;
pub mod fuzz;
pub mod live;
pub mod outputs;
pub mod pcd;
pub mod picture;
pub mod pipeline;
pub mod pose;
pub mod record;
pub mod ros;
pub mod sim;
pub mod tum;
