//! Robot profiles, stairway traversability, the multi-floor graph and its
//! planner.
//!
//! This crate answers, for each robot, "may I use this stairway, and how
//! dearly?" and plans across floors with the answer. It builds on the
//! stairway models of `stairway-plugin` and, like it, knows nothing of
//! middleware or files.
//!
//! The crate is laid out for the planner issue; today it holds only the
//! floor identifiers that the simulator and the plugin already share.

/// Index of a floor of a building, counted from the lowest (0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct FloorId(pub usize);
