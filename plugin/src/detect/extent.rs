//! How much of a flight one frame saw: whether each edge's ends were
//! observed or cut, and whether the floor before the first riser (the
//! foot) and a landing beyond the last nosing (the head) were in view.
//!
//! An edge's end is *observed* where the nosing meets something that stops
//! it: a wall or a rail standing at the end, or empty space beside the
//! flight (depth jumps away). It is *cut* where the image border,
//! something nearer standing elsewhere (a baluster or post in front of the
//! edge), or missing depth (the sensor's range, dropouts) ends it. The
//! check walks from each end of the fitted 3D line along its extension,
//! pixel by pixel in depth, while the depth there matches the line's.

use nalgebra::{Point3, Vector3};

use crate::{DepthImage, PinholeCamera};

/// Step of the walks \[m\]: finer than any gap between a nosing and what stops it.
const WALK_STEP_M: f64 = 0.01;
/// Farthest a walk goes past a fitted end before calling the end cut \[m\]:
/// lines stop short of a wall by the few centimetres of the projector's
/// shadow and the boundary removal, not by more.
const MAX_EXTENSION_M: f64 = 0.3;
/// A run of missing depth this long ends a walk as cut \[m\]: no reading is
/// no evidence of what is there.
const MAX_MISSING_M: f64 = 0.06;
/// A surface nearer than the line beyond an end counts as standing *at* the
/// end (a wall, or the rail's own post) when it lies within this distance
/// of the end along the edge \[m\]: a baluster is 3 cm thick and stands
/// 3 cm outside the flight; one farther along the edge is in front of it.
const ABUTS_M: f64 = 0.05;
/// Pixels from the border that count as the border: the filters' margin.
const BORDER_PX: f64 = 3.0;

/// How far a reading may be from the surface expected at that depth and
/// still be that surface \[m\]: twice the structured-light quantisation
/// step (1/8 px of disparity over a 580 px focal length and a 7.5 cm
/// baseline: 0.0029 z^2) and 1.5 cm of axial noise and nosing rounding.
fn tolerance_m(z: f64) -> f64 {
    0.015 + 0.006 * z * z
}

/// What one end of an edge met.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EndSeen {
    /// It meets a wall, a rail or empty space: the point where the nosing stops, camera frame \[m\].
    Observed(Point3<f64>),
    /// The image border, something nearer, or missing depth ends it.
    Cut,
}

impl EndSeen {
    /// The point where the nosing stops, if it was observed.
    pub fn point(self) -> Option<Point3<f64>> {
        match self {
            EndSeen::Observed(p) => Some(p),
            EndSeen::Cut => None,
        }
    }
}

/// The reading at a camera-frame point's pixel, if that pixel is inside the image (away from its border).
enum Pixel {
    Outside,
    Missing,
    Seen(Point3<f64>),
}

fn read(depth: &DepthImage, camera: &PinholeCamera, p: &Point3<f64>) -> Pixel {
    let Some((u, v)) = camera.project(p) else { return Pixel::Outside };
    let (w, h) = (f64::from(depth.width()), f64::from(depth.height()));
    if !(u >= BORDER_PX && v >= BORDER_PX && u < w - BORDER_PX && v < h - BORDER_PX) {
        return Pixel::Outside;
    }
    match depth.get(u as u32, v as u32) {
        Some(z) => Pixel::Seen(camera.back_project(u.floor() + 0.5, v.floor() + 0.5, f64::from(z))),
        None => Pixel::Missing,
    }
}

/// Pixels either side of a walk's sample, across the edge's image, where
/// the nosing is also looked for: a fitted line leaves the edge's pixels by
/// a pixel or two over its length, and a sample off the edge reads what
/// lies above or below the nosing (a post's foot on the tread behind, a
/// tread seen at a grazing angle), which is deeper than the edge by more
/// than the tolerance and read alone would end the walk as empty space.
const ACROSS_PX: [f64; 5] = [0.0, -1.0, 1.0, -2.0, 2.0];

/// The most the nosing's depth may be read past the reach of a fit's end
/// with that end still the edge's own \[m\]: two walk steps. Where it runs
/// on farther, either the line stopped short of the edge's end (at an open
/// side, the corner breaks the edge's pixels over 5-8 cm) or something flush
/// beyond it (a stringer's or a rail foot's 4-5 cm) reads as more nosing.
/// The walk cannot tell which, so the end is cut: in the three-floor lab's
/// lobby flight (open sides, 2.40 m), allowing 6 cm left its edges seen whole
/// at 2.33 m; walking on to where the depth ends put the office's
/// open-riser service stair (0.80 m) at 0.89 m, its stringers included.
const RUNS_ON_M: f64 = 0.02;

/// What the readings at one walk sample say of the nosing there.
enum Sample {
    /// The nosing's own depth, within the quantisation's half step, at the
    /// sample's own pixel (`true`) or only at one beside it.
    Nosing(bool),
    /// Within the tolerance of the line's depth, but not the nosing's own.
    Near,
    /// No reading at any of the sample's pixels.
    Missing,
    /// Past the image's border.
    Outside,
    /// Only surfaces off the line's depth: the one on the line itself, if read.
    Off(Option<Point3<f64>>),
}

fn sample(depth: &DepthImage, camera: &PinholeCamera, p: &Point3<f64>, across: (f64, f64)) -> Sample {
    let tolerance = tolerance_m(p.z);
    let mut centre = None;
    let (mut near, mut any) = (false, false);
    for (i, k) in ACROSS_PX.iter().enumerate() {
        let q = Point3::new(p.x + k * across.0 * p.z / camera.fx, p.y + k * across.1 * p.z / camera.fy, p.z);
        match read(depth, camera, &q) {
            Pixel::Outside if i == 0 => return Sample::Outside,
            Pixel::Outside | Pixel::Missing => {}
            Pixel::Seen(r) => {
                any = true;
                let dz = (r.z - p.z).abs();
                // The nosing's own depth is within a third of the tolerance (the
                // quantisation's half step); past a concave corner with a wall the
                // residual grows by a few millimetres a step, still inside the
                // tolerance for a step or two: those do not lengthen the edge.
                if dz <= tolerance / 3.0 {
                    return Sample::Nosing(i == 0);
                }
                near |= dz <= tolerance;
                if i == 0 {
                    centre = Some(r);
                }
            }
        }
    }
    match (near, any) {
        (true, _) => Sample::Near,
        (false, false) => Sample::Missing,
        (false, true) => Sample::Off(centre),
    }
}

/// Walks from `end` along `outward` (a unit vector along the edge, away
/// from its other end). An observed end lies half a walk step past where
/// the nosing's depth was last read (it stops somewhere in the next step),
/// but at most `reach_m` past `end`: the fit's end falls short
/// of the nosing's by the pixels the boundary removal took, while what
/// lies flush beyond it (a stringer, a rail's foot) reads as more nosing.
/// A nosing that runs on more than 2 cm past that reach is cut.
pub fn classify_end(
    depth: &DepthImage,
    camera: &PinholeCamera,
    end: Point3<f64>,
    outward: Vector3<f64>,
    reach_m: f64,
) -> EndSeen {
    let reach_m = reach_m.max(0.0);
    // The end lies where the nosing was last read on the line itself; how far
    // it runs on counts the pixels beside the line too (`farthest`).
    let observed = |last: Point3<f64>, farthest: f64| {
        if farthest > reach_m + RUNS_ON_M {
            return EndSeen::Cut;
        }
        // The nosing stops somewhere in the step after the last one that read it: half a step on.
        let past = (last - end).dot(&outward) + WALK_STEP_M / 2.0;
        EndSeen::Observed(end + outward * past.clamp(0.0, reach_m))
    };
    // The edge's direction in the image at the end, and across it.
    let ahead = end + outward * WALK_STEP_M;
    let across = match (camera.project(&end), camera.project(&ahead)) {
        (Some((u0, v0)), Some((u1, v1))) => {
            let (du, dv) = (u1 - u0, v1 - v0);
            let n = du.hypot(dv);
            if n > 1e-9 {
                (-dv / n, du / n)
            } else {
                (0.0, 1.0)
            }
        }
        _ => return EndSeen::Cut,
    };
    let (mut last, mut farthest) = (end, 0.0);
    let mut missing = 0.0;
    let steps = (MAX_EXTENSION_M / WALK_STEP_M) as usize;
    for j in 1..=steps {
        let p = end + outward * (j as f64 * WALK_STEP_M);
        match sample(depth, camera, &p, across) {
            Sample::Outside => return EndSeen::Cut,
            // No reading, or off the line's depth only beside it with no reading on it
            // (empty space seen past a thin edge's end, or its pixels lost): nothing is known.
            Sample::Missing | Sample::Off(None) => {
                missing += WALK_STEP_M;
                if missing >= MAX_MISSING_M {
                    return EndSeen::Cut;
                }
            }
            Sample::Nosing(on_line) => {
                missing = 0.0;
                farthest = j as f64 * WALK_STEP_M;
                if on_line {
                    last = p;
                }
            }
            Sample::Near => missing = 0.0,
            // Empty space beside the flight: what is seen lies beyond the line.
            Sample::Off(Some(q)) if q.z - p.z > 0.0 => return observed(last, farthest),
            // Something nearer standing at the end (a wall, the rail's own post).
            Sample::Off(Some(q)) if (q - last).dot(&outward).abs() <= ABUTS_M => return observed(last, farthest),
            Sample::Off(Some(_)) => return EndSeen::Cut,
        }
    }
    EndSeen::Cut
}

/// How far a flat surface runs from `start` along `direction` (horizontal,
/// unit), up to `limit` \[m\], and the first point seen on it (its height
/// is the surface's); `None` where the image ends first (nothing is known
/// beyond) or nothing is seen.
pub fn flat_run(
    depth: &DepthImage,
    camera: &PinholeCamera,
    start: Point3<f64>,
    direction: Vector3<f64>,
    up: &Vector3<f64>,
    limit: f64,
) -> Option<(f64, Point3<f64>)> {
    let mut run = 0.0;
    let mut missing = 0.0;
    let mut surface: Option<Point3<f64>> = None;
    let steps = (limit / WALK_STEP_M).ceil() as usize;
    for j in 0..=steps {
        let p = start + direction * (j as f64 * WALK_STEP_M);
        match read(depth, camera, &p) {
            Pixel::Outside => return None,
            Pixel::Missing => {
                missing += WALK_STEP_M;
                if missing >= MAX_MISSING_M {
                    break;
                }
            }
            Pixel::Seen(q) => {
                missing = 0.0;
                let reference = *surface.get_or_insert(q);
                // Level with the first reading, and where the sample is along the
                // walk: a riser above the camera, seen under a tread, is read level
                // with the tread's edge at every sample, but stays where it stands.
                let level = (q - reference).dot(up).abs() <= tolerance_m(p.z) / 2.0;
                let along = (q - start).dot(&direction) >= j as f64 * WALK_STEP_M - tolerance_m(p.z);
                if !(level && along) {
                    break;
                }
                run = j as f64 * WALK_STEP_M;
            }
        }
    }
    surface.map(|s| (run, s))
}

/// The flight's rhythm in one frame: median rise and run between adjacent
/// edges (midpoints), and the direction of ascent, in the camera frame.
pub struct Rhythm {
    /// Rise between adjacent edges \[m\].
    pub rise_m: f64,
    /// Run between adjacent edges \[m\].
    pub run_m: f64,
    /// Horizontal direction of ascent.
    pub ascent: Vector3<f64>,
}

impl Rhythm {
    /// Edges a frame's rhythm is taken from, at most: a frame holds a few
    /// dozen at the most, and the rhythm is measured without allocating.
    const MAX_EDGES: usize = 64;

    /// From the edges' midpoints and the edge plane's normal; `None` with fewer than two edges.
    pub fn of(midpoints: impl Iterator<Item = Point3<f64>>, normal: &Vector3<f64>, up: &Vector3<f64>) -> Option<Self> {
        let n = if normal.dot(up) < 0.0 { -normal } else { *normal };
        let ascent = -(n - up * n.dot(up)).try_normalize(1e-9)?;
        let mut by_height = [(0.0f64, 0.0f64); Self::MAX_EDGES];
        let mut count = 0;
        for (slot, p) in by_height.iter_mut().zip(midpoints) {
            *slot = (p.coords.dot(up), p.coords.dot(&ascent));
            count += 1;
        }
        let by_height = &mut by_height[..count];
        by_height.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let (mut rises, mut runs) = ([0.0f64; Self::MAX_EDGES], [0.0f64; Self::MAX_EDGES]);
        for (k, w) in by_height.windows(2).enumerate() {
            rises[k] = w[1].0 - w[0].0;
            runs[k] = w[1].1 - w[0].1;
        }
        let pairs = count.checked_sub(1).filter(|&p| p > 0)?;
        let median = |v: &mut [f64]| {
            v.sort_unstable_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (rise_m, run_m) = (median(&mut rises[..pairs]), median(&mut runs[..pairs]));
        (rise_m > 0.0 && run_m > 0.0).then_some(Self { rise_m, run_m, ascent })
    }
}

/// A flat this many of the frame's own runs long beyond the top edge is a
/// landing, and before the bottom edge a floor: a tread is one run deep, so
/// half a run more than one rules out the next tread by the noise on the run.
pub const FLAT_RUNS: f64 = 1.5;
/// Where the walks over a tread or a floor start, clear of the nosing's own pixels \[m\].
const CLEAR_OF_NOSING_M: f64 = 0.03;

/// A landing beyond `top` (the top edge's midpoint): a point on it.
pub fn head(
    depth: &DepthImage,
    camera: &PinholeCamera,
    top: Point3<f64>,
    rhythm: &Rhythm,
    up: &Vector3<f64>,
) -> Option<Point3<f64>> {
    let start = top + rhythm.ascent * CLEAR_OF_NOSING_M;
    flat_at(depth, camera, start, rhythm.ascent, (rhythm, up), top.coords.dot(up))
}

/// The floor before `bottom` (the bottom edge's midpoint): a point on it.
/// The bottom edge may be the first nosing, the floor one rise below it,
/// or the first riser's foot (a concave corner), the floor at its height:
/// both are tried.
pub fn foot(
    depth: &DepthImage,
    camera: &PinholeCamera,
    bottom: Point3<f64>,
    rhythm: &Rhythm,
    up: &Vector3<f64>,
) -> Option<Point3<f64>> {
    [0.0, rhythm.rise_m].into_iter().find_map(|below| {
        let start = bottom - up * below - rhythm.ascent * CLEAR_OF_NOSING_M;
        flat_at(depth, camera, start, -rhythm.ascent, (rhythm, up), start.coords.dot(up))
    })
}

/// A flat of [`FLAT_RUNS`] runs from `start` along `direction`, within half
/// a rise of the height `expect` (along `up`): its first point.
fn flat_at(
    depth: &DepthImage,
    camera: &PinholeCamera,
    start: Point3<f64>,
    direction: Vector3<f64>,
    (rhythm, up): (&Rhythm, &Vector3<f64>),
    expect: f64,
) -> Option<Point3<f64>> {
    let need = FLAT_RUNS * rhythm.run_m;
    let (run, surface) = flat_run(depth, camera, start, direction, up, need)?;
    let level = (surface.coords.dot(up) - expect).abs() <= rhythm.rise_m / 2.0;
    (level && run >= need - CLEAR_OF_NOSING_M).then_some(surface)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall facing the camera 2 m away, ending at `x = 0.3` m; beyond it `beyond(z)` (depth or 0).
    fn wall_ending_at(beyond: f32) -> (DepthImage, PinholeCamera) {
        let camera = PinholeCamera::kinect_v1();
        let edge_u = camera.project(&Point3::new(0.3, 0.0, 2.0)).map_or(0.0, |(u, _)| u);
        let depth = DepthImage::from_fn(640, 480, |u, _| if f64::from(u) + 0.5 <= edge_u { 2.0 } else { beyond });
        (depth, camera)
    }

    #[test]
    fn an_end_is_observed_at_a_gap_and_cut_by_the_border_an_occluder_or_no_depth() {
        let end = Point3::new(0.1, 0.0, 2.0);
        let right = Vector3::x();
        // Empty space beyond: the floor 4 m away. The end is where the wall stops, within a walk step.
        let (depth, camera) = wall_ending_at(4.0);
        let p = classify_end(&depth, &camera, end, right, 1.0).point().expect("observed");
        assert!((p.x - 0.3).abs() <= 0.015, "stops at {:.3}", p.x);
        // Something 1 m from the camera beyond the end stands far from it along the edge: cut.
        let (depth, camera) = wall_ending_at(1.0);
        assert_eq!(classify_end(&depth, &camera, end, right, 1.0), EndSeen::Cut);
        // No reading beyond: nothing is known.
        let (depth, camera) = wall_ending_at(0.0);
        assert_eq!(classify_end(&depth, &camera, end, right, 1.0), EndSeen::Cut);
        // The surface goes on past the walk's reach: cut (and the image border cuts the same way).
        let (depth, camera) = wall_ending_at(2.0);
        assert_eq!(classify_end(&depth, &camera, end, right, 1.0), EndSeen::Cut);
        let far = Point3::new(1.05, 0.0, 2.0);
        assert_eq!(classify_end(&depth, &camera, far, right, 1.0), EndSeen::Cut, "the border at 1.1 m");
        // A wall standing at the end, nearer: the surface beyond is within 5 cm of the end along the edge.
        let camera = PinholeCamera::kinect_v1();
        let edge_u = camera.project(&Point3::new(0.3, 0.0, 2.0)).map_or(0.0, |(u, _)| u);
        let side_wall = DepthImage::from_fn(640, 480, |u, _| {
            let u = f64::from(u) + 0.5;
            // The wall in the plane x = 0.3, running away from the camera: each ray meets it nearer than 2 m.
            if u <= edge_u {
                2.0
            } else {
                (0.3 / ((u - camera.cx) / camera.fx)).min(2.0) as f32
            }
        });
        let p = classify_end(&side_wall, &camera, end, right, 1.0).point().expect("meets a wall");
        assert!((p.x - 0.3).abs() <= 0.02, "stops at {:.3}", p.x);
    }

    #[test]
    fn a_line_a_pixel_off_its_edge_walks_on_and_one_stopping_short_of_it_is_cut() {
        // A nosing 2 m away ending at x = 0.3, the tread above it 0.3 m deeper, open space beyond.
        let camera = PinholeCamera::kinect_v1();
        let edge_u = camera.project(&Point3::new(0.3, 0.0, 2.0)).map_or(0.0, |(u, _)| u);
        let v0 = camera.cy.floor();
        let depth = DepthImage::from_fn(640, 480, |u, v| match (f64::from(u) + 0.5 <= edge_u, f64::from(v) >= v0) {
            (true, true) => 2.0,
            (true, false) => 2.3,
            (false, _) => 4.0,
        });
        // The line's extension runs 1.5 px above the edge, over the tread: read alone,
        // its first sample would be empty space, and the end observed where the line stops.
        // The pixels across it find the nosing running on 20 cm past the reach of a fit's
        // end (1.5 cm): the fit stopped short of the edge, and its end is not seen.
        let y = (v0 - 1.5 + 0.5 - camera.cy) / camera.fy * 2.0;
        let end = Point3::new(0.1, y, 2.0);
        assert_eq!(classify_end(&depth, &camera, end, Vector3::x(), 0.015), EndSeen::Cut);
        // A fit's end 1 cm short of where the nosing stops is the edge's end.
        let near = Point3::new(0.29, y, 2.0);
        let p = classify_end(&depth, &camera, near, Vector3::x(), 0.015).point().expect("observed");
        assert!((p.x - 0.3).abs() <= 0.015, "stops at {:.3}", p.x);
    }

    #[test]
    fn a_flat_runs_until_a_riser_and_a_riser_under_a_tread_is_no_flat() {
        // A level camera 0.5 m above a floor, looking along it: the floor in view from 1.25 m, a riser at 2 m.
        let camera = PinholeCamera::kinect_v1();
        let up = -Vector3::y();
        let depth = DepthImage::from_fn(640, 480, |_, v| {
            let dv = (f64::from(v) + 0.5 - camera.cy) / camera.fy;
            if dv <= 0.0 {
                return 0.0;
            }
            let floor = 0.5 / dv;
            floor.min(2.0) as f32
        });
        let start = Point3::new(0.0, 0.5, 1.4);
        let (run, surface) = flat_run(&depth, &camera, start, Vector3::z(), &up, 1.5).expect("in view");
        assert!((surface.y - 0.5).abs() < 0.01, "the floor's height");
        assert!((run - 0.6).abs() <= 0.05, "runs to the riser at 2 m: {run:.2}");
        // The same walk started beyond the riser, at the floor's height: the riser stays where it stands.
        let (run, _) = flat_run(&depth, &camera, Point3::new(0.0, 0.5, 2.2), Vector3::z(), &up, 0.5).expect("in view");
        assert!(run < 0.1, "a riser read level with the walk is not a flat: {run:.2}");
    }
}
