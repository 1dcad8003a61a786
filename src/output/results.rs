//! What `stairway run` and the demo leave behind: `report.json`,
//! `octree.bt`, a picture of each floor per robot, and `results.mcap`,
//! which Foxglove plays:
//! - as the recording goes: the input depth (`sensor_msgs/msg/Image`, CDR,
//!   every 10th frame) with its `foxglove.CameraCalibration`, so the 3D
//!   panel shows it as a cloud; `/tf` (`tf2_msgs/msg/TFMessage`, CDR), the
//!   map to camera transform at every frame; and `/stairway/models`, a
//!   `foxglove.SceneUpdate` at every refit, so each model is seen forming
//!   and converging;
//! - at the end: per robot a `foxglove.SceneUpdate` of the stairways (box,
//!   plane, step edges) coloured by that robot's verdict, the portal graph,
//!   the aggregated edge points (`foxglove.PointCloud`), each floor's
//!   occupancy as a `foxglove.Grid`, and the camera's path
//!   (`foxglove.PosesInFrame`).
//!
//! The `foxglove.*` messages are JSON encoded.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use base64::Engine;
use nalgebra::UnitQuaternion;
use serde_json::{json, Value};
use stairway_costmap::{FloorPlanner, VerdictConfig};
use stairway_plugin::{PinholeCamera, StairwayMapper, StairwayModel};

use super::drawing::orientation;
use crate::input::InputFrame;
use crate::live::ros_out::map_msg;
use crate::pipeline::{Findings, RunResult};
use crate::ros::bag_writer::transform;
use crate::ros::msgs::{self, types, Header, Image, TfMessage, Time};

/// The optical frame the depth images and their calibration are in.
const CAMERA_FRAME: &str = "camera_depth_optical_frame";

/// The channels written as the recording goes.
struct Live {
    depth: u16,
    calibration: u16,
    tf: u16,
    models: u16,
}

/// Writes the input depth every `depth_every`-th frame, the camera's
/// transform at every frame and the models at every refit, then the
/// results, into one MCAP.
pub struct ResultsMcap {
    sink: Sink,
    live: Live,
    depth_every: usize,
    seen: usize,
    last_stamp: Time,
    /// The camera's pose at every frame, for the path.
    path_m: Vec<nalgebra::Isometry3<f64>>,
    /// What the last models update showed, to write one only when a refit changed it.
    shown: ShownModels,
}

/// What a model update shows of a stairway: its id and the bits of its numbers.
type ModelKey = (usize, [u64; 4], u32, bool);

/// The models the last `/stairway/models` update showed.
#[derive(Default)]
struct ShownModels(Vec<ModelKey>);

impl ShownModels {
    /// The update that shows `models`, when they differ from what was shown last.
    fn update(&mut self, models: &[&StairwayModel], frame_id: &str, stamp: Time) -> Option<Value> {
        let keys: Vec<ModelKey> = models.iter().map(|m| model_key(m)).collect();
        (keys != self.0).then(|| {
            let update = models_update(models, &self.0, frame_id, stamp);
            self.0 = keys;
            update
        })
    }
}

fn model_key(m: &StairwayModel) -> ModelKey {
    let bits = [m.step_height_m, m.step_depth_m, m.size_m.width, m.pitch_deg].map(f64::to_bits);
    (m.id, bits, m.step_count, m.converged)
}

fn json_schema(writer: &mut mcap::Writer<BufWriter<File>>, name: &str) -> mcap::McapResult<u16> {
    writer.add_schema(name, "jsonschema", br#"{"type":"object"}"#)
}

/// A channel of JSON-encoded `schema` messages on `topic`.
fn json_channel(writer: &mut mcap::Writer<BufWriter<File>>, schema: &str, topic: &str) -> mcap::McapResult<u16> {
    let schema = json_schema(writer, schema)?;
    writer.add_channel(schema, topic, "json", &BTreeMap::new())
}

/// An MCAP file being written: its channels and messages in sequence.
struct Sink {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    sequence: u32,
}

impl Sink {
    fn create(path: &Path) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("{}: cannot create", path.display()))?;
        let writer = mcap::Writer::new(BufWriter::new(file)).with_context(|| format!("{}", path.display()))?;
        Ok(Self { path: path.to_owned(), writer, sequence: 0 })
    }

    /// A channel of CDR-encoded ROS 2 `type_name` messages on `topic`.
    fn cdr_channel(&mut self, type_name: &str, topic: &str) -> Result<u16> {
        let definition = msgs::definition(type_name).unwrap_or_default();
        let schema = self.writer.add_schema(type_name, "ros2msg", definition.as_bytes())?;
        Ok(self.writer.add_channel(schema, topic, "cdr", &BTreeMap::new())?)
    }

    /// A channel of JSON-encoded `schema` messages on `topic`.
    fn json_channel(&mut self, schema: &str, topic: &str) -> Result<u16> {
        Ok(json_channel(&mut self.writer, schema, topic)?)
    }

    fn put(&mut self, channel: u16, stamp: Time, data: &[u8]) -> Result<()> {
        self.sequence += 1;
        let ns = stamp.nanos();
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.writer.write_to_known_channel(&header, data).with_context(|| format!("{}", self.path.display()))
    }

    /// Writes `parent_from_child` as a one-transform `/tf` message on `channel`.
    fn put_tf(
        &mut self,
        channel: u16,
        (parent, child): (&str, &str),
        stamp: Time,
        parent_from_child: &nalgebra::Isometry3<f64>,
    ) -> Result<()> {
        let tf = TfMessage { transforms: vec![transform(parent, child, stamp, parent_from_child)] };
        self.put(channel, stamp, &msgs::encode(types::TF, &tf)?)
    }

    /// Writes `value` as JSON on `channel`.
    fn put_json(&mut self, channel: u16, stamp: Time, value: &Value) -> Result<()> {
        self.put(channel, stamp, serde_json::to_string(value)?.as_bytes())
    }

    /// Each floor's occupancy on its own `foxglove.Grid` channel.
    fn floor_grids(&mut self, grids: &[stairway_plugin::OccupancyGrid], frame_id: &str, stamp: Time) -> Result<()> {
        for (i, grid) in grids.iter().enumerate() {
            let channel = self.json_channel("foxglove.Grid", &format!("/stairway/floor{i}/grid"))?;
            self.put_json(channel, stamp, &floor_grid(grid, frame_id, stamp))?;
        }
        Ok(())
    }

    fn finish(mut self) -> Result<()> {
        self.writer.finish().with_context(|| format!("{}", self.path.display()))?;
        Ok(())
    }
}

impl ResultsMcap {
    /// Creates `path`.
    pub fn create(path: &Path, depth_every: usize) -> Result<Self> {
        let mut sink = Sink::create(path)?;
        let depth = sink.cdr_channel(types::IMAGE, "/camera/depth/image_raw")?;
        let tf = sink.cdr_channel(types::TF, "/tf")?;
        let calibration = sink.json_channel("foxglove.CameraCalibration", "/camera/depth/calibration")?;
        let models = sink.json_channel("foxglove.SceneUpdate", "/stairway/models")?;
        Ok(Self {
            sink,
            live: Live { depth, calibration, tf, models },
            depth_every: depth_every.max(1),
            seen: 0,
            last_stamp: Time::default(),
            path_m: Vec::new(),
            shown: ShownModels::default(),
        })
    }

    /// Records a frame once `mapper` has taken it: its camera transform,
    /// its depth and calibration (every `depth_every`-th call), and the
    /// models when a refit changed them, in the map frame `frame_id`.
    pub fn frame(&mut self, frame: &InputFrame, mapper: &StairwayMapper, frame_id: &str) -> Result<()> {
        self.seen += 1;
        let stamp = Time::from_seconds(frame.stamp_s.max(0.0));
        self.last_stamp = stamp;
        if let Some(pose) = &frame.pose {
            self.sink.put_tf(self.live.tf, (frame_id, CAMERA_FRAME), stamp, pose)?;
            self.path_m.push(*pose);
        }
        if (self.seen - 1) % self.depth_every == 0 {
            let header = Header { stamp, frame_id: CAMERA_FRAME.into() };
            let bytes = msgs::encode(types::IMAGE, &Image::depth_16uc1(header, &frame.depth))?;
            self.sink.put(self.live.depth, stamp, &bytes)?;
            self.sink.put_json(self.live.calibration, stamp, &calibration(&frame.camera, stamp))?;
        }
        if let Some(update) = self.shown.update(&mapper.stairways(), frame_id, stamp) {
            self.sink.put_json(self.live.models, stamp, &update)?;
        }
        Ok(())
    }

    /// Writes the scene, the portal graph and the edge points at the last stamp, and closes the file.
    pub fn finish(mut self, result: &RunResult) -> Result<()> {
        let stamp = self.last_stamp;
        let sink = &mut self.sink;
        for (robot, _) in &result.verdicts {
            let channel = sink.json_channel("foxglove.SceneUpdate", &format!("/stairway/scene/{}", robot.name))?;
            sink.put_json(channel, stamp, &scene(&result.findings(), &robot.name, stamp))?;
        }
        let channel = sink.json_channel("foxglove.SceneUpdate", "/stairway/portals")?;
        sink.put_json(channel, stamp, &portal_graph(&result.findings(), stamp))?;
        let channel = sink.json_channel("foxglove.PointCloud", "/stairway/edge_points")?;
        sink.put_json(channel, stamp, &edge_points(&result.findings(), stamp))?;
        sink.floor_grids(&result.mapper.floor_grids(), &result.frame_id, stamp)?;
        let channel = sink.json_channel("foxglove.PosesInFrame", "/camera/path")?;
        sink.put_json(channel, stamp, &camera_path(&self.path_m, &result.frame_id, stamp))?;
        self.sink.finish()
    }
}

/// Writes an exploration run's `results.mcap` at `path`, in the map frame
/// `frame_id`: at each plan `/tf` (`map` to `base_link`, where the robot
/// believed it was), `/explore/truth` and `/explore/goal`
/// (`foxglove.PoseInFrame`: where it was, and where it was going), and
/// `/stairway/models` when they changed; at the end each floor's grid and
/// `/explore/path` and `/explore/believed_path` (`foxglove.PosesInFrame`).
pub fn write_explore(
    path: &Path,
    moments: &[crate::explore::Moment],
    grids: &[stairway_plugin::OccupancyGrid],
) -> Result<()> {
    const FRAME: &str = "map";
    let mut sink = Sink::create(path)?;
    let tf = sink.cdr_channel(types::TF, "/tf")?;
    let truth = sink.json_channel("foxglove.PoseInFrame", "/explore/truth")?;
    let goal = sink.json_channel("foxglove.PoseInFrame", "/explore/goal")?;
    let models_channel = sink.json_channel("foxglove.SceneUpdate", "/stairway/models")?;
    let mut shown = ShownModels::default();
    for m in moments {
        let stamp = Time::from_seconds(m.time_s.max(0.0));
        sink.put_tf(tf, (FRAME, "base_link"), stamp, &m.believed)?;
        let at = isometry(&m.truth);
        sink.put_json(truth, stamp, &json!({ "timestamp": ts(stamp), "frame_id": FRAME, "pose": at }))?;
        if let Some(g) = m.goal_m {
            let at = pose(g, UnitQuaternion::identity());
            sink.put_json(goal, stamp, &json!({ "timestamp": ts(stamp), "frame_id": FRAME, "pose": at }))?;
        }
        if let Some(update) = shown.update(&m.models.iter().collect::<Vec<_>>(), FRAME, stamp) {
            sink.put_json(models_channel, stamp, &update)?;
        }
    }
    let stamp = Time::from_seconds(moments.last().map_or(0.0, |m| m.time_s.max(0.0)));
    sink.floor_grids(grids, FRAME, stamp)?;
    for (topic, poses) in [
        ("/explore/path", moments.iter().map(|m| m.truth).collect::<Vec<_>>()),
        ("/explore/believed_path", moments.iter().map(|m| m.believed).collect()),
    ] {
        let channel = sink.json_channel("foxglove.PosesInFrame", topic)?;
        sink.put_json(channel, stamp, &camera_path(&poses, FRAME, stamp))?;
    }
    sink.finish()
}

fn ts(t: Time) -> Value {
    json!({ "sec": t.sec, "nsec": t.nanosec })
}

fn point(p: [f64; 3]) -> Value {
    json!({ "x": p[0], "y": p[1], "z": p[2] })
}

fn pose(p: [f64; 3], q: UnitQuaternion<f64>) -> Value {
    json!({ "position": point(p), "orientation": { "x": q.i, "y": q.j, "z": q.k, "w": q.w } })
}

/// `p` as a `foxglove.Pose`.
fn isometry(p: &nalgebra::Isometry3<f64>) -> Value {
    let t = p.translation.vector;
    pose([t.x, t.y, t.z], p.rotation)
}

/// A stairway as a scene entity: its box, its plane (a thin box along the
/// slope), its step edges and a label, in `rgb`.
fn stairway_entity(m: &StairwayModel, frame_id: &str, stamp: Time, rgb: [f32; 3], label: &str) -> Value {
    let (yaw, slope) = orientation(m);
    let [r, g, b] = rgb;
    let colour = |a: f64| json!({ "r": r, "g": g, "b": b, "a": a });
    let (h, w, d) = (m.size_m.height, m.size_m.width, m.size_m.depth);
    let length = h.hypot(d);
    let edges: Vec<Value> = m.edges_m.iter().flat_map(|e| [point(e[0]), point(e[1])]).collect();
    json!({
        "timestamp": ts(stamp), "frame_id": frame_id, "id": format!("stairway-{}", m.id),
        "lifetime": { "sec": 0, "nsec": 0 }, "frame_locked": false, "metadata": [],
        "arrows": [], "spheres": [], "cylinders": [], "triangles": [], "models": [],
        "cubes": [
            { "pose": pose(m.centroid_m, yaw), "size": { "x": d, "y": w, "z": h }, "color": colour(0.15) },
            { "pose": pose(m.centroid_m, slope), "size": { "x": length, "y": w, "z": 0.01 }, "color": colour(0.45) }
        ],
        "lines": [{ "type": 2, "pose": pose([0.0; 3], UnitQuaternion::identity()), "thickness": 0.03,
                    "scale_invariant": false, "points": edges, "color": colour(1.0), "colors": [], "indices": [] }],
        "texts": [{ "pose": pose([m.top_m[0], m.top_m[1], m.top_m[2] + 0.5], UnitQuaternion::identity()),
                    "billboard": true, "font_size": 14.0, "scale_invariant": true, "color": colour(1.0), "text": label }]
    })
}

/// One entity per stairway, coloured by `robot`'s verdict.
pub fn scene(result: &Findings, robot: &str, stamp: Time) -> Value {
    let entities: Vec<Value> = result
        .mapper
        .stairways()
        .into_iter()
        .map(|m| {
            let drawing = result.drawing(m, robot);
            stairway_entity(m, result.frame_id, stamp, drawing.rgb(), &drawing.label)
        })
        .collect();
    json!({ "deletions": [], "entities": entities })
}

/// The models as a refit left them: amber while they form, blue once
/// converged, each labelled with its numbers and observations; the
/// stairways shown before and gone now (merged into another) deleted.
fn models_update(models: &[&StairwayModel], shown: &[ModelKey], frame_id: &str, stamp: Time) -> Value {
    let entities: Vec<Value> = models
        .iter()
        .map(|m| {
            let rgb = if m.converged { [0.2, 0.45, 0.95] } else { [0.95, 0.65, 0.1] };
            let label = format!(
                "stairway {}: h {:.3} m, d {:.3} m, W {:.2} m, P {:.1} deg\n{} steps, {} observations{}",
                m.id,
                m.step_height_m,
                m.step_depth_m,
                m.size_m.width,
                m.pitch_deg,
                m.step_count,
                m.observations,
                if m.converged { ", converged" } else { "" }
            );
            stairway_entity(m, frame_id, stamp, rgb, &label)
        })
        .collect();
    let deletions: Vec<Value> = shown
        .iter()
        .filter(|(id, ..)| !models.iter().any(|m| m.id == *id))
        .map(|(id, ..)| json!({ "timestamp": ts(stamp), "type": 0, "id": format!("stairway-{id}") }))
        .collect();
    json!({ "deletions": deletions, "entities": entities })
}

/// A frame's intrinsics, for Foxglove to place its depth image as a cloud.
fn calibration(c: &PinholeCamera, stamp: Time) -> Value {
    json!({
        "timestamp": ts(stamp), "frame_id": CAMERA_FRAME, "width": c.width, "height": c.height,
        "distortion_model": "plumb_bob", "D": [0.0, 0.0, 0.0, 0.0, 0.0],
        "K": [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "P": [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    })
}

/// A floor's occupancy as nav_msgs gives it (-1 unknown, 0 free, 100
/// occupied), one signed byte a cell, at the floor's elevation.
fn floor_grid(grid: &stairway_plugin::OccupancyGrid, frame_id: &str, stamp: Time) -> Value {
    let g = grid.geometry;
    let data: Vec<u8> = map_msg(grid, frame_id, stamp).data.iter().map(|&v| v as u8).collect();
    json!({
        "timestamp": ts(stamp), "frame_id": frame_id,
        "pose": pose([g.origin_m[0], g.origin_m[1], grid.elevation_m], UnitQuaternion::identity()),
        "column_count": g.cols, "cell_size": { "x": g.resolution_m, "y": g.resolution_m },
        "row_stride": g.cols, "cell_stride": 1,
        // NumericType 2: INT8.
        "fields": [{ "name": "occupancy", "offset": 0, "type": 2 }],
        "data": base64::engine::general_purpose::STANDARD.encode(&data)
    })
}

/// The camera's pose at every frame.
fn camera_path(poses: &[nalgebra::Isometry3<f64>], frame_id: &str, stamp: Time) -> Value {
    let poses: Vec<Value> = poses.iter().map(isometry).collect();
    json!({ "timestamp": ts(stamp), "frame_id": frame_id, "poses": poses })
}

/// The floors as discs at their elevations and each portal as a line from foot to head.
pub fn portal_graph(result: &Findings, stamp: Time) -> Value {
    let floors = result.mapper.floors();
    let spheres: Vec<Value> = result
        .portals
        .iter()
        .flat_map(|p| [p.bottom_m, p.top_m])
        .map(|c| json!({ "pose": pose(c, UnitQuaternion::identity()), "size": { "x": 0.3, "y": 0.3, "z": 0.3 }, "color": { "r": 0.2, "g": 0.4, "b": 0.9, "a": 1.0 } }))
        .collect();
    let lines: Vec<Value> = result
        .portals
        .iter()
        .map(|p| json!({ "type": 0, "pose": pose([0.0; 3], UnitQuaternion::identity()), "thickness": 0.06, "scale_invariant": false,
                        "points": [point(p.bottom_m), point(p.top_m)], "color": { "r": 0.2, "g": 0.4, "b": 0.9, "a": 1.0 }, "colors": [], "indices": [] }))
        .collect();
    let texts: Vec<Value> = floors
        .iter()
        .enumerate()
        .map(|(i, z)| json!({ "pose": pose([0.0, 0.0, *z], UnitQuaternion::identity()), "billboard": true, "font_size": 16.0, "scale_invariant": true,
                             "color": { "r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0 }, "text": format!("floor {i} at {z:.2} m") }))
        .collect();
    let entity = json!({
        "timestamp": ts(stamp), "frame_id": result.frame_id, "id": "portal-graph", "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": false, "metadata": [], "arrows": [], "cubes": [], "cylinders": [], "triangles": [], "models": [],
        "spheres": spheres, "lines": lines, "texts": texts
    });
    json!({ "deletions": [], "entities": [entity] })
}

/// Every stairway's voxel aggregate as x, y, z float32 points.
pub fn edge_points(result: &Findings, stamp: Time) -> Value {
    let mut data = Vec::new();
    for s in result.mapper.tracker().tracked() {
        for (_, p) in s.grid().centroids() {
            for v in [p.x, p.y, p.z] {
                data.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
    }
    json!({
        "timestamp": ts(stamp), "frame_id": result.frame_id, "pose": pose([0.0; 3], UnitQuaternion::identity()),
        "point_stride": 12,
        "fields": [{ "name": "x", "offset": 0, "type": 7 }, { "name": "y", "offset": 4, "type": 7 }, { "name": "z", "offset": 8, "type": 7 }],
        "data": base64::engine::general_purpose::STANDARD.encode(&data)
    })
}

/// `report.json`, `octree.bt`, `floorN.pgm` and `floorN.yaml` (ROS `map_server`
/// maps of each floor's occupancy), and `ROBOT-floorN.png` for each robot and floor.
pub fn write(r: &RunResult, out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let report = out.join("report.json");
    std::fs::write(&report, serde_json::to_string_pretty(&r.report())?)
        .with_context(|| format!("{}: cannot write", report.display()))?;
    r.mapper.octree().tree().write_bt(&out.join("octree.bt"))?;
    let floors = r.floor_grids();
    for (i, grid) in floors.iter().enumerate() {
        // Each floor's occupancy as a ROS map_server map (stairs drawn free, as the flight is no wall).
        let pgm = out.join(format!("floor{i}.pgm"));
        std::fs::write(&pgm, grid.to_pgm()).with_context(|| format!("{}: cannot write", pgm.display()))?;
        let yaml = out.join(format!("floor{i}.yaml"));
        std::fs::write(&yaml, grid.map_yaml(&format!("floor{i}.pgm")))
            .with_context(|| format!("{}: cannot write", yaml.display()))?;
    }
    if floors.is_empty() {
        return Ok(());
    }
    for robot in r.verdicts.iter().map(|(robot, _)| robot) {
        let planner = FloorPlanner::new(floors.to_vec(), r.portals.clone(), robot.clone(), VerdictConfig::default())?;
        crate::output::floors::save_floors(&planner, None, out, |f| format!("{}-floor{f}.png", robot.name))?;
    }
    Ok(())
}
