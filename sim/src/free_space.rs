//! Where a simulated robot may stand: a 2D grid of one floor, with every box
//! that reaches into the robot's body height marked and inflated by its
//! radius; and shortest routes on it.

use std::collections::VecDeque;

use nalgebra::Point3;

use crate::building::{Solid, SolidKind};

/// A blocked-or-free grid of one floor.
#[derive(Clone, Debug)]
pub struct FreeSpace {
    origin: [f64; 2],
    resolution_m: f64,
    cols: usize,
    rows: usize,
    blocked: Vec<bool>,
}

/// Grid cell (column, row).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Cell {
    col: usize,
    row: usize,
}

impl FreeSpace {
    /// The free space of the floor at `floor_z` inside `extent`
    /// (`[x_min, y_min, x_max, y_max]`), for a robot of `radius_m` and body
    /// height up to `body_height_m`.
    pub fn new(solids: &[Solid], floor_z: f64, extent: [f64; 4], radius_m: f64, body_height_m: f64) -> Self {
        let resolution_m = 0.05;
        let margin = 1.0;
        let origin = [extent[0] - margin, extent[1] - margin];
        let cols = ((extent[2] - extent[0] + 2.0 * margin) / resolution_m).ceil() as usize;
        let rows = ((extent[3] - extent[1] + 2.0 * margin) / resolution_m).ceil() as usize;
        let mut grid = Self { origin, resolution_m, cols, rows, blocked: vec![false; cols * rows] };
        let band = (floor_z + 0.03, floor_z + body_height_m);
        for solid in solids.iter().filter(|s| !matches!(s.kind, SolidKind::Ceiling)) {
            grid.mark(solid, band);
        }
        grid.inflate(radius_m);
        grid
    }

    /// Blocks every cell with no floor under it (a stairwell, the space
    /// beyond a slab's edge), as the robot's own cliff sensing would: the
    /// floor at `floor_z` is a [`SolidKind::Floor`] or a flight's top
    /// whose top face lies there. Not inflated, so that a robot may drive to
    /// the edge and look down.
    pub fn block_where_no_floor(&mut self, solids: &[Solid], floor_z: f64) {
        let top = |s: &Solid| s.corners().iter().map(|c| c.z).fold(f64::NEG_INFINITY, f64::max);
        let under: Vec<&Solid> = solids
            .iter()
            .filter(|s| matches!(s.kind, SolidKind::Floor | SolidKind::Stair(_)) && (top(s) - floor_z).abs() < 0.05)
            .collect();
        for row in 0..self.rows {
            for col in 0..self.cols {
                let [x, y] = self.center(Cell { col, row });
                let p = Point3::new(x, y, floor_z - 0.01);
                if !under.iter().any(|s| s.contains(&p)) {
                    self.blocked[row * self.cols + col] = true;
                }
            }
        }
    }

    fn mark(&mut self, solid: &Solid, band: (f64, f64)) {
        let corners = solid.corners();
        let (z_lo, z_hi) =
            corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(c.z), b.max(c.z)));
        if z_hi < band.0 || z_lo > band.1 {
            return;
        }
        let (x0, y0, x1, y1) = corners
            .iter()
            .fold((f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY), |(a, b, c, d), p| {
                (a.min(p.x), b.min(p.y), c.max(p.x), d.max(p.y))
            });
        let (Some(lo), Some(hi)) = (self.cell_clamped(x0, y0), self.cell_clamped(x1, y1)) else {
            return;
        };
        let z_probe = [band.0, (band.0 + band.1) / 2.0, band.1, z_lo.max(band.0) + 1e-3];
        for row in lo.row..=hi.row {
            for col in lo.col..=hi.col {
                let [x, y] = self.center(Cell { col, row });
                if z_probe.iter().any(|&z| solid.contains(&Point3::new(x, y, z))) {
                    self.blocked[row * self.cols + col] = true;
                }
            }
        }
    }

    fn inflate(&mut self, radius_m: f64) {
        let r = (radius_m / self.resolution_m).ceil() as isize;
        let source = self.blocked.clone();
        for row in 0..self.rows {
            for col in 0..self.cols {
                if !source[row * self.cols + col] {
                    continue;
                }
                for dr in -r..=r {
                    for dc in -r..=r {
                        if dr * dr + dc * dc > r * r {
                            continue;
                        }
                        let (rr, cc) = (row as isize + dr, col as isize + dc);
                        if rr >= 0 && cc >= 0 && (rr as usize) < self.rows && (cc as usize) < self.cols {
                            self.blocked[rr as usize * self.cols + cc as usize] = true;
                        }
                    }
                }
            }
        }
    }

    fn cell(&self, x: f64, y: f64) -> Option<Cell> {
        let col = ((x - self.origin[0]) / self.resolution_m).floor();
        let row = ((y - self.origin[1]) / self.resolution_m).floor();
        let inside = col >= 0.0 && row >= 0.0 && (col as usize) < self.cols && (row as usize) < self.rows;
        inside.then_some(Cell { col: col as usize, row: row as usize })
    }

    fn cell_clamped(&self, x: f64, y: f64) -> Option<Cell> {
        let col = ((x - self.origin[0]) / self.resolution_m).floor().clamp(0.0, self.cols as f64 - 1.0);
        let row = ((y - self.origin[1]) / self.resolution_m).floor().clamp(0.0, self.rows as f64 - 1.0);
        (self.cols > 0 && self.rows > 0).then_some(Cell { col: col as usize, row: row as usize })
    }

    fn center(&self, c: Cell) -> [f64; 2] {
        [
            self.origin[0] + (c.col as f64 + 0.5) * self.resolution_m,
            self.origin[1] + (c.row as f64 + 0.5) * self.resolution_m,
        ]
    }

    /// The area the grid covers, `[x_min, y_min, x_max, y_max]` \[m\]: the
    /// extent it was made for and a margin. Outside it nothing is free.
    pub fn area_m(&self) -> [f64; 4] {
        let [x, y] = self.origin;
        [x, y, x + self.cols as f64 * self.resolution_m, y + self.rows as f64 * self.resolution_m]
    }

    /// Whether the robot may stand at `[x, y]`.
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        self.cell(p[0], p[1]).is_some_and(|c| !self.blocked[c.row * self.cols + c.col])
    }

    /// Whether the straight segment from `a` to `b` is free throughout.
    pub fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let length = (b[0] - a[0]).hypot(b[1] - a[1]);
        let steps = (length / (self.resolution_m / 2.0)).ceil().max(1.0) as usize;
        (0..=steps).all(|k| {
            let t = k as f64 / steps as f64;
            self.is_free([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
        })
    }

    /// A short free route from `a` to `b` (breadth-first on the grid, then
    /// straightened by line of sight), or `None` when `b` cannot be reached.
    pub fn route(&self, a: [f64; 2], b: [f64; 2]) -> Option<Vec<[f64; 2]>> {
        if self.segment_free(a, b) {
            return Some(vec![a, b]);
        }
        let (start, goal) = (self.cell(a[0], a[1])?, self.cell(b[0], b[1])?);
        let index = |c: Cell| c.row * self.cols + c.col;
        let mut parent = vec![usize::MAX; self.blocked.len()];
        parent[index(start)] = index(start);
        let mut queue = VecDeque::from([start]);
        while let Some(c) = queue.pop_front() {
            if c == goal {
                break;
            }
            for (dc, dr) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let (col, row) = (c.col as i64 + dc, c.row as i64 + dr);
                if col < 0 || row < 0 || col as usize >= self.cols || row as usize >= self.rows {
                    continue;
                }
                let n = Cell { col: col as usize, row: row as usize };
                if self.blocked[index(n)] || parent[index(n)] != usize::MAX {
                    continue;
                }
                parent[index(n)] = index(c);
                queue.push_back(n);
            }
        }
        if parent[index(goal)] == usize::MAX {
            return None;
        }
        let mut cells = vec![index(goal)];
        while *cells.last()? != index(start) {
            cells.push(parent[*cells.last()?]);
        }
        cells.reverse();
        let points: Vec<[f64; 2]> =
            cells.iter().map(|&k| self.center(Cell { col: k % self.cols, row: k / self.cols })).collect();
        Some(self.straighten(a, &points, b))
    }

    fn straighten(&self, a: [f64; 2], points: &[[f64; 2]], b: [f64; 2]) -> Vec<[f64; 2]> {
        let mut all = vec![a];
        all.extend_from_slice(points);
        all.push(b);
        let mut out = vec![a];
        let mut i = 0;
        while i + 1 < all.len() {
            let mut j = all.len() - 1;
            while j > i + 1 && !self.segment_free(all[i], all[j]) {
                j -= 1;
            }
            out.push(all[j]);
            i = j;
        }
        out
    }
}
