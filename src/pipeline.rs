//! `stairway run`'s engine: depth frames with poses through the plugin's
//! mapper, then portals, verdicts for every robot, and the report.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use stairway_costmap::{judge, RobotProfile, Verdict, VerdictConfig};
use stairway_plugin::{
    DepthImage, EdgeObservation, MapperConfig, MapperError, OccupancyGrid, PinholeCamera, Portal, StairwayMapper,
    StairwayModel,
};

/// One frame from a recording.
pub struct InputFrame {
    /// Time stamp \[s\].
    pub stamp_s: f64,
    /// The depth image.
    pub depth: DepthImage,
    /// Its intrinsics.
    pub camera: PinholeCamera,
    /// The camera pose at the stamp (`frame_id` from the optical frame), if known.
    pub pose: Option<Isometry3<f64>>,
}

/// A frame that could not be used, with the reason's key for `skipped`.
#[derive(Debug)]
pub struct FrameSkip {
    /// Key in the report's `skipped` (`no_pose`, `bad_image`, ...).
    pub reason: &'static str,
    /// What was wrong, for the log.
    pub detail: String,
}

/// Refuses frames whose pose cannot be right: a stamp not after the last
/// accepted one (time going backwards, or a repeat), or a camera that
/// moved faster than [`PoseGate::max_speed_m_s`] since it (a teleport, a
/// relocalisation jump). The frame after a jump is judged against the
/// jumped pose, so a robot that really was moved carries on after one
/// skipped frame; a model never takes a frame from the wrong place.
#[derive(Clone, Debug)]
pub struct PoseGate {
    /// Fastest believable camera motion \[m/s\]. Default 3 (a running robot).
    pub max_speed_m_s: f64,
    /// Motion allowed whatever the time step \[m\]. Default 0.3.
    pub slack_m: f64,
    last: Option<(f64, nalgebra::Vector3<f64>)>,
}

impl Default for PoseGate {
    fn default() -> Self {
        Self { max_speed_m_s: 3.0, slack_m: 0.3, last: None }
    }
}

impl PoseGate {
    /// Checks the frame at `stamp_s` with camera pose `pose`.
    pub fn check(&mut self, stamp_s: f64, pose: &Isometry3<f64>) -> Result<(), FrameSkip> {
        let at = pose.translation.vector;
        let Some((t0, p0)) = self.last else {
            self.last = Some((stamp_s, at));
            return Ok(());
        };
        if stamp_s.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
            return Err(FrameSkip {
                reason: "time_backwards",
                detail: format!("frame at {stamp_s:.3} s: not after the last frame at {t0:.3} s"),
            });
        }
        self.last = Some((stamp_s, at));
        let moved = (at - p0).norm();
        let allowed = self.max_speed_m_s * (stamp_s - t0) + self.slack_m;
        if moved > allowed {
            return Err(FrameSkip {
                reason: "pose_jump",
                detail: format!(
                    "frame at {stamp_s:.3} s: the camera moved {moved:.2} m in {:.3} s (at most {allowed:.2} m believable)",
                    stamp_s - t0
                ),
            });
        }
        Ok(())
    }
}

/// What a run produced.
pub struct RunResult {
    /// The frame poses' reference frame (`map` or `odom`).
    pub frame_id: String,
    /// Frames read (used or skipped).
    pub frames: usize,
    /// Frames with a detection.
    pub detections: usize,
    /// Skipped frames by reason.
    pub skipped: BTreeMap<&'static str, usize>,
    /// The first few skip messages.
    pub skip_log: Vec<String>,
    /// Wall time of the frame loop \[s\].
    pub seconds: f64,
    /// The mapper, holding models and maps.
    pub mapper: StairwayMapper,
    /// Portals, one per reported stairway that rests on a floor.
    pub portals: Vec<Portal>,
    /// Per robot, its verdict on each portal (portal order).
    pub verdicts: Vec<(RobotProfile, Vec<Verdict>)>,
    /// The mapper's floor grids, made once when first asked for.
    floor_grids: std::sync::OnceLock<Vec<OccupancyGrid>>,
}

impl RunResult {
    /// Each floor's occupancy grid ([`StairwayMapper::floor_grids`], computed once).
    pub fn floor_grids(&self) -> &[OccupancyGrid] {
        self.floor_grids.get_or_init(|| self.mapper.floor_grids())
    }

    /// Frames processed per second of wall time, end to end.
    pub fn frames_per_s(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }

    /// The models, portals and verdicts, as the report and the scenes see them.
    pub fn findings(&self) -> Findings<'_> {
        Findings { frame_id: &self.frame_id, mapper: &self.mapper, portals: &self.portals, verdicts: &self.verdicts }
    }

    /// The report of DESIGN.md, with `frames_per_s` and `skipped`.
    pub fn report(&self) -> Value {
        json!({
            "frame_id": self.frame_id,
            "frames": self.frames,
            "detections": self.detections,
            "frames_per_s": self.frames_per_s(),
            "skipped": self.skipped,
            "floors_m": self.mapper.floors(),
            "stairways": self.findings().stairways_json(),
        })
    }
}

/// Every robot's verdict on each portal (portal order).
pub fn judge_all(robots: &[RobotProfile], portals: &[Portal]) -> Vec<(RobotProfile, Vec<Verdict>)> {
    let config = VerdictConfig::default();
    robots.iter().map(|r| (r.clone(), portals.iter().map(|p| judge(r, p, &config)).collect())).collect()
}

/// What the pipeline knows at one moment: the mapper's models, their
/// portals and every robot's verdicts. The report, the Foxglove scenes,
/// and the live node's messages are all made from this.
#[derive(Clone, Copy)]
pub struct Findings<'a> {
    /// The map frame.
    pub frame_id: &'a str,
    /// Models and maps.
    pub mapper: &'a StairwayMapper,
    /// Portals of the reported stairways that rest on a floor.
    pub portals: &'a [Portal],
    /// Per robot, its verdict on each portal (portal order).
    pub verdicts: &'a [(RobotProfile, Vec<Verdict>)],
}

impl Findings<'_> {
    /// The portal of stairway `id`, with its index.
    pub fn portal_of(&self, id: usize) -> Option<(usize, &Portal)> {
        self.portals.iter().enumerate().find(|(_, p)| p.stairway == id)
    }

    /// `robot`'s verdict on stairway `id`, if it rests on a floor.
    pub fn verdict(&self, robot: &str, id: usize) -> Option<&Verdict> {
        let (i, _) = self.portal_of(id)?;
        self.verdicts.iter().find(|(r, _)| r.name == robot).and_then(|(_, v)| v.get(i))
    }

    /// How a stairway is drawn for `robot` (the Foxglove scene and the RViz
    /// markers): whether it may climb it, the box's and the plane's
    /// orientations, and the label.
    pub fn drawing(&self, m: &StairwayModel, robot: &str) -> Drawing {
        let verdict = self.verdict(robot, m.id);
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), m.yaw_rad);
        let why = verdict.map_or_else(
            || "rests on no mapped floor".to_owned(),
            |v| if v.ok { "ok".into() } else { v.reasons.join("; ") },
        );
        Drawing {
            ok: verdict.is_some_and(|v| v.ok),
            yaw,
            slope: yaw * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -m.pitch_deg.to_radians()),
            label: format!(
                "stairway {}: h {:.3} m, d {:.3} m, W {:.2} m, P {:.1} deg\n{robot}: {why}",
                m.id, m.step_height_m, m.step_depth_m, m.size_m[1], m.pitch_deg
            ),
        }
    }

    /// The report's `stairways` array.
    pub fn stairways_json(&self) -> Vec<Value> {
        self.mapper.stairways().into_iter().map(|m| self.stairway_json(m)).collect()
    }

    /// One entry of the report's `stairways`.
    pub fn stairway_json(&self, m: &StairwayModel) -> Value {
        serde_json::to_value(self.stairway_report(m)).unwrap_or(Value::Null)
    }

    /// One entry of the report's `stairways`, typed.
    pub fn stairway_report(&self, m: &StairwayModel) -> StairwayReport {
        let traversable = self
            .verdicts
            .iter()
            .map(|(robot, _)| {
                let entry = match self.verdict(&robot.name, m.id) {
                    Some(v) => Traversable::of(v),
                    None => Traversable::unanchored(),
                };
                (robot.name.clone(), entry)
            })
            .collect();
        let p = self.portal_of(m.id).map(|(_, p)| p);
        let e = &m.std_error;
        StairwayReport {
            id: m.id,
            observations: m.observations,
            centroid_m: m.centroid_m,
            size_m: Size { height: m.size_m[0], width: m.size_m[1], depth: m.size_m[2] },
            yaw_rad: m.yaw_rad,
            pitch_deg: m.pitch_deg,
            step_height_m: m.step_height_m,
            step_depth_m: m.step_depth_m,
            step_count: m.step_count,
            bottom_m: m.bottom_m,
            top_m: m.top_m,
            std_error: ReportStdErrors {
                step_height_m: e.step_height_m,
                step_depth_m: e.step_depth_m,
                width_m: e.width_m,
                pitch_deg: e.pitch_deg,
            },
            converged: m.converged,
            bottom_floor: p.map(|p| p.bottom_floor),
            top_floor: p.and_then(|p| p.top_floor),
            traversable,
        }
    }
}

/// A stairway as drawn for one robot ([`Findings::drawing`]).
pub struct Drawing {
    /// Whether the robot may climb it (green), or not (red).
    pub ok: bool,
    /// The box's orientation: the direction of ascent.
    pub yaw: UnitQuaternion<f64>,
    /// The plane's: the direction of ascent, pitched up the slope.
    pub slope: UnitQuaternion<f64>,
    /// Its parameters and the robot's verdict in words.
    pub label: String,
}

impl Drawing {
    /// Its colour, RGB 0-1: green where the robot may climb, red where not.
    pub fn rgb(&self) -> [f32; 3] {
        if self.ok {
            [0.15, 0.7, 0.25]
        } else {
            [0.85, 0.15, 0.15]
        }
    }
}

/// One entry of the report's `stairways` (DESIGN.md): what `report.json`
/// holds and what a node publishes on `stairway/<robot-id>/stairways`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StairwayReport {
    /// The model's id (stable within one run of one robot).
    pub id: usize,
    /// Detector observations aggregated.
    pub observations: usize,
    /// Bounding-box centroid in the map frame \[m\].
    pub centroid_m: [f64; 3],
    /// Bounding-box size \[m\].
    pub size_m: Size,
    /// Direction of ascent, from the map's x axis \[rad\].
    pub yaw_rad: f64,
    /// Slope \[deg\].
    pub pitch_deg: f64,
    /// Riser height \[m\].
    pub step_height_m: f64,
    /// Tread depth \[m\].
    pub step_depth_m: f64,
    /// Steps seen.
    pub step_count: u32,
    /// Foot of the flight, on the floor \[m\].
    pub bottom_m: [f64; 3],
    /// Head of the flight \[m\].
    pub top_m: [f64; 3],
    /// Standard errors (`null` where unknown).
    pub std_error: ReportStdErrors,
    /// Whether the estimates are stable over the last refits.
    pub converged: bool,
    /// The floor at its foot, when mapped.
    #[serde(default)]
    pub bottom_floor: Option<usize>,
    /// The floor at its head, when mapped.
    #[serde(default)]
    pub top_floor: Option<usize>,
    /// Each robot's verdict, by robot name.
    #[serde(default)]
    pub traversable: BTreeMap<String, Traversable>,
}

impl StairwayReport {
    /// Why this entry cannot be a stairway, if it cannot: a value that is
    /// not finite or out of its range.
    pub fn problem(&self) -> Option<String> {
        let finite = [self.yaw_rad, self.pitch_deg, self.step_height_m, self.step_depth_m, self.size_m.height]
            .into_iter()
            .chain([self.size_m.width, self.size_m.depth])
            .chain(self.centroid_m)
            .chain(self.bottom_m)
            .chain(self.top_m)
            .all(f64::is_finite);
        if !finite {
            return Some(format!("stairway {}: a value is not a finite number", self.id));
        }
        let far = self.centroid_m.iter().chain(&self.bottom_m).chain(&self.top_m).any(|v| v.abs() > 1e5);
        if far {
            return Some(format!("stairway {}: a position lies beyond 100 km", self.id));
        }
        if !(0.0..=90.0).contains(&self.pitch_deg)
            || !(0.0..=2.0).contains(&self.step_height_m)
            || !(0.0..=5.0).contains(&self.step_depth_m)
            || [self.size_m.height, self.size_m.width, self.size_m.depth].iter().any(|v| !(0.0..=1000.0).contains(v))
        {
            return Some(format!("stairway {}: pitch, step or size out of range", self.id));
        }
        let e = &self.std_error;
        if [e.step_height_m, e.step_depth_m, e.width_m, e.pitch_deg].iter().any(|v| *v < 0.0) {
            return Some(format!("stairway {}: a negative standard error", self.id));
        }
        None
    }

    /// The standard errors as the plugin holds them.
    pub fn std_errors(&self) -> stairway_plugin::StdErrors {
        let e = &self.std_error;
        stairway_plugin::StdErrors {
            step_height_m: e.step_height_m,
            step_depth_m: e.step_depth_m,
            width_m: e.width_m,
            pitch_deg: e.pitch_deg,
        }
    }

    /// This stairway as a portal from floor `bottom` to `top`.
    pub fn portal(&self, bottom: usize, top: Option<usize>) -> Portal {
        Portal {
            stairway: self.id,
            name: None,
            bottom_floor: bottom,
            top_floor: top,
            bottom_m: self.bottom_m,
            top_m: self.top_m,
            step_height_m: self.step_height_m,
            step_depth_m: self.step_depth_m,
            width_m: self.size_m.width,
            pitch_deg: self.pitch_deg,
            step_count: self.step_count,
            std_error: self.std_errors(),
        }
    }
}

/// A bounding box's size \[m\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Size {
    /// Vertical.
    pub height: f64,
    /// Across the flight.
    pub width: f64,
    /// Along the flight.
    pub depth: f64,
}

/// The report's standard errors; JSON `null` (an unknown error) reads as NaN.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportStdErrors {
    /// Step height \[m\].
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub step_height_m: f64,
    /// Step depth \[m\].
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub step_depth_m: f64,
    /// Width \[m\].
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub width_m: f64,
    /// Pitch \[deg\].
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub pitch_deg: f64,
}

/// One robot's verdict in the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Traversable {
    /// Whether its planner may use the stairway.
    pub ok: bool,
    /// Why not, or what is uncertain.
    pub reasons: Vec<String>,
    /// The outcome before the uncertainty policy (absent when unanchored).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome: Option<stairway_costmap::Traversability>,
    /// Probability of being within every limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probability: Option<f64>,
    /// Cost of the traversal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost: Option<f64>,
}

impl Traversable {
    /// The entry of a verdict.
    pub fn of(v: &Verdict) -> Self {
        Self {
            ok: v.ok,
            reasons: v.reasons.clone(),
            outcome: Some(v.outcome),
            probability: Some(v.probability),
            cost: v.cost,
        }
    }

    /// The entry of a stairway that rests on no mapped floor.
    pub fn unanchored() -> Self {
        Self {
            ok: false,
            reasons: vec!["the stairway rests on no mapped floor".into()],
            outcome: None,
            probability: None,
            cost: None,
        }
    }
}

/// Runs the pipeline over `frames`, calling `progress(frames_done)` as it
/// goes and `on_frame` with each frame that has a pose (to record it).
pub fn run(
    frames: impl Iterator<Item = Result<InputFrame, FrameSkip>>,
    frame_id: &str,
    config: MapperConfig,
    robots: &[RobotProfile],
    progress: &mut dyn FnMut(usize),
    on_frame: &mut dyn FnMut(&InputFrame),
) -> Result<RunResult, MapperError> {
    run_detected(frames.map(|f| (f, None)), frame_id, config, robots, progress, on_frame)
}

/// A frame's detection made ahead of the pipeline ([`stairway_plugin::detect_frame`]).
pub type Detection = Result<Option<EdgeObservation>, MapperError>;

/// [`run`] over frames that may come with their detection made ahead, on
/// another thread, by a detector of `config`'s (`None`: the pipeline detects).
pub fn run_detected(
    frames: impl Iterator<Item = (Result<InputFrame, FrameSkip>, Option<Detection>)>,
    frame_id: &str,
    config: MapperConfig,
    robots: &[RobotProfile],
    progress: &mut dyn FnMut(usize),
    on_frame: &mut dyn FnMut(&InputFrame),
) -> Result<RunResult, MapperError> {
    let mut mapper = StairwayMapper::new(config)?;
    let mut skipped: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut skip_log = Vec::new();
    let mut count = 0;
    let mut gate = PoseGate::default();
    let started = Instant::now();
    let mut skip = |reason: &'static str, detail: String, log: &mut Vec<String>| {
        *skipped.entry(reason).or_default() += 1;
        if log.len() < 20 {
            log.push(detail);
        }
    };
    for (frame, detection) in frames {
        count += 1;
        progress(count);
        let frame = match frame {
            Ok(f) => f,
            Err(s) => {
                skip(s.reason, s.detail, &mut skip_log);
                continue;
            }
        };
        let Some(pose) = frame.pose else {
            skip("no_pose", format!("frame at {:.3} s: no camera pose at its stamp", frame.stamp_s), &mut skip_log);
            continue;
        };
        if let Err(s) = gate.check(frame.stamp_s, &pose) {
            skip(s.reason, s.detail, &mut skip_log);
            continue;
        }
        on_frame(&frame);
        let fed = match detection {
            Some(d) => d.and_then(|o| mapper.feed_detected(&frame.depth, &frame.camera, &pose, o)),
            None => mapper.feed(&frame.depth, &frame.camera, &pose),
        };
        if let Err(e) = fed {
            let reason = match e {
                MapperError::Pose => "bad_pose",
                MapperError::NoDepth => "no_depth",
                _ => "bad_image",
            };
            skip(reason, format!("frame at {:.3} s: {e}", frame.stamp_s), &mut skip_log);
        }
    }
    let seconds = started.elapsed().as_secs_f64();
    mapper.finish();
    let portals = mapper.portals();
    let verdicts = judge_all(robots, &portals);
    let (_, detections) = mapper.counts();
    Ok(RunResult {
        frame_id: frame_id.to_owned(),
        frames: count,
        detections,
        skipped,
        skip_log,
        seconds,
        mapper,
        portals,
        verdicts,
        floor_grids: std::sync::OnceLock::new(),
    })
}
