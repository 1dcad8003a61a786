//! The occupancy octree a stairway is anchored in: OctoMap, fed with depth
//! frames the way `octomap_server` is fed with clouds.

use nalgebra::Isometry3;
use octomap_sys::{Leaf, OccupancyTree, OctomapError};
use serde::{Deserialize, Serialize};

use super::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::camera::PinholeCamera;
use crate::depth::DepthImage;

/// How depth frames go into the octree.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OctreeConfig {
    /// Leaf size \[m\]. Default `0.05` (`octomap_server`'s).
    pub resolution_m: f64,
    /// Rays longer than this clear space up to it and mark nothing \[m\].
    /// Default `4.5` (the Kinect's useful range).
    pub max_range_m: f64,
    /// Take every n-th pixel in each direction. Default `6` (107 x 80 rays
    /// of a 640 x 480 frame: for the Kinect's 580 px focal length, one ray
    /// per 4.7 cm at the 4.5 m range, still finer than a 5 cm leaf, and per
    /// 2.1 cm at 2 m; the voxel filter a pipeline puts in front of
    /// `octomap_server`). Every 4th pixel cost 6 % more of `stairway run`'s time.
    pub pixel_stride: u32,
    /// One ray per leaf that rays end in, to the leaf's centre, instead of
    /// one per pixel (OctoMap's `discretize`). Default `true`: a near
    /// surface puts several of the pixels in one 5 cm leaf (at 2 m, about
    /// five), and with one ray per pixel the octree took 9 % more of
    /// `stairway run`'s time on the office, for the same report.
    pub ray_per_leaf: bool,
    /// A floor's cell with no surface seen is a drop when the space below
    /// its level is seen empty at least this far down \[m\]. Default `0.1`:
    /// two leaves, so that one stray deep reading, which clears the leaf
    /// under the floor its ray ends in, marks no drop.
    pub min_drop_m: f64,
}

impl Default for OctreeConfig {
    fn default() -> Self {
        Self { resolution_m: 0.05, max_range_m: 4.5, pixel_stride: 6, ray_per_leaf: true, min_drop_m: 0.1 }
    }
}

/// How far below a floor drops are probed \[m\]: deeper than any robot
/// profile's step limit, so a deeper drop is as much a cliff; it is
/// reported at this depth.
pub const DROP_PROBE_M: f64 = 1.0;

/// An OctoMap occupancy tree in the map frame.
#[derive(Debug)]
pub struct OctreeMap {
    tree: OccupancyTree,
    config: OctreeConfig,
    points: Vec<[f64; 3]>,
}

impl OctreeMap {
    /// An empty map.
    pub fn new(config: OctreeConfig) -> Result<Self, OctomapError> {
        if config.pixel_stride == 0 {
            return Err(OctomapError::Argument("pixel_stride must be at least 1".into()));
        }
        Ok(Self { tree: OccupancyTree::new(config.resolution_m)?, config, points: Vec::new() })
    }

    /// A map holding an existing tree.
    pub fn from_tree(tree: OccupancyTree, config: OctreeConfig) -> Self {
        Self { tree, config, points: Vec::new() }
    }

    /// The tree.
    pub fn tree(&self) -> &OccupancyTree {
        &self.tree
    }

    /// Inserts one depth frame seen from `map_from_camera`; returns the rays cast.
    pub fn insert_depth(
        &mut self,
        depth: &DepthImage,
        camera: &PinholeCamera,
        map_from_camera: &Isometry3<f64>,
    ) -> Result<usize, OctomapError> {
        let far = self.config.max_range_m;
        self.points.clear();
        self.points
            .extend(depth.map_points(camera, map_from_camera, self.config.pixel_stride).map(|(_, p)| [p.x, p.y, p.z]));
        let o = map_from_camera.translation.vector;
        if self.config.ray_per_leaf {
            self.tree.insert_cloud_per_leaf(&self.points, [o.x, o.y, o.z], far)?;
        } else {
            self.tree.insert_cloud(&self.points, [o.x, o.y, o.z], far)?;
        }
        Ok(self.points.len())
    }

    /// The occupancy of the horizontal slice at height `z_m`, on a grid of
    /// the tree's resolution covering its extent: occupied where an
    /// occupied leaf holds `z_m`, free where a free one does, else unknown.
    pub fn slice(&self, z_m: f64) -> Option<OccupancyGrid> {
        slice(&self.tree, z_m)
    }
}

/// The slice of `tree` at height `z_m`; `None` for an empty tree.
pub fn slice(tree: &OccupancyTree, z_m: f64) -> Option<OccupancyGrid> {
    band(tree, z_m, z_m, z_m)
}

/// The occupancy of the band `z_lo..=z_hi` on a grid of the tree's
/// resolution over its extent: occupied where an occupied leaf reaches
/// into the band, free where only free ones do, else unknown. The grid's
/// elevation is `elevation_m`. `None` for an empty tree.
pub fn band(tree: &OccupancyTree, z_lo: f64, z_hi: f64, elevation_m: f64) -> Option<OccupancyGrid> {
    bands(tree, &[(z_lo, z_hi, elevation_m)]).pop()
}

/// [`band`] for each `(z_lo, z_hi, elevation_m)`, from one walk over the
/// tree's leaves that copies only those reaching into a band (on a large
/// map the walk and the copies cost more than the rest together); empty
/// for an empty tree.
pub fn bands(tree: &OccupancyTree, bands: &[(f64, f64, f64)]) -> Vec<OccupancyGrid> {
    let res = tree.resolution_m();
    let threshold = tree.sensor_model().occupancy_threshold;
    // Occupied above the threshold's log-odds: no exponential per leaf.
    let occupied_above = (threshold / (1.0 - threshold)).ln();
    let ranges: Vec<(f64, f64)> = bands.iter().map(|&(z_lo, z_hi, _)| (z_lo, z_hi)).collect();
    let Some(octomap_sys::BandLeaves { leaves, min_m: lo, max_m: hi }) = tree.leaves_in_bands(&ranges) else {
        return Vec::new();
    };
    // Free first, so that occupied leaves win where both touch a cell.
    let (occupied, free): (Vec<Leaf>, Vec<Leaf>) =
        leaves.into_iter().partition(|l| f64::from(l.log_odds) > occupied_above);
    let leaves: Vec<(Leaf, Occupancy)> = free
        .into_iter()
        .map(|l| (l, Occupancy::Free))
        .chain(occupied.into_iter().map(|l| (l, Occupancy::Occupied)))
        .collect();
    let g = GridGeometry::covering([lo[0], lo[1], hi[0], hi[1]], res);
    bands
        .iter()
        .map(|&(z_lo, z_hi, elevation_m)| {
            let mut grid = OccupancyGrid::unknown(g, elevation_m);
            let inside = |l: &Leaf| l.center_m[2] + l.size_m / 2.0 >= z_lo && l.center_m[2] - l.size_m / 2.0 <= z_hi;
            for (l, value) in leaves.iter().filter(|(l, _)| inside(l)) {
                let half = l.size_m / 2.0 - res / 4.0;
                let (Some(a), Some(b)) = (
                    g.cell_of([l.center_m[0] - half, l.center_m[1] - half]),
                    g.cell_of([l.center_m[0] + half, l.center_m[1] + half]),
                ) else {
                    continue;
                };
                for row in a.row..=b.row {
                    for col in a.col..=b.col {
                        grid.set(super::CellIndex { col, row }, *value);
                    }
                }
            }
            grid
        })
        .collect()
}

/// How far the floor's surface may lie from its estimated level \[m\]:
/// the level is a mean over frames, and the Kinect's noise at a few metres,
/// seen at a grazing angle, spreads the surface's readings about as much.
const SURFACE_TOLERANCE_M: f64 = 0.015;

/// What the tree shows under a cell that is free above a floor.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Under {
    /// The floor's surface: an occupied leaf at its level.
    Floor,
    /// No surface at the level and empty space below it.
    Empty {
        /// Seen empty this far below the level \[m\].
        seen_m: f64,
        /// Where the floor below lies at most \[m\].
        depth_m: f64,
    },
    /// Neither seen.
    Unseen,
}

/// Which of `under`'s answers holds at `xy` for the floor at `z`.
fn under(tree: &OccupancyTree, xy: [f64; 2], z: f64) -> Under {
    let res = tree.resolution_m();
    let at = |h: f64| tree.query([xy[0], xy[1], h]).0;
    let surface = [z - SURFACE_TOLERANCE_M, z, z + SURFACE_TOLERANCE_M];
    if surface.iter().any(|&h| at(h) == octomap_sys::Occupancy::Occupied) {
        return Under::Floor;
    }
    // Leaf k under the lowest the surface may be in has its centre here
    // (OctoMap's leaves lie on multiples of `res`).
    let lowest = ((z - SURFACE_TOLERANCE_M) / res).floor();
    let centre = |k: usize| (lowest - k as f64 + 0.5) * res;
    let probes = (DROP_PROBE_M / res).ceil() as usize;
    let free = (1..=probes).take_while(|&k| at(centre(k)) == octomap_sys::Occupancy::Free).count();
    if free == 0 {
        return Under::Unseen;
    }
    let seen = z - (centre(free) - res / 2.0);
    // The lower floor lies within the leaf that ends the empty run when it is occupied;
    // where it is unknown, the floor below was not seen and may lie anywhere deeper.
    let depth = if at(centre(free + 1)) == octomap_sys::Occupancy::Occupied { seen + res } else { DROP_PROBE_M };
    Under::Empty { seen_m: seen, depth_m: depth.min(DROP_PROBE_M) }
}

/// Keeps a floor's free cells (at `grid.elevation_m`) only where there is
/// floor to stand on: where the tree holds the floor's surface in the cell
/// or in one of its eight neighbours (a surface seen at a grazing angle is
/// hit in every other cell or so). A free cell whose surface is missing and
/// whose space below the floor's level is empty at least `min_drop_m` down
/// becomes [`Occupancy::Drop`]: a ledge, a dock's edge, a pit, a stairwell
/// beside its flight. Its depth is the bottom of the empty space seen plus
/// the leaf under it when that leaf is occupied (the lower floor lies
/// within it), else [`DROP_PROBE_M`] (the floor below was not seen: as
/// deep as any cliff). Any other free cell is unknown: the space
/// above it was seen, the floor under it was not. A floor seen from below
/// is solid slab under its level, which rays never enter: no drop there.
///
/// Returns, per cell, whether it was such a free cell made unknown.
pub fn keep_supported_floor(tree: &OccupancyTree, grid: &mut OccupancyGrid, min_drop_m: f64) -> Vec<bool> {
    let g = grid.geometry;
    let z = grid.elevation_m;
    let found: Vec<Option<Under>> = (0..g.len())
        .map(|i| (grid.cells[i] == Occupancy::Free).then(|| under(tree, g.center_of(g.cell_at(i)), z)))
        .collect();
    let floor_at = |i: usize| found[i] == Some(Under::Floor);
    let mut unseen = vec![false; g.len()];
    for (i, f) in found.iter().enumerate() {
        grid.cells[i] = match f {
            None | Some(Under::Floor) => continue,
            Some(Under::Empty { seen_m, depth_m }) if *seen_m + 1e-9 >= min_drop_m => {
                Occupancy::Drop((depth_m * 100.0).ceil() as u16)
            }
            Some(_) if g.neighbours(i).any(|(j, _)| floor_at(j)) => Occupancy::Free,
            Some(_) => {
                unseen[i] = true;
                Occupancy::Unknown
            }
        };
    }
    unseen
}

/// Occupied and free volume of a tree's leaves \[m^3\].
pub fn volumes_m3(tree: &OccupancyTree) -> (f64, f64) {
    let threshold = tree.sensor_model().occupancy_threshold;
    tree.leaves().iter().fold((0.0, 0.0), |(occ, free), l| {
        let v = l.size_m.powi(3);
        if l.probability() > threshold {
            (occ + v, free)
        } else {
            (occ, free + v)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_cells_keep_their_floor_or_become_drops_or_unknown() {
        // Floor at z = 0 for x < 1; then nothing seen under the level to 1.5; then a drop to
        // a floor 0.31 m lower to 2.5, and nothing seen again; the band above free everywhere.
        let mut tree = OccupancyTree::new(0.05).unwrap();
        for i in 0..60 {
            let x = 0.025 + 0.05 * f64::from(i);
            for _ in 0..3 {
                for h in [0.125, 0.175] {
                    tree.update_node([x, 0.025, h], false).unwrap();
                }
                if x < 1.0 {
                    tree.update_node([x, 0.025, 0.01], true).unwrap();
                } else if (1.5..2.5).contains(&x) {
                    for k in 0..6 {
                        tree.update_node([x, 0.025, -0.025 - 0.05 * f64::from(k)], false).unwrap();
                    }
                    tree.update_node([x, 0.025, -0.31], true).unwrap();
                }
            }
        }
        let mut grid = band(&tree, 0.1, 1.0, 0.0).unwrap();
        keep_supported_floor(&tree, &mut grid, 0.1);
        let at = |x: f64| grid.at([x, 0.025]);
        assert_eq!(at(0.5), Occupancy::Free);
        assert_eq!(at(1.025), Occupancy::Free, "a cell past the floor's edge");
        assert_eq!(at(1.25), Occupancy::Unknown, "no floor seen, nothing below");
        assert_eq!(at(2.0), Occupancy::Drop(35), "the lower floor lies in the leaf under the empty run");
        assert_eq!(at(2.8), Occupancy::Unknown);
    }
}
