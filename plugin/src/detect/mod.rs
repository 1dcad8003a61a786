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

/// Defines the method `$name(&mut self, args)` of `$owner`, which runs the
/// `#[inline(always)]` method `$body` compiled again for wider vectors on
/// the active [`crate::simd::SimdPath`], and as built otherwise: AVX2 (the per-pixel loops twice
/// as wide as the baseline x86-64's SSE2) and, with `avx512` first, AVX-512
/// (four times). Without FMA, which would round differently: every build
/// gives the same bits.
macro_rules! with_simd {
    (avx512 $owner:ty; $(#[$doc:meta])* $vis:vis fn $name:ident(&mut self $(, $arg:ident: $ty:ty)* $(,)?) => $body:ident) => {
        with_simd! { @build [true] $owner; $(#[$doc])* $vis fn $name(&mut self $(, $arg: $ty)*) => $body }
    };
    ($owner:ty; $(#[$doc:meta])* $vis:vis fn $name:ident(&mut self $(, $arg:ident: $ty:ty)* $(,)?) => $body:ident) => {
        with_simd! { @build [false] $owner; $(#[$doc])* $vis fn $name(&mut self $(, $arg: $ty)*) => $body }
    };
    (@build [$wide:expr] $owner:ty; $(#[$doc:meta])* $vis:vis fn $name:ident(&mut self $(, $arg:ident: $ty:ty)*) => $body:ident) => {
        $(#[$doc])*
        #[allow(unsafe_code)]
        $vis fn $name(&mut self $(, $arg: $ty)*) {
            #[cfg(target_arch = "x86_64")]
            {
                use $crate::simd::SimdPath;
                let path = SimdPath::active();
                if $wide && path == SimdPath::Avx512 {
                    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx2")]
                    fn avx512(this: &mut $owner $(, $arg: $ty)*) {
                        this.$body($($arg),*)
                    }
                    // SAFETY: `avx512` requires AVX-512 F, BW and VL and AVX2, which this CPU has
                    // (`SimdPath::active` is never wider than `SimdPath::detected`).
                    unsafe { avx512(self $(, $arg)*) };
                    return;
                }
                if path >= SimdPath::Avx2 {
                    #[target_feature(enable = "avx2")]
                    fn avx2(this: &mut $owner $(, $arg: $ty)*) {
                        this.$body($($arg),*)
                    }
                    // SAFETY: `avx2` requires AVX2 alone, which this CPU has (the active path is
                    // never wider than the detected one).
                    unsafe { avx2(self $(, $arg)*) };
                    return;
                }
            }
            self.$body($($arg),*)
        }
    };
}

mod canny;
pub mod corner;
pub mod extent;
mod flight;
mod hough;
mod lines;
mod plane;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::{DepthImage, PinholeCamera};
use flight::{Edge3, LineScratch};
pub use hough::{HoughParams, Segment};
pub use plane::Plane;

/// Thresholds of the detector. Every field has a default; unknown keys are an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Canny low threshold on the derivative of inverse depth \[1/m per px^2\]. Default
    /// `0.0005`: half the high one, so that the weaker creases of steps below
    /// the camera continue the strong edges they touch.
    pub canny_low: f32,
    /// Canny high threshold \[1/m per px^2\]. Default `0.0010`.
    pub canny_high: f32,
    /// Raise Canny's high threshold (the edges' seeds) by the sensor's
    /// noise at each maximum's depth, so that it holds at every range:
    /// nearer than where the noise in inverse depth is least (1.98 m for the
    /// Kinect), a maximum's gradient counts as much as that least over the
    /// noise at its depth (see `canny::NoiseWeight`). Default `false`. A
    /// floor 0.5-1 m away, three to 1.3 times as noisy in inverse depth as
    /// one 2-4 m away, is otherwise covered in edges of noise: with it, a
    /// camera looking down a flight from its head takes a fifth of the time
    /// a frame and detects the flight a little more often, but near edges
    /// seen from the foot with weak seeds are lost too, and on flights seen
    /// through balusters the step depth's mean error rose from 0.34 to 0.52 cm
    /// (`docs/design.md`, "The seeds' threshold by range").
    pub noise_weighted_seeds: bool,
    /// The sensor's axial depth noise for `noise_weighted_seeds`,
    /// `sigma(z) = noise_base_m + noise_quadratic_per_m (z - noise_offset_m)^2`
    /// \[m\]. Defaults: the Kinect v1 as Nguyen, Izadi and Lovell (2012)
    /// measured it, `0.0012` m, `0.0019` 1/m and `0.4` m. A
    /// `noise_quadratic_per_m` or `noise_offset_m` of 0 weights nothing.
    pub noise_base_m: f64,
    /// See `noise_base_m` \[1/m\].
    pub noise_quadratic_per_m: f64,
    /// See `noise_base_m` \[m\].
    pub noise_offset_m: f64,
    /// Edge pixels this close to a pixel with no reading are dropped \[px\]. Default `2`.
    pub boundary_px: usize,
    /// Hough votes before a line is followed, 1 to 255. Default `20`.
    pub hough_threshold: u32,
    /// Each edge pixel votes only for line angles within this of its own
    /// gradient direction \[deg\]; 90 or more votes at every angle, as the
    /// plain transform does. Default `90`: on the simulated paper trials,
    /// windows of 15 to 60 deg keep 95.5-96.3 % of the detections and save
    /// up to 6 % of the time, but the bookshelf negative then gives 1 or 2
    /// detections in 500 frames with windows of 15, 20 and 60 deg (none with
    /// 30 and 45): the votes' spurious peaks change, not in one direction.
    pub hough_window_deg: u32,
    /// Shortest line segment \[px\]. Default `25`.
    pub min_line_px: f32,
    /// Longest gap bridged in a segment \[px\]. Default `8`.
    pub max_gap_px: u32,
    /// Collinear merge: direction tolerance \[deg\]. Default `3`.
    pub merge_angle_deg: f32,
    /// Collinear merge: offset tolerance \[px\]. Default `3`.
    pub merge_offset_px: f32,
    /// Collinear merge: largest gap between pieces \[px\]. Default `20`.
    pub merge_gap_px: f32,
    /// Width of a bin of the direction histogram \[deg\]. The histogram is
    /// over each line's direction in the ground plane (from its 3D points and
    /// gravity), where step edges are parallel whatever the perspective.
    /// Default `6`.
    pub direction_bin_deg: f64,
    /// Two lines closer than this are one edge seen twice \[m\]. Default `0.04`.
    pub same_edge_m: f64,
    /// Smallest rise from one edge of a flight to the next \[m\]. Default
    /// `0.04`; building codes start at 0.10 m, a missed edge only doubles it.
    pub min_rise_m: f64,
    /// Largest rise from one edge to the next \[m\]. Default `0.5`: two
    /// steepest common risers (0.25 m), so that one missed edge does not break the flight.
    pub max_rise_m: f64,
    /// Smallest run (horizontal, across the edges) from one edge to the next \[m\]. Default `0.05`.
    pub min_run_m: f64,
    /// Largest run from one edge to the next \[m\]. Default `0.9`: two deep treads (0.45 m).
    pub max_run_m: f64,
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
            canny_low: 0.0005,
            canny_high: 0.0010,
            noise_weighted_seeds: false,
            noise_base_m: 0.0012,
            noise_quadratic_per_m: 0.0019,
            noise_offset_m: 0.4,
            boundary_px: 2,
            hough_threshold: 20,
            hough_window_deg: 90,
            min_line_px: 25.0,
            max_gap_px: 8,
            merge_angle_deg: 3.0,
            merge_offset_px: 3.0,
            merge_gap_px: 20.0,
            direction_bin_deg: 6.0,
            same_edge_m: 0.04,
            min_rise_m: 0.04,
            max_rise_m: 0.5,
            min_run_m: 0.05,
            max_run_m: 0.9,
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
    /// What each end met, in the order of `ends_in_camera`.
    pub ends_seen: [extent::EndSeen; 2],
    /// Near 1 for a nosing, near -1 for a crease at a tread's back ([`corner::convexity`]).
    pub convexity: f64,
}

impl EdgeLine {
    /// Where the nosing stops at both ends, when both were observed: the edge seen whole.
    pub fn whole(&self) -> Option<[Point3<f64>; 2]> {
        Some([self.ends_seen[0].point()?, self.ends_seen[1].point()?])
    }

    /// Whether the depth across it says it is a crease, not a nosing.
    pub fn is_crease(&self) -> bool {
        self.convexity < corner::CREASE_BELOW
    }
}

/// The stair edges of one frame, in the camera's optical frame.
#[derive(Clone, Debug, PartialEq)]
pub struct EdgeObservation {
    /// Every edge point \[m\], line by line in the order of `lines`
    /// (each line's `support` of them: [`EdgeObservation::points_of`]).
    pub points_in_camera: Vec<Point3<f64>>,
    /// The edge lines, top of the image first.
    pub lines: Vec<EdgeLine>,
    /// Least-squares plane through the points as first measured (before the
    /// creases were measured again at their bottoms): it decides the detection.
    pub plane: Plane,
    /// Pitch of that plane from horizontal \[rad\].
    pub pitch_rad: f64,
    /// Bounding box of the kept lines `[u_min, v_min, u_max, v_max]` \[px\].
    pub bbox_px: [f32; 4],
    /// A point on a landing seen beyond the top edge, if one was (the head).
    pub head_in_camera: Option<Point3<f64>>,
    /// A point on the floor seen before the bottom edge, one rise below it, if one was (the foot).
    pub foot_in_camera: Option<Point3<f64>>,
}

impl EdgeObservation {
    /// Centroid of the edge points as first measured \[m\] (the plane passes through it).
    pub fn centroid_in_camera(&self) -> Point3<f64> {
        self.plane.centroid
    }

    /// Each line with its own points (all points, in one piece, when the
    /// lines' support does not add up to them).
    pub fn points_of(&self) -> impl Iterator<Item = (Option<&EdgeLine>, &[Point3<f64>])> {
        let total: usize = self.lines.iter().map(|l| l.support).sum();
        let by_line = total == self.points_in_camera.len();
        let mut start = 0;
        let lines = self.lines.iter().filter(move |_| by_line).map(move |l| {
            let points = &self.points_in_camera[start..start + l.support];
            start += l.support;
            (Some(l), points)
        });
        let whole = (!by_line).then_some((None, &self.points_in_camera[..]));
        lines.chain(whole)
    }
}

/// Intermediate images of the last frame, for pictures like the paper's Fig. 2.
#[derive(Debug, Default)]
pub struct Stages {
    /// The image Canny saw (kept only with `keep_stages`, as the edge images are).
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

/// Why the last frame gave no detection.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Rejection {
    /// The image is too small for the filters.
    TooSmall,
    /// Fewer than `min_lines` stacked lines in the dominant direction (Alg. 1 line 7).
    TooFewLines {
        /// Lines found.
        lines: usize,
    },
    /// Too few of the lines are horizontal in 3D or have depth along them.
    TooFewEdges {
        /// Edges left.
        edges: usize,
    },
    /// The edge plane's pitch is outside the accepted range (Alg. 1 line 11).
    Pitch {
        /// The pitch \[deg\].
        pitch_deg: f64,
    },
    /// The edge points do not define a plane.
    NoPlane,
}

/// Finds the edges of ascending steps in depth images.
///
/// Keeps every per-pixel buffer between frames: after the first frame of a
/// given size, a frame allocates only for its result.
#[derive(Debug)]
pub struct StairEdgeDetector {
    config: DetectorConfig,
    /// The seeds' weight by the sensor's noise, with `noise_weighted_seeds`.
    noise: Option<canny::NoiseWeight>,
    filter: canny::FilterScratch,
    holes: Vec<u8>,
    /// Canny's input, w x h from a 64-byte boundary ([`canny::aligned`]),
    /// when directed voting or the stage pictures need it whole.
    derivative: Vec<f32>,
    link: canny::LinkScratch,
    edges: Vec<u8>,
    found: Vec<u32>,
    hough: hough::Hough,
    keep_stages: bool,
    stages: Stages,
    rejection: Option<Rejection>,
    lines: LineScratch,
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
        let noise = [config.noise_base_m, config.noise_quadratic_per_m, config.noise_offset_m];
        if !noise.iter().all(|x| x.is_finite() && *x >= 0.0) {
            return bad("noise_base_m", &format!("{noise:?}"), "and the other noise terms must be finite and >= 0");
        }
        if !(1..=255).contains(&config.hough_threshold) {
            return bad("hough_threshold", &config.hough_threshold, "must lie in 1..=255");
        }
        if config.min_lines < 2 {
            return bad("min_lines", &config.min_lines, "must be at least 2");
        }
        if !(config.min_pitch_deg >= 0.0 && config.max_pitch_deg > config.min_pitch_deg && config.max_pitch_deg < 90.0)
        {
            return bad("max_pitch_deg", &config.max_pitch_deg, "must lie in (min_pitch_deg, 90)");
        }
        if !(config.direction_bin_deg > 0.0 && config.min_line_px > 0.0) {
            return bad("direction_bin_deg", &config.direction_bin_deg, "and min_line_px must be > 0");
        }
        Ok(Self {
            noise: config
                .noise_weighted_seeds
                .then(|| canny::NoiseWeight::of_model(noise[0], noise[1], noise[2]))
                .flatten(),
            config,
            filter: canny::FilterScratch::default(),
            holes: Vec::new(),
            derivative: Vec::new(),
            link: canny::LinkScratch::default(),
            edges: Vec::new(),
            found: Vec::new(),
            hough: hough::Hough::default(),
            keep_stages: false,
            stages: Stages::default(),
            rejection: None,
            lines: LineScratch::default(),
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

    /// Why the last frame gave no detection (`None` after a detection).
    pub fn rejection(&self) -> Option<Rejection> {
        self.rejection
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
        check_fit(depth, camera)?;
        let up = up_in_camera.and_then(|u| u.try_normalize(1e-9)).unwrap_or(-Vector3::y());
        let (w, h) = (depth.width() as usize, depth.height() as usize);
        self.stages.candidates.clear();
        self.stages.kept.clear();
        self.rejection = Some(Rejection::TooSmall);
        if w < 16 || h < 16 {
            return Ok(None);
        }
        self.prepare(depth, w, h);
        let params = HoughParams {
            threshold: self.config.hough_threshold,
            min_length_px: self.config.min_line_px,
            max_gap_px: self.config.max_gap_px,
        };
        let derivative = canny::aligned_view(&self.derivative, w * h);
        let normal_of = |k: usize| canny::normal_at(derivative, w, k);
        let normals = (self.config.hough_window_deg < 90)
            .then_some((&normal_of as &dyn Fn(usize) -> u8, self.config.hough_window_deg));
        self.hough.segments(&mut self.edges, &self.found, normals, (w, h), &params, &mut self.stages.candidates);
        let c = &self.config;
        self.lines.measure_edges(&self.stages.candidates, (depth, camera), &up, c);
        self.lines.keep_best_flight(&up, c);
        self.stages.kept.extend(self.lines.kept.iter().map(|e| e.image));
        if self.lines.kept.len() < c.min_lines {
            self.rejection = Some(Rejection::TooFewLines { lines: self.lines.kept.len() });
            return Ok(None);
        }
        let window = c.overlap_window_only.then(|| flight::overlap_window(&self.stages.kept));
        if let Some(window) = window {
            self.lines.remeasure_within(window, depth, camera);
        }
        let mut observed = Self::observe(&self.config, &self.lines.kept, &up);
        self.rejection = observed.as_ref().err().copied();
        if let Ok(observation) = observed.as_mut() {
            // Nosings told from creases once the frame is a detection: the plane and its
            // pitch, which decide that, are the lines' as first measured.
            let remeasured = self.lines.classify_corners(window, (depth, camera), &up, self.config.min_rise_m);
            take_corners(observation, &self.lines.kept, remeasured);
            survey(observation, (depth, camera), &up, self.config.boundary_px);
        }
        Ok(observed.ok())
    }

    with_simd! { avx512 StairEdgeDetector;
        /// Alg. 1 lines 2-3: Canny on the vertical derivative of smoothed inverse
        /// depth, then the boundary edges removed. Leaves the mask in `edges`
        /// and its pixels in `found`. With AVX-512 or AVX2 where the CPU has it.
        fn prepare(&mut self, depth: &DepthImage, w: usize, h: usize) => prepare_pixels
    }

    /// [`Self::prepare`]'s body, inlined into both of its builds with the filters it calls.
    #[inline(always)]
    fn prepare_pixels(&mut self, depth: &DepthImage, w: usize, h: usize) {
        // Canny's input whole only for the normals of directed voting and for the pictures.
        let whole = self.keep_stages || self.config.hough_window_deg < 90;
        let derivative = whole.then(|| canny::aligned(&mut self.derivative, w * h));
        let out = canny::Filtered { derivative, holes: &mut self.holes };
        let thresholds = (self.config.canny_low, self.config.canny_high);
        let mut suppression =
            canny::Suppression::new((w, h), thresholds, &mut self.link, &mut self.edges, &mut self.found)
                .weighted(depth.data(), self.noise);
        canny::filter(depth.data(), w, h, &mut self.filter, out, &mut suppression);
        suppression.link();
        self.stages.canny_input.clear();
        if self.keep_stages {
            self.stages.canny_input.extend_from_slice(canny::aligned_view(&self.derivative, w * h));
            self.stages.edges.clone_from(&self.edges);
        }
        remove_boundary(&mut self.edges, &mut self.found, &self.holes, w, h, self.config.boundary_px);
        if self.keep_stages {
            self.stages.edges_inner.clone_from(&self.edges);
        } else {
            self.stages.edges.clear();
            self.stages.edges_inner.clear();
        }
    }

    /// Alg. 1 lines 8-11: the plane through the kept edges and its pitch.
    fn observe(config: &DetectorConfig, kept: &[Edge3], up: &Vector3<f64>) -> Result<EdgeObservation, Rejection> {
        if kept.len() < config.min_lines {
            return Err(Rejection::TooFewEdges { edges: kept.len() });
        }
        let bbox = lines::bounding_box(kept.iter().map(|e| &e.image));
        // The observation's own two allocations (its points and its lines), each made once:
        // the points' for as many as the lines' segments can give, as a crease measured
        // again ([`take_corners`]) may give more than its first measure.
        let most = kept.iter().map(|e| e.points.len().max(e.image.length().ceil() as usize + 1)).sum();
        let mut points: Vec<Point3<f64>> = Vec::with_capacity(most);
        points.extend(kept.iter().flat_map(|e| e.points.iter().copied()));
        let plane = Plane::fit(&points).ok_or(Rejection::NoPlane)?;
        let pitch = plane.normal.dot(up).abs().clamp(0.0, 1.0).acos();
        let pitch_deg = pitch.to_degrees();
        if pitch_deg < config.min_pitch_deg || pitch_deg > config.max_pitch_deg {
            return Err(Rejection::Pitch { pitch_deg });
        }
        let lines = kept
            .iter()
            .map(|e| EdgeLine {
                image: e.image,
                ends_in_camera: e.ends,
                support: e.points.len(),
                ends_seen: [extent::EndSeen::Cut; 2],
                convexity: 0.0,
            })
            .collect();
        Ok(EdgeObservation {
            points_in_camera: points,
            lines,
            plane,
            pitch_rad: pitch,
            bbox_px: bbox,
            head_in_camera: None,
            foot_in_camera: None,
        })
    }
}

/// The kept lines' corners into `observation`: each line's convexity, and
/// the points and ends of the creases measured again at their bottoms
/// (`LineScratch::classify_corners`), only when some line was `remeasured`:
/// otherwise the observation already holds the lines' points. Within the
/// points' capacity.
fn take_corners(observation: &mut EdgeObservation, kept: &[Edge3], remeasured: bool) {
    if remeasured {
        observation.points_in_camera.clear();
        observation.points_in_camera.extend(kept.iter().flat_map(|e| e.points.iter().copied()));
    }
    for (line, e) in observation.lines.iter_mut().zip(kept) {
        line.convexity = e.convexity;
        line.ends_in_camera = e.ends;
        line.support = e.points.len();
    }
}

/// What of the flight `observation` saw in `depth`: each edge's ends, the
/// head and the foot (see [`extent`]).
fn survey(
    observation: &mut EdgeObservation,
    (depth, camera): (&DepthImage, &PinholeCamera),
    up: &Vector3<f64>,
    boundary_px: usize,
) {
    // How far the fit's end may fall short of the nosing's: the boundary
    // removal's pixels and one more for the segment's end, at the end's depth.
    let reach = |p: &Point3<f64>| (boundary_px as f64 + 1.0) * p.z / camera.fx;
    for line in &mut observation.lines {
        let [a, b] = line.ends_in_camera;
        let Some(along) = (b - a).try_normalize(1e-9) else { continue };
        line.ends_seen = [
            extent::classify_end(depth, camera, a, -along, reach(&a)),
            extent::classify_end(depth, camera, b, along, reach(&b)),
        ];
    }
    let midpoints = || observation.lines.iter().map(|l| nalgebra::center(&l.ends_in_camera[0], &l.ends_in_camera[1]));
    let Some(rhythm) = extent::Rhythm::of(midpoints(), &observation.plane.normal, up) else { return };
    let height = |p: &Point3<f64>| p.coords.dot(up);
    let top = midpoints().max_by(|a, b| height(a).total_cmp(&height(b)));
    let bottom = midpoints().min_by(|a, b| height(a).total_cmp(&height(b)));
    observation.head_in_camera = top.and_then(|t| extent::head(depth, camera, t, &rhythm, up));
    observation.foot_in_camera = bottom.and_then(|b| extent::foot(depth, camera, b, &rhythm, up));
}

/// Whether `depth` fits usable intrinsics `camera`.
pub(crate) fn check_fit(depth: &DepthImage, camera: &PinholeCamera) -> Result<(), DetectError> {
    let fail = |reason: String| DetectError::Input { image_w: depth.width(), image_h: depth.height(), reason };
    camera.validate().map_err(|e| fail(e.to_string()))?;
    if (depth.width(), depth.height()) != (camera.width, camera.height) {
        return Err(fail(format!("the camera is {} x {}", camera.width, camera.height)));
    }
    Ok(())
}

/// `(k % w, k / w)`: the column and row of pixel index `k` in a w-wide
/// image, by a product with `1 / w` (hoisted out of a loop with `w`)
/// instead of an integer division, which takes tens of cycles on the CPUs
/// this runs on. Exact: `(k + 0.5) / w` lies at least `0.5 / w` from a
/// whole number, and the product's two roundings move it by less than
/// `(k / w) 2^-52`, which is smaller for any image under `2^51` pixels.
#[inline(always)]
fn column_row(k: usize, w: usize) -> (usize, usize) {
    let v = ((k as f64 + 0.5) * (1.0 / w as f64)) as usize;
    (k - v * w, v)
}

/// Alg. 1 line 3: drops the edge pixels within `radius` of a hole in the
/// smoothed inverse depth (`holes`, 1 where it has no value: real holes;
/// isolated dropouts were filled) or of the image border, from the mask and
/// from the pixel list.
///
/// The window is tested eight columns at a time: the rows' 8-byte words
/// OR-ed together, then the columns past the window masked off.
#[inline(always)]
fn remove_boundary(edges: &mut [u8], found: &mut Vec<u32>, holes: &[u8], w: usize, h: usize, radius: usize) {
    let side = 2 * radius + 1;
    // The 8 bytes from `at`, zero past the end of `holes`.
    let word = |at: usize| match holes.get(at..).and_then(|b| b.first_chunk::<8>()) {
        Some(bytes) => u64::from_le_bytes(*bytes),
        None => holes.get(at..).unwrap_or(&[]).iter().rev().fold(0, |word, &b| word << 8 | u64::from(b)),
    };
    found.retain(|&k| {
        let k = k as usize;
        let (u, v) = column_row(k, w);
        let inside = u >= radius && v >= radius && u + radius < w && v + radius < h;
        // The window's first byte, for a pixel inside.
        let first = if inside { (v - radius) * w + u - radius } else { 0 };
        let any = |c: usize| (0..side).fold(0, |any, r| any | word(first + c + r * w));
        // Eight columns a turn (one for radii up to 3), the bytes past the window masked off.
        let keep = inside && (0..side).step_by(8).all(|c| any(c) & (u64::MAX >> (64 - 8 * (side - c).min(8))) == 0);
        if !keep {
            edges[k] = 0;
        }
        keep
    });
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

    #[test]
    fn the_column_and_row_by_a_product_are_those_of_a_division() {
        for w in [1, 2, 3, 7, 16, 100, 639, 640, 641, 1920, 4095, 65_535] {
            let ends = [0, 1, w - 1, w, w + 1, 479 * w + w - 1, 480 * w, (1 << 24) - 1, u32::MAX as usize];
            let mut state = w as u64;
            for k in ends.into_iter().chain((0..10_000).map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (state >> 32) as usize
            })) {
                assert_eq!(column_row(k, w), (k % w, k / w), "k {k}, w {w}");
            }
            for v in [1, 2, 479, 480, 1 << 16] {
                for k in [v * w - 1, v * w, v * w + 1] {
                    assert_eq!(column_row(k, w), (k % w, k / w), "k {k}, w {w}");
                }
            }
        }
    }

    #[test]
    fn the_boundary_test_by_words_drops_what_the_window_test_drops() {
        // Random holes, every pixel an edge, radii below, at and above one word.
        let mut state = 12345u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        for (w, h, radius) in [(40, 30, 2), (23, 17, 0), (23, 17, 1), (64, 20, 3), (50, 40, 4), (37, 41, 9)] {
            let holes: Vec<u8> = (0..w * h).map(|_| u8::from(next() % 97 == 0)).collect();
            let mut edges = vec![1u8; w * h];
            let mut found: Vec<u32> = (0..(w * h) as u32).collect();
            remove_boundary(&mut edges, &mut found, &holes, w, h, radius);
            let expected: Vec<u32> = (0..w * h)
                .filter(|&k| {
                    let (u, v) = ((k % w) as i64, (k / w) as i64);
                    let r = radius as i64;
                    (-r..=r).all(|dv| {
                        (-r..=r).all(|du| {
                            let (uu, vv) = (u + du, v + dv);
                            (0..w as i64).contains(&uu)
                                && (0..h as i64).contains(&vv)
                                && holes[(vv * w as i64 + uu) as usize] == 0
                        })
                    })
                })
                .map(|k| k as u32)
                .collect();
            assert_eq!(found, expected, "{w} x {h}, radius {radius}");
            assert!(!found.is_empty() || radius > 4, "{w} x {h}, radius {radius}: some kept");
            assert!(edges.iter().enumerate().all(|(k, &e)| (e == 1) == found.binary_search(&(k as u32)).is_ok()));
        }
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
