//! The paper's evaluation (Table I and Fig. 5) on simulated stairways:
//! detection, tracking and modeling against each scene's ground truth.

pub mod families;

use std::path::Path;

use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::Serialize;
use stairway_plugin::{
    DepthImage, DetectorConfig, ModelConfig, PinholeCamera, Seen, StairEdgeDetector, StairwayModel, StairwayTracker,
};

use stairway_sim::building::{self, Building, StairTruth};
use stairway_sim::visibility::{EdgeVisibility, StairInView};
use stairway_sim::{SimConfig, SimScratch, Simulation};

/// What a run of the pipeline over a simulation gave.
#[derive(Clone, Debug)]
pub struct SequenceResult {
    /// Frames read.
    pub frames: usize,
    /// Frames with a detection.
    pub detections: usize,
    /// Frames that qualify, and of those the frames with a detection.
    pub qualifying: Qualifying,
    /// The reported models.
    pub models: Vec<StairwayModel>,
    /// Per refit of the stairway with the most observations: observations and its figures.
    pub convergence: Vec<(usize, Figures)>,
}

/// Runs detection, tracking and modeling over every [`FRAME_STRIDE`]-th
/// frame of `sim`, with the camera pose from odometry (drift on) when
/// `odometry`, else the true one, on at most `max_observations` detections
/// (see [`run_frames`]).
pub fn run_sequence(
    sim: &Simulation,
    detector: &DetectorConfig,
    model: &ModelConfig,
    max_observations: usize,
    odometry: bool,
) -> anyhow::Result<SequenceResult> {
    run_frames(
        sim_frames(sim, FRAME_STRIDE, odometry),
        &sim.config().camera,
        sim.floor_z(),
        detector,
        model,
        max_observations,
    )
}

/// Every `stride`-th frame of `sim` with what its truth shows, posed by
/// odometry when `odometry`, else truly.
pub fn sim_frames(
    sim: &Simulation,
    stride: usize,
    odometry: bool,
) -> impl Iterator<Item = anyhow::Result<EvalFrame>> + '_ {
    let mut scratch = SimScratch::default();
    let camera = sim.config().camera;
    let visibility = EdgeVisibility::default();
    (0..sim.len()).step_by(stride.max(1)).map_while(move |k| {
        let frame = sim.frame(k, &mut scratch)?;
        let view = visibility.in_view(sim.truth(), &camera, &frame.map_from_camera, scratch.ideal(), &frame.depth);
        let pose = if odometry { frame.odom_from_camera } else { frame.map_from_camera };
        let qualifies = view.iter().any(StairInView::qualifies);
        Some(Ok(EvalFrame { depth: frame.depth, map_from_camera: pose, qualifies }))
    })
}

/// Frames whose truth says they show a flight well enough to be detected
/// ([`EvalFrame::qualifies`]), and of those the frames with a detection.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Qualifying {
    /// Frames that qualify.
    pub frames: usize,
    /// Of those, the frames with a detection.
    pub detected: usize,
}

impl Qualifying {
    /// The counts of `cases` together.
    pub fn of(cases: &[Case]) -> Self {
        let frames = cases.iter().map(|c| c.qualifying.frames).sum();
        Self { frames, detected: cases.iter().map(|c| c.qualifying.detected).sum() }
    }

    /// The share of qualifying frames with a detection, if any qualify.
    pub fn rate(&self) -> Option<f64> {
        (self.frames > 0).then(|| self.detected as f64 / self.frames as f64)
    }
}

/// One frame for [`run_frames`].
#[derive(Clone, Debug)]
pub struct EvalFrame {
    /// The depth image.
    pub depth: DepthImage,
    /// The camera pose the pipeline gets.
    pub map_from_camera: Isometry3<f64>,
    /// Whether the scene's truth says the frame shows a flight well enough
    /// to be detected ([`StairInView::qualifies`]); false where no truth says so.
    pub qualifies: bool,
}

impl EvalFrame {
    /// A recorded frame, with no truth of what it shows.
    pub fn recorded(depth: DepthImage, map_from_camera: Isometry3<f64>) -> Self {
        Self { depth, map_from_camera, qualifies: false }
    }
}

/// Runs detection, tracking and modeling over depth frames with their
/// camera poses (`map_from_camera`), the robot on the floor at `floor_z`.
/// When the frames hold more than `max_observations` detections, the
/// tracker gets that many of them, evenly spaced over the sequence (as a
/// robot passing by at a lower frame rate would), so that a sweep's first
/// seconds do not stand for the whole.
pub fn run_frames(
    frames: impl Iterator<Item = anyhow::Result<EvalFrame>>,
    camera: &PinholeCamera,
    floor_z: f64,
    detector: &DetectorConfig,
    model: &ModelConfig,
    max_observations: usize,
) -> anyhow::Result<SequenceResult> {
    let mut det = StairEdgeDetector::new(detector.clone())?;
    let mut tracker = StairwayTracker::new(model.clone())?;
    let mut count = 0;
    let mut qualifying = Qualifying::default();
    let mut observed = Vec::new();
    for frame in frames {
        let EvalFrame { depth, map_from_camera: pose, qualifies } = frame?;
        count += 1;
        let up = pose.rotation.inverse() * nalgebra::Vector3::z();
        let observation = det.detect(&depth, camera, Some(up))?;
        if qualifies {
            qualifying.frames += 1;
            qualifying.detected += usize::from(observation.is_some());
        }
        if let Some(observation) = observation {
            observed.push((observation, pose));
        }
    }
    let detections = observed.len();
    let keep = max_observations.min(detections);
    let mut convergence = Vec::new();
    for j in 0..keep {
        let (observation, pose) = &observed[j * detections / keep.max(1)];
        tracker.observe(observation, pose, floor_z);
        if let Some(m) = tracker.stairways().into_iter().max_by_key(|m| m.observations) {
            let entry = (m.observations, Figures::of_model(m));
            if convergence.last().is_none_or(|(n, _): &(usize, Figures)| *n != entry.0) {
                convergence.push(entry);
            }
        }
    }
    tracker.refit_all();
    let models = tracker.stairways().into_iter().cloned().collect();
    Ok(SequenceResult { frames: count, detections, qualifying, models, convergence })
}

/// A flight's four figures of Table I: step height, step depth and width
/// (m) and pitch (deg). In JSON it is the array `[h, d, W, P]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
#[serde(into = "[f64; 4]")]
pub struct Figures {
    /// Step height (m).
    pub step_height_m: f64,
    /// Step depth (m).
    pub step_depth_m: f64,
    /// Width (m).
    pub width_m: f64,
    /// Pitch (deg).
    pub pitch_deg: f64,
}

impl Figures {
    /// A model's figures.
    pub fn of_model(m: &StairwayModel) -> Self {
        Self {
            step_height_m: m.step_height_m,
            step_depth_m: m.step_depth_m,
            width_m: m.width_m(),
            pitch_deg: m.pitch_deg,
        }
    }

    /// A flight's true figures.
    pub fn of_truth(t: &StairTruth) -> Self {
        Self {
            step_height_m: t.step_height_m,
            step_depth_m: t.step_depth_m,
            width_m: t.width_m,
            pitch_deg: t.pitch_deg,
        }
    }

    /// The figures in Table I's column order, for tables and plots.
    pub fn columns(self) -> [f64; 4] {
        [self.step_height_m, self.step_depth_m, self.width_m, self.pitch_deg]
    }

    /// `f` of each figure.
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        self.zip(self, |a, _| f(a))
    }

    /// `f` of each figure with the same figure of `other`.
    pub fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        Self {
            step_height_m: f(self.step_height_m, other.step_height_m),
            step_depth_m: f(self.step_depth_m, other.step_depth_m),
            width_m: f(self.width_m, other.width_m),
            pitch_deg: f(self.pitch_deg, other.pitch_deg),
        }
    }
}

impl From<Figures> for [f64; 4] {
    fn from(f: Figures) -> Self {
        f.columns()
    }
}

/// One evaluated stairway: estimate against truth.
#[derive(Clone, Debug, Serialize)]
pub struct Case {
    /// Its name.
    pub name: String,
    /// Observations used.
    pub observations: usize,
    /// The estimate, if a model came out.
    pub estimate: Option<Figures>,
    /// The truth.
    pub truth: Figures,
    /// Models reported in the sequence.
    pub models: usize,
    /// Steps modeled, if a model came out.
    pub step_count: Option<u32>,
    /// Steps of the truth.
    pub truth_step_count: u32,
    /// What the model saw of the flight, if a model came out.
    pub seen: Option<Seen>,
    /// Frames read, and frames with a detection.
    pub frames: usize,
    /// Frames with a detection.
    pub detections: usize,
    /// Frames that qualify, and of those the frames with a detection.
    pub qualifying: Qualifying,
    /// Convergence of the main model: observations and its figures.
    #[serde(skip)]
    pub convergence: Vec<(usize, Figures)>,
}

impl Case {
    /// Absolute errors, if there is an estimate.
    pub fn errors(&self) -> Option<Figures> {
        self.estimate.map(|e| e.zip(self.truth, |a, b| (a - b).abs()))
    }
}

/// Evaluates the flight `truth` against a run's models: the model nearest its centroid.
pub fn evaluate(name: &str, result: &SequenceResult, truth: &StairTruth) -> Case {
    let centre = nalgebra::Point3::from(truth.centroid_m);
    let model = result.models.iter().min_by(|a, b| {
        let da = (nalgebra::Point3::from(a.centroid_m) - centre).norm();
        let db = (nalgebra::Point3::from(b.centroid_m) - centre).norm();
        da.total_cmp(&db)
    });
    Case {
        name: name.to_string(),
        observations: model.map_or(0, |m| m.observations),
        estimate: model.map(Figures::of_model),
        truth: Figures::of_truth(truth),
        models: result.models.len(),
        step_count: model.map(|m| m.step_count),
        truth_step_count: truth.step_count,
        seen: model.map(|m| m.seen),
        frames: result.frames,
        detections: result.detections,
        qualifying: result.qualifying,
        convergence: result.convergence.clone(),
    }
}

/// A set's figures for `stairway eval --json`: the mean absolute errors
/// (width over the cases whose two sides were both seen, when any case
/// says what it saw), `width_cases`, `step_count_exact` over the cases
/// whose head was seen, `step_count_exact_whole` over those whose foot and
/// head both were, and `step_count_over`: the cases counted more steps than
/// they have.
pub fn set_summary(cases: &[Case]) -> Option<serde_json::Value> {
    let (mean, _) = summary(cases)?;
    let both_sides: Vec<Case> = cases.iter().filter(|c| c.seen.is_some_and(|s| s.sides == 2)).cloned().collect();
    let width = summary(&both_sides).map(|(m, _)| m.width_m);
    let headed: Vec<&Case> = cases.iter().filter(|c| c.seen.is_some_and(|s| s.head)).collect();
    let exact = headed.iter().filter(|c| c.step_count == Some(c.truth_step_count)).count();
    // Seen from its head, a flight's far end is its foot: the count is whole only where both were seen.
    let whole: Vec<&Case> = headed.iter().copied().filter(|c| c.seen.is_some_and(|s| s.foot)).collect();
    let whole_exact = whole.iter().filter(|c| c.step_count == Some(c.truth_step_count)).count();
    let over = cases.iter().filter(|c| c.step_count.is_some_and(|n| n > c.truth_step_count)).count();
    let qualifying = Qualifying::of(cases);
    Some(serde_json::json!({
        "step_height_m": mean.step_height_m,
        "step_depth_m": mean.step_depth_m,
        "width_m": width,
        "width_all_m": mean.width_m,
        "pitch_deg": mean.pitch_deg,
        "width_cases": both_sides.len(),
        "step_count_exact": (!headed.is_empty()).then(|| exact as f64 / headed.len() as f64),
        "head_seen_cases": headed.len(),
        "step_count_exact_whole": (!whole.is_empty()).then(|| whole_exact as f64 / whole.len() as f64),
        "whole_seen_cases": whole.len(),
        "step_count_over": over,
        "qualifying_frames": qualifying.frames,
        "qualifying_detected": qualifying.rate(),
        "cases": cases.len(),
        "modeled": cases.iter().filter(|c| c.estimate.is_some()).count(),
    }))
}

/// Mean and standard deviation of the absolute errors over cases with an estimate.
pub fn summary(cases: &[Case]) -> Option<(Figures, Figures)> {
    let errors: Vec<Figures> = cases.iter().filter_map(Case::errors).collect();
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let mean = errors.iter().fold(Figures::default(), |s, e| s.zip(*e, |a, b| a + b / n));
    let std =
        errors.iter().fold(Figures::default(), |s, e| s.zip(e.zip(mean, |a, m| (a - m).powi(2)), |a, b| a + b / n));
    Some((mean, std.map(f64::sqrt)))
}

/// Simulated frames are taken at 10 Hz (every third of the 30 Hz sweep): the
/// observations then come from the whole sweep at a third of the cost.
pub const FRAME_STRIDE: usize = 3;

/// Under 100 observations per trial, as in the paper.
pub const MAX_OBSERVATIONS: usize = 99;

/// Simulates and evaluates one building's first flight.
pub fn evaluate_building(name: &str, b: &Building, config: SimConfig, models: &ModelConfig) -> anyhow::Result<Case> {
    let sim = Simulation::new(b, config)?;
    let truth = sim.truth().first().cloned().ok_or_else(|| anyhow::anyhow!("{name}: no stairway"))?;
    let result = run_sequence(&sim, &DetectorConfig::default(), models, MAX_OBSERVATIONS, true)?;
    Ok(evaluate(name, &result, &truth))
}

/// The five trials of `maps/paper-trials/`, by file name.
pub const TRIALS: [&str; 5] = ["building1-front", "building1-rear", "building3", "davis-hall-front", "davis-hall-rear"];

/// The five trials of `maps/paper-trials/`.
pub fn paper_trials(dir: &Path, models: &ModelConfig) -> anyhow::Result<Vec<Case>> {
    let mut jobs = Vec::new();
    for name in TRIALS {
        let path = dir.join(format!("{name}.toml"));
        jobs.push((name.to_string(), building::load(&path)?, SimConfig::default()));
    }
    evaluate_all(jobs, models)
}

/// [`evaluate_building`] on every job, in their order, the jobs spread over
/// the machine's cores (each case is independent and single-threaded).
pub fn evaluate_all(jobs: Vec<(String, Building, SimConfig)>, models: &ModelConfig) -> anyhow::Result<Vec<Case>> {
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get()).min(jobs.len()).max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<Option<anyhow::Result<Case>>> = (0..jobs.len()).map(|_| None).collect();
    let done = std::sync::Mutex::new(&mut out);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some((name, b, config)) = jobs.get(k) else { return };
                let case = evaluate_building(name, b, config.clone(), models);
                if let Ok(mut slots) = done.lock() {
                    slots[k] = Some(case);
                }
            });
        }
    });
    out.into_iter()
        .zip(&jobs)
        .map(|(case, (name, _, _))| case.unwrap_or_else(|| Err(anyhow::anyhow!("{name}: its evaluation stopped"))))
        .collect()
}

/// A random flight of the issue's ranges in the trials' hall, as a building file.
pub fn random_stairway(seed: u64) -> (String, f64) {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let rise: f64 = rng.random_range(0.10..0.22);
    let run: f64 = rng.random_range(0.22..0.35);
    let width: f64 = rng.random_range(0.8..2.0);
    let steps: u32 = rng.random_range(3..=14);
    let camera_height: f64 = rng.random_range(0.3..0.6);
    let top = f64::from(steps) * rise;
    let last = f64::from(steps - 1) * run;
    let gap = width / 2.0 + 0.12;
    let text = format!(
        r#"name = "random-{seed}"
description = "random flight {seed}: {steps} steps of {rise:.3} x {run:.3} m, {width:.2} m wide"

[[floors]]
name = "hall"
elevation_m = 0.0
height_m = 3.0

[[floors]]
name = "landing"
elevation_m = {top}
slabs = [[{last}, {ngap}, {far}, {gap}]]

[[stairs]]
name = "random-{seed}"
floor = "hall"
to_floor = "landing"
foot_m = [0.0, 0.0]
yaw_deg = 0.0
steps = {steps}
rise_m = {rise}
run_m = {run}
width_m = {width}
side_walls = true
top_landing_m = 2.5

[[walls]]
floor = "hall"
from_m = [-7.0, -4.0]
to_m = [0.0, -4.0]

[[walls]]
floor = "hall"
from_m = [-7.0, 4.0]
to_m = [0.0, 4.0]

[[walls]]
floor = "hall"
from_m = [0.0, -4.0]
to_m = [0.0, {ngap}]

[[walls]]
floor = "hall"
from_m = [0.0, {gap}]
to_m = [0.0, 4.0]

[[walls]]
floor = "hall"
from_m = [-7.0, -4.0]
to_m = [-7.0, 4.0]

[[obstacles]]
kind = "ceiling"
floor = "hall"
position_m = [-3.5, 0.0, 3.0]
size_m = [7.3, 8.3, 0.2]
"#,
        ngap = -gap,
        far = last + 2.5,
    );
    (text, camera_height)
}

/// The seeded flights of one scene family.
pub fn family_set(family: families::Family, models: &ModelConfig) -> anyhow::Result<Vec<Case>> {
    evaluate_all(families::jobs(family)?, models)
}

/// A descending set: its flights seen from their heads.
pub fn descending_set(set: families::DescendingSet, trials: &Path, models: &ModelConfig) -> anyhow::Result<Vec<Case>> {
    evaluate_all(families::descending_jobs(set, trials)?, models)
}

/// The 20 seeded random flights.
pub fn random_set(models: &ModelConfig) -> anyhow::Result<Vec<Case>> {
    let mut jobs = Vec::new();
    for seed in 1..=20u64 {
        let (text, camera_height) = random_stairway(seed);
        let name = format!("random-{seed}");
        let b = building::parse(&text, Path::new(&name))?;
        let mut config = SimConfig { seed, ..SimConfig::default() };
        config.mount.height_m = camera_height;
        jobs.push((name, b, config));
    }
    evaluate_all(jobs, models)
}
