//! The pipeline: depth frames with poses through the plugin's mapper
//! (behind the pose gate of [`gate`]), then portals and verdicts for every
//! robot. [`crate::engine`] runs it on three threads for `stairway run` and
//! the demo.

pub mod gate;

use std::time::Instant;

use serde_json::{json, Value};
use stairway_costmap::{judge, RobotProfile, Verdict, VerdictConfig};
use stairway_plugin::{EdgeObservation, MapperConfig, MapperError, OccupancyGrid, Portal, StairwayMapper};

pub use gate::{mapper_skip, PoseGate, SkipLog};

use crate::input::{FrameSkip, InputFrame};

/// What a run produced.
pub struct RunResult {
    /// The frame poses' reference frame (`map` or `odom`).
    pub frame_id: String,
    /// Frames read (used or skipped).
    pub frames: usize,
    /// Frames with a detection.
    pub detections: usize,
    /// Skipped frames by reason, and the first few skips' details.
    pub skipped: SkipLog,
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
            "simd": stairway_plugin::SimdPath::active().name(),
            "skipped": self.skipped.counts,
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
}

/// Runs the pipeline over `frames`, calling `progress(frames_done)` as it
/// goes and `on_frame` with each frame that has a pose and the mapper
/// once it has taken that frame (to record them).
pub fn run(
    frames: impl Iterator<Item = Result<InputFrame, FrameSkip>>,
    frame_id: &str,
    config: MapperConfig,
    robots: &[RobotProfile],
    progress: &mut dyn FnMut(usize),
    on_frame: &mut dyn FnMut(&InputFrame, &StairwayMapper),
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
    on_frame: &mut dyn FnMut(&InputFrame, &StairwayMapper),
) -> Result<RunResult, MapperError> {
    let mut mapper = StairwayMapper::new(config)?;
    let mut skipped = SkipLog::keeping_first();
    let mut count = 0;
    let mut gate = PoseGate::default();
    let started = Instant::now();
    for (frame, detection) in frames {
        count += 1;
        progress(count);
        let frame = match frame {
            Ok(f) => f,
            Err(s) => {
                skipped.record(s);
                continue;
            }
        };
        let Some(pose) = frame.pose else {
            let detail = format!("frame at {:.3} s: no camera pose at its stamp", frame.stamp_s);
            skipped.record(FrameSkip { reason: "no_pose", detail });
            continue;
        };
        if let Err(s) = gate.check(frame.stamp_s, &pose) {
            skipped.record(s);
            continue;
        }
        let fed = match detection {
            Some(d) => d.and_then(|o| mapper.feed_detected(&frame.depth, &frame.camera, &pose, o)),
            None => mapper.feed(&frame.depth, &frame.camera, &pose),
        };
        if let Err(e) = fed {
            skipped.record(mapper_skip(frame.stamp_s, &e));
        }
        on_frame(&frame, &mapper);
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
        seconds,
        mapper,
        portals,
        verdicts,
        floor_grids: std::sync::OnceLock::new(),
    })
}
