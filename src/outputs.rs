//! What `stairway run` and the demo leave behind: `report.json`,
//! `octree.bt`, a picture of each floor per robot, and `results.mcap`,
//! which Foxglove opens: the input depth (`sensor_msgs/msg/Image`, CDR),
//! per robot a `foxglove.SceneUpdate` of the stairways (box, plane, step
//! edges) coloured by that robot's verdict, the portal graph, and the
//! aggregated edge points as a `foxglove.PointCloud` (JSON encoded).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use base64::Engine;
use nalgebra::UnitQuaternion;
use serde_json::{json, Value};
use stairway_costmap::{FloorPlanner, VerdictConfig};

use crate::pipeline::{Drawing, Findings, InputFrame, RunResult};
use crate::ros::msgs::{self, types, Header, Image, Time};

/// Writes the input depth every `depth_every`-th frame, then the results, into one MCAP.
pub struct ResultsMcap {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    depth: u16,
    depth_every: usize,
    seen: usize,
    last_stamp: Time,
    sequence: u32,
}

fn json_schema(writer: &mut mcap::Writer<BufWriter<File>>, name: &str) -> mcap::McapResult<u16> {
    writer.add_schema(name, "jsonschema", br#"{"type":"object"}"#)
}

impl ResultsMcap {
    /// Creates `path`.
    pub fn create(path: &Path, depth_every: usize) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("{}: cannot create", path.display()))?;
        let mut writer = mcap::Writer::new(BufWriter::new(file)).with_context(|| format!("{}", path.display()))?;
        let definition = msgs::definition(types::IMAGE).unwrap_or_default();
        let schema = writer.add_schema(types::IMAGE, "ros2msg", definition.as_bytes())?;
        let depth = writer.add_channel(schema, "/camera/depth/image_raw", "cdr", &BTreeMap::new())?;
        Ok(Self {
            path: path.to_owned(),
            writer,
            depth,
            depth_every: depth_every.max(1),
            seen: 0,
            last_stamp: Time::default(),
            sequence: 0,
        })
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

    /// Records a frame's depth (every `depth_every`-th call).
    pub fn frame(&mut self, frame: &InputFrame) -> Result<()> {
        self.seen += 1;
        let stamp = Time::from_seconds(frame.stamp_s.max(0.0));
        self.last_stamp = stamp;
        if (self.seen - 1) % self.depth_every != 0 {
            return Ok(());
        }
        let header = Header { stamp, frame_id: "camera_depth_optical_frame".into() };
        let image = Image::depth_16uc1(header, &frame.depth);
        let bytes = msgs::encode(types::IMAGE, &image)?;
        let channel = self.depth;
        self.put(channel, stamp, &bytes)
    }

    /// Writes the scene, the portal graph and the edge points at the last stamp, and closes the file.
    pub fn finish(mut self, result: &RunResult) -> Result<()> {
        let stamp = self.last_stamp;
        for (robot, _) in &result.verdicts {
            let schema = json_schema(&mut self.writer, "foxglove.SceneUpdate")?;
            let topic = format!("/stairway/scene/{}", robot.name);
            let channel = self.writer.add_channel(schema, &topic, "json", &BTreeMap::new())?;
            let scene = scene(&result.findings(), &robot.name, stamp);
            self.put(channel, stamp, serde_json::to_string(&scene)?.as_bytes())?;
        }
        let schema = json_schema(&mut self.writer, "foxglove.SceneUpdate")?;
        let channel = self.writer.add_channel(schema, "/stairway/portals", "json", &BTreeMap::new())?;
        self.put(channel, stamp, serde_json::to_string(&portal_graph(&result.findings(), stamp))?.as_bytes())?;
        let schema = json_schema(&mut self.writer, "foxglove.PointCloud")?;
        let channel = self.writer.add_channel(schema, "/stairway/edge_points", "json", &BTreeMap::new())?;
        self.put(channel, stamp, serde_json::to_string(&edge_points(&result.findings(), stamp))?.as_bytes())?;
        self.writer.finish().with_context(|| format!("{}", self.path.display()))?;
        Ok(())
    }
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

fn colour(drawing: &Drawing, alpha: f64) -> Value {
    let [r, g, b] = drawing.rgb();
    json!({ "r": r, "g": g, "b": b, "a": alpha })
}

/// One entity per stairway: its box, its plane (a thin box along the
/// slope), its step edges and a label, coloured by `robot`'s verdict.
pub fn scene(result: &Findings, robot: &str, stamp: Time) -> Value {
    let entities: Vec<Value> = result
        .mapper
        .stairways()
        .into_iter()
        .map(|m| {
            let drawing = result.drawing(m, robot);
            let (yaw, slope, label) = (drawing.yaw, drawing.slope, &drawing.label);
            let [h, w, d] = m.size_m;
            let length = h.hypot(d);
            let edges: Vec<Value> = m.edges_m.iter().flat_map(|e| [point(e[0]), point(e[1])]).collect();
            json!({
                "timestamp": ts(stamp), "frame_id": result.frame_id, "id": format!("stairway-{}", m.id),
                "lifetime": { "sec": 0, "nsec": 0 }, "frame_locked": false, "metadata": [],
                "arrows": [], "spheres": [], "cylinders": [], "triangles": [], "models": [],
                "cubes": [
                    { "pose": pose(m.centroid_m, yaw), "size": { "x": d, "y": w, "z": h }, "color": colour(&drawing, 0.15) },
                    { "pose": pose(m.centroid_m, slope), "size": { "x": length, "y": w, "z": 0.01 }, "color": colour(&drawing, 0.45) }
                ],
                "lines": [{ "type": 2, "pose": pose([0.0; 3], UnitQuaternion::identity()), "thickness": 0.03,
                            "scale_invariant": false, "points": edges, "color": colour(&drawing, 1.0), "colors": [], "indices": [] }],
                "texts": [{ "pose": pose([m.top_m[0], m.top_m[1], m.top_m[2] + 0.5], UnitQuaternion::identity()),
                            "billboard": true, "font_size": 14.0, "scale_invariant": true, "color": colour(&drawing, 1.0), "text": label }]
            })
        })
        .collect();
    json!({ "deletions": [], "entities": entities })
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
        crate::floor_picture::save_floors(&planner, None, out, |f| format!("{}-floor{f}.png", robot.name))?;
    }
    Ok(())
}

/// Frames decoded, and frames detected, ahead of the pipeline, at most:
/// 16 rather than 8 took the office from 305-312 to 311-338 frames/s (the
/// octree's frames and the detector's cluttered ones come in bursts), for
/// 10 MB more.
const READ_AHEAD: usize = 16;

/// A finished run whose outputs are not written yet.
pub struct Recording {
    /// The run (its `frame_id` may still be set before [`finish`](Self::finish)).
    pub result: RunResult,
    mcap: Option<(ResultsMcap, PathBuf)>,
}

impl Recording {
    /// Writes the results into the folder given to [`run_into`], if any.
    pub fn finish(self) -> Result<RunResult> {
        if let Some((mcap, dir)) = self.mcap {
            mcap.finish(&self.result)?;
            write(&self.result, &dir)?;
        }
        Ok(self.result)
    }
}

/// Runs the pipeline, recording the input depth into `out/results.mcap`
/// (every 10th frame) as it goes; [`Recording::finish`] writes the rest.
/// The frames are read and decoded on a second thread and run through the
/// detector on a third, each up to `READ_AHEAD` frames ahead, so that
/// decoding (PNG, CDR, decompression) and detection overlap with the maps
/// and the modeler.
pub fn run_into(
    frames: impl Iterator<Item = Result<InputFrame, crate::pipeline::FrameSkip>> + Send,
    frame_id: &str,
    config: stairway_plugin::MapperConfig,
    robots: &[stairway_costmap::RobotProfile],
    out: Option<&Path>,
    progress: &mut dyn FnMut(usize),
) -> Result<Recording> {
    let mut mcap = match out {
        Some(dir) => {
            std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
            Some(ResultsMcap::create(&dir.join("results.mcap"), 10)?)
        }
        None => None,
    };
    let mut failed = None;
    let mut record = |f: &InputFrame| {
        if let (Some(m), None) = (mcap.as_mut(), failed.as_ref()) {
            failed = m.frame(f).err();
        }
    };
    // Three threads: one reads and decodes, one runs the detector with the
    // pose each frame came with (it needs nothing from the maps), and this
    // one updates the maps and the modeler. On two cores the scheduler
    // shares them out: with decoding and detecting on one thread, that
    // thread took 54 % of the run's samples and this one 43 %.
    let mut detector = stairway_plugin::StairEdgeDetector::new(config.detector.clone())?;
    let result = std::thread::scope(|scope| {
        let (decoded_tx, decoded_rx) = std::sync::mpsc::sync_channel(READ_AHEAD);
        let (tx, rx) = std::sync::mpsc::sync_channel(READ_AHEAD);
        scope.spawn(move || {
            for f in frames {
                if decoded_tx.send(f).is_err() {
                    break;
                }
            }
        });
        scope.spawn(move || {
            for f in decoded_rx {
                let detection = f.as_ref().ok().and_then(|f: &InputFrame| {
                    let pose = f.pose.as_ref()?;
                    Some(stairway_plugin::detect_frame(&mut detector, &f.depth, &f.camera, pose))
                });
                if tx.send((f, detection)).is_err() {
                    break;
                }
            }
        });
        crate::pipeline::run_detected(rx.into_iter(), frame_id, config, robots, progress, &mut record)
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    Ok(Recording { result, mcap: mcap.zip(out.map(Path::to_path_buf)) })
}
