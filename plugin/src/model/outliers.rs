//! Alg. 2 line 4: statistical outlier removal. For every voxel of the
//! aggregate, the mean distance to its `k` nearest occupied neighbours; a
//! voxel whose mean exceeds the global mean by more than `std_ratio`
//! standard deviations is an outlier (Rusu et al.'s filter, as in PCL).
//!
//! The neighbours are found on the voxel lattice itself rather than with a
//! k-d tree: the aggregate is already a 1 cm lattice, so the cells around a
//! voxel, visited in order of distance, give its nearest neighbours exactly
//! (to the voxel size) in a few dozen bit tests. A k-d tree (kiddo 6.3, k = 9)
//! measured 180-220 ms here for 100 000 queries, twenty times the refit
//! budget of 10 ms. Neighbours farther than [`SEARCH_RADIUS`] voxels count
//! at that radius plus one.

use super::voxel::{counting_order, pack, KeyMap};

/// Voxels searched around each voxel, per axis.
pub const SEARCH_RADIUS: i64 = 3;

/// Largest plane (x by y, with margins) of the bit ring [`ring_means`] keeps
/// \[voxels\]: 1 MiB a plane, 150 m^2 at 1 cm. A wider aggregate is searched
/// through a hash set.
const MAX_PLANE: i64 = 1 << 23;

/// Largest height of the aggregate \[voxels\] for [`ring_means`].
const MAX_PLANES: i64 = 1 << 16;

/// The lattice offsets within [`SEARCH_RADIUS`], nearest first, with their lengths in voxels.
fn offsets_by_distance() -> Vec<([i64; 3], f64)> {
    let r = SEARCH_RADIUS;
    let mut out: Vec<([i64; 3], f64)> = (-r..=r)
        .flat_map(|x| (-r..=r).flat_map(move |y| (-r..=r).map(move |z| [x, y, z])))
        .filter(|o| *o != [0, 0, 0])
        .map(|o| (o, ((o[0] * o[0] + o[1] * o[1] + o[2] * o[2]) as f64).sqrt()))
        .collect();
    out.sort_by(|a, b| a.1.total_cmp(&b.1));
    out
}

/// Which voxels to keep: `false` for the statistical outliers among
/// `indices` (voxel indices), with `k` neighbours and `std_ratio`.
pub fn keep_inliers(indices: &[[i64; 3]], k: usize, std_ratio: f64) -> Vec<bool> {
    if indices.len() <= k {
        return vec![true; indices.len()];
    }
    let (mut min, mut max) = ([i64::MAX; 3], [i64::MIN; 3]);
    for i in indices {
        for a in 0..3 {
            min[a] = min[a].min(i[a]);
            max[a] = max[a].max(i[a]);
        }
    }
    let r = SEARCH_RADIUS;
    let extent = |a: usize| max[a].saturating_sub(min[a]).saturating_add(1);
    // A margin of the search radius round each plane, so that no neighbour test leaves it.
    let (width, length) = (extent(0).saturating_add(2 * r), extent(1).saturating_add(2 * r));
    let means = if width.checked_mul(length).is_some_and(|a| a <= MAX_PLANE) && extent(2) <= MAX_PLANES {
        ring_means(indices, k, min, [width, length, extent(2)])
    } else {
        sparse_means(indices, k)
    };
    let n = means.len() as f64;
    let mean = means.iter().sum::<f64>() / n;
    let std = (means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / n).sqrt();
    let limit = mean + std_ratio * std;
    means.iter().map(|&m| m <= limit).collect()
}

/// The mean distance to `k` neighbours when `found` were within the radius at distances summing to `sum`.
fn mean_of(k: usize, found: usize, sum: f64) -> f64 {
    (sum + (k - found) as f64 * (SEARCH_RADIUS + 1) as f64) / k as f64
}

/// Of neighbours counted by squared distance (`by_d2[d2]`), the nearest `k`
/// or as many as there are: how many, and their distances' sum.
fn nearest(k: usize, by_d2: &[usize]) -> (usize, f64) {
    let (mut found, mut sum) = (0, 0.0);
    for (d2, &count) in by_d2.iter().enumerate() {
        let take = count.min(k - found);
        found += take;
        sum += take as f64 * (d2 as f64).sqrt();
        if found == k {
            break;
        }
    }
    (found, sum)
}

/// [`keep_inliers`]' mean distances, plane by plane. The voxels are taken
/// in order of height (a counting sort on z); the occupancy of the 2r + 1
/// planes a voxel's search reaches is held as bits in a ring of planes,
/// each `dims[0]` by `dims[1]` with a margin of r, a plane set as the search
/// rises to it and cleared, bit by bit, as it leaves. So the bits read stay
/// in cache (seven planes of a 5 x 4 m aggregate are 180 KiB), and nothing
/// is allocated or cleared for the empty space of the aggregate's box.
///
/// The 26 touching cells are tested one by one, nearest first; a voxel with
/// fewer than k of them occupied (a stray, an edge's rim) reads its whole
/// cube row by row, a 7-bit window per row, and counts its neighbours by
/// squared distance: 49 reads instead of 342 tests.
fn ring_means(indices: &[[i64; 3]], k: usize, min: [i64; 3], dims: [i64; 3]) -> Vec<f64> {
    let r = SEARCH_RADIUS;
    // Bit of a voxel within its plane.
    let in_plane = |i: &[i64; 3]| ((i[1] - min[1] + r) * dims[0] + (i[0] - min[0] + r)) as usize;
    let height = |i: &[i64; 3]| (i[2] - min[2]) as usize;
    let (order, starts) = counting_order(indices.len(), dims[2] as usize, |n| height(&indices[n]));
    // Each voxel's bit within its plane, in that order: the passes below read it in sequence.
    let at_sorted: Vec<u32> = order.iter().map(|&n| in_plane(&indices[n as usize]) as u32).collect();
    let mut ring = PlaneRing::new(dims, &at_sorted, &starts);
    let offsets = offsets_by_distance();
    let touching = offsets.iter().take_while(|(_, d)| *d * *d <= 3.0 + 1e-9).count();
    let cube = Cube {
        // (plane step, offset within the plane, length) of each touching cell, nearest first.
        touching: offsets[..touching].iter().map(|(o, d)| (o[2], (o[1] * dims[0] + o[0]) as isize, *d)).collect(),
        // (plane step, offset of the row's first cell, squared distance of the row) of each row.
        rows: (-r..=r)
            .flat_map(|dz| (-r..=r).map(move |dy| (dz, dy)))
            .map(|(dz, dy)| (dz, (dy * dims[0] - r) as isize, (dy * dy + dz * dz) as usize))
            .collect(),
        k,
    };
    let mut means = vec![0.0; indices.len()];
    for z in 0..dims[2] {
        if starts[z as usize] == starts[z as usize + 1] {
            continue;
        }
        ring.load_around(z);
        let bases: Vec<isize> = (-r..=r).map(|dz| ring.base(z + dz) as isize).collect();
        for j in starts[z as usize]..starts[z as usize + 1] {
            means[order[j] as usize] = cube.mean_distance(&ring, &bases, at_sorted[j] as isize);
        }
    }
    means
}

/// The occupancy of the planes a voxel's search reaches, as bits in a ring
/// of `2 r + 1` planes ([`ring_means`]).
struct PlaneRing<'a> {
    bits: Vec<u64>,
    plane_words: usize,
    ring: usize,
    planes: i64,
    /// Each voxel's bit within its plane, plane by plane.
    at_sorted: &'a [u32],
    /// Where each plane's voxels start in `at_sorted`.
    starts: &'a [usize],
    /// The planes in the ring.
    loaded: Option<(i64, i64)>,
}

impl<'a> PlaneRing<'a> {
    fn new(dims: [i64; 3], at_sorted: &'a [u32], starts: &'a [usize]) -> Self {
        let ring = (2 * SEARCH_RADIUS + 1) as usize;
        let plane_words = (dims[0] * dims[1]) as usize / 64 + 1;
        Self { bits: vec![0; ring * plane_words], plane_words, ring, planes: dims[2], at_sorted, starts, loaded: None }
    }

    /// The first bit of plane `z`'s slot.
    fn base(&self, z: i64) -> usize {
        (z.rem_euclid(self.ring as i64) as usize) * self.plane_words * 64
    }

    /// Sets (or clears) the bits of plane `z`'s voxels in its slot.
    fn mark(&mut self, z: i64, set: bool) {
        if !(0..self.planes).contains(&z) {
            return;
        }
        let base = self.base(z);
        for &at in &self.at_sorted[self.starts[z as usize]..self.starts[z as usize + 1]] {
            let at = base + at as usize;
            if set {
                self.bits[at / 64] |= 1 << (at % 64);
            } else {
                self.bits[at / 64] &= !(1 << (at % 64));
            }
        }
    }

    /// Holds planes `z - r ..= z + r`: those that left are cleared before
    /// those that arrive are set, as a plane leaving and one arriving may
    /// share a slot.
    fn load_around(&mut self, z: i64) {
        let (want_low, want_high) = (z - SEARCH_RADIUS, z + SEARCH_RADIUS);
        let (low, high) = self.loaded.unwrap_or((i64::MAX, i64::MIN));
        for p in low..=high {
            if p < want_low {
                self.mark(p, false);
            }
        }
        for p in want_low..=want_high {
            if p < low || p > high {
                self.mark(p, true);
            }
        }
        self.loaded = Some((want_low, want_high));
    }

    fn bit(&self, b: usize) -> bool {
        self.bits[b / 64] & (1 << (b % 64)) != 0
    }

    /// The `len` bits from bit `first` on.
    fn window(&self, first: isize, len: i64) -> u64 {
        let word = |w: usize| self.bits.get(w).copied().unwrap_or(0);
        let first = first as usize;
        let (w, o) = (first / 64, first % 64);
        let low = word(w) >> o;
        let high = if o == 0 { 0 } else { word(w + 1) << (64 - o) };
        (low | high) & ((1 << len) - 1)
    }
}

/// A voxel's search cube, as offsets from its bit.
struct Cube {
    touching: Vec<(i64, isize, f64)>,
    rows: Vec<(i64, isize, usize)>,
    k: usize,
}

impl Cube {
    /// The mean distance of the voxel at bit `at` to its `k` nearest
    /// occupied neighbours; `bases` are the first bits of planes `z - r ..= z + r`.
    fn mean_distance(&self, ring: &PlaneRing, bases: &[isize], at: isize) -> f64 {
        let (r, k) = (SEARCH_RADIUS, self.k);
        let (mut found, mut sum) = (0, 0.0);
        for &(dz, delta, d) in &self.touching {
            if ring.bit((bases[(dz + r) as usize] + at + delta) as usize) {
                found += 1;
                sum += d;
                if found == k {
                    return mean_of(k, found, sum);
                }
            }
        }
        let mut by_d2 = [0usize; 28];
        for &(dz, start, row_d2) in &self.rows {
            let mut w = ring.window(bases[(dz + r) as usize] + at + start, 2 * r + 1);
            while w != 0 {
                let dx = w.trailing_zeros() as usize;
                w &= w - 1;
                let dx = dx.abs_diff(r as usize);
                by_d2[row_d2 + dx * dx] += 1;
            }
        }
        by_d2[0] = 0;
        let (found, sum) = nearest(k, &by_d2[..=(3 * r * r) as usize]);
        mean_of(k, found, sum)
    }
}

/// [`keep_inliers`]' mean distances through a hash set of the voxels, for
/// an aggregate too wide for [`ring_means`].
fn sparse_means(indices: &[[i64; 3]], k: usize) -> Vec<f64> {
    let set: KeyMap<()> = indices.iter().map(|&i| (pack(i), ())).collect();
    let offsets = offsets_by_distance();
    indices
        .iter()
        .map(|i| {
            let (mut found, mut sum) = (0, 0.0);
            for (o, d) in &offsets {
                if set.contains_key(&pack([i[0] + o[0], i[1] + o[1], i[2] + o[2]])) {
                    found += 1;
                    sum += d;
                    if found == k {
                        break;
                    }
                }
            }
            mean_of(k, found, sum)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn isolated_voxels_are_outliers_and_a_surface_is_not() {
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        // A dense 60 x 60 voxel sheet, and 40 voxels scattered in the space around it.
        let mut indices: Vec<[i64; 3]> = (0..60).flat_map(|x| (0..60).map(move |y| [x, y, 0])).collect();
        let sheet = indices.len();
        for _ in 0..40 {
            indices.push([rng.random_range(-50..110), rng.random_range(-50..110), rng.random_range(8..60)]);
        }
        let keep = keep_inliers(&indices, 8, 1.0);
        let sheet_kept = keep[..sheet].iter().filter(|&&k| k).count();
        let strays_kept = keep[sheet..].iter().filter(|&&k| k).count();
        assert!(sheet_kept as f64 >= 0.98 * sheet as f64, "kept {sheet_kept} of {sheet} sheet voxels");
        assert_eq!(strays_kept, 0, "kept {strays_kept} strays");
        // The dense path's row windows give what testing every cell in order of distance gives.
        let reference: Vec<bool> = {
            let set: std::collections::HashSet<[i64; 3]> = indices.iter().copied().collect();
            let offsets = offsets_by_distance();
            let means: Vec<f64> = indices
                .iter()
                .map(|i| {
                    let (mut found, mut sum) = (0, 0.0);
                    for (o, d) in &offsets {
                        if found < 8 && set.contains(&[i[0] + o[0], i[1] + o[1], i[2] + o[2]]) {
                            found += 1;
                            sum += d;
                        }
                    }
                    (sum + (8 - found) as f64 * (SEARCH_RADIUS + 1) as f64) / 8.0
                })
                .collect();
            let n = means.len() as f64;
            let mean = means.iter().sum::<f64>() / n;
            let std = (means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / n).sqrt();
            means.iter().map(|&m| m <= mean + std).collect()
        };
        assert_eq!(keep, reference);
        // The sparse path (a huge bounding box) gives the same answer.
        let mut far = indices.clone();
        far.push([1 << 19, 1 << 19, 1 << 19]);
        let keep_far = keep_inliers(&far, 8, 1.0);
        assert_eq!(keep_far[..sheet].iter().filter(|&&k| k).count(), sheet_kept);
        assert!(!keep_far[far.len() - 1]);
    }
}
