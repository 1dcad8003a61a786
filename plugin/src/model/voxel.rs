//! Alg. 2 line 3: the aggregate of a stairway's edge points on a voxel grid.
//! Each occupied voxel keeps the running mean of the points that fell in it,
//! so the aggregate never grows past its voxelised size however many frames
//! are fed.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::Point3;

/// A fast hasher for packed voxel keys (one multiply; the keys are already well spread).
#[derive(Default)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, key: u64) {
        self.0 = (key ^ (key >> 29)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        self.0 ^= self.0 >> 32;
    }
}

/// A hash map keyed by packed voxel indices.
pub type KeyMap<V> = HashMap<u64, V, BuildHasherDefault<KeyHasher>>;

/// Packs voxel indices (each within +-2^20 voxels, 10 km at 1 cm) into one key.
pub fn pack(index: [i64; 3]) -> u64 {
    const MASK: u64 = (1 << 21) - 1;
    let [x, y, z] = index.map(|i| (i + (1 << 20)) as u64 & MASK);
    x | (y << 21) | (z << 42)
}

/// Unpacks [`pack`].
pub fn unpack(key: u64) -> [i64; 3] {
    const MASK: u64 = (1 << 21) - 1;
    [key & MASK, (key >> 21) & MASK, (key >> 42) & MASK].map(|v| v as i64 - (1 << 20))
}

/// A voxel's running mean.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Voxel {
    /// Sum of the points \[m\], relative to the voxel's corner.
    pub sum: [f64; 3],
    /// How many points.
    pub count: u32,
}

/// Points averaged per voxel of side `size_m`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(from = "GridData", into = "GridData")]
pub struct VoxelGrid {
    size_m: f64,
    voxels: KeyMap<Voxel>,
}

/// A grid as it is stored: its voxels in key order.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct GridData {
    size_m: f64,
    voxels: Vec<(u64, Voxel)>,
}

impl From<VoxelGrid> for GridData {
    fn from(g: VoxelGrid) -> Self {
        let mut voxels: Vec<(u64, Voxel)> = g.voxels.into_iter().collect();
        voxels.sort_unstable_by_key(|v| v.0);
        Self { size_m: g.size_m, voxels }
    }
}

impl From<GridData> for VoxelGrid {
    fn from(d: GridData) -> Self {
        Self { size_m: d.size_m, voxels: d.voxels.into_iter().collect() }
    }
}

impl VoxelGrid {
    /// An empty grid of voxels `size_m` on a side.
    pub fn new(size_m: f64) -> Self {
        Self { size_m, voxels: KeyMap::default() }
    }

    /// Voxel side \[m\].
    pub fn size_m(&self) -> f64 {
        self.size_m
    }

    /// The voxel holding `p`.
    pub fn index_of(&self, p: &Point3<f64>) -> [i64; 3] {
        [p.x, p.y, p.z].map(|c| (c / self.size_m).floor() as i64)
    }

    /// Adds points; non-finite ones and those beyond the grid's reach are skipped.
    pub fn insert(&mut self, points: impl IntoIterator<Item = Point3<f64>>) {
        let reach = self.size_m * f64::from(1u32 << 20);
        for p in points {
            if !(p.iter().all(|c| c.is_finite() && c.abs() < reach)) {
                continue;
            }
            let index = self.index_of(&p);
            let corner = index.map(|i| i as f64 * self.size_m);
            let v = self.voxels.entry(pack(index)).or_default();
            for k in 0..3 {
                v.sum[k] += p[k] - corner[k];
            }
            v.count = v.count.saturating_add(1);
        }
    }

    /// Adds every voxel of `other` (same size) into this grid.
    pub fn absorb(&mut self, other: &VoxelGrid) {
        for (&key, o) in &other.voxels {
            let v = self.voxels.entry(key).or_default();
            for k in 0..3 {
                v.sum[k] += o.sum[k];
            }
            v.count = v.count.saturating_add(o.count);
        }
    }

    /// Occupied voxels.
    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// Whether no voxel is occupied.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// The mean point of every occupied voxel, with its voxel index.
    pub fn centroids(&self) -> Vec<([i64; 3], Point3<f64>)> {
        // A fixed order (by packed key), so that a refit does not depend on the hash map's.
        // The voxels copied out in the map's order, then put in key order as (key, slot)
        // pairs: ordering small pairs and reading a vector beats chasing keys through the map.
        let voxels: Vec<(u64, Voxel)> = self.voxels.iter().map(|(&k, v)| (k, *v)).collect();
        key_order(&voxels)
            .into_iter()
            .map(|(key, slot)| {
                let v = &voxels[slot as usize].1;
                let index = unpack(key);
                let n = f64::from(v.count.max(1));
                let p = [0, 1, 2].map(|k| index[k] as f64 * self.size_m + v.sum[k] / n);
                (index, Point3::new(p[0], p[1], p[2]))
            })
            .collect()
    }
}

/// `(key, slot)` of every voxel, in key order: by a radix sort on the keys
/// made compact over the voxels' bounding box (the same order: z, then y,
/// then x), or by a comparison sort when the box is too large for that.
fn key_order(voxels: &[(u64, Voxel)]) -> Vec<(u64, u32)> {
    let (mut min, mut max) = ([i64::MAX; 3], [i64::MIN; 3]);
    for (k, _) in voxels {
        let i = unpack(*k);
        for a in 0..3 {
            min[a] = min[a].min(i[a]);
            max[a] = max[a].max(i[a]);
        }
    }
    let dims = [0, 1, 2].map(|a| (max[a] - min[a] + 1).max(1) as u64);
    const DIGIT: u32 = 11;
    let bits = dims.iter().map(|d| 64 - (d - 1).leading_zeros()).sum::<u32>();
    if voxels.len() < 1024 || bits > 4 * DIGIT {
        let mut order: Vec<(u64, u32)> = voxels.iter().enumerate().map(|(i, (k, _))| (*k, i as u32)).collect();
        order.sort_unstable_by_key(|(k, _)| *k);
        return order;
    }
    let compact = |key: u64| {
        let i = unpack(key);
        (((i[2] - min[2]) as u64 * dims[1] + (i[1] - min[1]) as u64) * dims[0]) + (i[0] - min[0]) as u64
    };
    let mut keyed: Vec<(u64, u32)> = voxels.iter().enumerate().map(|(i, (k, _))| (compact(*k), i as u32)).collect();
    let mut spare = vec![(0u64, 0u32); keyed.len()];
    let mask = (1u64 << DIGIT) - 1;
    for pass in 0..bits.div_ceil(DIGIT) {
        let shift = pass * DIGIT;
        let mut counts = vec![0usize; 1 << DIGIT];
        for &(k, _) in &keyed {
            counts[((k >> shift) & mask) as usize] += 1;
        }
        let mut at = 0;
        for c in counts.iter_mut() {
            (*c, at) = (at, at + *c);
        }
        for &(k, slot) in &keyed {
            let digit = ((k >> shift) & mask) as usize;
            spare[counts[digit]] = (k, slot);
            counts[digit] += 1;
        }
        std::mem::swap(&mut keyed, &mut spare);
    }
    keyed.into_iter().map(|(_, slot)| (voxels[slot as usize].0, slot)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn the_radix_order_is_the_key_order() {
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        for spread in [30i64, 3000, 1 << 19] {
            let voxels: Vec<(u64, Voxel)> = (0..5000)
                .map(|_| (pack([0; 3].map(|_| rng.random_range(-spread..spread))), Voxel::default()))
                .collect();
            let mut sorted: Vec<u64> = voxels.iter().map(|v| v.0).collect();
            sorted.sort_unstable();
            let order = key_order(&voxels);
            assert_eq!(order.iter().map(|o| o.0).collect::<Vec<_>>(), sorted, "spread {spread}");
            assert!(order.iter().all(|&(k, slot)| voxels[slot as usize].0 == k));
        }
    }

    #[test]
    fn keys_round_trip() {
        for index in [[0, 0, 0], [-1, 2, -3], [(1 << 20) - 1, -(1 << 20), 77]] {
            assert_eq!(unpack(pack(index)), index);
        }
    }

    #[test]
    fn each_voxel_holds_the_mean_of_its_points_and_the_grid_stays_bounded() {
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let mut grid = VoxelGrid::new(0.01);
        // 50 000 points in a 10 x 10 x 1 cm slab: at most 100 voxels.
        let points: Vec<Point3<f64>> = (0..50_000)
            .map(|_| Point3::new(rng.random_range(0.0..0.1), rng.random_range(0.0..0.1), rng.random_range(0.0..0.01)))
            .collect();
        grid.insert(points.iter().copied());
        assert!(grid.len() <= 100, "{} voxels", grid.len());
        for (index, c) in grid.centroids() {
            let inside: Vec<&Point3<f64>> = points.iter().filter(|p| grid.index_of(p) == index).collect();
            let mean = inside.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / inside.len() as f64;
            assert!((mean - c.coords).norm() < 1e-9);
        }
        let before = grid.len();
        grid.insert(points.iter().copied());
        assert_eq!(grid.len(), before, "the same points again add no voxel");
        grid.insert([Point3::new(f64::NAN, 0.0, 0.0), Point3::new(1e12, 0.0, 0.0)]);
        assert_eq!(grid.len(), before, "non-finite and unreachable points are skipped");
    }
}
