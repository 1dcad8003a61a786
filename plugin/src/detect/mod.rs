//! Stair edge detection (Delmerico et al. 2013, Algorithm 1): finds the
//! edges of ascending steps in one depth image.
//!
//! What Canny sees: the vertical derivative of inverse depth (disparity up to
//! a constant), smoothed. Inverse depth is linear across any plane in the
//! image, so its derivative is constant on each face of a step and changes
//! at every step edge: at the occluding nosings of steps above the camera
//! (where depth jumps) and at the creases of steps below it, which plain
//! depth gradients miss. Its noise is also nearly independent of range, as
//! the Kinect measures disparity. Every threshold is in `DetectorConfig`.

mod canny;
mod hough;
mod lines;
mod plane;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::depth::is_valid;
use crate::{DepthImage, PinholeCamera};
pub use hough::{HoughParams, Segment};
pub use plane::Plane;

/// Thresholds of the detector. Every field has a default; unknown keys are an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Canny low threshold on the derivative of inverse depth \[1/m per px^2\]. Default
    /// `0.0008`: above the Kinect's disparity quantisation (1/348 per m) after smoothing.
    pub canny_low: f32,
    /// Canny high threshold \[1/m per px^2\]. Default `0.0016`.
    pub canny_high: f32,
    /// Edge pixels this close to a pixel with no reading are dropped \[px\]. Default `2`.
    pub boundary_px: usize,
    /// Hough votes before a line is followed. Default `40`.
    pub hough_threshold: u32,
    /// Shortest line segment \[px\]. Default `40`.
    pub min_line_px: f32,
    /// Longest gap bridged in a segment \[px\]. Default `4`.
    pub max_gap_px: u32,
    /// Collinear merge: direction tolerance \[deg\]. Default `3`.
    pub merge_angle_deg: f32,
    /// Collinear merge: offset tolerance \[px\]. Default `3`.
    pub merge_offset_px: f32,
    /// Collinear merge: largest gap between pieces \[px\]. Default `20`.
    pub merge_gap_px: f32,
    /// Width of a slope-histogram bin \[deg\]. Default `6`.
    pub slope_bin_deg: f32,
    /// Fewest lines that make a stairway. Default `3`.
    pub min_lines: usize,
    /// Steepest edge plane accepted \[deg\]; the robot's climbable limit or more. Default `55`.
    pub max_pitch_deg: f64,
    /// Flattest edge plane accepted (floors, tables) \[deg\]. Default `15`.
    pub min_pitch_deg: f64,
    /// Largest tilt of an edge line from horizontal \[deg\]. Default `20`.
    pub max_edge_tilt_deg: f64,
    /// Take edge points only where all lines overlap, as the paper did
    /// (narrower widths). Default `false`: each edge's whole visible extent.
    pub overlap_window_only: bool,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            canny_low: 0.0008,
            canny_high: 0.0016,
            boundary_px: 2,
            hough_threshold: 40,
            min_line_px: 40.0,
            max_gap_px: 4,
            merge_angle_deg: 3.0,
            merge_offset_px: 3.0,
            merge_gap_px: 20.0,
            slope_bin_deg: 6.0,
            min_lines: 3,
            max_pitch_deg: 55.0,
            min_pitch_deg: 15.0,
            max_edge_tilt_deg: 20.0,
            overlap_window_only: false,
        }
    }
}

/// Why a detector config or input was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DetectError {
    /// A config value out of its range.
    #[error("detector config: {key} = {value} {reason}")]
    Config {
        /// The key.
        key: &'static str,
        /// The value.
        value: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// The image and the intrinsics disagree, or the intrinsics are unusable.
    #[error("depth image {image_w} x {image_h} does not fit the camera: {reason}")]
    Input {
        /// Image width \[px\].
        image_w: u32,
        /// Image height \[px\].
        image_h: u32,
        /// What is wrong.
        reason: String,
    },
}

/// One detected step edge.
#[derive(Clone, Debug, PartialEq)]
pub struct EdgeLine {
    /// The image segment.
    pub image: Segment,
    /// The ends of its 3D points, camera frame \[m\].
    pub ends_in_camera: [Point3<f64>; 2],
    /// How many 3D points support it.
    pub support: usize,
}

/// The stair edges of one frame, in the camera's optical frame.
#[derive(Clone, Debug, PartialEq)]
pub struct EdgeObservation {
    /// Every edge point \[m\].
    pub points_in_camera: Vec<Point3<f64>>,
    /// The edge lines, top of the image first.
    pub lines: Vec<EdgeLine>,
    /// Least-squares plane through the points.
    pub plane: Plane,
    /// Pitch of that plane from horizontal \[rad\].
    pub pitch_rad: f64,
    /// Bounding box of the kept lines `[u_min, v_min, u_max, v_max]` \[px\].
    pub bbox_px: [f32; 4],
}

impl EdgeObservation {
    /// Centroid of the edge points \[m\] (the plane passes through it).
    pub fn centroid_in_camera(&self) -> Point3<f64> {
        self.plane.centroid
    }
}

/// Intermediate images of the last frame, for pictures like the paper's Fig. 2.
#[derive(Debug, Default)]
pub struct Stages {
    /// The image Canny saw.
    pub canny_input: Vec<f32>,
    /// Canny edges.
    pub edges: Vec<u8>,
    /// Edges without boundary edges.
    pub edges_inner: Vec<u8>,
    /// Hough segments.
    pub candidates: Vec<Segment>,
    /// Lines kept.
    pub kept: Vec<Segment>,
}

/// Finds the edges of ascending steps in depth images.
///
/// Keeps every per-pixel buffer between frames: after the first frame of a
/// given size, a frame allocates only for its result.
#[derive(Debug)]
pub struct StairEdgeDetector {
    config: DetectorConfig,
    inverse: Vec<f32>,
    tmp: Vec<f32>,
    magnitude: Vec<f32>,
    stack: Vec<u32>,
    edges: Vec<u8>,
    found: Vec<u32>,
    hough: hough::Hough,
    keep_stages: bool,
    stages: Stages,
}

impl StairEdgeDetector {
    /// A detector with `config`, checked.
    pub fn new(config: DetectorConfig) -> Result<Self, DetectError> {
        let bad = |key, value: &dyn std::fmt::Display, reason| {
            Err(DetectError::Config { key, value: value.to_string(), reason })
        };
        if !(config.canny_low > 0.0 && config.canny_high >= config.canny_low) {
            return bad("canny_low", &config.canny_low, "must be > 0 and at most canny_high");
        }
        if config.min_lines < 2 {
            return bad("min_lines", &config.min_lines, "must be at least 2");
        }
        if !(config.min_pitch_deg >= 0.0 && config.max_pitch_deg > config.min_pitch_deg && config.max_pitch_deg < 90.0)
        {
            return bad("max_pitch_deg", &config.max_pitch_deg, "must lie in (min_pitch_deg, 90)");
        }
        if !(config.slope_bin_deg > 0.0 && config.min_line_px > 0.0) {
            return bad("slope_bin_deg", &config.slope_bin_deg, "and min_line_px must be > 0");
        }
        Ok(Self {
            config,
            inverse: Vec::new(),
            tmp: Vec::new(),
            magnitude: Vec::new(),
            stack: Vec::new(),
            edges: Vec::new(),
            found: Vec::new(),
            hough: hough::Hough::default(),
            keep_stages: false,
            stages: Stages::default(),
        })
    }

    /// The config.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Whether to keep the intermediate images of each frame for
    /// [`StairEdgeDetector::stages`] (off by default: it costs two copies of
    /// the edge mask per frame).
    pub fn keep_stages(&mut self, keep: bool) {
        self.keep_stages = keep;
    }

    /// The intermediate images of the last call to
    /// [`StairEdgeDetector::detect`]; the images are empty unless
    /// [`StairEdgeDetector::keep_stages`] is on, the lines are always there.
    pub fn stages(&self) -> &Stages {
        &self.stages
    }

    /// Returns the stair edge points seen in `depth`, in the camera frame, or
    /// `None` when the frame holds no stairway. `up_in_camera` is the
    /// direction against gravity in the camera frame (from an IMU or the
    /// pose); `None` assumes a level camera (`-y`). A frame with no valid
    /// pixels is `None`, not an error; an image that does not fit the
    /// intrinsics is an error.
    pub fn detect(
        &mut self,
        depth: &DepthImage,
        camera: &PinholeCamera,
        up_in_camera: Option<Vector3<f64>>,
    ) -> Result<Option<EdgeObservation>, DetectError> {
        let fail = |reason: String| DetectError::Input { image_w: depth.width(), image_h: depth.height(), reason };
        camera.validate().map_err(|e| fail(e.to_string()))?;
        if (depth.width(), depth.height()) != (camera.width, camera.height) {
            return Err(fail(format!("the camera is {} x {}", camera.width, camera.height)));
        }
        let up = up_in_camera.and_then(|u| u.try_normalize(1e-9)).unwrap_or(-Vector3::y());
        let (w, h) = (depth.width() as usize, depth.height() as usize);
        self.stages.candidates.clear();
        self.stages.kept.clear();
        if w < 16 || h < 16 {
            return Ok(None);
        }
        self.prepare(depth, w, h);
        let params = HoughParams {
            threshold: self.config.hough_threshold,
            min_length_px: self.config.min_line_px,
            max_gap_px: self.config.max_gap_px,
        };
        self.hough.segments(&mut self.edges, &self.found, w, h, &params, &mut self.stages.candidates);
        let c = &self.config;
        let merged =
            lines::merge_collinear(&self.stages.candidates, c.merge_angle_deg, c.merge_offset_px, c.merge_gap_px);
        let dominant = lines::dominant_slope(&merged, c.slope_bin_deg);
        let (mut kept, bbox) = lines::stacked_set(&dominant);
        kept.sort_by(|a, b| (a.a[1] + a.b[1]).total_cmp(&(b.a[1] + b.b[1])));
        self.stages.kept.clone_from(&kept);
        if kept.len() < c.min_lines {
            return Ok(None);
        }
        let window = c.overlap_window_only.then(|| overlap_window(&kept));
        Ok(self.observe(&kept, bbox, window, depth, camera, &up))
    }

    /// Alg. 1 lines 2-3: Canny on the vertical derivative of smoothed inverse
    /// depth, then the boundary edges removed. Leaves the mask in `edges`
    /// and its pixels in `found`.
    fn prepare(&mut self, depth: &DepthImage, w: usize, h: usize) {
        self.inverse.clear();
        self.inverse.extend(depth.data().iter().map(|&z| if is_valid(z) { 1.0 / z } else { f32::NAN }));
        let input = &mut self.stages.canny_input;
        canny::separable(&self.inverse, w, h, &canny::SMOOTH5, &canny::smooth_then_derivative(), &mut self.tmp, input);
        let (low, high) = (self.config.canny_low, self.config.canny_high);
        let buffers = canny::Buffers { magnitude: &mut self.magnitude, stack: &mut self.stack };
        canny::canny(input, w, h, (low, high), buffers, &mut self.edges, &mut self.found);
        if self.keep_stages {
            self.stages.edges.clone_from(&self.edges);
        }
        remove_boundary(&mut self.edges, &mut self.found, depth, self.config.boundary_px);
        if self.keep_stages {
            self.stages.edges_inner.clone_from(&self.edges);
        } else {
            self.stages.edges.clear();
            self.stages.edges_inner.clear();
        }
    }

    fn observe(
        &self,
        kept: &[Segment],
        bbox: [f32; 4],
        window: Option<(f32, f32)>,
        depth: &DepthImage,
        camera: &PinholeCamera,
        up: &Vector3<f64>,
    ) -> Option<EdgeObservation> {
        let mut points = Vec::new();
        let mut lines_out = Vec::new();
        for s in kept {
            let line_points = edge_points(s, window, depth, camera);
            if line_points.len() < 10 {
                continue;
            }
            let ends = [line_points[0], line_points[line_points.len() - 1]];
            let dir = (ends[1] - ends[0]).normalize();
            if dir.dot(up).abs() > self.config.max_edge_tilt_deg.to_radians().sin() {
                continue; // not a horizontal edge
            }
            lines_out.push(EdgeLine { image: *s, ends_in_camera: ends, support: line_points.len() });
            points.extend(line_points);
        }
        if lines_out.len() < self.config.min_lines {
            return None;
        }
        let plane = Plane::fit(&points)?;
        let pitch = plane.normal.dot(up).abs().clamp(0.0, 1.0).acos();
        let pitch_deg = pitch.to_degrees();
        if pitch_deg < self.config.min_pitch_deg || pitch_deg > self.config.max_pitch_deg {
            return None;
        }
        Some(EdgeObservation { points_in_camera: points, lines: lines_out, plane, pitch_rad: pitch, bbox_px: bbox })
    }
}

/// Alg. 1 line 3: drops the edge pixels within `radius` of a pixel with no
/// reading or of the image border, from the mask and from the pixel list.
fn remove_boundary(edges: &mut [u8], found: &mut Vec<u32>, depth: &DepthImage, radius: usize) {
    let (w, h) = (depth.width() as usize, depth.height() as usize);
    let data = depth.data();
    found.retain(|&k| {
        let k = k as usize;
        let (u, v) = (k % w, k / w);
        let inside = u >= radius && v >= radius && u + radius < w && v + radius < h;
        let keep = inside
            && (v - radius..=v + radius)
                .all(|vv| data[vv * w + u - radius..=vv * w + u + radius].iter().all(|&z| is_valid(z)));
        if !keep {
            edges[k] = 0;
        }
        keep
    });
}

/// The columns where every kept line is present (the paper's window).
fn overlap_window(kept: &[Segment]) -> (f32, f32) {
    kept.iter().fold((f32::NEG_INFINITY, f32::INFINITY), |(lo, hi), s| {
        (lo.max(s.a[0].min(s.b[0])), hi.min(s.a[0].max(s.b[0])))
    })
}

/// Alg. 1 line 7: 3D points along a line. At each pixel the nearest reading
/// within two rows is taken: at an occluding nosing that is the nosing, not
/// the riser behind it.
fn edge_points(
    s: &Segment,
    window: Option<(f32, f32)>,
    depth: &DepthImage,
    camera: &PinholeCamera,
) -> Vec<Point3<f64>> {
    let steps = s.length().ceil() as usize;
    let mut out = Vec::with_capacity(steps + 1);
    for k in 0..=steps {
        let t = if steps == 0 { 0.0 } else { k as f32 / steps as f32 };
        let (x, y) = (s.a[0] + t * (s.b[0] - s.a[0]), s.a[1] + t * (s.b[1] - s.a[1]));
        if window.is_some_and(|(lo, hi)| x < lo || x > hi) {
            continue;
        }
        let (u, v) = (x.round() as i64, y.round() as i64);
        let nearest = (-2..=2)
            .filter_map(|dv| {
                let vv = v + dv;
                (u >= 0 && vv >= 0).then(|| depth.get(u as u32, vv as u32)).flatten().map(|z| (z, vv))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((z, vv)) = nearest {
            out.push(camera.back_project(u as f64, vv as f64, f64::from(z)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn detect(depth: &DepthImage, camera: &PinholeCamera) -> Result<Option<EdgeObservation>, DetectError> {
        StairEdgeDetector::new(DetectorConfig::default()).unwrap().detect(depth, camera, None)
    }

    #[test]
    fn empty_and_degenerate_images_give_no_detection() {
        let camera = PinholeCamera::kinect_v1();
        for fill in [0.0, f32::NAN, -1.0, f32::INFINITY, 2.0] {
            let depth = DepthImage::from_fn(640, 480, |_, _| fill);
            assert_eq!(detect(&depth, &camera).unwrap(), None, "image filled with {fill}");
        }
        let tiny = PinholeCamera { width: 1, height: 1, fx: 50.0, fy: 50.0, cx: 0.0, cy: 0.0 };
        assert_eq!(detect(&DepthImage::empty(1, 1), &tiny).unwrap(), None);
    }

    #[test]
    fn an_image_that_does_not_fit_the_camera_is_an_error() {
        let camera = PinholeCamera::kinect_v1();
        assert!(detect(&DepthImage::empty(320, 240), &camera).is_err());
        let bad = PinholeCamera { fx: 0.0, ..camera };
        assert!(detect(&DepthImage::empty(640, 480), &bad).is_err());
        let absurd = PinholeCamera { fx: 1e9, ..camera };
        assert!(detect(&DepthImage::empty(640, 480), &absurd).is_err());
    }

    proptest::proptest! {
        #[test]
        fn random_images_never_panic(w in 1u32..64, h in 1u32..64, seed in 0u64..1000) {
            let camera = PinholeCamera { width: w, height: h, fx: 50.0, fy: 50.0, cx: f64::from(w) / 2.0, cy: f64::from(h) / 2.0 };
            let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            let depth = DepthImage::from_fn(w, h, |_, _| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                match state >> 61 { 0 => f32::NAN, 1 => 0.0, 2 => -1.0, _ => (state >> 40) as f32 / (1u64 << 24) as f32 * 6.0 }
            });
            let _ = detect(&depth, &camera).unwrap();
        }
    }
}
