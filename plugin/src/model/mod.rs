//! Stairway tracking and modeling (Delmerico et al. 2013, Section II-C and
//! Algorithm 2): detector observations plus camera poses in, one model per
//! stairway out.
//!
//! Each observation is moved into the map frame and joins the stairway whose
//! tracked centroid lies within [`ModelConfig::join_distance_m`], or starts a
//! new one. A stairway's edge points are aggregated on a voxel grid, and
//! every [`ModelConfig::refit_every`] observations it is refit: statistical
//! outlier removal, a RANSAC plane, the bounding box in the plane's
//! direction, the step edges in the cross-section, and a lattice fit of the
//! edges for the step height and depth ([`steps`]). A stairway is reported
//! once it has [`ModelConfig::min_observations`]; two that come to lie within
//! the join distance are merged.

mod extent;
mod fit;
pub mod outliers;
pub mod ransac;
mod stands;
pub mod steps;
mod tracker;
pub mod voxel;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::detect::EdgeObservation;
pub use extent::EdgeLengths;
use extent::Extent;
pub use fit::{fit_model, register_to_lattice, Floors};
use stands::{CameraStands, FloorTally};
pub use tracker::{StairwayTracker, TrackerState};
use voxel::VoxelGrid;

/// Parameters of tracking and modeling. Every field has a default; unknown keys are an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// An observation whose centroid lies this close to a stairway's joins it \[m\]. Default `2.0` (the paper's).
    pub join_distance_m: f64,
    /// Refit a stairway every this many observations. Default `5` (the paper's k).
    pub refit_every: usize,
    /// Observations before a stairway is reported. Default `3`: a false detection seen once never is.
    pub min_observations: usize,
    /// Voxel side of the aggregate \[m\]. Default `0.01`.
    pub voxel_m: f64,
    /// Statistical outlier removal: neighbours per voxel. Default `8`.
    pub outlier_neighbours: usize,
    /// Statistical outlier removal: standard deviations above the mean that make an outlier. Default `1.0`.
    pub outlier_std_ratio: f64,
    /// RANSAC: largest distance of an inlier from the plane \[m\]. Default `0.04`.
    pub ransac_threshold_m: f64,
    /// RANSAC: hypotheses. Default `200`.
    pub ransac_iterations: usize,
    /// Cross-section grid cell: points in touching cells are one edge \[m\]. Default `0.02`.
    pub cluster_cell_m: f64,
    /// An edge cluster needs at least this fraction of the points a full-width
    /// edge of the model would hold (width / voxel). Default `0.25`.
    pub edge_support_width_fraction: f64,
    /// An edge cluster needs at least this fraction of the aggregate's points. Default `0.01`.
    pub edge_support_aggregate_fraction: f64,
    /// An edge's position along the ascent is the densest stretch among its
    /// points within this of its front (see [`steps::front`]) \[m\]. Default `0.05`:
    /// wider than the sensor's spread of one nosing at 4 m, narrower than
    /// the shallowest step depth codes allow (0.22 m) by four times.
    pub nosing_window_m: f64,
    /// Register each observation to its stairway's current lattice along the
    /// direction of ascent before it joins the aggregate (see
    /// [`register_to_lattice`]). Default `true`.
    pub register_observations: bool,
    /// Edges lower than this above the floor are not step edges \[m\]. Default `0.05`:
    /// half the lowest riser building codes allow.
    pub min_edge_height_m: f64,
    /// A voxel of the aggregate that no observation of its stairway has hit
    /// for this many observations per point it holds is dropped at the next
    /// refit (see [`VoxelGrid::prune`]) \[observations\]. Default `100`. A
    /// stray of the sensor lands in a voxel of its own and is seldom hit
    /// again, while the flight's voxels are hit by frame after frame; without
    /// this the aggregate keeps growing with the strays of every frame. A
    /// voxel hit at least once per 100 observations stays, and one that a
    /// hundred points built up outlives its last hit by 10,000 observations.
    /// `0` keeps every voxel.
    pub prune_after_observations: usize,
    /// Refits whose parameters must agree before the model is converged. Default `3`.
    pub converge_refits: usize,
    /// Convergence: largest change of step height and depth over those refits \[m\]. Default `0.003`.
    pub converge_step_m: f64,
    /// Convergence: largest change of width \[m\]. Default `0.02`.
    pub converge_width_m: f64,
    /// Convergence: largest change of pitch \[deg\]. Default `0.5`.
    pub converge_pitch_deg: f64,
    /// A model whose risers are higher than this is no stairway and is not
    /// reported \[m\]. Default `0.30`: the steepest stairs people climb
    /// (ship's ladders, alternating-tread stairs) rise 0.25-0.30 m a step,
    /// while a lecture hall's riser bank or a loading platform rises 0.40 m
    /// or more. A frame that misses an edge sees two rises as one, which is
    /// why the detector's `max_rise_m` is higher; the model's lattice has them all.
    pub max_riser_m: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            join_distance_m: 2.0,
            refit_every: 5,
            min_observations: 3,
            voxel_m: 0.01,
            outlier_neighbours: 8,
            outlier_std_ratio: 1.0,
            ransac_threshold_m: 0.04,
            ransac_iterations: 200,
            cluster_cell_m: 0.02,
            edge_support_width_fraction: 0.25,
            edge_support_aggregate_fraction: 0.01,
            nosing_window_m: 0.05,
            register_observations: true,
            min_edge_height_m: 0.05,
            prune_after_observations: 100,
            converge_refits: 3,
            converge_step_m: 0.003,
            converge_width_m: 0.02,
            converge_pitch_deg: 0.5,
            max_riser_m: 0.30,
        }
    }
}

/// A model config value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("model config: {key} = {value} {reason}")]
pub struct ModelConfigError {
    /// The key.
    pub key: &'static str,
    /// The value.
    pub value: String,
    /// What is wrong.
    pub reason: &'static str,
}

impl ModelConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), ModelConfigError> {
        let bad = |key, value: &dyn std::fmt::Display, reason| {
            Err(ModelConfigError { key, value: value.to_string(), reason })
        };
        let positive = [
            ("join_distance_m", self.join_distance_m),
            ("voxel_m", self.voxel_m),
            ("ransac_threshold_m", self.ransac_threshold_m),
            ("cluster_cell_m", self.cluster_cell_m),
            ("nosing_window_m", self.nosing_window_m),
            ("outlier_std_ratio", self.outlier_std_ratio),
            ("max_riser_m", self.max_riser_m),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, &v, "must be a positive number");
            }
        }
        if self.voxel_m < 0.001 {
            return bad("voxel_m", &self.voxel_m, "must be at least 0.001");
        }
        for (key, v) in [("refit_every", self.refit_every), ("min_observations", self.min_observations)] {
            if v == 0 {
                return bad(key, &v, "must be at least 1");
            }
        }
        if self.outlier_neighbours == 0 || self.ransac_iterations == 0 {
            return bad("outlier_neighbours", &self.outlier_neighbours, "and ransac_iterations must be at least 1");
        }
        Ok(())
    }
}

/// Which estimate of step height and depth a model returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepEstimate {
    /// The least-squares fit of the whole lattice of edges (three or more edges).
    Lattice,
    /// The paper's mean of adjacent differences (only two edges).
    Differences,
}

/// Observations whose longest edges must agree (lie within 2.5 cm) for
/// their lengths to give the width; where fewer do, the aggregate's extent
/// does. Once both sides of the flight have been seen
/// ([`Seen::sides`]), the lengths of the edges seen whole give it
/// ([`WidthSource::WholeEdges`]); until then any frame's longest edge
/// does, a lower bound.
pub const MIN_WIDTH_OBSERVATIONS: u64 = 5;

/// Where a model's width comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WidthSource {
    /// The aggregate's extent across the flight (the widest edges, 2nd to 98th percentile).
    #[default]
    Aggregate,
    /// The most common length of each observation's longest edge, where at
    /// least [`MIN_WIDTH_OBSERVATIONS`] agree (see [`EdgeLengths::mode_agreed_by`]).
    EdgeLengths,
    /// The most common length of the edges seen whole, both ends observed:
    /// used once both sides of the flight have been seen.
    WholeEdges,
}

/// How much of a flight was seen, over its observations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Seen {
    /// The floor before the first riser was seen.
    pub foot: bool,
    /// A landing or floor beyond the last nosing was seen: the flight ends there.
    pub head: bool,
    /// How many of the flight's two side ends were observed, not cut off (0, 1 or 2).
    pub sides: u8,
}

impl Seen {
    /// A flight seen whole: foot, head and both sides.
    pub const WHOLE: Seen = Seen { foot: true, head: true, sides: 2 };

    /// [`Seen::WHOLE`], for serde defaults: an entry that does not say what
    /// was seen is taken at its word, as surveyed.
    pub fn whole() -> Seen {
        Seen::WHOLE
    }
}

/// Where a flight was seen from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeenFrom {
    /// From its foot's floor, looking up the flight.
    #[default]
    Below,
    /// From its head's floor, looking down the flight.
    Above,
    /// From both.
    Both,
}

impl SeenFrom {
    /// Its name as the report and the messages spell it: `below`, `above` or `both`.
    pub fn name(self) -> &'static str {
        match self {
            SeenFrom::Below => "below",
            SeenFrom::Above => "above",
            SeenFrom::Both => "both",
        }
    }

    /// Both ends' evidence together.
    pub fn and(self, other: SeenFrom) -> SeenFrom {
        if self == other {
            self
        } else {
            SeenFrom::Both
        }
    }
}

/// Observations that must agree before a side, the foot or the head counts
/// as seen: one frame's misreading (a dropout taken for a gap) is not enough.
pub const MIN_SEEN_OBSERVATIONS: u32 = 3;

/// Standard errors of a model's parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StdErrors {
    /// Step height \[m\].
    #[serde(deserialize_with = "crate::nan_if_null")]
    pub step_height_m: f64,
    /// Step depth \[m\].
    #[serde(deserialize_with = "crate::nan_if_null")]
    pub step_depth_m: f64,
    /// Width \[m\].
    #[serde(deserialize_with = "crate::nan_if_null")]
    pub width_m: f64,
    /// Pitch \[deg\].
    #[serde(deserialize_with = "crate::nan_if_null")]
    pub pitch_deg: f64,
}

/// A stairway: the inclined plane in its bounding box, with its steps, in the map frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StairwayModel {
    /// Stable id.
    pub id: usize,
    /// Observations aggregated.
    pub observations: usize,
    /// Centre of the flight: midway between the first and last edge, centred across \[m\].
    pub centroid_m: [f64; 3],
    /// The bounding box: vertical rise H = steps x h, width W, horizontal run D = (steps - 1) x d.
    pub size_m: BoxSize,
    /// Direction of ascent in the map's XY plane \[rad\].
    pub yaw_rad: f64,
    /// Pitch of the flight \[deg\].
    pub pitch_deg: f64,
    /// Step height h \[m\].
    pub step_height_m: f64,
    /// Step depth d \[m\].
    pub step_depth_m: f64,
    /// Steps: the highest edge's index on the lattice, counted from the floor.
    pub step_count: u32,
    /// Foot of the flight, on the lower floor \[m\].
    pub bottom_m: [f64; 3],
    /// Head of the flight, at the last edge on the upper floor \[m\].
    pub top_m: [f64; 3],
    /// The edge plane, upward normal.
    pub plane_normal: [f64; 3],
    /// The step edges, lowest first, each `[one end, other end]` \[m\].
    pub edges_m: Vec<[[f64; 3]; 2]>,
    /// Which estimate h and d are.
    pub estimate: StepEstimate,
    /// The paper's estimate (mean adjacent differences), for comparison `[h, d]` \[m\].
    pub differences_m: Option<[f64; 2]>,
    /// Standard errors.
    pub std_error: StdErrors,
    /// The parameters have been stable over the last refits.
    pub converged: bool,
    /// Where the width comes from.
    #[serde(default)]
    pub width_source: WidthSource,
    /// How much of the flight was seen. Where both sides were, `size_m.width`
    /// is the observed width; otherwise it is a lower bound. Where the head
    /// was not, the flight may go on beyond `step_count`.
    #[serde(default)]
    pub seen: Seen,
    /// Where the flight was seen from: below (the robot at its foot), above
    /// (at its head), or both.
    #[serde(default)]
    pub seen_from: SeenFrom,
    /// Voxels in the aggregate.
    pub voxels: usize,
    /// Voxels left after outlier removal and RANSAC.
    pub inliers: usize,
}

impl StairwayModel {
    /// Whether `p` (map frame) lies over the flight: between its foot and
    /// its head along the ascent (with a margin; beyond an end that was not
    /// seen, as far as the flight may go on), within half its width and the
    /// margin across, and within half a metre of its nosing line, carried
    /// on at its pitch, in height. The part of a long flight that one end
    /// shows joins the model of the part the other end showed this way,
    /// though their centroids lie farther apart than the join distance.
    pub fn over_flight(&self, p: &Point3<f64>) -> bool {
        const MARGIN_M: f64 = 0.3;
        let (c, s) = (self.yaw_rad.cos(), self.yaw_rad.sin());
        let [bx, by, bz] = self.bottom_m;
        let run = (self.top_m[0] - bx) * c + (self.top_m[1] - by) * s;
        let (along, across) = ((p.x - bx) * c + (p.y - by) * s, -(p.x - bx) * s + (p.y - by) * c);
        let from = if self.seen.foot { -MARGIN_M } else { f64::NEG_INFINITY };
        let to = if self.seen.head { run + MARGIN_M } else { f64::INFINITY };
        let slope = self.pitch_deg.to_radians().tan();
        let z = bz + self.step_height_m + along * slope;
        run.is_finite()
            && run > 0.0
            && slope.is_finite()
            && (from..=to).contains(&along)
            && across.abs() <= self.size_m.width / 2.0 + MARGIN_M
            && (p.z - z).abs() <= 0.5
    }

    /// How high `p` stands over the plane of the nosings, measured
    /// vertically \[m\]: positive on the side the treads face, negative
    /// under the flight. The plane rises at the pitch through the centroid,
    /// which lies on the nosings' lattice whatever the floors and the count.
    pub fn height_over_nosings(&self, p: &Point3<f64>) -> f64 {
        let (c, s) = (self.yaw_rad.cos(), self.yaw_rad.sin());
        let [cx, cy, cz] = self.centroid_m;
        let along = (p.x - cx) * c + (p.y - cy) * s;
        p.z - (cz + along * self.pitch_deg.to_radians().tan())
    }

    /// Width W \[m\].
    pub fn width_m(&self) -> f64 {
        self.size_m.width
    }

    /// Its step height, step depth, width and pitch.
    pub fn parameters(&self) -> Parameters {
        Parameters {
            step_height_m: self.step_height_m,
            step_depth_m: self.step_depth_m,
            width_m: self.width_m(),
            pitch_deg: self.pitch_deg,
        }
    }
}

/// A flight's bounding box \[m\].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BoxSize {
    /// Vertical: the rise, steps x h.
    pub height: f64,
    /// Across the flight: its width W.
    pub width: f64,
    /// Along the flight: the run, (steps - 1) x d.
    pub depth: f64,
}

/// The four parameters of Table I.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameters {
    /// Step height h \[m\].
    pub step_height_m: f64,
    /// Step depth d \[m\].
    pub step_depth_m: f64,
    /// Width W \[m\].
    pub width_m: f64,
    /// Pitch P \[deg\].
    pub pitch_deg: f64,
}

/// One tracked stairway.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Stairway {
    id: usize,
    grid: VoxelGrid,
    observations: usize,
    since_refit: usize,
    centroid_sum: Vector3<f64>,
    /// The robot's floor summed over the observations from below, and from above.
    floor_sum: f64,
    #[serde(default)]
    head_sum: f64,
    /// Observations made from above the flight (the robot at its head).
    #[serde(default)]
    above: usize,
    /// The floors the robot stood on for the observations from below, and from above
    /// (empty in a state stored before they were kept: the sums above stand in).
    #[serde(default)]
    feet: FloorTally,
    #[serde(default)]
    heads: FloorTally,
    /// Where the camera stood for the observations.
    #[serde(default)]
    stands: CameraStands,
    /// The latest refit found the camera mostly under the flight's nosings.
    #[serde(default)]
    seen_from_under: bool,
    model: Option<StairwayModel>,
    history: Vec<Parameters>,
    #[serde(default)]
    lengths: EdgeLengths,
    #[serde(default)]
    extent: Extent,
}

impl Stairway {
    fn new(id: usize, voxel_m: f64) -> Self {
        Self {
            id,
            grid: VoxelGrid::new(voxel_m),
            observations: 0,
            since_refit: 0,
            centroid_sum: Vector3::zeros(),
            floor_sum: 0.0,
            head_sum: 0.0,
            above: 0,
            feet: FloorTally::default(),
            heads: FloorTally::default(),
            stands: CameraStands::default(),
            seen_from_under: false,
            model: None,
            history: Vec::new(),
            lengths: EdgeLengths::default(),
            extent: Extent::default(),
        }
    }

    /// Stable id.
    pub fn id(&self) -> usize {
        self.id
    }

    /// Observations so far.
    pub fn observations(&self) -> usize {
        self.observations
    }

    /// The aggregate.
    pub fn grid(&self) -> &VoxelGrid {
        &self.grid
    }

    /// The longest edge of each observation.
    pub fn edge_lengths(&self) -> &EdgeLengths {
        &self.lengths
    }

    /// The latest model, if a refit has succeeded.
    pub fn model(&self) -> Option<&StairwayModel> {
        self.model.as_ref()
    }

    /// Where observations of this stairway are centred: the model's centroid, else their mean \[m\].
    pub fn tracked_centroid(&self) -> Point3<f64> {
        match &self.model {
            Some(m) => Point3::from(m.centroid_m),
            None => Point3::from(self.centroid_sum / self.observations.max(1) as f64),
        }
    }

    /// The floor the robot stood on for its observations from below (at the
    /// foot) and from above (at the head), each the one nearest the flight
    /// that a share of them were made from ([`FloorTally::nearest_floor`]). Both on
    /// one floor (less than `min_rise_m` apart) cannot be: a flight's head
    /// stands a riser or more above its foot, so the fewer observations, one
    /// stray detection at the robot's floor height, taken for the other end,
    /// are not counted as having seen an end.
    fn vantages(&self, min_rise_m: f64) -> (Option<f64>, Option<f64>) {
        let below = self.observations.saturating_sub(self.above);
        let mean = |sum: f64, n: usize| (n > 0).then(|| sum / n as f64);
        let foot = self.feet.nearest_floor(true).or_else(|| mean(self.floor_sum, below));
        let head = self.heads.nearest_floor(false).or_else(|| mean(self.head_sum, self.above));
        match (foot, head) {
            (Some(f), Some(h)) if h - f < min_rise_m => {
                if self.above > below {
                    (None, head)
                } else {
                    (foot, None)
                }
            }
            ends => ends,
        }
    }

    /// The floors at the foot and the head, as the observations know them:
    /// the robot's own floor below and above ([`Self::vantages`]), else a
    /// floor seen beyond the lowest nosing by enough observations from above.
    fn floors(&self, min_rise_m: f64) -> Floors {
        let (foot, head) = self.vantages(min_rise_m);
        Floors { foot: foot.or_else(|| self.extent.foot_below()), head }
    }

    /// Where the flight was seen from ([`Self::vantages`]).
    fn seen_from(&self, min_rise_m: f64) -> SeenFrom {
        match self.vantages(min_rise_m) {
            (Some(_), Some(_)) => SeenFrom::Both,
            (None, Some(_)) => SeenFrom::Above,
            _ => SeenFrom::Below,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64Mcg;

    /// A tracked stairway of `below` observations from the floor at `foot` and `above` from the floor at `head`.
    fn seen_by(below: usize, foot: f64, above: usize, head: f64) -> Stairway {
        let mut s = Stairway::new(0, 0.01);
        s.observations = below + above;
        s.above = above;
        s.floor_sum = foot * below as f64;
        s.head_sum = head * above as f64;
        s
    }

    #[test]
    fn one_floor_is_not_both_ends_of_a_flight() {
        // Looked down on from a floor 0.59 m up, with one detection of 99 made a centimetre over
        // that floor (the head's nosing and its neighbours) and so taken for one from the foot.
        let from_head = seen_by(1, 0.59, 98, 0.59);
        assert_eq!(from_head.vantages(0.05), (None, Some(0.59)));
        assert_eq!(from_head.seen_from(0.05), SeenFrom::Above);
        // Seen from its foot, with one stray detection just under the floor.
        let from_foot = seen_by(40, 0.0, 1, 0.0);
        assert_eq!(from_foot.vantages(0.05), (Some(0.0), None));
        assert_eq!(from_foot.seen_from(0.05), SeenFrom::Below);
        // Seen from both floors, 1.4 m apart: both ends.
        let both = seen_by(30, 0.0, 20, 1.4);
        assert_eq!(both.vantages(0.05), (Some(0.0), Some(1.4)));
        assert_eq!(both.seen_from(0.05), SeenFrom::Both);
    }

    /// Nosing points of a flight rising along `yaw` from a foot at `(x, y)` on the floor at `floor`.
    fn flight(foot: [f64; 2], yaw: f64, floor: f64, (h, d, w, n): (f64, f64, f64, usize), seed: u64) -> VoxelGrid {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let noise = Normal::new(0.0, 0.004).unwrap();
        let (a, e) = (Vector3::new(yaw.cos(), yaw.sin(), 0.0), Vector3::new(-yaw.sin(), yaw.cos(), 0.0));
        let mut grid = VoxelGrid::new(0.01);
        let points: Vec<Point3<f64>> = (0..n)
            .flat_map(|k| (0..3000).map(move |_| k))
            .map(|k| {
                let (s, z, t) = (k as f64 * d, floor + (k + 1) as f64 * h, rng.random_range(-w / 2.0..w / 2.0));
                let p = Vector3::new(foot[0], foot[1], 0.0) + a * s + e * t + Vector3::z() * z;
                Point3::from(p + Vector3::new(noise.sample(&mut rng), noise.sample(&mut rng), noise.sample(&mut rng)))
            })
            .collect();
        grid.insert(points);
        grid
    }

    /// An observation of bare points: their plane, no lines, nothing surveyed.
    pub(super) fn of_points(points: Vec<Point3<f64>>) -> EdgeObservation {
        let plane = crate::detect::Plane::fit(&points).unwrap();
        EdgeObservation {
            points_in_camera: points,
            lines: Vec::new(),
            plane,
            pitch_rad: 0.0,
            bbox_px: [0.0; 4],
            head_in_camera: None,
            foot_in_camera: None,
        }
    }

    /// A camera 2 m back from the origin along -x, 0.5 m up: before the foot of every flight
    /// the tests below put at or beyond the origin.
    fn standing_back() -> Isometry3<f64> {
        Isometry3::translation(-2.0, 0.0, 0.5)
    }

    /// An observation of `points` (in the map) by the camera at `map_from_camera`.
    fn seen_from(points: Vec<Point3<f64>>, map_from_camera: &Isometry3<f64>) -> EdgeObservation {
        of_points(points.into_iter().map(|p| map_from_camera.inverse_transform_point(&p)).collect())
    }

    #[test]
    fn edges_that_fit_a_flight_only_with_the_camera_under_it_are_no_stairway() {
        let (h, d) = (0.18, 0.28);
        let points: Vec<Point3<f64>> =
            flight([0.0, 0.0], 0.0, 0.0, (h, d, 1.0, 6), 5).centroids().into_iter().map(|(_, p)| p).collect();
        // Past the top (x 1.4 m) at 0.5 m, the camera is under the nosings' plane: shelves whose
        // higher boards stand out further look so, and a flight's treads never do.
        let under = Isometry3::translation(4.0, 0.0, 0.5);
        let mut tracker = StairwayTracker::new(ModelConfig::default()).unwrap();
        for _ in 0..10 {
            tracker.observe(&seen_from(points.clone(), &under), &under, 0.0);
        }
        tracker.refit_all();
        let model = tracker.tracked()[0].model().expect("the edges are modelled");
        assert!(model.height_over_nosings(&Point3::new(4.0, 0.0, 0.5)) < -2.0);
        assert!(tracker.stairways().is_empty(), "tracked, not reported");
        // The same edges from before the foot, and from the head (1.08 m up, 0.3 m past the top
        // nosing, within 0.5 / tan(pitch) = 0.78 m of it): a stairway.
        for camera in [standing_back(), Isometry3::translation(1.7, 0.0, 1.08 + 0.5)] {
            let mut tracker = StairwayTracker::new(ModelConfig::default()).unwrap();
            for _ in 0..10 {
                tracker.observe(&seen_from(points.clone(), &camera), &camera, 0.0);
            }
            tracker.refit_all();
            assert_eq!(tracker.stairways().len(), 1, "seen from {:?}", camera.translation);
        }
    }

    #[test]
    fn an_observation_shifted_along_the_ascent_is_moved_back_onto_the_lattice() {
        let yaw = 0.4f64;
        let grid = flight([1.0, -2.0], yaw, 0.0, (0.17, 0.28, 1.0, 6), 3);
        let model = fit_model(&grid, 0.0, &ModelConfig::default(), 1).expect("a model");
        let ascent = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        // One frame's points of the same flight, 4 cm off along the ascent.
        let one = flight([1.0, -2.0], yaw, 0.0, (0.17, 0.28, 1.0, 6), 9).centroids();
        let mut points: Vec<Point3<f64>> = one.iter().map(|(_, p)| p + ascent * 0.04).collect();
        let moved: Vec<Point3<f64>> = points.clone();
        let shift = register_to_lattice(&model, 0.0, &mut points, 0.05).expect("a shift");
        assert!((shift - 0.04).abs() < 0.005, "shift {shift}");
        assert!(((moved[0] - points[0]) - ascent * shift).norm() < 1e-3, "moved along the model's ascent");
        // A model no flight could have (as a corrupt stored state might hold) registers nothing.
        for broken in [
            StairwayModel { step_count: u32::MAX, ..model.clone() },
            StairwayModel { yaw_rad: f64::NAN, ..model.clone() },
            StairwayModel { step_depth_m: f64::INFINITY, ..model.clone() },
        ] {
            let mut points: Vec<Point3<f64>> = one.iter().map(|(_, p)| p + ascent * 0.04).collect();
            assert_eq!(register_to_lattice(&broken, 0.0, &mut points, 0.05), None);
        }
        // Half a step off is ambiguous: nothing moves.
        let mut points: Vec<Point3<f64>> = one.iter().map(|(_, p)| p + ascent * 0.14).collect();
        let before = points.clone();
        assert_eq!(register_to_lattice(&model, 0.0, &mut points, 0.05), None);
        assert_eq!(points, before);
    }

    #[test]
    fn the_box_the_steps_and_the_ends_of_a_known_flight() {
        let (h, d, w, n) = (0.18, 0.28, 1.1, 9);
        let yaw = 2.0f64;
        let grid = flight([3.0, -1.0], yaw, 2.5, (h, d, w, n), 4);
        let m = fit_model(&grid, 2.5, &ModelConfig::default(), 1).expect("a model");
        assert_eq!(m.estimate, StepEstimate::Lattice);
        assert_eq!(m.step_count, n as u32);
        assert!((m.step_height_m - h).abs() < 0.002 && (m.step_depth_m - d).abs() < 0.002, "{m:?}");
        assert!((m.width_m() - w).abs() < 0.03, "width {}", m.width_m());
        assert!((m.pitch_deg - (h / d).atan().to_degrees()).abs() < 0.3);
        assert!((m.yaw_rad - yaw).sin().abs() < 0.01 && (m.yaw_rad - yaw).cos() > 0.0, "yaw {}", m.yaw_rad);
        let expect = |v: [f64; 3], e: [f64; 3], what: &str| {
            let gap = (Point3::from(v) - Point3::from(e)).norm();
            assert!(gap < 0.03, "{what}: {v:?} vs {e:?}");
        };
        let (a, top) = ([yaw.cos(), yaw.sin()], n as f64 * h);
        let run = (n - 1) as f64 * d;
        expect(m.bottom_m, [3.0, -1.0, 2.5], "bottom");
        expect(m.top_m, [3.0 + a[0] * run, -1.0 + a[1] * run, 2.5 + top], "top");
        let mid = [3.0 + a[0] * run / 2.0, -1.0 + a[1] * run / 2.0, 2.5 + (h + top) / 2.0];
        expect(m.centroid_m, mid, "centroid");
        let size = [m.size_m.height, m.size_m.width, m.size_m.depth];
        for (got, want) in size.iter().zip([top, w, run]) {
            assert!((got - want).abs() < 0.03, "size {:?}", m.size_m);
        }
        assert!(m.std_error.step_height_m < 0.002 && m.std_error.pitch_deg < 0.5);
    }

    #[test]
    fn the_aggregate_stops_growing_with_fresh_strays_and_keeps_its_flight() {
        // Each observation: the flight with fresh noise, and 20 strays
        // scattered through the space around it, new ones every time.
        let observation = |n: u64| {
            let mut rng = Pcg64Mcg::seed_from_u64(1000 + n);
            let mut points: Vec<Point3<f64>> =
                flight([0.0, 0.0], 0.3, 0.0, (0.18, 0.28, 1.0, 6), n).centroids().into_iter().map(|(_, p)| p).collect();
            points.extend((0..20).map(|_| {
                Point3::new(rng.random_range(-1.0..3.0), rng.random_range(-2.0..2.0), rng.random_range(0.1..1.5))
            }));
            seen_from(points, &standing_back())
        };
        let run = |prune_after_observations: usize| {
            let config = ModelConfig { prune_after_observations, ..ModelConfig::default() };
            let mut tracker = StairwayTracker::new(config).unwrap();
            let mut sizes = Vec::new();
            for n in 1..=400 {
                tracker.observe(&observation(n), &standing_back(), 0.0);
                if n % 200 == 0 {
                    sizes.push(tracker.tracked()[0].grid().len());
                }
            }
            (sizes, tracker.stairways().first().map(|m| (m.step_height_m, m.step_depth_m)))
        };
        let (kept, _) = run(0);
        let (pruned, model) = run(10);
        assert!(kept[1] as f64 > 1.3 * kept[0] as f64, "without pruning the strays pile up: {kept:?}");
        assert!((pruned[1] as f64) < 1.05 * pruned[0] as f64, "with pruning the aggregate levels off: {pruned:?}");
        let (h, d) = model.expect("a model");
        assert!((h - 0.18).abs() < 0.005 && (d - 0.28).abs() < 0.005, "h {h} d {d}");
    }

    #[test]
    fn a_refit_on_two_edges_off_the_lattice_keeps_the_lattice_fit() {
        // Six edges seen ten times, then only the first and the third, while the aggregate
        // forgets the others (pruned after one batch per point they hold): their difference is
        // two steps deep and high, off the lattice.
        let config = ModelConfig { prune_after_observations: 1, ..ModelConfig::default() };
        let mut tracker = StairwayTracker::new(config.clone()).unwrap();
        let camera = standing_back();
        let edges = |n: usize, seed: u64, skip_second: bool| {
            let grid = flight([0.0, 0.0], 0.0, 0.0, (0.18, 0.28, 1.0, n), seed);
            let points = grid.centroids().into_iter().map(|(_, p)| p);
            seen_from(points.filter(|p| !skip_second || (p.z - 0.36).abs() > 0.05).collect(), &camera)
        };
        for k in 0..10 {
            tracker.observe(&edges(6, k, false), &camera, 0.0);
        }
        let lattice = tracker.stairways()[0].clone();
        assert_eq!((lattice.estimate, lattice.step_count), (StepEstimate::Lattice, 6));
        for k in 0..300 {
            tracker.observe(&edges(3, 100 + k, true), &camera, 0.0);
        }
        tracker.refit_all();
        let s = &tracker.tracked()[0];
        let alone = fit::fit_model(&s.grid, s.floors(config.min_edge_height_m), &config, 0).expect("two edges");
        assert_eq!(alone.estimate, StepEstimate::Differences, "the aggregate holds two edges");
        assert!((alone.step_depth_m - 0.56).abs() < 0.02, "two steps apart: {}", alone.step_depth_m);
        let kept = tracker.stairways()[0];
        assert_eq!((kept.estimate, kept.step_count, kept.observations), (StepEstimate::Lattice, 6, 310));
        assert!((kept.step_height_m - 0.18).abs() < 0.005 && kept.std_error.step_height_m.is_finite());
    }

    #[test]
    fn the_tracker_separates_two_flights_and_forgets_a_lone_detection() {
        let mut tracker = StairwayTracker::new(ModelConfig::default()).unwrap();
        let camera = standing_back();
        let as_observation = |grid: &VoxelGrid| {
            let points: Vec<Point3<f64>> = grid.centroids().into_iter().map(|(_, p)| p).collect();
            seen_from(points, &camera)
        };
        let a = as_observation(&flight([0.0, 0.0], 0.0, 0.0, (0.18, 0.28, 1.0, 6), 1));
        let b = as_observation(&flight([10.0, 5.0], 1.5, 0.0, (0.2, 0.25, 0.9, 5), 2));
        let stray = as_observation(&flight([-8.0, 3.0], 0.5, 0.0, (0.15, 0.3, 1.0, 4), 3));
        tracker.observe(&stray, &camera, 0.0);
        for _ in 0..20 {
            tracker.observe(&a, &camera, 0.0);
            tracker.observe(&b, &camera, 0.0);
        }
        tracker.refit_all();
        let models = tracker.stairways();
        assert_eq!(models.len(), 2, "{} models", models.len());
        // Four refits of the same aggregate agree: converged.
        assert!(models.iter().all(|m| m.observations == 20 && m.converged));
        assert_eq!(tracker.tracked().len(), 3, "the lone detection is tracked but not reported");
    }
}
