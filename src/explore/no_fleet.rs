//! Without the `zenoh` feature there is no fleet: robots share their maps
//! over Zenoh only. A [`FleetLink`] here has no value, so a run is always
//! one robot's, and the explore loop compiles unchanged.

use anyhow::Result;
use stairway_costmap::{RobotProfile, Waypoint};
use stairway_plugin::{MapperConfig, OccupancyGrid, Portal, StairwayMapper};

/// A link to a fleet, which cannot be made without Zenoh.
#[derive(Debug)]
pub enum FleetLink {}

#[allow(clippy::unused_self, missing_docs)]
impl FleetLink {
    pub fn id(&self) -> &str {
        match *self {}
    }
    pub fn reached(&mut self, _time_s: f64) {
        match *self {}
    }
    pub fn upkeep(&mut self, _mapper: &mut StairwayMapper, _config: &MapperConfig, _time_s: f64) -> Result<bool> {
        match *self {}
    }
    pub fn share(&mut self, _mapper: &StairwayMapper, _grids: &[OccupancyGrid], _robot: &RobotProfile, _time_s: f64) {
        match *self {}
    }
    pub fn claim(&self, _goal_m: Option<[f64; 3]>, _crossing: bool, _time_s: f64) {
        match *self {}
    }
    pub fn shared_grids(&self, _own: Vec<OccupancyGrid>) -> Vec<OccupancyGrid> {
        match *self {}
    }
    pub fn fleet_portals(&self, _own: &[Portal], _grids: &[OccupancyGrid]) -> Vec<Portal> {
        match *self {}
    }
    pub fn claims(&self, _grids: &[OccupancyGrid], _time_s: f64) -> (Vec<Waypoint>, Vec<Waypoint>) {
        match *self {}
    }
    pub fn stop(&self, _time_s: f64) {
        match *self {}
    }
}
