//! Whether a step edge is a nosing or a crease. At a tread's height the
//! detector may find the nosing (a convex corner: the tread's front) or
//! the crease at the tread's back, where it meets the next riser (a concave
//! corner), one step depth behind: both are horizontal lines on the
//! flight's lattice, and the step chain takes whichever of the two a frame
//! shows at each height. Low risers seen from well above show the crease
//! more often than the nosing. Taken for nosings, creases put the edges a
//! step back; told apart, a crease says where the nosing above it stands.
//!
//! The cue is the depth across the edge. Inverse depth is affine in the
//! image across any plane, so across an edge it stands out of the chord
//! between the readings on either side at a convex corner (and at an
//! occluding nosing, where the far side jumps away), and falls behind it
//! at a concave one.

use super::Segment;
use crate::DepthImage;

/// Pixels across the edge where the edge's own reading is looked for, on
/// either side of the fitted line: the nearest reading there is the edge
/// (at an occluding nosing, the far side is a pixel or two off the line).
const ON_EDGE_PX: i32 = 2;
/// Pixels across from the edge's reading to the two readings of the chord:
/// clear of the corner's own rounding and of the line's offset, and within
/// a riser's image of 10 cm seen from 4 m (14 px).
const CHORD_PX: i32 = 6;
/// How far the edge's inverse depth must stand out of (or fall behind) the
/// chord to count \[1/m\]: a sixth of the structured-light quantisation step
/// (1/8 px of disparity over a 580 px focal length and a 7.5 cm baseline,
/// 0.0029 1/m), so that a single step counts and identical readings do not.
const BEND_PER_M: f64 = 0.0005;

/// The share of the samples along `segment` where the edge stands out of
/// the chord across it, less the share where it falls behind: near 1 for a
/// nosing, near -1 for a crease, 0 with no evidence (no sample had the
/// edge and both chord readings). Allocates nothing.
pub fn convexity(depth: &DepthImage, segment: &Segment) -> f64 {
    let (du, dv) = (segment.b[0] - segment.a[0], segment.b[1] - segment.a[1]);
    let length = du.hypot(dv);
    if length.is_nan() || length < 1.0 {
        return 0.0;
    }
    // Across the edge in the image; which way does not matter, the chord is symmetric.
    let across = (-dv / length, du / length);
    let inverse_at = |x: f32, y: f32, k: i32| {
        let (u, v) = ((x + k as f32 * across.0).round(), (y + k as f32 * across.1).round());
        (u >= 0.0 && v >= 0.0).then(|| depth.get(u as u32, v as u32)).flatten().map(|z| 1.0 / f64::from(z))
    };
    let steps = length.ceil() as usize;
    let (mut out, mut behind) = (0usize, 0usize);
    for j in 0..=steps {
        let t = j as f32 / steps as f32;
        let (x, y) = (segment.a[0] + t * du, segment.a[1] + t * dv);
        let Some((k, w)) = (-ON_EDGE_PX..=ON_EDGE_PX)
            .filter_map(|k| inverse_at(x, y, k).map(|w| (k, w)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            continue;
        };
        let (Some(a), Some(b)) = (inverse_at(x, y, k - CHORD_PX), inverse_at(x, y, k + CHORD_PX)) else { continue };
        let bend = w - (a + b) / 2.0;
        if bend > BEND_PER_M {
            out += 1;
        } else if bend < -BEND_PER_M {
            behind += 1;
        }
    }
    (out as f64 - behind as f64) / (steps + 1) as f64
}

/// An edge whose convexity is below this is a crease: more than a quarter
/// of its samples more behind the chord than out of it. Between, the edge
/// is taken as a nosing, as before the two were told apart.
pub const CREASE_BELOW: f64 = -0.25;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PinholeCamera;

    /// A flight seen along its axis: the floor, then `n` steps of rise `h`
    /// and run `d` from a first riser `foot` metres ahead, a landing beyond;
    /// the camera `height` m over the floor, pitched down by `tilt_deg`.
    struct Flight {
        h: f64,
        d: f64,
        n: usize,
        foot: f64,
        height: f64,
        tilt_deg: f64,
    }

    impl Flight {
        /// The ground's height at `s` metres ahead of the camera.
        fn ground(&self, s: f64) -> f64 {
            if s < self.foot {
                return 0.0;
            }
            let k = ((s - self.foot) / self.d).floor() as usize + 1;
            k.min(self.n) as f64 * self.h
        }

        /// The camera's forward and image-down axes in (ahead, up).
        fn axes(&self) -> ([f64; 2], [f64; 2]) {
            let t = self.tilt_deg.to_radians();
            ([t.cos(), -t.sin()], [-t.sin(), -t.cos()])
        }

        /// The depth of the ray through image row `y` (continuous), marched in 1 mm steps.
        fn depth_at(&self, y: f64, camera: &PinholeCamera) -> f32 {
            let (f, down) = self.axes();
            let yv = (y - camera.cy) / camera.fy;
            let dir = [f[0] + yv * down[0], f[1] + yv * down[1]];
            let below = |t: f64| self.height + t * dir[1] < self.ground(t * dir[0]);
            let mut t = 0.0;
            while t < 8.0 {
                if below(t + 0.001) {
                    // The surface between t and t + 1 mm, to a micrometre.
                    let (mut lo, mut hi) = (t, t + 0.001);
                    for _ in 0..12 {
                        let mid = (lo + hi) / 2.0;
                        if below(mid) {
                            hi = mid;
                        } else {
                            lo = mid;
                        }
                    }
                    return hi as f32;
                }
                t += 0.001;
            }
            0.0
        }

        fn image(&self, camera: &PinholeCamera) -> DepthImage {
            let rows: Vec<f32> = (0..camera.height).map(|v| self.depth_at(f64::from(v) + 0.5, camera)).collect();
            DepthImage::from_fn(camera.width, camera.height, |_, v| rows[v as usize])
        }

        /// The image row of a corner at (ahead, up), if the ray to it reaches it.
        fn row_of(&self, corner: [f64; 2], camera: &PinholeCamera) -> Option<f64> {
            let (f, down) = self.axes();
            let p = [corner[0], corner[1] - self.height];
            let (zc, yc) = (p[0] * f[0] + p[1] * f[1], p[0] * down[0] + p[1] * down[1]);
            let y = camera.cy + camera.fy * yc / zc;
            let seen = zc > 0.3 && (0.0..f64::from(camera.height)).contains(&y);
            (seen && (f64::from(self.depth_at(y, camera)) - zc).abs() < 0.01).then_some(y)
        }
    }

    /// The convexity of every corner in view, nosings first, at 0 and 2 px
    /// off; only corners farther than the chord's reach from any other in
    /// the image and from its border, with depth across, which are what the cue can tell apart
    /// (a tread seen at a grazing angle puts its crease a few pixels from its nosing).
    fn corners(flight: &Flight) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        let camera = PinholeCamera::kinect_v1();
        let depth = flight.image(&camera);
        let at = |y: f64| {
            [0.0, -2.0, 2.0].map(|o| {
                let y = (y + o) as f32;
                convexity(&depth, &Segment { a: [100.0, y], b: [540.0, y] })
            })
        };
        // (row, is a nosing) of every corner in view.
        let mut rows = Vec::new();
        for k in 0..flight.n {
            let s = flight.foot + k as f64 * flight.d;
            // A millimetre inside the nosing's solid corner, and out of the crease's.
            let (nosing, crease) =
                ([s + 1e-3, (k + 1) as f64 * flight.h - 1e-3], [s - 1e-3, k as f64 * flight.h + 1e-3]);
            rows.extend(flight.row_of(nosing, &camera).map(|y| (y, true)));
            rows.extend(flight.row_of(crease, &camera).map(|y| (y, false)));
        }
        let reach = f64::from(CHORD_PX + ON_EDGE_PX + 1);
        // Within the image, with depth on both sides (past the top nosing, the landing can lie beyond range).
        let inside = |y: f64| {
            let read = |y: f64| flight.depth_at(y, &camera) > 0.0;
            y >= reach && y < f64::from(camera.height) - reach && read(y - reach) && read(y + reach)
        };
        let apart = |y: f64| inside(y) && rows.iter().filter(|(other, _)| (other - y).abs() < reach).count() == 1;
        let (mut nosings, mut creases) = (Vec::new(), Vec::new());
        for &(y, nosing) in rows.iter().filter(|(y, _)| apart(*y)) {
            if nosing { &mut nosings } else { &mut creases }.push(at(y));
        }
        (nosings, creases)
    }

    #[test]
    fn nosings_stand_out_of_the_depth_across_them_and_creases_fall_behind_it() {
        let cases = [
            // Low risers from well above (the crease-prone view), a robot's view from 1 and 1.2 m.
            Flight { h: 0.10, d: 0.30, n: 8, foot: 1.0, height: 0.8, tilt_deg: 28.0 },
            Flight { h: 0.17, d: 0.28, n: 8, foot: 1.2, height: 0.6, tilt_deg: 20.0 },
            // A low camera, level: the nosings above it occlude the risers behind.
            Flight { h: 0.18, d: 0.26, n: 10, foot: 3.5, height: 0.3, tilt_deg: 0.0 },
            // A flight's head seen from its top: the camera a step above the top tread.
            Flight { h: 0.17, d: 0.28, n: 4, foot: -0.3, height: 0.9, tilt_deg: 35.0 },
        ];
        for (i, flight) in cases.iter().enumerate() {
            let (nosings, creases) = corners(flight);
            println!("case {i}: nosings {nosings:.2?} creases {creases:.2?}");
            assert!(nosings.len() >= 2 && !creases.is_empty() || nosings.len() >= 3, "case {i}: corners in view");
            assert!(nosings.iter().flatten().all(|&c| c > 0.5), "case {i}: nosings {nosings:.2?}");
            assert!(creases.iter().flatten().all(|&c| c < -0.5), "case {i}: creases {creases:.2?}");
        }
        // A plane gives no bend, and an image with no depth no evidence.
        let camera = PinholeCamera::kinect_v1();
        let floor = Flight { h: 0.17, d: 0.28, n: 0, foot: 9.0, height: 0.5, tilt_deg: 20.0 }.image(&camera);
        let line = Segment { a: [100.0, 400.0], b: [540.0, 400.0] };
        assert!(convexity(&floor, &line).abs() < 0.2, "floor {:.2}", convexity(&floor, &line));
        assert_eq!(convexity(&DepthImage::empty(640, 480), &line), 0.0);
    }
}
