//! Scan-to-map alignment: where a depth frame's walls fit a floor's
//! occupancy grid best, near the pose the odometry gives.
//!
//! Wheel odometry drifts without bound: a heading off by a degree puts a
//! wall seen again 10 m away 17 cm from where the map has it, and the grids
//! grow doubled walls and closed doors. A robot with a SLAM stack feeds its
//! corrected poses and needs none of this. For one that has only odometry,
//! [`WallField::align`] is the front end of a scan-to-map matcher (as
//! Hector SLAM's or Cartographer's local one): the frame's points at wall
//! height, flattened to 2D, are scored against a likelihood field of the
//! grid's occupied cells over a window of small corrections (coarse, then
//! fine), and the best correction that beats "none" is returned. Its caller
//! keeps the running correction (ROS's `map -> odom`) and feeds the mapper
//! corrected poses.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use super::grid::{Occupancy, OccupancyGrid};
use crate::camera::PinholeCamera;
use crate::depth::DepthImage;

/// How a frame is matched to a grid. Unknown keys are an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignConfig {
    /// Largest correction searched, each way along x and y \[m\]. Default `0.15`.
    pub search_m: f64,
    /// ... and in heading \[deg\]. Default `2`.
    pub search_deg: f64,
    /// Width of the likelihood around an occupied cell \[m\]. Default `0.05` (one octree leaf).
    pub sigma_m: f64,
    /// Points between these heights above the floor are wall points \[m\].
    /// Default `[0.15, 0.95]`: inside the floor grids' obstacle band (0.1-1.0 m).
    pub band_m: [f64; 2],
    /// Readings farther than this are not used \[m\]. Default `4` (the Kinect's
    /// error grows with the square of range: 4 cm at 4 m).
    pub max_range_m: f64,
    /// Every n-th pixel in each direction. Default `8`.
    pub pixel_stride: u32,
    /// A frame with fewer wall points (one per 5 cm cell) is not aligned. Default `60`.
    pub min_points: usize,
    /// Nor is one whose mean likelihood without correction is below this:
    /// its walls are not in the map yet. Default `0.25`.
    pub min_overlap: f64,
    /// A correction must raise the mean likelihood by this much: a map made
    /// from the same poses fits any frame to within its noise, and chasing
    /// that noise walks the pose away. Default `0.05` (about 2 cm off a wall).
    pub min_gain: f64,
    /// Corrections scoring within this of the best are as good; the
    /// smallest is taken, so that a direction the walls do not fix (a
    /// corridor's length) stays where the odometry put it. Default `0.01`.
    pub tolerance: f64,
}

impl Default for AlignConfig {
    fn default() -> Self {
        Self {
            search_m: 0.15,
            search_deg: 2.0,
            sigma_m: 0.05,
            band_m: [0.15, 0.95],
            max_range_m: 4.0,
            pixel_stride: 8,
            min_points: 60,
            min_overlap: 0.25,
            min_gain: 0.05,
            tolerance: 0.01,
        }
    }
}

impl AlignConfig {
    /// The values out of range, named.
    pub fn validate(&self) -> Result<(), String> {
        let positive =
            [self.search_m, self.search_deg, self.sigma_m, self.max_range_m].iter().all(|v| v.is_finite() && *v > 0.0);
        if !positive || self.search_m > 1.0 || self.search_deg > 20.0 {
            return Err("search_m (0, 1], search_deg (0, 20], sigma_m and max_range_m must be positive".into());
        }
        if !(self.band_m[0].is_finite() && self.band_m[1].is_finite() && self.band_m[0] < self.band_m[1]) {
            return Err("band_m must be [low, high] with low < high".into());
        }
        if self.pixel_stride == 0
            || [self.min_overlap, self.min_gain, self.tolerance].iter().any(|v| !(0.0..=1.0).contains(v))
        {
            return Err("pixel_stride must be at least 1; min_overlap, min_gain and tolerance in [0, 1]".into());
        }
        Ok(())
    }
}

/// A frame's wall points, flattened to 2D, relative to the camera's position.
#[derive(Clone, Debug, Default)]
pub struct WallScan {
    /// Where the camera stood, in the map frame the pose gave \[m\].
    pub about_m: [f64; 2],
    /// The points relative to `about_m`, along the map's axes \[m\], one per 5 cm cell.
    pub points_m: Vec<[f64; 2]>,
}

impl WallScan {
    /// The points of `depth` at wall height over the floor at `floor_z`,
    /// placed by the pose `map_from_camera`.
    pub fn of_frame(
        depth: &DepthImage,
        camera: &PinholeCamera,
        map_from_camera: &Isometry3<f64>,
        floor_z: f64,
        config: &AlignConfig,
    ) -> Self {
        const CELL_M: f64 = 0.05;
        let o = map_from_camera.translation.vector;
        let [lo, hi] = [floor_z + config.band_m[0], floor_z + config.band_m[1]];
        let mut seen = std::collections::HashSet::new();
        let mut points_m = Vec::new();
        let near = depth
            .map_points(camera, map_from_camera, config.pixel_stride)
            .filter(|(z, _)| f64::from(*z) <= config.max_range_m);
        for (_, p) in near {
            if !(lo..=hi).contains(&p.z) {
                continue;
            }
            let q = [p.x - o.x, p.y - o.y];
            let key = ((q[0] / CELL_M).round() as i64, (q[1] / CELL_M).round() as i64);
            if seen.insert(key) {
                points_m.push(q);
            }
        }
        Self { about_m: [o.x, o.y], points_m }
    }
}

/// A correction to a pose: turn by `yaw_rad` about `about_m`, then shift by `shift_m`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Correction {
    /// The point turned about \[m\].
    pub about_m: [f64; 2],
    /// The shift \[m\].
    pub shift_m: [f64; 2],
    /// The turn \[rad\].
    pub yaw_rad: f64,
    /// Mean likelihood of the scan's points with the correction (0 to 1).
    pub score: f64,
    /// ... less their mean likelihood without it.
    pub gain: f64,
}

impl Correction {
    /// The correction as a transform of the map frame (`corrected_from_believed`).
    pub fn isometry(&self) -> Isometry3<f64> {
        let [ax, ay] = self.about_m;
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw_rad);
        Isometry3::from_parts(Translation3::new(ax + self.shift_m[0], ay + self.shift_m[1], 0.0), turn)
            * Isometry3::translation(-ax, -ay, 0.0)
    }
}

/// How likely a wall point is at each cell of a floor grid: a Gaussian of
/// the distance to the nearest occupied cell.
#[derive(Clone, Debug)]
pub struct WallField {
    origin_m: [f64; 2],
    resolution_m: f64,
    cols: usize,
    rows: usize,
    likelihood: Vec<f32>,
    /// Cells the grid knew, free or occupied: a point elsewhere is news, not a misfit.
    known: Vec<bool>,
    occupied: usize,
}

impl WallField {
    /// The field of `grid`'s occupied cells, each spread by `sigma_m`.
    pub fn new(grid: &OccupancyGrid, sigma_m: f64) -> Self {
        let g = grid.geometry;
        let mut likelihood = vec![0.0_f32; g.len()];
        let reach = (3.0 * sigma_m / g.resolution_m).ceil() as isize;
        let kernel: Vec<(isize, isize, f32)> = (-reach..=reach)
            .flat_map(|dr| (-reach..=reach).map(move |dc| (dr, dc)))
            .map(|(dr, dc)| {
                let d2 = ((dr * dr + dc * dc) as f64) * g.resolution_m * g.resolution_m;
                (dr, dc, (-d2 / (2.0 * sigma_m * sigma_m)).exp() as f32)
            })
            .collect();
        let mut occupied = 0;
        for (i, _) in grid.cells.iter().enumerate().filter(|(_, c)| **c == Occupancy::Occupied) {
            occupied += 1;
            let (row, col) = ((i / g.cols) as isize, (i % g.cols) as isize);
            for &(dr, dc, w) in &kernel {
                let (r, c) = (row + dr, col + dc);
                if r >= 0 && c >= 0 && (r as usize) < g.rows && (c as usize) < g.cols {
                    let cell = &mut likelihood[r as usize * g.cols + c as usize];
                    *cell = cell.max(w);
                }
            }
        }
        let known = grid.cells.iter().map(|c| matches!(c, Occupancy::Free | Occupancy::Occupied)).collect();
        Self {
            origin_m: g.origin_m,
            resolution_m: g.resolution_m,
            cols: g.cols,
            rows: g.rows,
            likelihood,
            known,
            occupied,
        }
    }

    /// Occupied cells the field was made of.
    pub fn occupied_cells(&self) -> usize {
        self.occupied
    }

    /// The likelihood at a map-frame point, interpolated; 0 off the grid.
    pub fn at(&self, xy_m: [f64; 2]) -> f64 {
        let c = (xy_m[0] - self.origin_m[0]) / self.resolution_m - 0.5;
        let r = (xy_m[1] - self.origin_m[1]) / self.resolution_m - 0.5;
        if !(c >= 0.0 && r >= 0.0) {
            return 0.0;
        }
        let (c0, r0) = (c as usize, r as usize);
        if c0 + 1 >= self.cols || r0 + 1 >= self.rows {
            return 0.0;
        }
        let (fc, fr) = (c - c0 as f64, r - r0 as f64);
        let i = r0 * self.cols + c0;
        let l = |k: usize| f64::from(self.likelihood[k]);
        (l(i) * (1.0 - fc) + l(i + 1) * fc) * (1.0 - fr)
            + (l(i + self.cols) * (1.0 - fc) + l(i + self.cols + 1) * fc) * fr
    }

    /// Mean likelihood of `scan`'s points turned by `yaw` about its centre and shifted by `shift`.
    pub fn score(&self, scan: &WallScan, shift_m: [f64; 2], yaw_rad: f64) -> f64 {
        if scan.points_m.is_empty() {
            return 0.0;
        }
        let (s, c) = yaw_rad.sin_cos();
        let [x0, y0] = [scan.about_m[0] + shift_m[0], scan.about_m[1] + shift_m[1]];
        let sum: f64 =
            scan.points_m.iter().map(|p| self.at([x0 + c * p[0] - s * p[1], y0 + s * p[0] + c * p[1]])).sum();
        sum / scan.points_m.len() as f64
    }

    /// The correction within the window of `config` under which `scan` fits
    /// the field best (the smallest of those as good); `None` when the scan
    /// has too few points, overlaps the map too little, or no correction
    /// gains `min_gain` over none.
    pub fn align(&self, scan: &WallScan, config: &AlignConfig) -> Option<Correction> {
        // Only the points over what the map knew: the rest were seen since it was made.
        let known = |p: &[f64; 2]| {
            let c = (scan.about_m[0] + p[0] - self.origin_m[0]) / self.resolution_m;
            let r = (scan.about_m[1] + p[1] - self.origin_m[1]) / self.resolution_m;
            c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows && {
                self.known[r as usize * self.cols + c as usize]
            }
        };
        let points_m: Vec<[f64; 2]> = scan.points_m.iter().copied().filter(known).collect();
        if points_m.len() < config.min_points {
            return None;
        }
        let scan = &WallScan { about_m: scan.about_m, points_m };
        let zero = self.score(scan, [0.0, 0.0], 0.0);
        if zero < config.min_overlap {
            return None;
        }
        let (window_m, window_rad) = (config.search_m, config.search_deg.to_radians());
        // Coarse: 7 x 7 shifts by 9 turns over the window; then fine, a quarter of a step, about the best.
        let mut candidates: Vec<(f64, [f64; 2], f64)> = vec![(zero, [0.0, 0.0], 0.0)];
        let mut search = |centre: ([f64; 2], f64), step_m: f64, step_rad: f64| {
            const HALF: i32 = 4;
            for k in -HALF..=HALF {
                let yaw = centre.1 + f64::from(k) * step_rad;
                if yaw.abs() > window_rad + 1e-12 {
                    continue;
                }
                for i in -HALF..=HALF {
                    for j in -HALF..=HALF {
                        let shift = [centre.0[0] + f64::from(i) * step_m, centre.0[1] + f64::from(j) * step_m];
                        if shift[0].abs() <= window_m + 1e-12 && shift[1].abs() <= window_m + 1e-12 {
                            candidates.push((self.score(scan, shift, yaw), shift, yaw));
                        }
                    }
                }
            }
            candidates.iter().copied().max_by(|a, b| a.0.total_cmp(&b.0)).map_or(centre, |c| (c.1, c.2))
        };
        let coarse = search(([0.0, 0.0], 0.0), window_m / 3.0, window_rad / 4.0);
        search(coarse, window_m / 12.0, window_rad / 16.0);
        let top = candidates.iter().map(|c| c.0).fold(f64::MIN, f64::max);
        if top - zero < config.min_gain {
            return None;
        }
        // Of the corrections as good as the best, the smallest: along a direction the walls do
        // not fix (a corridor's length), the score is flat, and the odometry stays.
        let size = |c: &(f64, [f64; 2], f64)| {
            (c.1[0].powi(2) + c.1[1].powi(2)) / window_m.powi(2) + (c.2 / window_rad).powi(2)
        };
        let (_, shift_m, yaw_rad) = candidates
            .iter()
            .filter(|c| c.0 >= top - config.tolerance)
            .min_by(|a, b| size(a).total_cmp(&size(b)))
            .copied()?;
        let shift_m = fixed_part(&scan.points_m, shift_m);
        let score = self.score(scan, shift_m, yaw_rad);
        Some(Correction { about_m: scan.about_m, shift_m, yaw_rad, score, gain: score - zero })
    }
}

/// Points that lie along one line (a single wall) fix a shift across the
/// line, not along it: the part of `shift` across the points' narrowest
/// spread when that spread is under 15 cm, else all of it.
fn fixed_part(points_m: &[[f64; 2]], shift: [f64; 2]) -> [f64; 2] {
    const LINE_M: f64 = 0.15;
    let n = points_m.len().max(1) as f64;
    let m = points_m.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points_m {
        let (x, y) = (p[0] - m[0], p[1] - m[1]);
        sxx += x * x / n;
        sxy += x * y / n;
        syy += y * y / n;
    }
    // The smaller eigenvalue of the spread, and its eigenvector (the line's normal).
    let half_trace = (sxx + syy) / 2.0;
    let small = half_trace - (((sxx - syy) / 2.0).powi(2) + sxy * sxy).sqrt();
    if small.max(0.0).sqrt() >= LINE_M {
        return shift;
    }
    let normal = if sxy.abs() > 1e-12 {
        [sxy, small - sxx]
    } else if sxx < syy {
        [1.0, 0.0]
    } else {
        [0.0, 1.0]
    };
    let len = normal[0].hypot(normal[1]);
    let u = [normal[0] / len, normal[1] / len];
    let along = shift[0] * u[0] + shift[1] * u[1];
    [along * u[0], along * u[1]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::grid::{CellIndex, GridGeometry};

    /// A 6 x 4 m room's walls, and a scan of them from `at` as a robot
    /// would see it: points on the walls, every 5 cm.
    fn room() -> (OccupancyGrid, Vec<[f64; 2]>) {
        let g = GridGeometry::covering([-1.0, -1.0, 7.0, 5.0], 0.05);
        let mut grid = OccupancyGrid::unknown(g, 0.0);
        for i in 0..g.len() {
            let [x, y] = g.center_of(g.cell_at(i));
            if (-0.2..6.3).contains(&x) && (-0.2..4.3).contains(&y) {
                grid.cells[i] = Occupancy::Free;
            }
        }
        let mut wall = Vec::new();
        // On the cells' centres, where the grid has them.
        for i in 0..=120 {
            let x = 0.025 + f64::from(i) * 0.05;
            wall.extend([[x, 0.025], [x, 4.025]]);
        }
        for i in 0..=80 {
            let y = 0.025 + f64::from(i) * 0.05;
            // A doorway-less room with a pillar, so that no direction is featureless.
            wall.extend([[0.025, y], [6.025, y]]);
        }
        wall.extend((0..8).map(|i| [2.025 + f64::from(i) * 0.05, 2.025]));
        for p in &wall {
            let c = g.cell_of(*p).unwrap_or(CellIndex { col: 0, row: 0 });
            grid.set(c, Occupancy::Occupied);
        }
        (grid, wall)
    }

    #[test]
    fn a_scan_seen_from_a_drifted_pose_is_brought_back_onto_the_walls() {
        let (grid, wall) = room();
        let field = WallField::new(&grid, 0.05);
        let config = AlignConfig::default();
        let truth = [3.0, 2.5];
        // The odometry believes it stands 8 cm and 3 cm off, turned 1.2 deg: the scan, placed by that belief.
        let (dx, dy, dyaw) = (0.08, -0.03, 1.2_f64.to_radians());
        let believed = [truth[0] + dx, truth[1] + dy];
        let (s, c) = dyaw.sin_cos();
        let points_m = wall
            .iter()
            .map(|p| [p[0] - truth[0], p[1] - truth[1]])
            .map(|q| [c * q[0] - s * q[1], s * q[0] + c * q[1]])
            .collect();
        let scan = WallScan { about_m: believed, points_m };
        let fix = field.align(&scan, &config).expect("a correction");
        assert!(fix.gain > 0.1, "{fix:?}");
        // The correction undoes the error: the believed position goes to the truth, the turn back.
        let corrected = fix.isometry() * nalgebra::Point3::new(believed[0], believed[1], 0.0);
        let off = (corrected.x - truth[0]).hypot(corrected.y - truth[1]);
        assert!(off < 0.015, "{off} m off: {fix:?}");
        assert!((fix.yaw_rad + dyaw).abs() < 0.15_f64.to_radians(), "{fix:?}");
        // The scan in place needs nothing.
        let in_place =
            WallScan { about_m: truth, points_m: wall.iter().map(|p| [p[0] - truth[0], p[1] - truth[1]]).collect() };
        assert!(field.align(&in_place, &config).is_none_or(|f| f.shift_m[0].hypot(f.shift_m[1]) < 0.01));
    }

    #[test]
    fn a_scan_the_map_does_not_hold_is_not_aligned() {
        let (grid, _) = room();
        let field = WallField::new(&grid, 0.05);
        let config = AlignConfig::default();
        // Walls of some other room, 40 cm from any of this one's.
        let points_m = (0..100).map(|i| [-1.5 + f64::from(i) * 0.03, 1.1]).collect();
        assert!(field.align(&WallScan { about_m: [3.0, 0.5], points_m }, &config).is_none());
        let few = WallScan { about_m: [3.0, 2.0], points_m: vec![[0.0, -2.0]; 10] };
        assert!(field.align(&few, &config).is_none());
        assert!(AlignConfig { search_m: -1.0, ..AlignConfig::default() }.validate().is_err());
        assert!(AlignConfig::default().validate().is_ok());
    }
}
