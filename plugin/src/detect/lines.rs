//! Alg. 1 lines 5-6: merging collinear segments, the slope histogram, and the
//! box of the largest set of vertically stacked lines.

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

/// Alg. 1 line 6: the lines in the most frequent slope bin (`bin_deg` wide,
/// weighted by length), with the neighbouring bins' lines that lie within
/// one bin of its centre.
pub fn dominant_slope(lines: &[Segment], bin_deg: f32) -> Vec<Segment> {
    let bins = (180.0 / bin_deg).ceil() as usize;
    let mut weight = vec![0.0f32; bins];
    let bin_of = |s: &Segment| ((s.angle_deg() / bin_deg) as usize).min(bins - 1);
    for s in lines {
        weight[bin_of(s)] += s.length();
    }
    let Some(best) = (0..bins).max_by(|&a, &b| weight[a].total_cmp(&weight[b])) else { return Vec::new() };
    let centre = (best as f32 + 0.5) * bin_deg;
    lines
        .iter()
        .filter(|s| {
            let d = (s.angle_deg() - centre).abs();
            d.min(180.0 - d) <= bin_deg
        })
        .copied()
        .collect()
}

/// Alg. 1 line 5 (second part): keeps the largest set of lines that overlap
/// one another's horizontal extent (stacked like step edges), and returns
/// them with their bounding box `[u_min, v_min, u_max, v_max]`.
pub fn stacked_set(lines: &[Segment]) -> (Vec<Segment>, [f32; 4]) {
    let span = |s: &Segment| (s.a[0].min(s.b[0]), s.a[0].max(s.b[0]));
    let overlaps = |a: &Segment, b: &Segment| {
        let ((a0, a1), (b0, b1)) = (span(a), span(b));
        a0.max(b0) < a1.min(b1)
    };
    let best = (0..lines.len()).max_by_key(|&i| lines.iter().filter(|o| overlaps(&lines[i], o)).count());
    let Some(best) = best else { return (Vec::new(), [0.0; 4]) };
    let set: Vec<Segment> = lines.iter().filter(|o| overlaps(&lines[best], o)).copied().collect();
    let mut bbox = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
    for s in &set {
        for p in [s.a, s.b] {
            bbox = [bbox[0].min(p[0]), bbox[1].min(p[1]), bbox[2].max(p[0]), bbox[3].max(p[1])];
        }
    }
    (set, bbox)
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
    fn the_histogram_keeps_the_dominant_direction() {
        let lines = [seg([0.0, 0.0], [100.0, 2.0]), seg([0.0, 20.0], [90.0, 21.0]), seg([0.0, 0.0], [10.0, 60.0])];
        let kept = dominant_slope(&lines, 5.0);
        assert_eq!(kept.len(), 2);
        assert!(kept.iter().all(|s| s.angle_deg() < 5.0));
    }

    #[test]
    fn the_stacked_set_drops_lines_beside_it() {
        let lines = [
            seg([10.0, 0.0], [100.0, 0.0]),
            seg([20.0, 20.0], [90.0, 20.0]),
            seg([30.0, 40.0], [80.0, 40.0]),
            seg([200.0, 50.0], [260.0, 50.0]),
        ];
        let (set, bbox) = stacked_set(&lines);
        assert_eq!(set.len(), 3);
        assert_eq!(bbox, [10.0, 0.0, 100.0, 40.0]);
    }
}
