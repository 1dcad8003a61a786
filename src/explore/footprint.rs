//! Footprint clearing: where the robot's body has stood, nothing solid
//! stands. A door seen obliquely, or its frame at the edge of the depth
//! image, leaves a few wrong obstacle cells in the doorway; inflated by the
//! robot's radius they can close a door the robot has just driven through,
//! and it is boxed in. As nav2's costmaps clear the footprint, the explorer
//! frees, on its own floor maps, the cells its body has swept.

use stairway_plugin::{Occupancy, OccupancyGrid};

use super::share::SAME_FLOOR_M;

/// The body's positions are kept this far apart at least \[m\]: a quarter
/// of the smallest robot's radius, so that the discs overlap into a strip.
const SPACING_M: f64 = 0.05;

/// The positions the robot's body has stood at on a floor, in the frame it
/// believes, and the radius of its body.
#[derive(Clone, Debug)]
pub(crate) struct Swept {
    radius_m: f64,
    stands: Vec<[f64; 3]>,
}

impl Swept {
    /// Nothing swept yet, by a body of `radius_m` (its inscribed radius).
    pub(crate) fn new(radius_m: f64) -> Self {
        Self { radius_m, stands: Vec::new() }
    }

    /// The body stands at `xyz` (believed, on a floor, not on a flight).
    pub(crate) fn stand(&mut self, xyz: [f64; 3]) {
        let far =
            |s: &[f64; 3]| (s[0] - xyz[0]).hypot(s[1] - xyz[1]) >= SPACING_M || (s[2] - xyz[2]).abs() >= SPACING_M;
        if self.stands.last().is_none_or(far) {
            self.stands.push(xyz);
        }
    }

    /// Frees the obstacle and unknown cells of `grids` the body has swept,
    /// on the grid of the floor it stood on. Stairs and drops stay: a flight
    /// is crossed by its portal, and a cliff's edge is not moved by a pose
    /// that drifted.
    pub(crate) fn clear(&self, grids: &mut [OccupancyGrid]) {
        for grid in grids.iter_mut() {
            let g = grid.geometry;
            for s in self.stands.iter().filter(|s| (s[2] - grid.elevation_m).abs() < SAME_FLOOR_M) {
                for (cell, _) in g.cells_within([s[0], s[1]], self.radius_m) {
                    let i = g.index(cell);
                    if matches!(grid.cells[i], Occupancy::Occupied | Occupancy::Unknown) {
                        grid.cells[i] = Occupancy::Free;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use stairway_plugin::{CellIndex, GridGeometry};

    use super::*;

    #[test]
    fn the_cells_under_the_body_are_freed_on_its_floor_only_and_stairs_and_drops_stay() {
        let geometry = GridGeometry { origin_m: [0.0, 0.0], resolution_m: 0.05, cols: 40, rows: 20 };
        let grid = |elevation_m| OccupancyGrid { geometry, elevation_m, cells: vec![Occupancy::Occupied; 800] };
        let mut grids = vec![grid(0.0), grid(3.0)];
        grids[0].cells[geometry.index(CellIndex { col: 20, row: 10 })] = Occupancy::Stairs;
        grids[0].cells[geometry.index(CellIndex { col: 21, row: 10 })] = Occupancy::Drop(40);
        let mut swept = Swept::new(0.2);
        // Along y = 0.5 m from x = 0.5 to 1.5 m on the lower floor, in steps of 1 cm.
        for k in 0..=100 {
            swept.stand([0.5 + 0.01 * k as f64, 0.5, 0.02]);
        }
        assert!(swept.stands.len() <= 21, "kept {SPACING_M} m apart: {}", swept.stands.len());
        swept.clear(&mut grids);
        for i in 0..geometry.len() {
            let [x, y] = geometry.center_of(geometry.cell_at(i));
            let off = (x - x.clamp(0.5, 1.5)).hypot(y - 0.5);
            let want = match i {
                _ if i == geometry.index(CellIndex { col: 20, row: 10 }) => Occupancy::Stairs,
                _ if i == geometry.index(CellIndex { col: 21, row: 10 }) => Occupancy::Drop(40),
                _ if off <= 0.19 => Occupancy::Free,
                _ if off > 0.21 => Occupancy::Occupied,
                _ => grids[0].cells[i],
            };
            assert_eq!(grids[0].cells[i], want, "({x:.3}, {y:.3}), {off:.3} m off the path");
        }
        assert!(grids[1].cells.iter().all(|c| *c == Occupancy::Occupied), "the floor above is untouched");
    }
}
