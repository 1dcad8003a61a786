//! Per-floor costmaps with nav2's cost values, inflated for a robot's
//! footprint.
//!
//! The inflation follows nav2's `InflationLayer`: a cell whose centre lies
//! within the robot's inscribed radius of an obstacle cell is
//! [`INSCRIBED`]; beyond it the cost decays as
//! `252 * exp(-cost_scaling_factor * (d - inscribed))` out to the
//! inflation radius. Distances are exact Euclidean distances between cell
//! centres (a separable distance transform), not a chamfer approximation.
//! Unknown cells are [`NO_INFORMATION`]. A drop deeper than the robot may
//! step down (its descent step height) is a cliff: [`LETHAL`], and
//! inflated like an obstacle; a shallower one is driven as floor. Stairs
//! cells are [`LETHAL`] for
//! driving (the flight is crossed only through its portal) but are not
//! obstacles: they inflate nothing, so a robot can drive up to the foot.

use serde::{Deserialize, Serialize};
use stairway_plugin::{GridGeometry, Occupancy, OccupancyGrid};

use crate::robot::RobotProfile;

/// nav2's `LETHAL_OBSTACLE`.
pub const LETHAL: u8 = 254;
/// nav2's `INSCRIBED_INFLATED_OBSTACLE`: the robot's centre here means a collision.
pub const INSCRIBED: u8 = 253;
/// nav2's `NO_INFORMATION`.
pub const NO_INFORMATION: u8 = 255;

/// The costs of one floor for one robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Costmap {
    /// Where the grid lies.
    pub geometry: GridGeometry,
    /// nav2 cost values, row-major, row 0 at the lowest y.
    pub costs: Vec<u8>,
}

impl Costmap {
    /// The costmap of `grid` for `robot`.
    pub fn inflate(grid: &OccupancyGrid, robot: &RobotProfile) -> Self {
        let g = grid.geometry;
        let cliff = |c: Occupancy| c.drop_m().is_some_and(|d| d > robot.descent_step_height_m());
        let obstacles: Vec<bool> = grid.cells.iter().map(|&c| c == Occupancy::Occupied || cliff(c)).collect();
        let d2 = squared_distance_cells(&obstacles, g.cols, g.rows);
        let inscribed = robot.inscribed_radius_m();
        let radius = robot.inflation_radius_m.max(inscribed);
        let res = g.resolution_m;
        let costs = grid
            .cells
            .iter()
            .zip(&d2)
            .zip(&obstacles)
            .map(|((&cell, &d2), &obstacle)| match cell {
                _ if obstacle => LETHAL,
                Occupancy::Stairs => LETHAL,
                Occupancy::Unknown => NO_INFORMATION,
                _ => inflated_cost(d2.sqrt() * res, inscribed, radius, robot.cost_scaling_factor),
            })
            .collect();
        Self { geometry: g, costs }
    }

    /// The cost of a cell by row-major index.
    pub fn cost(&self, index: usize) -> u8 {
        self.costs[index]
    }

    /// Whether the robot's centre may be on this cell.
    pub fn passable(&self, index: usize) -> bool {
        self.costs[index] < INSCRIBED
    }
}

/// nav2's inflation cost at distance `d` from the nearest obstacle \[m\].
fn inflated_cost(d: f64, inscribed: f64, radius: f64, scaling: f64) -> u8 {
    if d <= inscribed {
        INSCRIBED
    } else if d <= radius {
        let c = 252.0 * (-scaling * (d - inscribed)).exp();
        c.round().clamp(1.0, 252.0) as u8
    } else {
        0
    }
}

/// Squared Euclidean distance, in cells, from each cell to the nearest
/// `true` cell (Felzenszwalb and Huttenlocher's separable transform);
/// infinite when there is none.
pub(crate) fn squared_distance_cells(sources: &[bool], cols: usize, rows: usize) -> Vec<f64> {
    let mut d: Vec<f64> = sources.iter().map(|&s| if s { 0.0 } else { f64::INFINITY }).collect();
    let mut line = Vec::new();
    let mut out = Vec::new();
    for r in 0..rows {
        line.clear();
        line.extend_from_slice(&d[r * cols..(r + 1) * cols]);
        transform_1d(&line, &mut out);
        d[r * cols..(r + 1) * cols].copy_from_slice(&out);
    }
    for c in 0..cols {
        line.clear();
        line.extend((0..rows).map(|r| d[r * cols + c]));
        transform_1d(&line, &mut out);
        for (r, v) in out.iter().enumerate() {
            d[r * cols + c] = *v;
        }
    }
    d
}

/// The 1D lower envelope of parabolas rooted at `f`.
fn transform_1d(f: &[f64], out: &mut Vec<f64>) {
    let n = f.len();
    out.clear();
    out.resize(n, f64::INFINITY);
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    let mut k = 0usize;
    let Some(first) = f.iter().position(|x| x.is_finite()) else {
        return;
    };
    v[0] = first;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let parabola =
        |q: usize, p: usize| ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
    for (q, fq) in f.iter().enumerate().skip(first + 1) {
        if !fq.is_finite() {
            continue;
        }
        // z[0] is -inf, so the loop stops at k = 0 at the latest.
        let mut s = parabola(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = parabola(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0usize;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f64 - p as f64;
        *o = dq * dq + f[p];
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use stairway_plugin::CellIndex;

    use super::*;

    #[test]
    fn distance_transform_matches_brute_force() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        for case in 0..50 {
            let (cols, rows) = (rng.random_range(1..30), rng.random_range(1..30));
            let p = rng.random_range(0.0..0.2);
            let src: Vec<bool> = (0..cols * rows).map(|_| rng.random_bool(p)).collect();
            let d = squared_distance_cells(&src, cols, rows);
            for (i, &di) in d.iter().enumerate() {
                let (c, r) = ((i % cols) as f64, (i / cols) as f64);
                let brute = (0..cols * rows)
                    .filter(|&j| src[j])
                    .map(|j| ((j % cols) as f64 - c).powi(2) + ((j / cols) as f64 - r).powi(2))
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(di, brute, "case {case}, cell {i}");
            }
        }
    }

    #[test]
    fn inflation_uses_nav2_values() {
        let g = GridGeometry::covering([0.0, 0.0, 3.0, 1.0], 0.05);
        let mut grid = OccupancyGrid::unknown(g, 0.0);
        grid.cells.fill(Occupancy::Free);
        grid.set(CellIndex { col: 0, row: 10 }, Occupancy::Occupied);
        grid.set(CellIndex { col: 59, row: 10 }, Occupancy::Unknown);
        grid.set(CellIndex { col: 30, row: 0 }, Occupancy::Stairs);
        let robot = RobotProfile { length_m: 0.5, width_m: 0.4, ..RobotProfile::default() };
        let cm = Costmap::inflate(&grid, &robot);
        let at = |col, row| cm.cost(g.index(CellIndex { col, row }));
        assert_eq!(at(0, 10), LETHAL);
        assert_eq!(at(4, 10), INSCRIBED, "0.20 m from it, inscribed radius 0.20 m");
        assert!(at(5, 10) < INSCRIBED && at(5, 10) > at(8, 10) && at(8, 10) > 0);
        assert_eq!(at(20, 10), 0);
        assert_eq!(at(59, 10), NO_INFORMATION);
        assert_eq!(at(30, 0), LETHAL);
        assert_eq!(at(30, 1), 0, "stairs inflate nothing");
    }

    #[test]
    fn a_drop_is_a_cliff_only_for_a_robot_that_cannot_step_down_it() {
        let g = GridGeometry::covering([0.0, 0.0, 2.0, 1.0], 0.05);
        let mut grid = OccupancyGrid::unknown(g, 0.0);
        grid.cells.fill(Occupancy::Free);
        for row in 0..g.rows {
            grid.set(CellIndex { col: 30, row }, Occupancy::Drop(17));
        }
        let at = |cm: &Costmap, col| cm.cost(g.index(CellIndex { col, row: 10 }));
        let small = RobotProfile { max_step_height_m: 0.01, length_m: 0.3, width_m: 0.3, ..RobotProfile::default() };
        let cm = Costmap::inflate(&grid, &small);
        assert_eq!((at(&cm, 30), at(&cm, 28)), (LETHAL, INSCRIBED), "a cliff, inflated like a wall");
        let big = RobotProfile { max_step_height_m: 0.3, ..small.clone() };
        assert!(Costmap::inflate(&grid, &big).passable(g.index(CellIndex { col: 30, row: 10 })));
        // The descent's own limit decides, not the climb's.
        let careful = RobotProfile { max_descent_step_height_m: Some(0.1), ..big };
        assert_eq!(at(&Costmap::inflate(&grid, &careful), 30), LETHAL);
    }
}
