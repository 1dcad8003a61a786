//! The maps a stairway is anchored in: 2D occupancy grids per floor, and
//! the portals that join floors through stairways.

pub mod align;
pub mod elevation;
pub mod floor;
mod grid;
pub mod octree;
mod portal;

pub use align::{AlignConfig, Correction, WallField, WallScan};
pub use elevation::{ElevationConfig, ElevationMap};
pub use grid::{CellIndex, GridGeometry, Occupancy, OccupancyGrid};
pub use octree::{OctreeConfig, OctreeMap};
pub use portal::Portal;
