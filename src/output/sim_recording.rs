//! Writing a simulated recording to disk: the TUM folder, the ground truth
//! and the pictures that go with it.

use std::path::Path;

use serde::Serialize;

use crate::input::tum::{TumError, TumWriter};
use crate::output::draw::{self, FloorPlan};
use stairway_sim::building::{self, Building, StairTruth};
use stairway_sim::{SimScratch, Simulation};

/// `truth.json`: what a recording's stairways really are, in `map`.
#[derive(Debug, Serialize, serde::Deserialize)]
pub struct TruthFile {
    /// Name of the building.
    pub building: String,
    /// Frame of every position (`map`).
    pub frame_id: String,
    /// Seed the recording was made with.
    pub seed: u64,
    /// Number of frames.
    pub frames: usize,
    /// Every stairway of the building.
    pub stairways: Vec<StairTruth>,
}

impl TruthFile {
    /// The truth of `frames` frames of `sim` of `building`.
    pub fn of(sim: &Simulation, building: &Building, frames: usize) -> Self {
        Self {
            building: building.name.clone(),
            frame_id: "map".to_owned(),
            seed: sim.config().seed,
            frames,
            stairways: sim.truth().to_vec(),
        }
    }
}

/// What a written recording holds.
#[derive(Debug, Clone, Copy)]
pub struct RecordingSummary {
    /// Frames written.
    pub frames: usize,
    /// Stairways in the building.
    pub stairways: usize,
    /// Length of the driven trajectory \[m\].
    pub distance_m: f64,
}

/// Writes `sim` into `dir` as a TUM folder with `truth.json`, `plan.png`
/// (floor plan and trajectory) and `depth_preview.png`. Calls `progress`
/// after each frame with (frames done, frames in all).
pub fn write_recording(
    sim: &Simulation,
    building: &Building,
    dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RecordingSummary, TumError> {
    let camera = sim.config().camera;
    let mut writer = TumWriter::create(dir, &camera)?;
    let mut scratch = SimScratch::default();
    let preview_index = sim.len() / 3;
    for index in 0..sim.len() {
        let Some(frame) = sim.frame(index, &mut scratch) else {
            break;
        };
        writer.write(frame.stamp_s, &frame.depth, &frame.map_from_camera, &frame.odom_from_camera)?;
        if index == preview_index {
            let path = dir.join("depth_preview.png");
            let max_m = sim.config().noise.max_range_m as f32;
            draw::colourise_depth(&frame.depth, max_m)
                .save(&path)
                .map_err(|e| TumError::Image { path, message: e.to_string() })?;
        }
        progress(index + 1, sim.len());
    }
    writer.finish()?;
    let truth = TruthFile::of(sim, building, sim.len());
    let path = dir.join("truth.json");
    let json = serde_json::to_string_pretty(&truth)
        .map_err(|e| TumError::Intrinsics { path: path.clone(), message: e.to_string() })?;
    std::fs::write(&path, json + "\n").map_err(|source| TumError::Io { path: path.clone(), source })?;
    let (true_base, _) = sim.base_poses();
    let points: Vec<[f64; 2]> = true_base.iter().map(|p| [p.x, p.y]).collect();
    let floor = true_base
        .first()
        .map_or(0, |p| building.floors.iter().position(|f| (f.elevation_m - p.z).abs() < 1e-6).unwrap_or(0));
    let mut plan = FloorPlan::new(building::plan_extent_of(building), 40.0);
    plan.draw_solids(sim.solids(), floor);
    plan.draw_stairs(sim.truth());
    plan.draw_path(&points, image::Rgb([220, 30, 30]));
    let path = dir.join("plan.png");
    plan.save(&path).map_err(|e| TumError::Image { path, message: e.to_string() })?;
    let distance_m = points.windows(2).map(|p| (p[1][0] - p[0][0]).hypot(p[1][1] - p[0][1])).sum();
    Ok(RecordingSummary { frames: sim.len(), stairways: sim.truth().len(), distance_m })
}

/// Writes `sim` into `dir` as a rosbag2 folder with MCAP storage (see
/// [`crate::ros::bag_writer`]), with `truth.json` beside the `.mcap`: depth,
/// camera info, `/tf` (`map -> odom` from the true and odometry poses,
/// `odom -> base_link` from odometry) and `/tf_static` (the camera mount).
pub fn write_rosbag(
    sim: &Simulation,
    building: &Building,
    dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<usize, Box<dyn std::error::Error + Send + Sync>> {
    write_rosbag_laps(std::slice::from_ref(sim), building, dir, progress)
}

/// The same for recordings made one after the other ([`Simulation::sequence`]), into one
/// folder: a long recording (soak runs, memory). The truth is the first one's; each starts
/// where the robot was put back, a jump that `stairway run` skips one frame for (`pose_jump`).
pub fn write_rosbag_laps(
    sims: &[Simulation],
    building: &Building,
    dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<usize, Box<dyn std::error::Error + Send + Sync>> {
    let Some(first) = sims.first() else {
        return Err("no recording to write".into());
    };
    let mut writer = crate::ros::bag_writer::BagWriter::create(dir)?;
    let mut scratch = SimScratch::default();
    let total: usize = sims.iter().map(Simulation::len).sum();
    let mut written = 0;
    for sim in sims {
        let camera = sim.config().camera;
        let (true_base, odom_base) = sim.base_poses();
        for index in 0..sim.len() {
            let Some(frame) = sim.frame(index, &mut scratch) else {
                break;
            };
            if written == 0 {
                writer.write_static(frame.stamp_s, &sim.base_from_camera())?;
            }
            let odom_from_base = odom_base[index].isometry();
            let map_from_odom = true_base[index].isometry() * odom_from_base.inverse();
            writer.write_frame(frame.stamp_s, &frame.depth, &camera, &map_from_odom, &odom_from_base)?;
            written += 1;
            progress(written, total);
        }
    }
    writer.finish()?;
    let truth = TruthFile::of(first, building, written);
    std::fs::write(dir.join("truth.json"), serde_json::to_string_pretty(&truth)? + "\n")?;
    Ok(written)
}
