//! Alg. 2 lines 7-11: the step edges in the cross-section of a stairway,
//! and its step height and depth from them.
//!
//! The aggregate's points are taken in the stairway's own frame: `s` along
//! the direction of ascent, `z` up, `t` across. Every step edge is a line
//! along `t`, so in the (s, z) cross-section it is a compact blob; blobs are
//! found as connected cells of a 2D grid.
//!
//! Two estimates of (h, d): the paper's, the mean difference of adjacent edge
//! centres sorted by height, which uses only the first and last edge
//! (differences telescope) and breaks when an edge is missing; and a fit of
//! the whole lattice, edge `n` at `(s0 + n d, z0 + n h)`, by least squares
//! over every edge, with each edge's index found from the height so that a
//! missing edge leaves a gap instead of a doubled step. The model returns
//! the lattice fit (it uses every edge and gives standard errors) and keeps
//! the differences for comparison.

use super::voxel::{counting_order, floor_index, pack, unpack};

/// One step edge seen in the cross-section.
#[derive(Clone, Debug, PartialEq)]
pub struct EdgeCluster {
    /// Centre along the ascent \[m\].
    pub s: f64,
    /// Centre height \[m\].
    pub z: f64,
    /// Extent across the flight, robust (2nd to 98th percentile) \[m\].
    pub t_range: (f64, f64),
    /// Points in it.
    pub support: usize,
}

/// Connected clusters of `points` (`(s, z, t)`) on a grid of `cell_m` in (s, z)
/// with 8-connectivity; those with at least `min_support` points, lowest first.
///
/// A cluster's position along the ascent is its [`front`] over
/// `front_window_m`, not its mean. At one tread's height the detector's lines sample the nosing and
/// also what lies behind it at that height (the tread and its crease with
/// the next riser, seen from above; the foot of the next riser beyond the
/// nosing's depth jump, seen from below), up to a whole step depth back;
/// the nosing is the front of all that.
pub fn edge_clusters(points: &[[f64; 3]], cell_m: f64, min_support: usize, front_window_m: f64) -> Vec<EdgeCluster> {
    let cell = |v: f64| floor_index(v / cell_m);
    // Each point's cell as a packed key (s in the low bits, so key order is
    // by height, then along the ascent); non-finite points are left out.
    let keyed: Vec<(u64, u32)> = points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.iter().all(|c| c.is_finite()))
        .map(|(i, p)| (pack([cell(p[0]), cell(p[1]), 0]), i as u32))
        .collect();
    let (order, cells) = group_by_cell(keyed);
    // The points in cell order, so that a cluster's are read a cell's run at a time.
    let sorted: Vec<[f64; 3]> = order.iter().map(|&i| points[i as usize]).collect();
    let find = |key: u64| cells.binary_search_by_key(&key, |c| c.0).ok();
    let mut seen = vec![false; cells.len()];
    let mut out = Vec::new();
    let (mut stack, mut members) = (Vec::new(), Vec::new());
    let (mut s_values, mut t_values) = (Vec::new(), Vec::new());
    for start in 0..cells.len() {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        // The runs of `sorted` that hold the cluster's points.
        members.clear();
        while let Some(c) = stack.pop() {
            let (key, first, end) = cells[c];
            members.push(first..end);
            let [a, b, _] = unpack(key);
            for da in -1..=1 {
                for db in -1..=1 {
                    if let Some(n) = find(pack([a + da, b + db, 0])) {
                        if !seen[n] {
                            seen[n] = true;
                            stack.push(n);
                        }
                    }
                }
            }
        }
        let support: usize = members.iter().map(|run| run.len()).sum();
        if support < min_support.max(1) {
            continue;
        }
        let of_cluster = || members.iter().flat_map(|run| &sorted[run.clone()]);
        let z = of_cluster().map(|p| p[1]).sum::<f64>() / support as f64;
        s_values.clear();
        s_values.extend(of_cluster().map(|p| p[0]));
        let s = front(&mut s_values, front_window_m);
        t_values.clear();
        t_values.extend(of_cluster().map(|p| p[2]));
        let rank = |q: f64| ((t_values.len() - 1) as f64 * q).round() as usize;
        let (lo, hi) = (rank(0.02), rank(0.98));
        let t_range = order_statistics(&mut t_values, lo, hi);
        out.push(EdgeCluster { s, z, t_range, support });
    }
    out.sort_by(|a, b| a.z.total_cmp(&b.z));
    out
}

/// Largest cell box counted densely by [`group_by_cell`]; a larger one is sorted.
const DENSE_CELLS: i64 = 1 << 20;

/// `(cell key, point)` pairs grouped by cell: the points in key order, and
/// for each occupied cell, in key order, its key and its range in them.
/// A counting sort over the cells' bounding box when it is small (the usual
/// cross-section, a few metres on a side), a comparison sort otherwise.
fn group_by_cell(mut keyed: Vec<(u64, u32)>) -> (Vec<u32>, Vec<(u64, usize, usize)>) {
    let (mut lo, mut hi) = ([i64::MAX; 2], [i64::MIN; 2]);
    for (k, _) in &keyed {
        let i = unpack(*k);
        for a in 0..2 {
            lo[a] = lo[a].min(i[a]);
            hi[a] = hi[a].max(i[a]);
        }
    }
    let width = hi[0].saturating_sub(lo[0]).saturating_add(1).max(1);
    let height = hi[1].saturating_sub(lo[1]).saturating_add(1).max(1);
    if width.checked_mul(height).is_some_and(|area| area <= DENSE_CELLS) {
        let dense = |k: u64| {
            let i = unpack(k);
            ((i[1] - lo[1]) * width + (i[0] - lo[0])) as usize
        };
        let (by_cell, _) = counting_order(keyed.len(), (width * height) as usize, |j| dense(keyed[j].0));
        keyed = by_cell.iter().map(|&j| keyed[j as usize]).collect();
    } else {
        keyed.sort_unstable();
    }
    let order: Vec<u32> = keyed.iter().map(|(_, i)| *i).collect();
    let mut cells: Vec<(u64, usize, usize)> = Vec::new();
    for (n, (k, _)) in keyed.iter().enumerate() {
        match cells.last_mut() {
            Some(last) if last.0 == *k => last.2 = n + 1,
            _ => cells.push((*k, n, n + 1)),
        }
    }
    (order, cells)
}

/// The front of `values`: among those within `window` above their 5th
/// percentile, the middle of the densest stretch `window / 2` long (the
/// nosing is a sharp peak, what lies behind it a spread), found on
/// [`FRONT_BINS`] bins across the window; `values` is reordered and must
/// not be empty.
pub fn front(values: &mut [f64], window: f64) -> f64 {
    let n = values.len();
    let k = (n - 1) * 5 / 100;
    let (_, &mut start, _) = values.select_nth_unstable_by(k, f64::total_cmp);
    let bin = window / FRONT_BINS as f64;
    let mut counts = [0u32; FRONT_BINS];
    for &v in values.iter() {
        let b = (v - start) / bin;
        if (0.0..FRONT_BINS as f64).contains(&b) {
            counts[b as usize] += 1;
        }
    }
    let span = FRONT_BINS / 2;
    let (mut best, mut best_count, mut running) = (0, 0u32, counts[..span].iter().sum::<u32>());
    for first in 0..=FRONT_BINS - span {
        if first > 0 {
            running = running - counts[first - 1] + counts.get(first + span - 1).copied().unwrap_or(0);
        }
        if running > best_count {
            (best, best_count) = (first, running);
        }
    }
    // The median of the densest stretch, to a bin.
    let (mut seen, half) = (0u32, best_count.div_ceil(2).max(1));
    for (b, &c) in counts.iter().enumerate().skip(best).take(span) {
        seen += c;
        if seen >= half {
            return start + (b as f64 + 0.5) * bin;
        }
    }
    start
}

/// Bins across [`front`]'s window: 1 mm for the default 5 cm.
pub const FRONT_BINS: usize = 50;

/// The `lo`-th and `hi`-th smallest of `values` (`lo <= hi < values.len()`), as a sort would
/// place them, in linear time; `values` is reordered.
pub fn order_statistics(values: &mut [f64], lo: usize, hi: usize) -> (f64, f64) {
    let (below, &mut high, _) = values.select_nth_unstable_by(hi, f64::total_cmp);
    let low = if lo < hi { *below.select_nth_unstable_by(lo, f64::total_cmp).1 } else { high };
    (low, high)
}

/// The paper's estimate: mean differences of adjacent edges sorted by height.
pub fn adjacent_differences(edges: &[EdgeCluster]) -> Option<(f64, f64)> {
    if edges.len() < 2 {
        return None;
    }
    let n = (edges.len() - 1) as f64;
    let h = edges.windows(2).map(|w| w[1].z - w[0].z).sum::<f64>() / n;
    let d = edges.windows(2).map(|w| w[1].s - w[0].s).sum::<f64>() / n;
    Some((h, d))
}

/// Two edges closer in height than this are not two steps \[m\].
pub const MIN_RISE_M: f64 = 0.04;

/// `edges` (lowest first) with one edge per height: of edges within
/// [`MIN_RISE_M`] of each other in height, the front one (lowest `s`), as
/// the nosing stands in front of whatever else lies at its tread's height.
pub fn one_per_height(edges: &[EdgeCluster]) -> Vec<EdgeCluster> {
    let mut out: Vec<EdgeCluster> = Vec::new();
    for e in edges {
        match out.last_mut() {
            Some(last) if e.z - last.z < MIN_RISE_M => {
                if e.s < last.s {
                    *last = e.clone();
                }
            }
            _ => out.push(e.clone()),
        }
    }
    out
}

/// The lattice fit of the edges.
#[derive(Clone, Debug, PartialEq)]
pub struct Lattice {
    /// Step height h \[m\].
    pub step_height_m: f64,
    /// Step depth d \[m\].
    pub step_depth_m: f64,
    /// Standard error of h \[m\].
    pub se_height_m: f64,
    /// Standard error of d \[m\].
    pub se_depth_m: f64,
    /// Position of lattice index 0 `(s, z)` \[m\].
    pub origin: (f64, f64),
    /// The edges used, with their lattice indices (lowest edge 0).
    pub indexed: Vec<(i64, EdgeCluster)>,
}

impl Lattice {
    /// Position `(s, z)` of the edge with lattice index `n` \[m\].
    pub fn at(&self, n: f64) -> (f64, f64) {
        (self.origin.0 + n * self.step_depth_m, self.origin.1 + n * self.step_height_m)
    }
}

/// Fits edge `n` at `(s0 + n d, z0 + n h)` to `edges` (lowest first):
/// indices from the heights and the median rise, least squares in s and z
/// separately, then the edge farthest off the fit (more than a quarter step
/// in s or z: a crease, a wall-floor line, a second edge at one index) is
/// dropped and the fit repeated until every edge sits on the lattice. `None`
/// with fewer than three edges at distinct indices.
pub fn fit_lattice(edges: &[EdgeCluster]) -> Option<Lattice> {
    let (h0, _) = median_steps(edges)?;
    let z_low = edges.first()?.z;
    let mut used: Vec<(i64, EdgeCluster)> =
        edges.iter().map(|e| (((e.z - z_low) / h0).round() as i64, e.clone())).collect();
    loop {
        let fit = least_squares(&used)?;
        let off = |(n, e): &(i64, EdgeCluster)| {
            let (s, z) = fit.at(*n as f64);
            ((e.s - s) / fit.step_depth_m).abs().max(((e.z - z) / fit.step_height_m).abs())
        };
        let worst = (0..used.len()).max_by(|&a, &b| off(&used[a]).total_cmp(&off(&used[b])))?;
        if off(&used[worst]) <= 0.25 {
            // Two edges left at one index: keep the nearer to the fit.
            let mut best: Vec<(i64, EdgeCluster)> = Vec::new();
            for u in &used {
                match best.iter_mut().find(|(n, _)| *n == u.0) {
                    Some(slot) if off(u) < off(slot) => *slot = u.clone(),
                    Some(_) => {}
                    None => best.push(u.clone()),
                }
            }
            let fit = if best.len() == used.len() { fit.clone() } else { least_squares(&best)? };
            return (fit.step_height_m > 0.0).then(|| rebased(fit));
        }
        used.remove(worst);
    }
}

/// The lattice with its lowest edge at index 0.
fn rebased(mut fit: Lattice) -> Lattice {
    let low = fit.indexed.iter().map(|(n, _)| *n).min().unwrap_or(0);
    for (n, _) in fit.indexed.iter_mut() {
        *n -= low;
    }
    fit.origin = fit.at(low as f64);
    fit
}

/// Median adjacent differences of height and run, over rises of 4 cm or
/// more (smaller ones are two edges of one step, or noise).
fn median_steps(edges: &[EdgeCluster]) -> Option<(f64, f64)> {
    let rising: Vec<(f64, f64)> =
        edges.windows(2).map(|w| (w[1].z - w[0].z, w[1].s - w[0].s)).filter(|(dz, _)| *dz >= MIN_RISE_M).collect();
    if rising.is_empty() {
        return None;
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Some((median(rising.iter().map(|r| r.0).collect()), median(rising.iter().map(|r| r.1).collect())))
}

fn least_squares(used: &[(i64, EdgeCluster)]) -> Option<Lattice> {
    let m = used.len();
    let mut distinct: Vec<i64> = used.iter().map(|(n, _)| *n).collect();
    distinct.dedup();
    if m < 3 || distinct.len() < 3 {
        return None;
    }
    let mf = m as f64;
    let n_mean = used.iter().map(|(n, _)| *n as f64).sum::<f64>() / mf;
    let sxx: f64 = used.iter().map(|(n, _)| (*n as f64 - n_mean).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let line = |value: &dyn Fn(&EdgeCluster) -> f64| {
        let mean = used.iter().map(|(_, e)| value(e)).sum::<f64>() / mf;
        let slope = used.iter().map(|(n, e)| (*n as f64 - n_mean) * (value(e) - mean)).sum::<f64>() / sxx;
        let intercept = mean - slope * n_mean;
        let rss: f64 = used.iter().map(|(n, e)| (value(e) - intercept - slope * *n as f64).powi(2)).sum();
        let se = if m > 2 { (rss / (mf - 2.0) / sxx).sqrt() } else { f64::INFINITY };
        (slope, intercept, se)
    };
    let (h, z0, se_h) = line(&|e| e.z);
    let (d, s0, se_d) = line(&|e| e.s);
    Some(Lattice {
        step_height_m: h,
        step_depth_m: d,
        se_height_m: se_h,
        se_depth_m: se_d,
        origin: (s0, z0),
        indexed: used.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64Mcg;

    /// Points of a flight's edges in (s, z, t), each edge a line 1 m wide with noise.
    fn flight(h: f64, d: f64, steps: i64, missing: &[i64], noise_m: f64, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let noise = Normal::new(0.0, noise_m).unwrap();
        (0..steps)
            .filter(|n| !missing.contains(n))
            .flat_map(|n| (0..200).map(move |k| (n, k)))
            .map(|(n, _)| {
                let t = rng.random_range(-0.5..0.5);
                [0.3 + n as f64 * d + noise.sample(&mut rng), 0.2 + n as f64 * h + noise.sample(&mut rng), t]
            })
            .collect()
    }

    #[test]
    fn the_front_is_the_nosing_peak_not_the_tread_behind_it() {
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let noise = Normal::new(0.0, 0.01).unwrap();
        // 1,000 points of a nosing at s = 1.0, 2,000 spread over the 0.3 m tread behind it.
        let mut values: Vec<f64> = (0..1000).map(|_| 1.0 + noise.sample(&mut rng)).collect();
        values.extend((0..2000).map(|_| rng.random_range(1.0..1.3)));
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        let f = front(&mut values, 0.05);
        assert!((f - 1.0).abs() < 0.01, "front {f}");
        assert!(mean > 1.08, "the mean ({mean}) is what the front avoids");
        assert!((front(&mut [0.5], 0.05) - 0.5).abs() <= 0.001, "one value is its own front, to a bin");
    }

    #[test]
    fn order_statistics_are_what_a_sort_gives() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        for n in [1usize, 2, 3, 10, 101, 1000] {
            // Ties included: values on a coarse grid.
            let v: Vec<f64> = (0..n).map(|_| f64::from(rng.random_range(-50i32..50)) * 0.01).collect();
            let mut sorted = v.clone();
            sorted.sort_by(f64::total_cmp);
            for (lo, hi) in [(0, n - 1), ((n - 1) * 2 / 100, (n - 1) * 98 / 100), (n / 2, n / 2)] {
                let mut w = v.clone();
                assert_eq!(order_statistics(&mut w, lo, hi), (sorted[lo], sorted[hi]), "n {n}, {lo}..{hi}");
            }
        }
    }

    #[test]
    fn clusters_are_the_edges() {
        let points = flight(0.18, 0.28, 6, &[], 0.004, 1);
        let edges = edge_clusters(&points, 0.02, 50, 0.05);
        assert_eq!(edges.len(), 6);
        for (n, e) in edges.iter().enumerate() {
            assert!((e.z - (0.2 + n as f64 * 0.18)).abs() < 0.003 && (e.s - (0.3 + n as f64 * 0.28)).abs() < 0.003);
            assert!((e.t_range.1 - e.t_range.0 - 0.96).abs() < 0.05, "{:?}", e.t_range);
        }
        assert!(edge_clusters(&points, 0.02, 500, 0.05).is_empty(), "no cluster has 500 points");
    }

    #[test]
    fn the_lattice_recovers_h_and_d_under_noise_and_a_missing_edge() {
        for (seed, (h, d)) in [(1, (0.196, 0.254)), (2, (0.165, 0.292)), (3, (0.12, 0.33))] {
            let points = flight(h, d, 8, &[3], 0.01, seed);
            let edges = edge_clusters(&points, 0.02, 50, 0.05);
            let lattice = fit_lattice(&edges).unwrap();
            assert!((lattice.step_height_m - h).abs() < 0.002, "h {} vs {h}", lattice.step_height_m);
            assert!((lattice.step_depth_m - d).abs() < 0.002, "d {} vs {d}", lattice.step_depth_m);
            assert!(lattice.se_height_m < 0.002 && lattice.se_depth_m < 0.002);
            assert_eq!(lattice.indexed.iter().map(|(n, _)| *n).max(), Some(7), "the gap keeps its index");
            // The paper's differences are thrown by the missing edge only through the mean of two diffs; they
            // still telescope to (last - first) / (edges - 1), which with a gap overestimates h and d.
            let (dh, dd) = adjacent_differences(&edges).unwrap();
            assert!(dh > h * 1.1 && dd > d * 1.1, "differences {dh} {dd} with a missing edge");
        }
        assert!(fit_lattice(&edge_clusters(&flight(0.2, 0.3, 2, &[], 0.005, 4), 0.02, 50, 0.05)).is_none());
    }
}
#[cfg(test)]
mod regression {
    use super::*;

    #[test]
    fn a_wall_floor_line_and_a_crease_do_not_throw_the_lattice() {
        // Clusters from a simulated Building 1 Front (s, z above the floor): a 4 m
        // wall-floor line, the first riser's crease, then the nosings.
        let raw = [
            (-0.143, 0.004),
            (-0.001, 0.160),
            (0.107, 0.196),
            (0.250, 0.366),
            (0.496, 0.568),
            (0.741, 0.768),
            (0.989, 0.965),
            (1.235, 1.164),
            (1.490, 1.360),
            (1.748, 1.556),
            (1.997, 1.749),
        ];
        let edges: Vec<EdgeCluster> =
            raw.iter().map(|&(s, z)| EdgeCluster { s, z, t_range: (-0.45, 0.45), support: 500 }).collect();
        let lattice = fit_lattice(&edges).expect("a lattice");
        assert!((lattice.step_height_m - 0.196).abs() < 0.004, "h {}", lattice.step_height_m);
        assert!((lattice.step_depth_m - 0.254).abs() < 0.006, "d {}", lattice.step_depth_m);
    }
}
