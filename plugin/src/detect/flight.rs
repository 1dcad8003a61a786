//! Alg. 1 lines 5-9 in 3D: the Hough segments merged, measured against the
//! depth image along their whole extent, and the stack of them that forms
//! a flight (each edge higher and farther than the one below) kept.

use nalgebra::{Point3, Vector3};

use super::hough::Segment;
use super::{corner, lines, plane, DetectorConfig};
use crate::{DepthImage, PinholeCamera};

/// The line stage's buffers, kept from one frame to the next so that a
/// warm detector allocates only the observation it returns.
#[derive(Debug, Default)]
pub(super) struct LineScratch {
    /// The merged image segments, and an order of segments or edges (the merges' sorts).
    pub(super) merged: Vec<Segment>,
    pub(super) order: Vec<usize>,
    /// The edges measured in 3D; the edges joined by `merge_same_edges`; the flight kept.
    pub(super) edges: Vec<Edge3>,
    pub(super) joined: Vec<Edge3>,
    pub(super) kept: Vec<Edge3>,
    /// Each edge's ground direction \[deg\].
    pub(super) directions: Vec<f64>,
    pub(super) points: PointScratch,
    /// The direction bins' edges, one bin's extents along it, its stacks, a stack's edges.
    pub(super) groups: lines::IndexLists,
    pub(super) group_scratch: lines::GroupScratch,
    pub(super) extents: Vec<(f64, f64)>,
    pub(super) stacks: lines::IndexLists,
    pub(super) stack_scratch: lines::StackScratch,
    pub(super) members: Vec<usize>,
    /// The longest flight so far and the one of the stack at hand.
    pub(super) best: Vec<usize>,
    pub(super) chain: ChainScratch,
}

impl LineScratch {
    /// Alg. 1 lines 5-7: the Hough segments merged where collinear, then
    /// every merged line measured in 3D (line 7 moved forward, so that
    /// direction and stacking are judged in 3D, where step edges are
    /// parallel, rather than in the image, where perspective fans them
    /// out); lines not horizontal in 3D, or that do not project back onto
    /// their segment, dropped; and two lines that are one edge joined.
    pub(super) fn measure_edges(
        &mut self,
        candidates: &[Segment],
        (depth, camera): (&DepthImage, &PinholeCamera),
        up: &Vector3<f64>,
        c: &DetectorConfig,
    ) {
        let Self { merged, order, edges, joined, kept, points, .. } = self;
        // The last frame's edges give their point buffers back.
        points.recycle(edges);
        points.recycle(kept);
        let merge = (c.merge_angle_deg, c.merge_offset_px, c.merge_gap_px);
        lines::merge_collinear(candidates, merge, order, merged);
        let tilt_limit = c.max_edge_tilt_deg.to_radians().sin();
        for s in merged.iter() {
            let Some(e) = Edge3::measure(s, None, Corner::Convex, depth, camera, points) else { continue };
            if e.direction.dot(up).abs() <= tilt_limit && e.projects_onto_its_segment(camera) {
                edges.push(e);
            } else {
                points.spare.push(e.points);
            }
        }
        merge_same_edges(edges, (joined, order), &mut points.spare, c.same_edge_m);
    }

    /// Alg. 1 lines 8-9: the slope histogram, then the stacks. In every
    /// direction bin, each set of lines that overlap one line along the
    /// bin's direction; the longest flight ([`step_chain`]) among them all
    /// goes into `kept` (ties: the larger stack, then the most populated
    /// bin, which comes first). The paper keeps the most populated bin's
    /// largest stack alone, which loses a short flight to two long
    /// wall-floor lines, or to the lines of a textured wall beside it.
    pub(super) fn keep_best_flight(&mut self, up: &Vector3<f64>, c: &DetectorConfig) {
        let Self {
            edges,
            kept,
            directions,
            groups,
            group_scratch,
            extents,
            stacks,
            stack_scratch,
            members,
            best,
            chain,
            ..
        } = self;
        let ground = GroundFrame::new(up);
        directions.clear();
        directions.extend(edges.iter().map(|e| ground.azimuth_deg(&e.direction)));
        best.clear();
        lines::direction_groups(directions, c.direction_bin_deg, group_scratch, groups);
        for group in groups.iter() {
            let along = group.iter().map(|&i| &edges[i]).max_by(|a, b| a.length_m().total_cmp(&b.length_m()));
            let Some(along) = along.map(|e| e.direction) else { continue };
            extents.clear();
            extents.extend(group.iter().map(|&i| edges[i].extent_along(&along)));
            lines::stacked_sets(extents, stack_scratch, stacks);
            for stack in stacks.iter() {
                // Largest first: a stack no larger than the best flight cannot beat it.
                if stack.len() <= best.len() {
                    break;
                }
                members.clear();
                members.extend(stack.iter().map(|&j| group[j]));
                step_chain(edges, members, up, c, chain);
                if chain.best.len() > best.len() {
                    std::mem::swap(best, &mut chain.best);
                }
            }
        }
        kept.extend(best.iter().map(|&i| std::mem::take(&mut edges[i])));
    }

    /// The paper's overlap window: each kept line measured again within
    /// `window`, the image columns that every kept segment spans.
    pub(super) fn remeasure_within(&mut self, window: (f32, f32), depth: &DepthImage, camera: &PinholeCamera) {
        let Self { kept, joined, points, .. } = self;
        for e in kept.drain(..) {
            joined.extend(Edge3::measure(&e.image, Some(window), Corner::Convex, depth, camera, points));
            points.spare.push(e.points);
        }
        std::mem::swap(kept, joined);
    }

    /// Tells each kept line a nosing or a crease ([`corner::convexity`]),
    /// and measures a crease again at the farthest reading across it: the
    /// nearest, right for a nosing, is for a crease the tread in front of it
    /// or the floor before the first riser, centimetres nearer the camera.
    /// A true crease keeps its height so measured (the tread and the riser
    /// meet there, and random flights' creases move by under 5 mm); a line
    /// whose farthest readings lie off its height by a quarter of the
    /// smallest rise (`min_rise_m`) or more is an occluding nosing whose far
    /// side misread the cue (seen from above, the tread below), and is no crease. One that
    /// gives no edge so measured keeps its first measure. Returns whether
    /// any line was measured again.
    pub(super) fn classify_corners(
        &mut self,
        window: Option<(f32, f32)>,
        (depth, camera): (&DepthImage, &PinholeCamera),
        up: &Vector3<f64>,
        min_rise_m: f64,
    ) -> bool {
        let Self { kept, points, .. } = self;
        let mut remeasured = false;
        for e in kept.iter_mut() {
            e.convexity = corner::convexity(depth, &e.image);
            if e.convexity >= corner::CREASE_BELOW {
                continue;
            }
            let Some(mut crease) = Edge3::measure(&e.image, window, Corner::Concave, depth, camera, points) else {
                continue;
            };
            if (crease.centroid - e.centroid).dot(up).abs() < min_rise_m / 4.0 {
                crease.convexity = e.convexity;
                std::mem::swap(e, &mut crease);
                remeasured = true;
            } else {
                e.convexity = 0.0;
            }
            points.spare.push(crease.points);
        }
        remeasured
    }
}

/// The buffers of one line's 3D points.
#[derive(Debug, Default)]
pub(super) struct PointScratch {
    /// Point buffers of edges no longer in use, for the next edges.
    pub(super) spare: Vec<Vec<Point3<f64>>>,
    /// `(t, point)` samples along the line.
    pub(super) samples: Vec<(f64, Point3<f64>)>,
    /// The slopes, then the offsets, of its depth profile.
    pub(super) values: Vec<f64>,
}

impl PointScratch {
    /// The spare buffer that best fits `need` points (the smallest that
    /// holds them), or a new one for twice as many, so that an edge joined
    /// with another later mostly fits too.
    pub(super) fn take(spare: &mut Vec<Vec<Point3<f64>>>, need: usize) -> Vec<Point3<f64>> {
        let fits = (0..spare.len()).filter(|&k| spare[k].capacity() >= need).min_by_key(|&k| spare[k].capacity());
        match fits {
            Some(k) => {
                let mut points = spare.swap_remove(k);
                points.clear();
                points
            }
            None => Vec::with_capacity(2 * need),
        }
    }

    /// Keeps the point buffers of `edges` for reuse, emptying it.
    pub(super) fn recycle(&mut self, edges: &mut Vec<Edge3>) {
        self.spare.extend(edges.drain(..).map(|e| e.points).filter(|p| p.capacity() > 0));
    }
}

/// The ground plane's axes in the camera frame, from the up direction.
pub(super) struct GroundFrame {
    pub(super) east: Vector3<f64>,
    pub(super) north: Vector3<f64>,
}

impl GroundFrame {
    pub(super) fn new(up: &Vector3<f64>) -> Self {
        // The camera's optical axis laid flat, or its x axis when it looks straight up or down.
        let flat = |v: Vector3<f64>| (v - up * v.dot(up)).try_normalize(1e-6);
        let east = flat(Vector3::z()).or_else(|| flat(Vector3::x())).unwrap_or_else(Vector3::x);
        Self { north: up.cross(&east), east }
    }

    /// Direction of a line in the ground plane, modulo 180 \[deg\].
    pub(super) fn azimuth_deg(&self, direction: &Vector3<f64>) -> f64 {
        direction.dot(&self.north).atan2(direction.dot(&self.east)).to_degrees().rem_euclid(180.0)
    }
}

/// A candidate edge with its 3D points.
#[derive(Clone, Debug, Default)]
pub(super) struct Edge3 {
    pub(super) image: Segment,
    pub(super) points: Vec<Point3<f64>>,
    pub(super) centroid: Point3<f64>,
    pub(super) direction: Vector3<f64>,
    pub(super) ends: [Point3<f64>; 2],
    /// [`corner::convexity`], once the line is kept.
    pub(super) convexity: f64,
}

/// Which reading across a line is the edge's: the nearest at a nosing (at
/// an occluding one, the far side lies a pixel or two off the line), the
/// farthest at a crease (the bottom of its V).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Corner {
    Convex,
    Concave,
}

impl Edge3 {
    /// The 3D points along `s` and the line through them, or `None` with
    /// fewer than 10 points. Points more than 5 cm off the first fit (depth
    /// from beside the edge) are dropped and the line refit.
    /// The points go into a buffer from `scratch`'s spares; a line that
    /// gives no edge returns its buffer there.
    pub(super) fn measure(
        s: &Segment,
        window: Option<(f32, f32)>,
        corner: Corner,
        depth: &DepthImage,
        camera: &PinholeCamera,
        scratch: &mut PointScratch,
    ) -> Option<Self> {
        // As many as the samples the segment can give.
        let mut points = PointScratch::take(&mut scratch.spare, s.length().ceil() as usize + 1);
        edge_points(s, (window, corner), depth, camera, (&mut scratch.samples, &mut scratch.values), &mut points);
        let give_back = |spare: &mut Vec<Vec<Point3<f64>>>, points| {
            spare.push(points);
            None
        };
        let mut edge = match Self::fit(*s, points) {
            Ok(edge) => edge,
            Err(points) => return give_back(&mut scratch.spare, points),
        };
        let before = edge.points.len();
        let (centroid, direction) = (edge.centroid, edge.direction);
        edge.points.retain(|p| {
            let d = p - centroid;
            (d - direction * d.dot(&direction)).norm() <= 0.05
        });
        if edge.points.len() == before {
            return Some(edge);
        }
        match Self::fit(*s, edge.points) {
            Ok(edge) => Some(edge),
            Err(points) => give_back(&mut scratch.spare, points),
        }
    }

    /// The line through `points` (at least 10), or the points back.
    pub(super) fn fit(image: Segment, points: Vec<Point3<f64>>) -> Result<Self, Vec<Point3<f64>>> {
        if points.len() < 10 {
            return Err(points);
        }
        let Some((centroid, direction)) = principal_axis(&points) else { return Err(points) };
        let t = |p: &Point3<f64>| (p - centroid).dot(&direction);
        let lo = points.iter().map(t).fold(f64::INFINITY, f64::min);
        let hi = points.iter().map(t).fold(f64::NEG_INFINITY, f64::max);
        let ends = [centroid + direction * lo, centroid + direction * hi];
        Ok(Self { image, points, centroid, direction, ends, convexity: 0.0 })
    }

    /// Whether the 3D line lies along its image segment: its ends project
    /// within 4 px of the segment's line, at least half its length apart. A
    /// segment whose depth jumps between a near and a far surface gives points
    /// strung along the viewing ray, which project to almost one pixel.
    pub(super) fn projects_onto_its_segment(&self, camera: &PinholeCamera) -> bool {
        let (Some(p), Some(q)) = (camera.project(&self.ends[0]), camera.project(&self.ends[1])) else { return false };
        let s = &self.image;
        let length = f64::from(s.length()).max(1e-9);
        let (dx, dy) = (f64::from(s.b[0] - s.a[0]) / length, f64::from(s.b[1] - s.a[1]) / length);
        let across = |x: f64, y: f64| ((x - f64::from(s.a[0])) * dy - (y - f64::from(s.a[1])) * dx).abs();
        across(p.0, p.1) <= 4.0 && across(q.0, q.1) <= 4.0 && (q.0 - p.0).hypot(q.1 - p.1) >= 0.5 * length
    }

    pub(super) fn length_m(&self) -> f64 {
        (self.ends[1] - self.ends[0]).norm()
    }

    /// The extent of the edge along a unit direction \[m\].
    pub(super) fn extent_along(&self, along: &Vector3<f64>) -> (f64, f64) {
        let (a, b) = (self.ends[0].coords.dot(along), self.ends[1].coords.dot(along));
        (a.min(b), a.max(b))
    }
}

/// The edges of `members` (indices into `edges`) that form a flight: the longest chain in which each edge,
/// from the bottom, lies higher by `min_rise_m..=max_rise_m` and farther
/// (along the ground direction across the edges) by `min_run_m..=max_run_m`
/// than the one before, as step nosings do. Lines stacked in a vertical
/// plane (a railing's bars, a shelf's boards, the two edges of one bar) or
/// one behind the other at one height form no such chain. Both directions
/// across the edges are tried. Returned as indices, top first.
///
/// The chain goes into `scratch.best`.
pub(super) fn step_chain(
    edges: &[Edge3],
    members: &[usize],
    up: &Vector3<f64>,
    c: &DetectorConfig,
    scratch: &mut ChainScratch,
) {
    let ChainScratch { order, length, previous, best } = scratch;
    best.clear();
    let longest = members.iter().map(|&i| &edges[i]).max_by(|a, b| a.length_m().total_cmp(&b.length_m()));
    let Some(longest) = longest else { return };
    let Some(across) = up.cross(&longest.direction).try_normalize(1e-9) else { return };
    order.clear();
    order.extend_from_slice(members);
    let height = |i: usize| edges[i].centroid.coords.dot(up);
    order.sort_by(|&a, &b| height(a).total_cmp(&height(b)));
    for sign in [1.0, -1.0] {
        let run = |i: usize| sign * edges[i].centroid.coords.dot(&across);
        let links = |i: usize, j: usize| {
            let (rise, dist) = (height(j) - height(i), run(j) - run(i));
            (c.min_rise_m..=c.max_rise_m).contains(&rise) && (c.min_run_m..=c.max_run_m).contains(&dist)
        };
        // Longest path in the DAG of links, by height order.
        let n = order.len();
        length.clear();
        length.resize(n, 1);
        previous.clear();
        previous.resize(n, usize::MAX);
        for j in 0..n {
            for i in 0..j {
                if links(order[i], order[j]) && length[i] + 1 > length[j] {
                    length[j] = length[i] + 1;
                    previous[j] = i;
                }
            }
        }
        let Some(mut at) = (0..n).max_by_key(|&j| length[j]) else { continue };
        if length[at] > best.len() {
            best.clear();
            loop {
                best.push(order[at]);
                if previous[at] == usize::MAX {
                    break;
                }
                at = previous[at];
            }
        }
    }
}

/// [`step_chain`]'s buffers, and its chain.
#[derive(Debug, Default)]
pub(super) struct ChainScratch {
    pub(super) order: Vec<usize>,
    pub(super) length: Vec<usize>,
    pub(super) previous: Vec<usize>,
    pub(super) best: Vec<usize>,
}

/// Centroid and principal direction of a point set.
pub(super) fn principal_axis(points: &[Point3<f64>]) -> Option<(Point3<f64>, Vector3<f64>)> {
    let (centroid, cov) = plane::scatter(points);
    let eigen = cov.symmetric_eigen();
    let (i, _) = eigen.eigenvalues.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    let direction = eigen.eigenvectors.column(i).into_owned().try_normalize(1e-12)?;
    Some((centroid, direction))
}

/// Joins edges that are one physical edge seen twice (the two Canny edges on
/// either side of a depth jump, or pieces the image merge missed): parallel
/// within 5 deg, and each one's centroid within `distance_m` of the other's
/// line. The joined edge keeps the longer one's image segment.
/// `out` and `order` are scratch; the point buffers of the edges joined
/// into others go to `spare`.
pub(super) fn merge_same_edges(
    edges: &mut Vec<Edge3>,
    (out, order): (&mut Vec<Edge3>, &mut Vec<usize>),
    spare: &mut Vec<Vec<Point3<f64>>>,
    distance_m: f64,
) {
    // Most points first, ties in the given order: a stable sort, without the
    // scratch a stable sort of many edges allocates.
    order.clear();
    order.extend(0..edges.len());
    order.sort_unstable_by_key(|&i| (std::cmp::Reverse(edges[i].points.len()), i));
    out.clear();
    let cos_limit = 5f64.to_radians().cos();
    let off = |e: &Edge3, p: &Point3<f64>| {
        let d = p - e.centroid;
        (d - e.direction * d.dot(&e.direction)).norm()
    };
    'next: for e in order.iter().map(|&i| std::mem::take(&mut edges[i])) {
        for o in out.iter_mut() {
            if o.direction.dot(&e.direction).abs() >= cos_limit
                && off(o, &e.centroid) <= distance_m
                && off(&e, &o.centroid) <= distance_m
            {
                let mut points = std::mem::take(&mut o.points);
                let need = points.len() + e.points.len();
                if points.capacity() < need {
                    // Into a spare that holds both, rather than growing this one.
                    let mut roomy = PointScratch::take(spare, need);
                    roomy.extend_from_slice(&points);
                    spare.push(std::mem::replace(&mut points, roomy));
                }
                points.extend_from_slice(&e.points);
                spare.push(e.points);
                let image = o.image;
                *o = Edge3::fit(image, points).unwrap_or_else(|points| {
                    spare.push(points);
                    Edge3::default()
                });
                continue 'next;
            }
        }
        out.push(e);
    }
    // All taken: only empty edges are left.
    edges.clear();
    std::mem::swap(edges, out);
}

/// The columns where every kept line is present (the paper's window).
pub(super) fn overlap_window(kept: &[Segment]) -> (f32, f32) {
    kept.iter().fold((f32::NEG_INFINITY, f32::INFINITY), |(lo, hi), s| {
        (lo.max(s.a[0].min(s.b[0])), hi.min(s.a[0].max(s.b[0])))
    })
}

/// Alg. 1 line 7: 3D points along a line. At each pixel the nearest reading
/// within two rows is taken (the farthest for a [`Corner::Concave`] line):
/// at an occluding nosing that is the nosing, not the riser behind it. Readings off the line's depth profile are dropped
/// ([`on_depth_profile`]): where the line runs into a nearer surface (a wall
/// beside the flight), a few of them would pull the first 3D fit off the edge.
///
/// The points go into `points`; `samples` and `values` are scratch.
pub(super) fn edge_points(
    s: &Segment,
    (window, corner): (Option<(f32, f32)>, Corner),
    depth: &DepthImage,
    camera: &PinholeCamera,
    (samples, values): (&mut Vec<(f64, Point3<f64>)>, &mut Vec<f64>),
    points: &mut Vec<Point3<f64>>,
) {
    let steps = s.length().ceil() as usize;
    samples.clear();
    for k in 0..=steps {
        let t = if steps == 0 { 0.0 } else { k as f32 / steps as f32 };
        let (x, y) = (s.a[0] + t * (s.b[0] - s.a[0]), s.a[1] + t * (s.b[1] - s.a[1]));
        if window.is_some_and(|(lo, hi)| x < lo || x > hi) {
            continue;
        }
        let (u, v) = (x.round() as i64, y.round() as i64);
        let readings = (-2..=2).filter_map(|dv| {
            let vv = v + dv;
            (u >= 0 && vv >= 0).then(|| depth.get(u as u32, vv as u32)).flatten().map(|z| (z, vv))
        });
        let edge = match corner {
            Corner::Convex => readings.min_by(|a, b| a.0.total_cmp(&b.0)),
            Corner::Concave => readings.max_by(|a, b| a.0.total_cmp(&b.0)),
        };
        if let Some((z, vv)) = edge {
            samples.push((f64::from(t), camera.back_project(u as f64, vv as f64, f64::from(z))));
        }
    }
    on_depth_profile(samples, values, DEPTH_PROFILE_TOLERANCE);
    points.clear();
    points.extend(samples.iter().map(|&(_, p)| p));
}

/// How far a reading may lie from its line's depth profile, as a fraction of its depth.
pub(super) const DEPTH_PROFILE_TOLERANCE: f64 = 0.05;

/// Keeps the samples `(t, point)` along an image segment whose depth is
/// within `tolerance` (a fraction of the depth) of the segment's depth
/// profile. The inverse depth of a 3D line is affine in the image position
/// along its projection; the profile is that affine function, fitted
/// robustly (Theil-Sen on the pairs half the samples apart, which holds
/// with up to a quarter of them off it). Fewer than 10 samples, or more
/// than a tenth off the profile, are kept as they are. `values` is scratch.
pub(super) fn on_depth_profile(samples: &mut Vec<(f64, Point3<f64>)>, values: &mut Vec<f64>, tolerance: f64) {
    let n = samples.len();
    if n < 10 {
        return;
    }
    let half = n / 2;
    let inverse = |i: usize| 1.0 / samples[i].1.z;
    values.clear();
    values.extend(
        (0..n - half)
            .filter(|&i| samples[i + half].0 > samples[i].0)
            .map(|i| (inverse(i + half) - inverse(i)) / (samples[i + half].0 - samples[i].0)),
    );
    let Some(slope) = median(values) else { return };
    values.clear();
    values.extend((0..n).map(|i| inverse(i) - slope * samples[i].0));
    let Some(offset) = median(values) else { return };
    let on = |(t, p): &(f64, Point3<f64>)| {
        let w = offset + slope * t;
        // A profile that reaches no positive depth keeps nothing there.
        w > 0.0 && (p.z - 1.0 / w).abs() <= tolerance / w
    };
    // More than a tenth off is no edge with a few strays but a segment
    // across two surfaces (a ledge against the wall behind it): kept whole,
    // for the 3D checks to judge, which reject it. Dropping a quarter let
    // such a ledge through once in the negatives.
    if 10 * samples.iter().filter(|s| on(s)).count() >= 9 * n {
        samples.retain(on);
    }
}

/// The median (the upper one of an even count) of finite values, reordering them.
pub(super) fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mid = values.len() / 2;
    Some(*values.select_nth_unstable_by(mid, f64::total_cmp).1)
}
