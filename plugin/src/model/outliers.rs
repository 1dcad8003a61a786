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

use super::voxel::{pack, KeyMap};

/// Voxels searched around each voxel, per axis.
pub const SEARCH_RADIUS: i64 = 3;

/// Occupancy of a set of voxel indices: a dense bit set over their bounding
/// box when it is small enough, else a hash set.
enum Occupancy {
    Dense { min: [i64; 3], dims: [i64; 3], bits: Vec<u64> },
    Sparse(KeyMap<()>),
}

impl Occupancy {
    fn new(indices: &[[i64; 3]]) -> Self {
        let mut min = [i64::MAX; 3];
        let mut max = [i64::MIN; 3];
        for i in indices {
            for k in 0..3 {
                min[k] = min[k].min(i[k]);
                max[k] = max[k].max(i[k]);
            }
        }
        // A margin of the search radius all round, so that no neighbour test leaves the box.
        let min = min.map(|m| m.saturating_sub(SEARCH_RADIUS));
        let dims = [0, 1, 2].map(|k| (max[k].saturating_add(SEARCH_RADIUS) - min[k] + 1).max(1));
        let volume = dims.iter().try_fold(1i64, |a, &d| a.checked_mul(d));
        match volume {
            Some(v) if v <= 1 << 28 => {
                let mut bits = vec![0u64; (v as usize).div_ceil(64)];
                for i in indices {
                    let at = Self::offset(&min, &dims, i).unwrap_or(0);
                    bits[at / 64] |= 1 << (at % 64);
                }
                Occupancy::Dense { min, dims, bits }
            }
            _ => Occupancy::Sparse(indices.iter().map(|&i| (pack(i), ())).collect()),
        }
    }

    fn offset(min: &[i64; 3], dims: &[i64; 3], i: &[i64; 3]) -> Option<usize> {
        let r = [0, 1, 2].map(|k| i[k] - min[k]);
        (0..3).all(|k| r[k] >= 0 && r[k] < dims[k]).then(|| ((r[2] * dims[1] + r[1]) * dims[0] + r[0]) as usize)
    }

    fn contains(&self, i: &[i64; 3]) -> bool {
        match self {
            Occupancy::Dense { min, dims, bits } => {
                Self::offset(min, dims, i).is_some_and(|at| bits[at / 64] & (1 << (at % 64)) != 0)
            }
            Occupancy::Sparse(set) => set.contains_key(&pack(*i)),
        }
    }
}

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
    let occupancy = Occupancy::new(indices);
    let offsets = offsets_by_distance();
    let far = (SEARCH_RADIUS + 1) as f64;
    let mean_of = |found: usize, sum: f64| (sum + (k - found) as f64 * far) / k as f64;
    let means: Vec<f64> = match &occupancy {
        Occupancy::Dense { min, dims, bits } => {
            // The margin keeps every neighbour inside: plain linear offsets, no bounds tests.
            // The 26 touching cells are tested one by one; a voxel with fewer
            // than k of them occupied (a stray, an edge's rim) reads the whole
            // cube row by row instead, a 7-bit window per row, and counts its
            // neighbours by squared distance: 49 reads instead of 342 tests.
            let touching = offsets.iter().take_while(|(_, d)| *d * *d <= 3.0 + 1e-9).count();
            let linear: Vec<(isize, f64)> = offsets[..touching]
                .iter()
                .map(|(o, d)| (((o[2] * dims[1] + o[1]) * dims[0] + o[0]) as isize, *d))
                .collect();
            let r = SEARCH_RADIUS;
            let rows: Vec<(isize, i64)> = (-r..=r)
                .flat_map(|dz| (-r..=r).map(move |dy| (dz, dy)))
                .map(|(dz, dy)| (((dz * dims[1] + dy) * dims[0] - r) as isize, dy * dy + dz * dz))
                .collect();
            let word = |w: usize| bits.get(w).copied().unwrap_or(0);
            let window = |first: usize| {
                let (w, o) = (first / 64, first % 64);
                let low = word(w) >> o;
                let high = if o == 0 { 0 } else { word(w + 1) << (64 - o) };
                (low | high) & ((1 << (2 * r + 1)) - 1)
            };
            let max_d2 = (3 * r * r) as usize;
            indices
                .iter()
                .map(|i| {
                    let at = Occupancy::offset(min, dims, i).unwrap_or(0) as isize;
                    let (mut found, mut sum) = (0, 0.0);
                    for &(delta, d) in &linear {
                        let n = (at + delta) as usize;
                        if bits[n / 64] & (1 << (n % 64)) != 0 {
                            found += 1;
                            sum += d;
                            if found == k {
                                return mean_of(found, sum);
                            }
                        }
                    }
                    let mut by_d2 = [0usize; 28];
                    for &(start, row_d2) in &rows {
                        let mut w = window((at + start) as usize);
                        while w != 0 {
                            let dx = w.trailing_zeros() as i64 - r;
                            w &= w - 1;
                            by_d2[(row_d2 + dx * dx) as usize] += 1;
                        }
                    }
                    by_d2[0] = 0;
                    let (mut found, mut sum) = (0, 0.0);
                    for (d2, &count) in by_d2.iter().enumerate().take(max_d2 + 1) {
                        let take = count.min(k - found);
                        found += take;
                        sum += take as f64 * (d2 as f64).sqrt();
                        if found == k {
                            break;
                        }
                    }
                    mean_of(found, sum)
                })
                .collect()
        }
        Occupancy::Sparse(_) => indices
            .iter()
            .map(|i| {
                let (mut found, mut sum) = (0, 0.0);
                for (o, d) in &offsets {
                    if occupancy.contains(&[i[0] + o[0], i[1] + o[1], i[2] + o[2]]) {
                        found += 1;
                        sum += d;
                        if found == k {
                            break;
                        }
                    }
                }
                mean_of(found, sum)
            })
            .collect(),
    };
    let n = means.len() as f64;
    let mean = means.iter().sum::<f64>() / n;
    let std = (means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / n).sqrt();
    let limit = mean + std_ratio * std;
    means.iter().map(|&m| m <= limit).collect()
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
