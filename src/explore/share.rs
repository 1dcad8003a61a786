//! What robots of a fleet make of each other's maps, apart from how they
//! hear them: floors matched by level, and a flight's far end anchored on a
//! floor that another robot mapped.

use stairway_plugin::{OccupancyGrid, Portal};

/// Floors of two robots' maps within this of each other are one \[m\]: a
/// floor's level is known to a few centimetres, and storeys differ by metres.
pub const SAME_FLOOR_M: f64 = 0.3;

/// Anchors the ends of `own` portals that rest on no floor of the robot's
/// own maps on the floors of `grids` that the others mapped there: a
/// flight whose far floor another robot explores leads to a known floor,
/// not to a new one.
pub fn anchor(own: &mut [Portal], grids: &[OccupancyGrid]) {
    for p in own {
        p.bottom_floor = p.bottom_floor.or_else(|| floor_at(grids, p.bottom_m[2]));
        p.top_floor = p.top_floor.or_else(|| floor_at(grids, p.top_m[2]));
    }
}

/// Whether floors at levels `a` and `b` are one ([`SAME_FLOOR_M`]).
fn same_level(a: f64, b: f64) -> bool {
    (a - b).abs() < SAME_FLOOR_M
}

/// The index of the floor of `grids` at level `z`, if one is within [`SAME_FLOOR_M`].
pub fn floor_at(grids: &[OccupancyGrid], z: f64) -> Option<usize> {
    grids.iter().position(|g| same_level(g.elevation_m, z))
}

/// `own`'s floors each filled from `theirs` on the same level, then the
/// levels only `theirs` have, each filled from the rest on it.
pub fn merge_floors(own: Vec<OccupancyGrid>, theirs: &[&OccupancyGrid]) -> Vec<OccupancyGrid> {
    let same = |a: &OccupancyGrid, b: &OccupancyGrid| same_level(a.elevation_m, b.elevation_m);
    let mut floors: Vec<OccupancyGrid> = own
        .into_iter()
        .map(|grid| {
            let level = grid.elevation_m;
            theirs.iter().filter(|t| same_level(t.elevation_m, level)).fold(grid, |g, t| g.filled_from(t))
        })
        .collect();
    let known = floors.len();
    for t in theirs {
        if floors[..known].iter().any(|f| same(f, t)) {
            continue;
        }
        match floors[known..].iter().position(|f| same(f, t)) {
            Some(i) => floors[known + i] = floors[known + i].filled_from(t),
            None => floors.push((*t).clone()),
        }
    }
    floors
}

#[cfg(test)]
mod tests {
    use super::*;
    use stairway_plugin::{GridGeometry, Occupancy};

    fn grid(x0: f64, elevation_m: f64, value: Occupancy) -> OccupancyGrid {
        let mut g = OccupancyGrid::unknown(GridGeometry::covering([x0, 0.0, x0 + 1.0, 1.0], 0.1), elevation_m);
        g.cells.fill(value);
        g
    }

    #[test]
    fn floors_merge_by_level_and_the_floors_only_others_know_are_added_once() {
        let own = vec![grid(0.0, 0.0, Occupancy::Free), grid(0.0, 3.0, Occupancy::Free)];
        let (a, b, c) = (
            grid(1.0, 0.05, Occupancy::Occupied),
            grid(0.0, 6.0, Occupancy::Free),
            grid(1.0, 6.1, Occupancy::Occupied),
        );
        let merged = merge_floors(own, &[&a, &b, &c]);
        assert_eq!(merged.len(), 3);
        // The ground floor grows by theirs, keeping its own level; the first floor is its own.
        assert_eq!(merged[0].elevation_m, 0.0);
        assert_eq!((merged[0].at([0.5, 0.5]), merged[0].at([1.5, 0.5])), (Occupancy::Free, Occupancy::Occupied));
        assert_eq!(merged[1].geometry.cols, 10);
        // The second floor, known only to others, from both of theirs.
        assert_eq!((merged[2].at([0.5, 0.5]), merged[2].at([1.5, 0.5])), (Occupancy::Free, Occupancy::Occupied));
    }
}
