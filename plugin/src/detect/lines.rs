//! Alg. 1 lines 5-6: merging collinear segments, the slope histogram, and the
//! largest set of stacked lines with its bounding box.

use super::hough::Segment;

/// Merges segments that lie on one line, into `lines`: directions within
/// `angle_deg`, perpendicular offset within `offset_px`, and end-to-end gap
/// within `gap_px`. `order` is scratch; both keep their capacity from one
/// frame to the next.
pub fn merge_collinear(
    segments: &[Segment],
    (angle_deg, offset_px, gap_px): (f32, f32, f32),
    order: &mut Vec<usize>,
    lines: &mut Vec<Segment>,
) {
    lines.clear();
    // Longest first, ties in the given order: a stable sort, without the
    // scratch a stable sort of many segments allocates.
    order.clear();
    order.extend(0..segments.len());
    order.sort_unstable_by(|&a, &b| segments[b].length().total_cmp(&segments[a].length()).then(a.cmp(&b)));
    'next: for s in order.iter().map(|&k| &segments[k]) {
        for line in lines.iter_mut() {
            if let Some(m) = try_merge(line, s, angle_deg, offset_px, gap_px) {
                *line = m;
                continue 'next;
            }
        }
        lines.push(*s);
    }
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
pub fn direction_groups(angles_deg: &[f64], bin_deg: f64, scratch: &mut GroupScratch, out: &mut IndexLists) {
    out.clear();
    let bins = (180.0 / bin_deg).ceil() as usize;
    let GroupScratch { count, order } = scratch;
    count.clear();
    count.resize(bins, 0);
    let bin_of = |angle: f64| ((angle.rem_euclid(180.0) / bin_deg) as usize).min(bins - 1);
    for &a in angles_deg {
        count[bin_of(a)] += 1;
    }
    order.clear();
    order.extend((0..bins).filter(|&b| count[b] > 0));
    order.sort_by(|&a, &b| count[b].cmp(&count[a]));
    for &b in order.iter() {
        let centre = (b as f64 + 0.5) * bin_deg;
        out.push((0..angles_deg.len()).filter(|&i| {
            let d = (angles_deg[i] - centre).rem_euclid(180.0);
            d.min(180.0 - d) <= bin_deg
        }));
    }
}

/// [`direction_groups`]' buffers.
#[derive(Debug, Default)]
pub struct GroupScratch {
    count: Vec<usize>,
    order: Vec<usize>,
}

/// Alg. 1 line 5 (second part): the sets of lines whose extents along the
/// edge direction (`[lo, hi]` each) overlap one common line's, as step
/// edges stacked one above the other do; one set per line, duplicates
/// dropped, largest first (ties in line order), into `out`. The paper keeps
/// the largest alone; the caller judges each as a flight, because a short
/// flight beside a textured wall loses the count to the wall's lines.
pub fn stacked_sets(extents: &[(f64, f64)], scratch: &mut StackScratch, out: &mut IndexLists) {
    let overlaps = |a: (f64, f64), b: (f64, f64)| a.0.max(b.0) < a.1.min(b.1);
    let StackScratch { sets, order } = scratch;
    sets.clear();
    for &e in extents {
        sets.push((0..extents.len()).filter(|&i| overlaps(e, extents[i])));
        let k = sets.len() - 1;
        if sets.get(k).is_empty() || (0..k).any(|j| sets.get(j) == sets.get(k)) {
            sets.pop();
        }
    }
    // Stable: equal sizes keep line order.
    order.clear();
    order.extend(0..sets.len());
    order.sort_by_key(|&k| std::cmp::Reverse(sets.get(k).len()));
    out.clear();
    for &k in order.iter() {
        out.push(sets.get(k).iter().copied());
    }
}

/// [`stacked_sets`]' buffers.
#[derive(Debug, Default)]
pub struct StackScratch {
    sets: IndexLists,
    order: Vec<usize>,
}

/// Lists of indices in two buffers that keep their capacity: list `k` is
/// `items[ends[k - 1]..ends[k]]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IndexLists {
    items: Vec<usize>,
    ends: Vec<usize>,
}

impl IndexLists {
    /// No lists.
    pub fn clear(&mut self) {
        self.items.clear();
        self.ends.clear();
    }

    /// Appends a list.
    pub fn push(&mut self, list: impl IntoIterator<Item = usize>) {
        self.items.extend(list);
        self.ends.push(self.items.len());
    }

    /// Drops the last list.
    pub fn pop(&mut self) {
        if self.ends.pop().is_some() {
            self.items.truncate(self.ends.last().copied().unwrap_or(0));
        }
    }

    /// How many lists.
    pub fn len(&self) -> usize {
        self.ends.len()
    }

    /// List `k` (empty past the last).
    pub fn get(&self, k: usize) -> &[usize] {
        let start = if k == 0 { 0 } else { self.ends.get(k - 1).copied().unwrap_or(self.items.len()) };
        let end = self.ends.get(k).copied().unwrap_or(start);
        &self.items[start..end]
    }

    /// The lists in order.
    pub fn iter(&self) -> impl Iterator<Item = &[usize]> {
        (0..self.len()).map(|k| self.get(k))
    }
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
        let (mut order, mut merged) = (Vec::new(), Vec::new());
        merge_collinear(&pieces, (3.0, 2.0, 5.0), &mut order, &mut merged);
        assert_eq!(merged.len(), 2, "{merged:?}");
        let long = merged.iter().map(Segment::length).fold(0.0, f32::max);
        assert!((long - 100.0).abs() < 1.0, "{merged:?}");
    }

    fn groups(angles_deg: &[f64], bin_deg: f64) -> Vec<Vec<usize>> {
        let mut out = IndexLists::default();
        direction_groups(angles_deg, bin_deg, &mut GroupScratch::default(), &mut out);
        out.iter().map(<[usize]>::to_vec).collect()
    }

    fn stacks(extents: &[(f64, f64)]) -> Vec<Vec<usize>> {
        let mut out = IndexLists::default();
        stacked_sets(extents, &mut StackScratch::default(), &mut out);
        out.iter().map(<[usize]>::to_vec).collect()
    }

    #[test]
    fn the_histogram_puts_the_dominant_direction_first() {
        // Two lines near 2 deg, one near 178 deg (the same direction modulo 180), one at 80 deg.
        let found = groups(&[1.0, 3.0, 178.5, 80.0], 6.0);
        assert_eq!(found[0], vec![0, 1, 2]);
        assert!(found.contains(&vec![3]));
        assert!(groups(&[], 6.0).is_empty());
    }

    #[test]
    fn index_lists_keep_their_lists_apart() {
        let mut lists = IndexLists::default();
        lists.push([3, 1]);
        lists.push([]);
        lists.push([7]);
        assert_eq!(lists.len(), 3);
        assert_eq!((lists.get(0), lists.get(1), lists.get(2), lists.get(9)), (&[3, 1][..], &[][..], &[7][..], &[][..]));
        lists.pop();
        lists.push([8, 9]);
        assert_eq!(lists.iter().collect::<Vec<_>>(), [&[3, 1][..], &[][..], &[8, 9][..]]);
        lists.clear();
        assert_eq!(lists.len(), 0);
    }

    #[test]
    fn stacked_sets_drop_lines_beside_them() {
        let extents = [(0.1, 1.0), (0.2, 0.9), (0.3, 0.8), (2.0, 2.6), (2.1, 2.5)];
        assert_eq!(stacks(&extents), vec![vec![0, 1, 2], vec![3, 4]]);
        // A line that bridges two stacks gives a set of its own, with both.
        let extents = [(0.0, 1.0), (0.1, 0.9), (0.8, 2.2), (2.0, 3.0)];
        assert_eq!(stacks(&extents), vec![vec![0, 1, 2, 3], vec![0, 1, 2], vec![2, 3]]);
        assert!(stacks(&[]).is_empty());
        let segments = [seg([10.0, 0.0], [100.0, 0.0]), seg([30.0, 40.0], [80.0, 42.0])];
        assert_eq!(bounding_box(&segments), [10.0, 0.0, 100.0, 42.0]);
    }
}
