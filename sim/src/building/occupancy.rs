//! A building's surveyed maps: one occupancy grid per floor and one portal
//! per stair flight, straight from the building file. The planner runs on
//! these until the pipeline's own maps replace them, and tests compare the
//! two.

use nalgebra::Point3;
use stairway_costmap::Waypoint;
use stairway_plugin::{GridGeometry, Occupancy, OccupancyGrid, Portal, StdErrors};

use super::solids::{building_solids, floor_index, plan_extent, Solid, SolidKind};
use super::{Building, StairTruth};

/// Obstacles are what reaches into this band above a floor \[m\].
const BODY_BAND_M: (f64, f64) = (0.05, 1.0);

/// A building's floors, portals and named places.
#[derive(Clone, Debug)]
pub struct SurveyedMap {
    /// Floor names, lowest first.
    pub floor_names: Vec<String>,
    /// One grid per floor.
    pub floors: Vec<OccupancyGrid>,
    /// One portal per stair flight, named after it.
    pub portals: Vec<Portal>,
    /// The flights' ground truth, in the portals' order.
    pub truth: Vec<StairTruth>,
    /// The building's named places.
    pub places: Vec<(String, Waypoint)>,
}

impl SurveyedMap {
    /// The surveyed map at `resolution_m` per cell.
    pub fn of(building: &Building, resolution_m: f64) -> Self {
        let solids = building_solids(building);
        let truth: Vec<StairTruth> = building
            .stairs
            .iter()
            .filter_map(|s| floor_index(building, &s.floor).map(|i| StairTruth::of(s, building.floors[i].elevation_m)))
            .collect();
        let geometry = GridGeometry::covering(extent(building), resolution_m);
        let portals: Vec<Portal> = truth
            .iter()
            .filter_map(|t| {
                let (a, b) = (floor_index(building, &t.floor)?, floor_index(building, &t.to_floor)?);
                Some(portal_of(t, a, b))
            })
            .collect();
        let floors = (0..building.floors.len()).map(|i| floor_grid(building, &solids, &portals, i, geometry)).collect();
        let places = building
            .places
            .iter()
            .filter_map(|p| {
                let floor = floor_index(building, &p.floor)?;
                Some((p.name.clone(), Waypoint { floor, xy_m: p.position_m }))
            })
            .collect();
        Self { floor_names: building.floors.iter().map(|f| f.name.clone()).collect(), floors, portals, truth, places }
    }

    /// The named place, if the building defines it.
    pub fn place(&self, name: &str) -> Option<Waypoint> {
        self.places.iter().find(|(n, _)| n == name).map(|(_, w)| *w)
    }

    /// Index of a floor by name.
    pub fn floor_index(&self, name: &str) -> Option<usize> {
        self.floor_names.iter().position(|n| n == name)
    }
}

/// The portal of a surveyed flight: exact parameters, zero standard errors.
pub fn portal_of(t: &StairTruth, bottom_floor: usize, top_floor: usize) -> Portal {
    Portal {
        stairway: bottom_floor * 1000 + top_floor,
        name: Some(t.name.clone()),
        bottom_floor: Some(bottom_floor),
        top_floor: Some(top_floor),
        bottom_m: t.bottom_m,
        top_m: t.top_m,
        step_height_m: t.step_height_m,
        step_depth_m: t.step_depth_m,
        width_m: t.width_m,
        pitch_deg: t.pitch_deg,
        step_count: t.step_count,
        std_error: StdErrors { step_height_m: 0.0, step_depth_m: 0.0, width_m: 0.0, pitch_deg: 0.0 },
        seen: stairway_plugin::Seen::WHOLE,
    }
}

fn extent(building: &Building) -> [f64; 4] {
    let mut e = plan_extent(building);
    for p in &building.places {
        e = [
            e[0].min(p.position_m[0]),
            e[1].min(p.position_m[1]),
            e[2].max(p.position_m[0]),
            e[3].max(p.position_m[1]),
        ];
    }
    let margin = 1.0;
    [e[0] - margin, e[1] - margin, e[2] + margin, e[3] + margin]
}

fn floor_grid(building: &Building, solids: &[Solid], portals: &[Portal], i: usize, g: GridGeometry) -> OccupancyGrid {
    let floor = &building.floors[i];
    let z = floor.elevation_m;
    let mut grid = OccupancyGrid::unknown(g, z);
    let flights: Vec<&Portal> =
        portals.iter().filter(|p| p.bottom_floor == Some(i) || p.top_floor == Some(i)).collect();
    let infinite_ground = i == 0 && floor.slabs.is_empty();
    for (k, cell) in grid.cells.iter_mut().enumerate() {
        let xy = g.center_of(g.cell_at(k));
        *cell = if flights.iter().any(|p| p.covers(xy)) {
            Occupancy::Stairs
        } else if infinite_ground || supported(solids, xy, z) {
            Occupancy::Free
        } else {
            Occupancy::Occupied
        };
    }
    let band = (z + BODY_BAND_M.0, z + BODY_BAND_M.1);
    for solid in solids.iter().filter(|s| !matches!(s.kind, SolidKind::Ceiling)) {
        mark_obstacle(&mut grid, solid, band);
    }
    grid
}

/// Whether a floor slab or a landing carries a walking surface at `z` under `xy`.
fn supported(solids: &[Solid], xy: [f64; 2], z: f64) -> bool {
    let p = Point3::new(xy[0], xy[1], z - 0.01);
    solids.iter().any(|s| matches!(s.kind, SolidKind::Floor | SolidKind::Stair(_)) && s.contains(&p))
}

/// Marks the cells (not under a flight) where `solid` reaches into `band`.
fn mark_obstacle(grid: &mut OccupancyGrid, solid: &Solid, band: (f64, f64)) {
    let corners = solid.corners();
    let fold = |f: fn(f64, f64) -> f64, init: f64, k: usize| corners.iter().map(|c| c[k]).fold(init, f);
    let (z_lo, z_hi) = (fold(f64::min, f64::INFINITY, 2), fold(f64::max, f64::NEG_INFINITY, 2));
    if z_hi < band.0 || z_lo > band.1 {
        return;
    }
    let g = grid.geometry;
    let lo = [fold(f64::min, f64::INFINITY, 0), fold(f64::min, f64::INFINITY, 1)];
    let hi = [fold(f64::max, f64::NEG_INFINITY, 0), fold(f64::max, f64::NEG_INFINITY, 1)];
    let clamp =
        |v: f64, o: f64, n: usize| (((v - o) / g.resolution_m).floor().max(0.0) as usize).min(n.saturating_sub(1));
    let (c0, c1) = (clamp(lo[0], g.origin_m[0], g.cols), clamp(hi[0], g.origin_m[0], g.cols));
    let (r0, r1) = (clamp(lo[1], g.origin_m[1], g.rows), clamp(hi[1], g.origin_m[1], g.rows));
    // A box that is only turned about z has a fixed height range: test the
    // band against it exactly; a tilted one (a rail, a ramp) is sampled.
    let level = (solid.map_from_box * nalgebra::Vector3::z()).z > 1.0 - 1e-9;
    let steps = ((band.1 - band.0) / 0.02).ceil() as usize;
    let mid = 0.5 * (z_lo.max(band.0) + z_hi.min(band.1));
    let r = g.resolution_m;
    for row in r0..=r1 {
        for col in c0..=c1 {
            let cell = stairway_plugin::CellIndex { col, row };
            if grid.get(cell) == Occupancy::Stairs {
                continue;
            }
            let c = g.center_of(cell);
            let hit = (0..9).any(|s| {
                let (x, y) = (c[0] + 0.4 * r * ((s % 3) as f64 - 1.0), c[1] + 0.4 * r * ((s / 3) as f64 - 1.0));
                if level {
                    solid.contains(&Point3::new(x, y, mid))
                } else {
                    (0..=steps).any(|k| solid.contains(&Point3::new(x, y, band.0 + k as f64 * 0.02)))
                }
            });
            if hit {
                grid.set(cell, Occupancy::Occupied);
            }
        }
    }
}
