//! Robot profiles, stairway traversability, the multi-floor graph and its
//! planner.
//!
//! This crate answers, for each robot, "may I use this stairway, and how
//! dearly?" and plans across floors with the answer: per-floor costmaps
//! with nav2's values, a petgraph graph over every floor's cells joined by
//! portal edges, and A* over it. It builds on the occupancy grids and
//! portals of `stairway-plugin` and knows nothing of middleware; it reads a
//! robot profile from a file only when asked to.
//!
//! ```
//! use stairway_costmap::{judge, RobotProfile, VerdictConfig};
//! use stairway_plugin::{Portal, Seen, StdErrors};
//!
//! let robot = RobotProfile { name: "turtlebot".into(), max_step_height_m: 0.01, ..RobotProfile::default() };
//! let portal = Portal {
//!     stairway: 0, name: None, bottom_floor: Some(0), top_floor: Some(1),
//!     bottom_m: [0.0, 0.0, 0.0], top_m: [2.0, 0.0, 1.57],
//!     step_height_m: 0.196, step_depth_m: 0.254, width_m: 0.965, pitch_deg: 37.6, step_count: 8,
//!     std_error: StdErrors { step_height_m: 0.001, step_depth_m: 0.002, width_m: 0.02, pitch_deg: 0.3 },
//!     seen: Seen::WHOLE,
//! };
//! let verdict = judge(&robot, &portal, &VerdictConfig::default());
//! assert!(!verdict.ok);
//! assert!(verdict.reasons[0].starts_with("step height 0.196 m exceeds 0.010 m"));
//! ```

pub mod costmap;
pub mod explore;
pub mod floors;
pub mod frontier;
pub mod graph;
pub mod robot;
pub mod verdict;

pub use costmap::{Costmap, INSCRIBED, LETHAL, NO_INFORMATION};
pub use explore::{ExploreConfig, ExploreGoal, ExploreTarget, Explorer};
pub use floors::{FloorGraph, FloorLink};
pub use frontier::{frontiers, Frontier, FrontierGoal, FrontierTarget};
pub use graph::{FloorPlanner, Plan, PlanError, PortalSlot, PortalUse, Waypoint};
pub use robot::{ProfileError, RobotProfile};
pub use verdict::{
    judge, judge_descent, judge_going, portal_cost, Check, Direction, Traversability, UncertainPolicy, Verdict,
    VerdictConfig,
};
