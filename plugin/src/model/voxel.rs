//! Alg. 2 line 3: the aggregate of a stairway's edge points on a voxel grid.
//! Each occupied voxel keeps the running mean of the points that fell in it,
//! so the aggregate never grows past its voxelised size however many frames
//! are fed; and the batch (observation) that last hit it, so that voxels hit
//! once long ago, the sensor's strays, can be pruned ([`VoxelGrid::prune`]).
//!
//! The voxels are kept in a vector, in the order they were first occupied,
//! with a hash map from key to slot. A refit reads them in that order, which
//! is fixed by the sequence of inserts (and kept by storing and restoring):
//! one stream of observations always gives one model, with no sort.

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

/// `x.floor() as i64`, without a call into libm (the baseline x86-64 target
/// has no rounding instruction, and a refit floors 200 000 coordinates).
/// Saturates as the cast does; NaN gives 0.
pub fn floor_index(x: f64) -> i64 {
    let i = x as i64;
    i.saturating_sub(i64::from((i as f64) > x))
}

/// The items `0..n` ordered stably by `bucket` (each below `buckets`), by
/// a counting sort; and where each bucket's items start in that order
/// (`buckets + 1` entries, the last `n`).
pub fn counting_order(n: usize, buckets: usize, bucket: impl Fn(usize) -> usize) -> (Vec<u32>, Vec<usize>) {
    let mut starts = vec![0usize; buckets + 1];
    for i in 0..n {
        starts[bucket(i) + 1] += 1;
    }
    for b in 1..starts.len() {
        starts[b] += starts[b - 1];
    }
    let mut next = starts.clone();
    let mut order = vec![0u32; n];
    for i in 0..n {
        let b = bucket(i);
        order[next[b]] = i as u32;
        next[b] += 1;
    }
    (order, starts)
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
    /// The batch ([`VoxelGrid::insert`] call) that last added a point to it.
    #[serde(default)]
    pub last: u32,
}

/// Points averaged per voxel of side `size_m`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(from = "GridData", into = "GridData")]
pub struct VoxelGrid {
    size_m: f64,
    /// `(key, voxel)` in the order first occupied.
    voxels: Vec<(u64, Voxel)>,
    /// Where each key's voxel is in `voxels`.
    slots: KeyMap<u32>,
    /// Batches inserted so far.
    batch: u32,
}

/// A grid as it is stored: its voxels in their order.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct GridData {
    size_m: f64,
    voxels: Vec<(u64, Voxel)>,
    #[serde(default)]
    batch: u32,
}

impl From<VoxelGrid> for GridData {
    fn from(g: VoxelGrid) -> Self {
        Self { size_m: g.size_m, voxels: g.voxels, batch: g.batch }
    }
}

impl From<GridData> for VoxelGrid {
    fn from(d: GridData) -> Self {
        // A stored key twice (a corrupt or hand-made state) is one voxel holding both.
        let mut grid = Self { size_m: d.size_m, voxels: Vec::new(), slots: KeyMap::default(), batch: d.batch };
        for (key, v) in d.voxels {
            grid.add(key, v, v.last);
        }
        grid
    }
}

impl VoxelGrid {
    /// An empty grid of voxels `size_m` on a side.
    pub fn new(size_m: f64) -> Self {
        Self { size_m, voxels: Vec::new(), slots: KeyMap::default(), batch: 0 }
    }

    /// Voxel side \[m\].
    pub fn size_m(&self) -> f64 {
        self.size_m
    }

    /// The voxel holding `p`.
    pub fn index_of(&self, p: &Point3<f64>) -> [i64; 3] {
        [p.x, p.y, p.z].map(|c| floor_index(c / self.size_m))
    }

    /// Batches inserted so far.
    pub fn batches(&self) -> u32 {
        self.batch
    }

    /// The voxel of `key`, created empty when new, stamped with batch `last`;
    /// `v`'s sums and count added to it.
    fn add(&mut self, key: u64, v: Voxel, last: u32) {
        let slot = *self.slots.entry(key).or_insert_with(|| {
            self.voxels.push((key, Voxel::default()));
            (self.voxels.len() - 1) as u32
        });
        let voxel = &mut self.voxels[slot as usize].1;
        for k in 0..3 {
            voxel.sum[k] += v.sum[k];
        }
        voxel.count = voxel.count.saturating_add(v.count);
        voxel.last = voxel.last.max(last);
    }

    /// Adds one batch of points (one observation); non-finite ones and those
    /// beyond the grid's reach are skipped.
    pub fn insert(&mut self, points: impl IntoIterator<Item = Point3<f64>>) {
        self.batch = self.batch.wrapping_add(1);
        let reach = self.size_m * f64::from(1u32 << 20);
        for p in points {
            if !(p.iter().all(|c| c.is_finite() && c.abs() < reach)) {
                continue;
            }
            let index = self.index_of(&p);
            let corner = index.map(|i| i as f64 * self.size_m);
            let sum = [0, 1, 2].map(|k| p[k] - corner[k]);
            self.add(pack(index), Voxel { sum, count: 1, last: 0 }, self.batch);
        }
    }

    /// Adds every voxel of `other` (same size) into this grid, each as old
    /// (in batches) as it was there.
    pub fn absorb(&mut self, other: &VoxelGrid) {
        for &(key, o) in &other.voxels {
            let age = other.batch.saturating_sub(o.last);
            self.add(key, o, self.batch.saturating_sub(age));
        }
    }

    /// Removes the voxels that no batch has hit for more than `age` batches
    /// per point they hold: a voxel of `n` points outlives its last hit by
    /// `n * age` batches. So a voxel is kept for as long as it goes on being
    /// hit at one point per `age` batches or more, and evidence once
    /// gathered fades in proportion to its weight. Returns how many went.
    /// Each removed voxel's slot is taken by the last voxel, so the cost is
    /// in the voxels removed, not in the grid.
    pub fn prune(&mut self, age: u32) -> usize {
        let batch = self.batch;
        let stale: Vec<usize> = (0..self.voxels.len())
            .filter(|&i| {
                let v = &self.voxels[i].1;
                u64::from(batch.saturating_sub(v.last)) > u64::from(v.count) * u64::from(age)
            })
            .collect();
        // From the back: every slot after the one removed is already kept, so
        // the voxel moved into it is one to keep.
        for &i in stale.iter().rev() {
            let (key, _) = self.voxels.swap_remove(i);
            self.slots.remove(&key);
            if let Some(&(moved, _)) = self.voxels.get(i) {
                self.slots.insert(moved, i as u32);
            }
        }
        stale.len()
    }

    /// Occupied voxels.
    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// Whether no voxel is occupied.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// The mean point of every occupied voxel, with its voxel index, in the
    /// order the voxels were first occupied.
    pub fn centroids(&self) -> Vec<([i64; 3], Point3<f64>)> {
        self.voxels
            .iter()
            .map(|&(key, v)| {
                let index = unpack(key);
                let n = f64::from(v.count.max(1));
                let p = [0, 1, 2].map(|k| index[k] as f64 * self.size_m + v.sum[k] / n);
                (index, Point3::new(p[0], p[1], p[2]))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn pruning_drops_voxels_unhit_for_longer_than_their_weight_and_keeps_the_rest_findable() {
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut grid = VoxelGrid::new(0.01);
        let at = |i: [i64; 3]| {
            Point3::new(i[0] as f64 * 0.01 + 0.005, i[1] as f64 * 0.01 + 0.005, i[2] as f64 * 0.01 + 0.005)
        };
        // Batch 1: 30 strays hit once, and a 10 x 10 patch hit twice per voxel.
        let strays: Vec<[i64; 3]> = (0..30).map(|n| [n * 7, 50 + rng.random_range(0..40), 9]).collect();
        let patch: Vec<[i64; 3]> = (0..10).flat_map(|x| (0..10).map(move |y| [x, y, 0])).collect();
        grid.insert(strays.iter().map(|&i| at(i)).chain(patch.iter().flat_map(|&i| [at(i), at(i)])));
        // Twelve more batches on a line, the last one with a fresh stray.
        for n in 0..12 {
            let fresh = (n == 11).then(|| at([-40, -40, -40]));
            grid.insert((0..10).map(|x| at([x, 0, 5])).chain(fresh));
        }
        let before: std::collections::HashMap<[i64; 3], Point3<f64>> = grid.centroids().into_iter().collect();
        assert_eq!(grid.len(), 30 + 100 + 10 + 1);
        assert_eq!(grid.prune(6), 30, "12 batches since: more than 6 per point for the strays, not for the patch");
        assert_eq!(grid.len(), 111);
        let after = grid.centroids();
        assert!(after.iter().all(|(i, p)| before[i] == *p && !strays.contains(i)));
        assert!(after.iter().any(|(i, _)| *i == [-40, -40, -40]), "a recent stray stays");
        // Every kept voxel is still found by its key: hitting them adds none.
        grid.insert(after.iter().map(|(i, _)| at(*i)));
        assert_eq!(grid.len(), 111);
        assert_eq!(grid.prune(0), 0, "every voxel left was hit by the last batch");
        assert_eq!(grid.prune(5), 0);
        grid.insert([]);
        assert_eq!(grid.prune(0), 111, "a batch later, none has been hit since");
    }

    #[test]
    fn a_stored_grid_comes_back_in_its_order_and_a_doubled_key_is_one_voxel() {
        let mut grid = VoxelGrid::new(0.01);
        grid.insert([Point3::new(0.3, 0.0, 0.0), Point3::new(-0.2, 0.1, 0.0), Point3::new(0.0, 0.0, 0.5)]);
        grid.insert([Point3::new(0.301, 0.0, 0.0)]);
        let data = GridData::from(grid.clone());
        let back = VoxelGrid::from(data.clone());
        assert_eq!(back.centroids(), grid.centroids());
        assert_eq!(back.batches(), 2);
        let mut doubled = data;
        doubled.voxels.push(doubled.voxels[0]);
        let back = VoxelGrid::from(doubled);
        assert_eq!(back.len(), 3);
        assert_eq!(back.voxels[0].1.count, 4);
    }

    #[test]
    fn floor_index_is_floor() {
        for x in [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.999, -2.999, 1e15 + 0.5, -7.0, f64::MAX, f64::MIN] {
            assert_eq!(floor_index(x), x.floor() as i64, "{x}");
        }
        assert_eq!(floor_index(f64::NAN), 0);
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
