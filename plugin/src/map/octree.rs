//! The occupancy octree a stairway is anchored in: OctoMap, fed with depth
//! frames the way `octomap_server` is fed with clouds.

use nalgebra::Isometry3;
use octomap_sys::{Leaf, OccupancyTree, OctomapError};
use serde::{Deserialize, Serialize};

use super::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::camera::PinholeCamera;
use crate::depth::{is_valid, DepthImage};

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
}

impl Default for OctreeConfig {
    fn default() -> Self {
        Self { resolution_m: 0.05, max_range_m: 4.5, pixel_stride: 6, ray_per_leaf: true }
    }
}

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
        let s = self.config.pixel_stride;
        let far = self.config.max_range_m;
        self.points.clear();
        for v in (0..depth.height()).step_by(s as usize) {
            for u in (0..depth.width()).step_by(s as usize) {
                let Some(z) = depth.get(u, v).filter(|&z| is_valid(z)) else {
                    continue;
                };
                let p = map_from_camera * camera.back_project(f64::from(u), f64::from(v), f64::from(z));
                self.points.push([p.x, p.y, p.z]);
            }
        }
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
    let (lo, hi) = tree.extent_m()?;
    let res = tree.resolution_m();
    let g = GridGeometry::covering([lo[0], lo[1], hi[0], hi[1]], res);
    let mut grid = OccupancyGrid::unknown(g, elevation_m);
    let threshold = tree.sensor_model().occupancy_threshold;
    let mut leaves: Vec<Leaf> = tree
        .leaves()
        .into_iter()
        .filter(|l| l.center_m[2] + l.size_m / 2.0 >= z_lo && l.center_m[2] - l.size_m / 2.0 <= z_hi)
        .collect();
    // Free first, so that occupied leaves win where both touch a cell.
    leaves.sort_by_key(|l| l.probability() > threshold);
    for l in leaves {
        let value = if l.probability() > threshold { Occupancy::Occupied } else { Occupancy::Free };
        let half = l.size_m / 2.0 - res / 4.0;
        let (Some(a), Some(b)) = (
            g.cell_of([l.center_m[0] - half, l.center_m[1] - half]),
            g.cell_of([l.center_m[0] + half, l.center_m[1] + half]),
        ) else {
            continue;
        };
        for row in a.row..=b.row {
            for col in a.col..=b.col {
                grid.set(super::CellIndex { col, row }, value);
            }
        }
    }
    Some(grid)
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
