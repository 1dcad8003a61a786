//! Alg. 1 lines 5-6: merging collinear segments, the slope histogram, and the
//! largest set of stacked lines with its bounding box.

use super::hough::Segment;

/// Merges segments that lie on one line: directions within `angle_deg`,
/// perpendicular offset within `offset_px`, and end-to-end gap within `gap_px`.
pub fn merge_collinear(segments: &[Segment], angle_deg: f32, offset_px: f32, gap_px: f32) -> Vec<Segment> {
    let mut lines: Vec<Segment> = Vec::new();
    let mut sorted = segments.to_vec();
    sorted.sort_by(|a, b| b.length().total_cmp(&a.length()));
    'next: for s in sorted {
        for line in lines.iter_mut() {
            if let Some(m) = try_merge(line, &s, angle_deg, offset_px, gap_px) {
                *line = m;
                continue 'next;
            }
        }
        lines.push(s);
    }
    lines
}

fn try_merge(line: &Segment, s: &Segment, angle_deg: f32, offset_px: f32, gap_px: f32) -> Option<Segment> {
    let d = (line.angle_deg() - s.angle_deg()).abs();
    if d.min(180.0 - d) > angle_deg {
        return None;
    }
    let len = line.length().max(1e-6);
    let dir = [(line.b[0] - line.a[0]) / len, (line.b[1] - line.a[1]) / len];
    let along = |p: [f32; 2]| (p[0] - line.a[0]) * dir[0] + (p[1] - line.a[1]) * dir[1];
    let across = |p: [f32; 2]| ((p[0] - line.a[0]) * dir[1] - (p[1] - line.a[1]) * dir[0]).abs();
    if across(s.a) > offset_px || across(s.b) > offset_px {
        return None;
    }
    let (sa, sb) = (along(s.a), along(s.b));
    let (lo, hi) = (sa.min(sb), sa.max(sb));
    if lo > len + gap_px || hi < -gap_px {
        return None;
    }
    let (t0, t1) = (lo.min(0.0), hi.max(len));
    let at = |t: f32| [line.a[0] + t * dir[0], line.a[1] + t * dir[1]];
    Some(Segment { a: at(t0), b: at(t1) })
}

/// Alg. 1 line 6: the slope histogram. Given each line's direction in
/// degrees (modulo 180), returns for every non-empty `bin_deg`-wide bin,
/// most populated first, the indices of the lines within one bin of its
/// centre (so a direction on a bin border is not split in two).
pub fn direction_groups(angles_deg: &[f64], bin_deg: f64) -> Vec<Vec<usize>> {
    let bins = (180.0 / bin_deg).ceil() as usize;
    let mut count = vec![0usize; bins];
    let bin_of = |angle: f64| ((angle.rem_euclid(180.0) / bin_deg) as usize).min(bins - 1);
    for &a in angles_deg {
        count[bin_of(a)] += 1;
    }
    let mut order: Vec<usize> = (0..bins).filter(|&b| count[b] > 0).collect();
    order.sort_by(|&a, &b| count[b].cmp(&count[a]));
    order
        .into_iter()
        .map(|b| {
            let centre = (b as f64 + 0.5) * bin_deg;
            (0..angles_deg.len())
                .filter(|&i| {
                    let d = (angles_deg[i] - centre).rem_euclid(180.0);
                    d.min(180.0 - d) <= bin_deg
                })
                .collect()
        })
        .collect()
}

/// Alg. 1 line 5 (second part): the sets of lines whose extents along the
/// edge direction (`[lo, hi]` each) overlap one common line's, as step
/// edges stacked one above the other do; one set per line, duplicates
/// dropped, largest first (ties in line order). The paper keeps the
/// largest alone; the caller judges each as a flight, because a short
/// flight beside a textured wall loses the count to the wall's lines.
pub fn stacked_sets(extents: &[(f64, f64)]) -> Vec<Vec<usize>> {
    let overlaps = |a: (f64, f64), b: (f64, f64)| a.0.max(b.0) < a.1.min(b.1);
    let mut sets: Vec<Vec<usize>> = Vec::with_capacity(extents.len());
    for &e in extents {
        let set: Vec<usize> = (0..extents.len()).filter(|&i| overlaps(e, extents[i])).collect();
        if !set.is_empty() && !sets.contains(&set) {
            sets.push(set);
        }
    }
    // Stable: equal sizes keep line order.
    sets.sort_by_key(|s| std::cmp::Reverse(s.len()));
    sets
}

/// Bounding box `[u_min, v_min, u_max, v_max]` of segments \[px\].
pub fn bounding_box<'a>(segments: impl IntoIterator<Item = &'a Segment>) -> [f32; 4] {
    let mut bbox = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
    for s in segments {
        for p in [s.a, s.b] {
            bbox = [bbox[0].min(p[0]), bbox[1].min(p[1]), bbox[2].max(p[0]), bbox[3].max(p[1])];
        }
    }
    bbox
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(a: [f32; 2], b: [f32; 2]) -> Segment {
        Segment { a, b }
    }

    #[test]
    fn collinear_pieces_merge_and_parallel_lines_do_not() {
        let pieces =
            [seg([0.0, 10.0], [50.0, 10.5]), seg([53.0, 10.6], [100.0, 11.0]), seg([0.0, 30.0], [100.0, 30.0])];
        let merged = merge_collinear(&pieces, 3.0, 2.0, 5.0);
        assert_eq!(merged.len(), 2, "{merged:?}");
        let long = merged.iter().map(Segment::length).fold(0.0, f32::max);
        assert!((long - 100.0).abs() < 1.0, "{merged:?}");
    }

    #[test]
    fn the_histogram_puts_the_dominant_direction_first() {
        // Two lines near 2 deg, one near 178 deg (the same direction modulo 180), one at 80 deg.
        let groups = direction_groups(&[1.0, 3.0, 178.5, 80.0], 6.0);
        assert_eq!(groups[0], vec![0, 1, 2]);
        assert!(groups.contains(&vec![3]));
        assert!(direction_groups(&[], 6.0).is_empty());
    }

    #[test]
    fn stacked_sets_drop_lines_beside_them() {
        let extents = [(0.1, 1.0), (0.2, 0.9), (0.3, 0.8), (2.0, 2.6), (2.1, 2.5)];
        assert_eq!(stacked_sets(&extents), vec![vec![0, 1, 2], vec![3, 4]]);
        // A line that bridges two stacks gives a set of its own, with both.
        let extents = [(0.0, 1.0), (0.1, 0.9), (0.8, 2.2), (2.0, 3.0)];
        assert_eq!(stacked_sets(&extents), vec![vec![0, 1, 2, 3], vec![0, 1, 2], vec![2, 3]]);
        assert!(stacked_sets(&[]).is_empty());
        let segments = [seg([10.0, 0.0], [100.0, 0.0]), seg([30.0, 40.0], [80.0, 42.0])];
        assert_eq!(bounding_box(&segments), [10.0, 0.0, 100.0, 42.0]);
    }
}
