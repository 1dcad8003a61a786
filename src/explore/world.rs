//! The building's truth as the exploration loop needs it: the renderer,
//! where the robot may truly stand, the true flights it rides, and the
//! free area it could reach, by its own limits, to score coverage against.

use anyhow::{bail, Result};
use stairway_costmap::{FloorPlanner, RobotProfile, VerdictConfig, Waypoint};
use stairway_plugin::{Occupancy, OccupancyGrid};
use stairway_sim::building::{building_solids, plan_extent_of, Building, StairTruth, SurveyedMap};
use stairway_sim::free_space::FreeSpace;
use stairway_sim::render::Renderer;

/// Cell of the surveyed maps coverage is scored on \[m\].
const SURVEY_RESOLUTION_M: f64 = 0.05;

/// A floor of the pipeline's maps is a building's floor when their elevations agree this well \[m\].
const SAME_FLOOR_M: f64 = 0.25;

/// What the loop knows that the robot does not.
pub(crate) struct World {
    renderer: Renderer,
    free: Vec<FreeSpace>,
    survey: SurveyedMap,
    reachable: Vec<Vec<bool>>,
}

impl World {
    /// The world of `building` for `robot` starting at `start`; an error
    /// when the start is not on the building's floors or not free.
    pub(crate) fn new(building: &Building, robot: &RobotProfile, start: Waypoint) -> Result<Self> {
        let solids = building_solids(building);
        let Some(start_floor) = building.floors.get(start.floor) else {
            bail!(
                "the start's floor {} does not exist ({} has {} floors)",
                start.floor,
                building.name,
                building.floors.len()
            );
        };
        let extent = plan_extent_of(building);
        let radius = 0.8 * robot.inscribed_radius_m();
        let free: Vec<FreeSpace> = building
            .floors
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let near: Vec<_> = solids.iter().filter(|s| s.floor == i || s.floor + 1 == i).cloned().collect();
                let mut space = FreeSpace::new(&near, f.elevation_m, extent, radius, 1.0);
                if i > 0 || !f.slabs.is_empty() {
                    space.block_where_no_floor(&near, f.elevation_m);
                }
                space
            })
            .collect();
        if !free[start.floor].is_free(start.xy_m) {
            bail!(
                "the start ({:.2}, {:.2}) on floor {} is inside a wall or off the floor for a robot {:.2} m wide",
                start.xy_m[0],
                start.xy_m[1],
                start_floor.name,
                robot.width_m
            );
        }
        let survey = SurveyedMap::of(building, SURVEY_RESOLUTION_M);
        let mut planner =
            FloorPlanner::new(survey.floors.clone(), survey.portals.clone(), robot.clone(), VerdictConfig::default())?;
        let reachable = planner.reachable(start)?;
        Ok(Self { renderer: Renderer::new(&solids), free, survey, reachable })
    }

    /// The building's true floor grids and portals.
    pub(crate) fn truth_maps(&self) -> &SurveyedMap {
        &self.survey
    }

    /// The renderer of the building.
    pub(crate) fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// Elevation of floor `i` \[m\].
    pub(crate) fn floor_z(&self, i: usize) -> f64 {
        self.survey.floors[i].elevation_m
    }

    /// The floors' names, lowest first.
    pub(crate) fn names(&self) -> &[String] {
        &self.survey.floor_names
    }

    /// The building's floor at elevation `z`, if one is there.
    pub(crate) fn floor_at(&self, z: f64) -> Option<usize> {
        self.survey.floors.iter().position(|f| (f.elevation_m - z).abs() < SAME_FLOOR_M)
    }

    /// The area the simulated world holds, `[x_min, y_min, x_max, y_max]` \[m\]: the
    /// building's plan and a margin, beyond which its open-air floors go on
    /// as far as the camera sees but nothing is free to drive on.
    pub(crate) fn area_m(&self) -> [f64; 4] {
        self.free.first().map_or([0.0; 4], FreeSpace::area_m)
    }

    /// Whether the robot may truly stand at `xy` on floor `floor`.
    pub(crate) fn free(&self, floor: usize, xy: [f64; 2]) -> bool {
        self.free.get(floor).is_some_and(|f| f.is_free(xy))
    }

    /// The true flights.
    pub(crate) fn flights(&self) -> &[StairTruth] {
        &self.survey.truth
    }

    /// Per building floor: the area of it the robot could reach that the
    /// pipeline's `grids` know as free, and the area it could reach \[m^2\].
    pub(crate) fn coverage(&self, grids: &[OccupancyGrid]) -> Vec<(f64, f64)> {
        let cell = SURVEY_RESOLUTION_M * SURVEY_RESOLUTION_M;
        self.survey
            .floors
            .iter()
            .zip(&self.reachable)
            .map(|(truth, reach)| {
                let g = truth.geometry;
                let reachable = reach.iter().filter(|&&r| r).count();
                let grid = grids.iter().find(|m| (m.elevation_m - truth.elevation_m).abs() < SAME_FLOOR_M);
                let known = grid.map_or(0, |m| {
                    (0..g.len())
                        .filter(|&i| reach[i] && matches!(m.at(g.center_of(g.cell_at(i))), Occupancy::Free))
                        .count()
                });
                (known as f64 * cell, reachable as f64 * cell)
            })
            .collect()
    }
}
