//! Building descriptions: the TOML files under `maps/` that the simulator
//! renders and the planner plans over.

mod description;
mod furniture;
mod load;
mod occupancy;
mod solids;
mod stairs;

pub use description::{
    Building, Door, Floor, FurnitureItem, FurnitureKind, MidLanding, Obstacle, Path, Place, Ramp, Sides, Stair, View,
    Wall,
};
pub use load::{load, load_dir, parse, BuildingError};
pub use occupancy::{portal_of, SurveyedMap};
pub use solids::{building_solids, plan_extent as plan_extent_of, Solid, SolidKind};
pub use stairs::StairTruth;
