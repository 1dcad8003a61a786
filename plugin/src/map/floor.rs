//! The floor under the camera, from the elevation map around it.
//!
//! A ground robot's floor is the level it stands on. Around the camera the
//! elevation map shows that level, and often others: the floor at the foot
//! of a flight seen from a landing, the street beyond a plinth. The most
//! common level is the robot's own on an open floor, but not on a small
//! landing that looks out over a larger floor below. So the floor is held:
//! a robot changes floors only by moving up or down, and the level it stood
//! on is kept for as long as the camera stays at the height it had there.

use std::collections::HashMap;

use super::ElevationMap;

/// Height bins of the levels \[m\]: finer than any riser (the detector takes
/// rises from 4 cm), coarser than the elevation map's noise on a floor.
const BIN_M: f64 = 0.02;
/// Cells a level needs among those sampled (every other cell of the
/// annulus): a strip of floor about 0.4 m long at the default 5 cm cells.
pub const MIN_FLOOR_CELLS: usize = 20;
/// The annulus around the camera whose cells are sampled \[m\]. Nearer, the
/// floor lies mostly below the camera's view; farther, it is more likely
/// another room's or another floor's.
const REACH_M: [f64; 2] = [0.5, 3.0];
/// How far below the camera a level must lie to be a floor \[m\]: table tops
/// and sills at the camera's height are not.
const BELOW_CAMERA_M: f64 = 0.2;

/// A level that a robot which moved up or down now stands on has at least
/// this share (one in four) of the largest level's cells: the floor at a
/// flight's head may show less than the floor below it at first, but a
/// tread, a strip of the flight's width and one step deep, shows far less.
const FLOOR_SHARE: usize = 4;

/// One level around the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FloorLevel {
    /// Its mean height \[m\].
    pub z_m: f64,
    /// The sampled cells at that height.
    pub cells: usize,
}

/// The levels of the known cells around `camera_m` (map frame) between 0.5
/// and 3 m from it and at least 0.2 m below it, each with at least
/// [`MIN_FLOOR_CELLS`] cells, lowest first. A level is a run of three 2 cm
/// bins whose count is a local maximum, so that a floor whose height falls
/// on the edge between two bins is counted whole.
pub fn levels_around(map: &ElevationMap, camera_m: [f64; 3]) -> Vec<FloorLevel> {
    let g = map.geometry();
    let reach = (REACH_M[1] / g.resolution_m).ceil() as isize;
    let Some(center) = g.cell_of([camera_m[0], camera_m[1]]) else {
        return Vec::new();
    };
    let mut heights = Vec::new();
    for dr in (-reach..=reach).step_by(2) {
        for dc in (-reach..=reach).step_by(2) {
            let (col, row) = (center.col as isize + dc, center.row as isize + dr);
            if col < 0 || row < 0 || col as usize >= g.cols || row as usize >= g.rows {
                continue;
            }
            let d = (dc as f64).hypot(dr as f64) * g.resolution_m;
            let Some(h) = map.height(row as usize * g.cols + col as usize) else {
                continue;
            };
            if (REACH_M[0]..=REACH_M[1]).contains(&d) && h <= camera_m[2] - BELOW_CAMERA_M {
                heights.push(h);
            }
        }
    }
    levels_of(heights)
}

/// [`levels_around`]'s levels of the heights sampled.
fn levels_of(heights: impl IntoIterator<Item = f64>) -> Vec<FloorLevel> {
    let mut bins: HashMap<i64, (usize, f64)> = HashMap::new();
    for h in heights {
        let e = bins.entry((h / BIN_M).round() as i64).or_insert((0, 0.0));
        e.0 += 1;
        e.1 += h;
    }
    let window = |b: i64| (b - 1..=b + 1).filter_map(|k| bins.get(&k)).fold((0, 0.0), |(n, s), (m, t)| (n + m, s + t));
    // A bin's window may peak one bin to either side of it.
    let mut keys: Vec<i64> = bins.keys().flat_map(|&b| [b - 1, b, b + 1]).collect();
    keys.sort_unstable();
    keys.dedup();
    let mut levels: Vec<FloorLevel> = Vec::new();
    for b in keys {
        let (n, sum) = window(b);
        // A local maximum: above the window below it, at least the one above.
        if n < MIN_FLOOR_CELLS || window(b - 1).0 >= n || window(b + 1).0 > n {
            continue;
        }
        levels.push(FloorLevel { z_m: sum / n as f64, cells: n });
    }
    levels
}

/// The floor the robot stands on, held from frame to frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FloorHold {
    /// The floor held \[m\], and the camera's height when it was taken \[m\].
    held: Option<(f64, f64)>,
    /// The camera's height over its floor \[m\], from the first floor taken.
    mount_m: Option<f64>,
}

impl FloorHold {
    /// The floor under a camera at height `camera_z_m` among `levels`:
    /// 1. the floor held, while the camera has moved less than `merge_m` up
    ///    or down since it was taken (the mapper's own bound on one floor's
    ///    spread) and the level is still there;
    /// 2. else the level nearest the camera's height less its mount height,
    ///    within `merge_m`: the floor a robot that has moved up or down
    ///    stands on now. It is held from then on;
    /// 3. else the level with the most cells. The first floor is taken so,
    ///    and gives the mount height; later this one is not held.
    ///
    /// `None` when there is no level.
    pub fn choose(&mut self, levels: &[FloorLevel], camera_z_m: f64, merge_m: f64) -> Option<f64> {
        if let Some((z, camera_then)) = self.held.filter(|(_, c)| (camera_z_m - c).abs() < merge_m) {
            // The same floor, seen again: within its own window of three bins.
            let same = levels.iter().filter(|l| (l.z_m - z).abs() <= 1.5 * BIN_M);
            if let Some(l) = same.max_by_key(|l| l.cells) {
                self.held = Some((l.z_m, camera_then));
                return Some(l.z_m);
            }
        }
        self.held = None;
        if let Some(mount) = self.mount_m {
            let expected = camera_z_m - mount;
            let off = |l: &FloorLevel| (l.z_m - expected).abs();
            // A floor, not a tread: a tread is a strip, a floor's cells are of the order of
            // the largest level's in view.
            let largest = levels.iter().map(|l| l.cells).max().unwrap_or(0);
            let floor_sized = |l: &&FloorLevel| l.cells * FLOOR_SHARE >= largest;
            let near = levels.iter().filter(floor_sized).filter(|l| off(l) < merge_m);
            if let Some(l) = near.min_by(|a, b| off(a).total_cmp(&off(b))) {
                self.held = Some((l.z_m, camera_z_m));
                return Some(l.z_m);
            }
        }
        // The most cells; of equal counts the lowest.
        let best = levels.iter().rev().max_by_key(|l| l.cells)?;
        if self.mount_m.is_none() {
            self.mount_m = Some(camera_z_m - best.z_m);
            self.held = Some((best.z_m, camera_z_m));
        }
        Some(best.z_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn level(z_m: f64, cells: usize) -> FloorLevel {
        FloorLevel { z_m, cells }
    }

    #[test]
    fn a_floor_on_the_edge_between_two_bins_is_one_level() {
        // 0.51 m is 25.5 bins: half its cells round down, half up. The
        // street has more cells than either half, fewer than both.
        let floor = (0..600).map(|k| if k % 2 == 0 { 0.5097 } else { 0.5103 });
        let street = (0..400).map(|k| f64::from(k % 3) * 0.001);
        let levels = levels_of(floor.chain(street));
        assert_eq!(levels.len(), 2, "{levels:?}");
        assert!((levels[0].z_m - 0.001).abs() < 1e-5 && levels[0].cells == 400, "{levels:?}");
        assert!((levels[1].z_m - 0.51).abs() < 1e-9 && levels[1].cells == 600, "{levels:?}");
    }

    #[test]
    fn levels_a_riser_apart_stay_apart_and_sparse_ones_are_none() {
        let treads = (0..5).flat_map(|k| std::iter::repeat_n(f64::from(k) * 0.1, 30));
        let stray = std::iter::repeat_n(0.77, MIN_FLOOR_CELLS - 1);
        let levels = levels_of(treads.chain(stray));
        let z: Vec<f64> = levels.iter().map(|l| l.z_m).collect();
        assert_eq!(z.len(), 5, "{levels:?}");
        for (k, z) in z.iter().enumerate() {
            assert!((z - k as f64 * 0.1).abs() < 1e-9, "{levels:?}");
        }
    }

    #[test]
    fn the_floor_stood_on_is_held_while_a_larger_one_below_is_seen() {
        let mut hold = FloorHold::default();
        assert_eq!(hold.choose(&[level(0.0, 300), level(0.51, 900)], 0.96, 0.25), Some(0.51));
        // Out on a landing looking over the street: the street has more cells.
        assert_eq!(hold.choose(&[level(0.0, 1200), level(0.51, 500)], 0.90, 0.25), Some(0.51));
        // Down on the street (the camera 0.5 m lower): the street, though the floor above shows more.
        assert_eq!(hold.choose(&[level(0.0, 1200), level(0.51, 500)], 0.45, 0.25), Some(0.0));
        assert_eq!(hold.choose(&[level(0.0, 1200), level(0.51, 1500)], 0.45, 0.25), Some(0.0));
    }

    #[test]
    fn at_the_head_of_a_flight_the_floor_is_the_one_under_the_camera() {
        let mut hold = FloorHold::default();
        assert_eq!(hold.choose(&[level(0.0, 1400)], 0.45, 0.25), Some(0.0));
        // On a tread half-way up: no floor there, so the most common, not held.
        assert_eq!(hold.choose(&[level(0.0, 1100), level(1.7, 30)], 2.16, 0.25), Some(0.0));
        // At the head, the floor there at first a small share of the floor below, then more.
        assert_eq!(hold.choose(&[level(0.0, 775), level(1.7, 30), level(3.5, 67)], 3.95, 0.25), Some(0.0));
        assert_eq!(hold.choose(&[level(0.0, 775), level(3.5, 200)], 3.95, 0.25), Some(3.5));
        // Held now, though the floor below has more cells.
        assert_eq!(hold.choose(&[level(0.0, 775), level(3.5, 90)], 3.95, 0.25), Some(3.5));
        // Gone from view: the most common for this frame, not held.
        assert_eq!(hold.choose(&[level(0.0, 775)], 3.95, 0.25), Some(0.0));
        assert_eq!(hold.choose(&[level(0.0, 775), level(3.5, 200)], 3.95, 0.25), Some(3.5));
    }

    #[test]
    fn a_held_floor_gone_from_view_gives_way_to_the_most_common() {
        let mut hold = FloorHold::default();
        assert_eq!(hold.choose(&[level(0.51, 900)], 0.96, 0.25), Some(0.51));
        assert_eq!(hold.choose(&[level(0.0, 100), level(0.20, 40)], 0.96, 0.25), Some(0.0));
        assert_eq!(hold.choose(&[], 0.96, 0.25), None);
        // Of equal counts the lowest.
        let mut fresh = FloorHold::default();
        assert_eq!(fresh.choose(&[level(0.0, 50), level(0.3, 50)], 0.8, 0.25), Some(0.0));
    }
}
