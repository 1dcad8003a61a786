//! ROS 2 messages in CDR, their type hashes (REP-2011), and the rosbag2
//! (MCAP) writer. The readers of
//! recordings and of the TF tree are in [`crate::input`].

pub mod bag_writer;
pub mod msgs;
pub mod stairway_msgs;
pub mod type_hash;
