//! A 2D occupancy grid of one floor, in the map frame, exportable as a ROS
//! `map_server` image (PGM) with its YAML.

use serde::{Deserialize, Serialize};

/// Where a grid lies and how fine it is. Cell `(col, row)` covers
/// `[x0 + col * res, x0 + (col + 1) * res) x [y0 + row * res, ...)`; row 0
/// is the lowest y, as in a ROS `OccupancyGrid`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    /// Map-frame position of the corner of cell (0, 0) \[m\].
    pub origin_m: [f64; 2],
    /// Cell size \[m/cell\].
    pub resolution_m: f64,
    /// Cells along x.
    pub cols: usize,
    /// Cells along y.
    pub rows: usize,
}

/// A cell of a grid, by column (x) and row (y).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct CellIndex {
    /// Column, along x.
    pub col: usize,
    /// Row, along y.
    pub row: usize,
}

impl GridGeometry {
    /// The geometry covering `[x_min, y_min, x_max, y_max]` at `resolution_m`.
    pub fn covering(extent_m: [f64; 4], resolution_m: f64) -> Self {
        let cols = ((extent_m[2] - extent_m[0]) / resolution_m).ceil().max(1.0) as usize;
        let rows = ((extent_m[3] - extent_m[1]) / resolution_m).ceil().max(1.0) as usize;
        Self { origin_m: [extent_m[0], extent_m[1]], resolution_m, cols, rows }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cell holding the map-frame point `xy`, if inside the grid.
    pub fn cell_of(&self, xy_m: [f64; 2]) -> Option<CellIndex> {
        // Not negative (which NaN is not either), the float truncates to its floor: no `floor`
        // call, which is a library call on the baseline x86-64 target.
        let c = (xy_m[0] - self.origin_m[0]) / self.resolution_m;
        let r = (xy_m[1] - self.origin_m[1]) / self.resolution_m;
        let inside = c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows;
        inside.then_some(CellIndex { col: c as usize, row: r as usize })
    }

    /// The map-frame centre of a cell \[m\].
    pub fn center_of(&self, cell: CellIndex) -> [f64; 2] {
        [
            self.origin_m[0] + (cell.col as f64 + 0.5) * self.resolution_m,
            self.origin_m[1] + (cell.row as f64 + 0.5) * self.resolution_m,
        ]
    }

    /// Row-major index of a cell.
    pub fn index(&self, cell: CellIndex) -> usize {
        cell.row * self.cols + cell.col
    }

    /// The 8 neighbours of row-major cell `i` inside the grid (the four
    /// sides first), each with whether it is a diagonal one.
    pub fn neighbours(&self, i: usize) -> impl Iterator<Item = (usize, bool)> {
        const STEPS: [(isize, isize, bool); 8] = [
            (1, 0, false),
            (-1, 0, false),
            (0, 1, false),
            (0, -1, false),
            (1, 1, true),
            (-1, 1, true),
            (1, -1, true),
            (-1, -1, true),
        ];
        let (cols, rows) = (self.cols, self.rows);
        let (c, r) = ((i % cols) as isize, (i / cols) as isize);
        STEPS.into_iter().filter_map(move |(dc, dr, diagonal)| {
            let (x, y) = (c + dc, r + dr);
            let inside = x >= 0 && y >= 0 && (x as usize) < cols && (y as usize) < rows;
            inside.then(|| (y as usize * cols + x as usize, diagonal))
        })
    }

    /// The cell at a row-major index.
    pub fn cell_at(&self, index: usize) -> CellIndex {
        CellIndex { col: index % self.cols, row: index / self.cols }
    }

    /// The cells whose centres lie within `radius_m` of `xy_m`, each with
    /// that distance \[m\]; none when `xy_m` is outside the grid.
    pub fn cells_within(&self, xy_m: [f64; 2], radius_m: f64) -> impl Iterator<Item = (CellIndex, f64)> {
        let g = *self;
        let reach = (radius_m / g.resolution_m).ceil() as isize;
        let centre = g.cell_of(xy_m);
        let square = centre.into_iter().flat_map(move |c| {
            (-reach..=reach)
                .flat_map(move |dr| (-reach..=reach).map(move |dc| (c.col as isize + dc, c.row as isize + dr)))
        });
        square.filter_map(move |(col, row)| {
            let inside = col >= 0 && row >= 0 && (col as usize) < g.cols && (row as usize) < g.rows;
            let cell = CellIndex { col: col as usize, row: row as usize };
            let [x, y] = g.center_of(cell);
            let d = (x - xy_m[0]).hypot(y - xy_m[1]);
            (inside && d <= radius_m).then_some((cell, d))
        })
    }
}

/// What a cell of a floor holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Occupancy {
    /// Never observed.
    Unknown,
    /// Walkable floor.
    Free,
    /// An obstacle, a wall, or a drop (no floor).
    Occupied,
    /// Under a stair flight: not an obstacle, but crossed only by climbing
    /// the flight, through its portal.
    Stairs,
    /// No floor here: the space below the floor's level was seen empty, to
    /// at most this many centimetres down (a ledge, a dock's edge, a pit, a
    /// stairwell beside its flight). A cliff for a robot that cannot step
    /// down that far.
    Drop(u16),
}

impl Occupancy {
    /// The depth of a [`Occupancy::Drop`] \[m\]; `None` for any other cell.
    pub fn drop_m(self) -> Option<f64> {
        match self {
            Self::Drop(cm) => Some(f64::from(cm) / 100.0),
            _ => None,
        }
    }
}

/// The occupancy of one floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    /// Where the grid lies.
    pub geometry: GridGeometry,
    /// Height of the floor's walking surface \[m\].
    pub elevation_m: f64,
    /// Cells, row-major, row 0 at the lowest y.
    pub cells: Vec<Occupancy>,
}

impl OccupancyGrid {
    /// A grid of unknown cells.
    pub fn unknown(geometry: GridGeometry, elevation_m: f64) -> Self {
        Self { geometry, elevation_m, cells: vec![Occupancy::Unknown; geometry.len()] }
    }

    /// The cell's occupancy.
    pub fn get(&self, cell: CellIndex) -> Occupancy {
        self.cells[self.geometry.index(cell)]
    }

    /// Sets a cell's occupancy.
    pub fn set(&mut self, cell: CellIndex, value: Occupancy) {
        let i = self.geometry.index(cell);
        self.cells[i] = value;
    }

    /// The occupancy at a map-frame point; `Unknown` outside the grid.
    pub fn at(&self, xy_m: [f64; 2]) -> Occupancy {
        self.geometry.cell_of(xy_m).map_or(Occupancy::Unknown, |c| self.get(c))
    }

    /// This floor's grid with what `other` (the same floor, as another robot
    /// mapped it) knows where this one knows nothing. The result covers both
    /// extents on this grid's lattice and at its resolution; a cell keeps
    /// this grid's value where that is known, and takes `other`'s at the
    /// cell's centre where it is not.
    pub fn filled_from(&self, other: &OccupancyGrid) -> OccupancyGrid {
        let (g, o) = (self.geometry, other.geometry);
        let r = g.resolution_m;
        if !(r > 0.0 && o.resolution_m > 0.0) || o.is_empty() {
            return self.clone();
        }
        // The lowest corner on this grid's lattice that holds the other's, and the highest.
        let low = |own: f64, theirs: f64| own - ((own - theirs) / r).ceil().max(0.0) * r;
        let origin = [low(g.origin_m[0], o.origin_m[0]), low(g.origin_m[1], o.origin_m[1])];
        let high = |axis: usize, own: usize, theirs: usize| {
            (g.origin_m[axis] + own as f64 * r).max(o.origin_m[axis] + theirs as f64 * o.resolution_m)
        };
        // Cells to the highest corner, a hair under a whole number counted as it.
        let cells = |axis: usize, top: f64| ((top - origin[axis]) / r - 1e-6).ceil().max(1.0) as usize;
        let geometry = GridGeometry {
            origin_m: origin,
            resolution_m: r,
            cols: cells(0, high(0, g.cols, o.cols)),
            rows: cells(1, high(1, g.rows, o.rows)),
        };
        let cells = (0..geometry.len())
            .map(|i| {
                let centre = geometry.center_of(geometry.cell_at(i));
                match self.at(centre) {
                    Occupancy::Unknown => other.at(centre),
                    known => known,
                }
            })
            .collect();
        OccupancyGrid { geometry, elevation_m: self.elevation_m, cells }
    }

    /// Number of cells holding `value`.
    pub fn count(&self, value: Occupancy) -> usize {
        self.cells.iter().filter(|&&c| c == value).count()
    }

    /// The grid as a binary PGM in `map_server`'s trinary convention: 254
    /// free, 0 occupied or a drop, 205 unknown; stairs are drawn free (the
    /// flight is not a wall), and the image's first row is the grid's highest y.
    pub fn to_pgm(&self) -> Vec<u8> {
        let GridGeometry { cols, rows, .. } = self.geometry;
        let mut out = format!("P5\n# stairway occupancy, {} m/cell\n{cols} {rows}\n255\n", self.geometry.resolution_m)
            .into_bytes();
        out.reserve(cols * rows);
        for row in (0..rows).rev() {
            out.extend(self.cells[row * cols..(row + 1) * cols].iter().map(|c| match c {
                Occupancy::Free | Occupancy::Stairs => 254u8,
                Occupancy::Occupied | Occupancy::Drop(_) => 0,
                Occupancy::Unknown => 205,
            }));
        }
        out
    }

    /// The `map_server` YAML for the PGM written as `image_file`.
    pub fn map_yaml(&self, image_file: &str) -> String {
        let [x, y] = self.geometry.origin_m;
        format!(
            "image: {image_file}\nmode: trinary\nresolution: {}\norigin: [{x}, {y}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
            self.geometry.resolution_m
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_within_a_radius_are_those_whose_centres_lie_in_it_and_in_the_grid() {
        let g = GridGeometry { origin_m: [0.0, 0.0], resolution_m: 0.05, cols: 30, rows: 20 };
        for (xy, r) in [([0.72, 0.51], 0.2), ([0.01, 0.02], 0.33), ([1.48, 0.97], 0.1), ([0.5, 0.5], 0.0)] {
            let got: Vec<(CellIndex, f64)> = g.cells_within(xy, r).collect();
            let mut want: Vec<CellIndex> = (0..g.len())
                .map(|i| g.cell_at(i))
                .filter(|&c| {
                    let [x, y] = g.center_of(c);
                    (x - xy[0]).hypot(y - xy[1]) <= r
                })
                .collect();
            let mut cells: Vec<CellIndex> = got.iter().map(|c| c.0).collect();
            cells.sort();
            want.sort();
            assert_eq!(cells, want, "{xy:?}, {r} m");
            for (c, d) in got {
                let [x, y] = g.center_of(c);
                assert!((d - (x - xy[0]).hypot(y - xy[1])).abs() < 1e-12);
            }
        }
        assert_eq!(g.cells_within([-0.1, 0.5], 1.0).count(), 0, "a centre outside the grid gives none");
    }

    #[test]
    fn a_grid_filled_from_another_keeps_its_own_cells_and_takes_theirs_where_it_knows_nothing() {
        // Ours: 4 x 2 cells at 0.1 m from (0, 0), free but one unknown cell and one occupied.
        let mut ours = OccupancyGrid::unknown(GridGeometry::covering([0.0, 0.0, 0.4, 0.2], 0.1), 0.0);
        ours.cells.fill(Occupancy::Free);
        ours.set(CellIndex { col: 1, row: 0 }, Occupancy::Unknown);
        ours.set(CellIndex { col: 3, row: 1 }, Occupancy::Occupied);
        // Theirs: 0.05 m cells from (-0.2, 0.1) to (0.3, 0.35): occupied everywhere.
        let mut theirs = OccupancyGrid::unknown(GridGeometry::covering([-0.2, 0.1, 0.3, 0.35], 0.05), 0.02);
        theirs.cells.fill(Occupancy::Occupied);
        let merged = ours.filled_from(&theirs);
        let g = merged.geometry;
        assert_eq!(g.resolution_m, 0.1);
        assert!((g.origin_m[0] + 0.2).abs() < 1e-12 && g.origin_m[1].abs() < 1e-12, "{g:?}");
        assert_eq!((g.cols, g.rows), (6, 4), "{g:?}");
        assert_eq!(merged.elevation_m, 0.0);
        // Our known cells stay as they were; our unknown cell at (0.15, 0.05) lies outside theirs.
        assert_eq!(merged.at([0.05, 0.05]), Occupancy::Free);
        assert_eq!(merged.at([0.35, 0.15]), Occupancy::Occupied);
        assert_eq!(merged.at([0.15, 0.15]), Occupancy::Free);
        assert_eq!(merged.at([0.15, 0.05]), Occupancy::Unknown);
        // Where only they know, theirs; where neither does, unknown.
        assert_eq!(merged.at([-0.15, 0.25]), Occupancy::Occupied);
        assert_eq!(merged.at([0.25, 0.25]), Occupancy::Occupied);
        assert_eq!(merged.at([-0.15, 0.05]), Occupancy::Unknown);
        assert_eq!(merged.at([0.35, 0.35]), Occupancy::Unknown);
        // Filled from an empty grid, a grid is itself.
        let empty = OccupancyGrid::unknown(GridGeometry { cols: 0, rows: 0, ..theirs.geometry }, 0.0);
        assert_eq!(ours.filled_from(&empty), ours);
    }

    #[test]
    fn cells_and_centres_round_trip() {
        let g = GridGeometry::covering([-1.0, 2.0, 3.0, 4.0], 0.1);
        assert_eq!((g.cols, g.rows), (40, 20));
        for i in [0, 17, 399, 799] {
            let c = g.cell_at(i);
            assert_eq!(g.cell_of(g.center_of(c)), Some(c));
            assert_eq!(g.index(c), i);
        }
        assert_eq!(g.cell_of([-1.01, 3.0]), None);
        assert_eq!(g.cell_of([3.0, 3.0]), None);
    }

    #[test]
    fn pgm_puts_high_y_first() {
        let g = GridGeometry::covering([0.0, 0.0, 2.0, 2.0], 1.0);
        let mut grid = OccupancyGrid::unknown(g, 0.0);
        grid.set(CellIndex { col: 0, row: 1 }, Occupancy::Occupied);
        grid.set(CellIndex { col: 1, row: 0 }, Occupancy::Free);
        let pgm = grid.to_pgm();
        assert_eq!(&pgm[pgm.len() - 4..], &[0, 205, 205, 254]);
        assert!(grid.map_yaml("f.pgm").contains("resolution: 1"));
    }
}
