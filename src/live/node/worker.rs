//! The node's worker thread: takes the newest depth frame from the inbox,
//! runs the mapper on it, and publishes the stairways, the maps, the
//! verdicts and the status.

use crate::input::bag::{camera_of, depth_of};
use crate::input::FrameSkip;
use crate::live::fleet::{distance, parse_fleet};
use crate::live::keys::{robot_key, FLEET};
use crate::live::rmw_zenoh::Qos;
use crate::live::ros_link::{RosLink, RosPublisher};
use crate::live::ros_out::{costmap_msg, map_msg, markers};
use crate::live::schema::{FleetStairway, Latency, NodeState, Source, StairwayReport, Status, VerdictEntry, Verdicts};
use crate::live::session::zenoh_error;
use crate::live::snapshot::{self, Stored};
use crate::pipeline::{judge_all, mapper_skip, Findings, PoseGate};
use crate::ros::msgs::{self, types, Image, Time};
use crate::ros::stairway_msgs::{self, stairway_array, verdict_array};
use anyhow::Result;
use nalgebra::Isometry3;
use stairway_costmap::{Costmap, FloorGraph, FloorLink, RobotProfile, VerdictConfig};
use stairway_plugin::{Portal, StairwayMapper};
use std::collections::hash_map::Entry;
use std::collections::{HashMap, VecDeque};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::pubsub::Publisher;
use zenoh::Wait;

use super::{Arrival, NodeOptions, Shared};

/// The node's JSON keys under `stairway/<robot-id>/`, and its ROS 2 topics.
struct Outputs {
    stairways: Publisher<'static>,
    portals: Publisher<'static>,
    verdicts: Publisher<'static>,
    status: Publisher<'static>,
    /// `/stairway/stairways`: `stairway_msgs/StairwayArray`.
    ros_stairways: RosPublisher,
    /// `/stairway/verdicts`: `stairway_msgs/VerdictArray`.
    ros_verdicts: RosPublisher,
    /// `/stairway/markers`, transient local.
    markers: RosPublisher,
    /// `/stairway/floorN/map` and `/stairway/floorN/costmap`, transient local, by topic.
    grids: HashMap<String, RosPublisher>,
}

/// The ROS topics of the node's results.
const STAIRWAYS_TOPIC: &str = "/stairway/stairways";
const VERDICTS_TOPIC: &str = "/stairway/verdicts";
const MARKERS_TOPIC: &str = "/stairway/markers";

pub(super) struct Worker {
    link: Arc<RosLink>,
    options: NodeOptions,
    shared: Arc<Shared>,
    mapper: StairwayMapper,
    out: Outputs,
    root: Option<String>,
    gate: PoseGate,
    stamp: Time,
    started: Instant,
    processed: u64,
    detections: u64,
    latencies: VecDeque<f64>,
    portals: Vec<Portal>,
    /// This robot's verdict on each portal, made with the portals.
    judged: Vec<(RobotProfile, Vec<stairway_costmap::Verdict>)>,
    /// The state as of the last refresh: what is published and answered.
    current: NodeState,
    fleet: Vec<FleetStairway>,
    last_status: Instant,
    last_maps: Instant,
    rate_mark: (Instant, u64, u64),
    rates: (f64, f64),
    last_snapshot: Instant,
    snapshot_frames: Option<usize>,
}

/// Own stairways and fleet ones closer than this are one \[m\].
const SAME_STAIRWAY_M: f64 = 1.5;

impl Worker {
    pub(super) fn new(
        link: Arc<RosLink>,
        options: NodeOptions,
        mapper: StairwayMapper,
        shared: Arc<Shared>,
    ) -> Result<Self> {
        let id = options.robot_id.clone();
        let session = link.session();
        let publisher =
            |key: String| -> Result<Publisher<'static>> { session.declare_publisher(key).wait().map_err(zenoh_error) };
        let out = Outputs {
            stairways: publisher(robot_key(&id, "stairways"))?,
            portals: publisher(robot_key(&id, "portals"))?,
            verdicts: publisher(robot_key(&id, "verdicts"))?,
            status: publisher(robot_key(&id, "status"))?,
            ros_stairways: link.publisher(STAIRWAYS_TOPIC, stairway_msgs::types::STAIRWAY_ARRAY, Qos::default())?,
            ros_verdicts: link.publisher(VERDICTS_TOPIC, stairway_msgs::types::VERDICT_ARRAY, Qos::default())?,
            markers: link.publisher(MARKERS_TOPIC, types::MARKER_ARRAY, Qos::latched())?,
            grids: HashMap::new(),
        };
        let now = Instant::now();
        Ok(Self {
            link,
            options,
            shared,
            mapper,
            out,
            root: None,
            gate: PoseGate::default(),
            stamp: Time::default(),
            started: now,
            processed: 0,
            detections: 0,
            latencies: VecDeque::new(),
            portals: Vec::new(),
            judged: Vec::new(),
            current: NodeState::default(),
            fleet: Vec::new(),
            last_status: now,
            last_maps: now,
            rate_mark: (now, 0, 0),
            rates: (0.0, 0.0),
            last_snapshot: now,
            snapshot_frames: None,
        })
    }

    pub(super) fn run(mut self) -> NodeState {
        self.refresh();
        self.ask_fleet();
        self.refresh();
        self.publish_all();
        loop {
            let next = {
                let mut inbox = self.shared.inbox();
                let deadline = self.last_status + self.options.status_period;
                while inbox.depth.is_none() && !self.shared.stop.load(Ordering::SeqCst) {
                    let now = Instant::now();
                    if now >= deadline {
                        break;
                    }
                    inbox = match self.shared.wake.wait_timeout(inbox, deadline - now) {
                        Ok((g, _)) => g,
                        Err(p) => p.into_inner().0,
                    };
                }
                inbox.depth.take()
            };
            if self.shared.stop.load(Ordering::SeqCst) {
                break;
            }
            if let Some(arrival) = next {
                self.process(arrival);
            }
            if self.last_status.elapsed() >= self.options.status_period {
                self.refresh();
                self.publish_all();
            }
            if self.last_maps.elapsed() >= self.options.maps_period {
                self.publish_maps();
            }
            if self.last_snapshot.elapsed() >= self.options.snapshot_period {
                self.save();
            }
        }
        self.mapper.finish();
        self.refresh();
        self.publish_all();
        self.publish_maps();
        self.save();
        self.state()
    }

    /// Writes the snapshot, when there is one to write and something changed.
    fn save(&mut self) {
        self.last_snapshot = Instant::now();
        let Some(path) = self.options.snapshot.clone() else {
            return;
        };
        let (frames, _) = self.mapper.counts();
        if self.snapshot_frames == Some(frames) {
            return;
        }
        let result = self.mapper.snapshot().map_err(|e| e.to_string()).and_then(|mapper| {
            let stored = Stored {
                robot_id: self.options.robot_id.clone(),
                saved_s: crate::live::fleet::unix_now_s(),
                stairways: self.current.stairways.clone(),
                mapper,
            };
            snapshot::write(&path, &stored).map_err(|e| e.to_string())
        });
        match result {
            Ok(()) => self.snapshot_frames = Some(frames),
            Err(e) => self.shared.inbox().skip("snapshot_failed", format!("snapshot: {e}")),
        }
    }

    /// The fleet map at start, so a node started late knows it at once.
    fn ask_fleet(&mut self) {
        let Ok(replies) = self.link.session().get(robot_key(FLEET, "state")).timeout(Duration::from_millis(500)).wait()
        else {
            return;
        };
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else {
                continue;
            };
            match serde_json::from_slice::<crate::live::schema::FleetState>(&sample.payload().to_bytes()) {
                Ok(state) => self.fleet = state.stairways,
                Err(e) => self.shared.inbox().skip("bad_fleet_state", format!("{}: {e}", sample.key_expr())),
            }
        }
    }

    fn skip(&self, s: FrameSkip) {
        self.shared.inbox().skip(s.reason, s.detail);
    }

    fn process(&mut self, arrival: Arrival) {
        let image = match msgs::decode::<Image>(types::IMAGE, &arrival.payload) {
            Ok(i) => i,
            Err(e) => {
                let topic = &self.options.topics.depth;
                return self.skip(FrameSkip { reason: "bad_image", detail: format!("{topic}: {e}") });
            }
        };
        let stamp_s = image.header.stamp.seconds();
        let frame =
            self.options.frame.clone().unwrap_or_else(|| image.header.frame_id.trim_start_matches('/').to_owned());
        let Some(info) = self.shared.inbox().info.clone() else {
            let detail = format!("frame at {stamp_s:.3} s: no CameraInfo yet");
            return self.skip(FrameSkip { reason: "no_camera_info", detail });
        };
        let frame_data = camera_of(&info).and_then(|camera| Ok((depth_of(&image, &camera)?, camera)));
        let (depth, camera) = match frame_data {
            Ok(f) => f,
            Err(s) => return self.skip(s),
        };
        let Some(pose) = self.pose_at(&frame, stamp_s) else {
            let detail = format!("frame at {stamp_s:.3} s: no camera pose for {frame:?} at its stamp");
            return self.skip(FrameSkip { reason: "no_pose", detail });
        };
        if let Err(s) = self.gate.check(stamp_s, &pose) {
            return self.skip(s);
        }
        self.stamp = image.header.stamp;
        let before = self.mapper.stairways().iter().map(|m| (m.id, m.observations)).collect::<Vec<_>>();
        match self.mapper.feed(&depth, &camera, &pose) {
            Ok(outcome) => {
                self.processed += 1;
                self.detections += u64::from(outcome.detected);
            }
            Err(e) => return self.skip(mapper_skip(stamp_s, &e)),
        }
        let after = self.mapper.stairways().iter().map(|m| (m.id, m.observations)).collect::<Vec<_>>();
        if after != before {
            self.refresh();
            self.publish_stairways(Some(image.header.stamp.nanos()));
            let ms = arrival.at.elapsed().as_secs_f64() * 1e3;
            if self.latencies.len() >= 1000 {
                self.latencies.pop_front();
            }
            self.latencies.push_back(ms);
        }
        let forget = stamp_s - self.options.tf_cache_s;
        self.shared.inbox().tf.forget_before(forget);
    }

    /// The camera pose at `stamp_s`, waiting up to `tf_wait` for TF news
    /// to reach the stamp, but not once a newer depth frame is waiting.
    fn pose_at(&mut self, frame: &str, stamp_s: f64) -> Option<Isometry3<f64>> {
        let deadline = Instant::now() + self.options.tf_wait;
        let mut inbox = self.shared.inbox();
        loop {
            if self.root.is_none() {
                self.root = inbox.tf.root_of(frame).map(str::to_owned);
            }
            if let Some(root) = &self.root {
                if let Some(p) = inbox.tf.lookup(root, frame, stamp_s) {
                    return Some(p);
                }
            }
            let now = Instant::now();
            let caught_up = inbox.tf.latest_s() >= stamp_s && self.root.is_some();
            if caught_up || now >= deadline || inbox.depth.is_some() || self.shared.stop.load(Ordering::SeqCst) {
                return None;
            }
            inbox = match self.shared.wake.wait_timeout(inbox, deadline - now) {
                Ok((g, _)) => g,
                Err(p) => p.into_inner().0,
            };
        }
    }

    fn frame_id(&self) -> String {
        self.root.clone().unwrap_or_else(|| "map".into())
    }

    /// Portals, verdicts and the fleet's stairways, recomputed.
    pub(super) fn refresh(&mut self) {
        self.portals = self.mapper.portals();
        self.judged = judge_all(&self.robots(), &self.portals);
        let fleet = self.shared.inbox().fleet.take();
        if let Some(bytes) = fleet {
            match parse_fleet(&bytes, &self.options.fleet) {
                Ok(list) => self.fleet = list,
                Err(e) => self.shared.inbox().skip("bad_fleet_stairways", e),
            }
        }
        self.current = self.state();
        if let Ok(bytes) = serde_json::to_vec(&self.current) {
            if let Ok(mut g) = self.shared.state.lock() {
                *g = Arc::new(bytes);
            }
        }
    }

    fn robots(&self) -> [RobotProfile; 1] {
        [self.options.robot.clone()]
    }

    /// The fleet's stairways that none of this robot's own is.
    fn fleet_only(&self) -> Vec<&FleetStairway> {
        let own = self.mapper.stairways();
        self.fleet
            .iter()
            .filter(|f| {
                let mine = f.robots.iter().any(|c| c.robot_id == self.options.robot_id);
                let near = own.iter().any(|m| distance(m.centroid_m, f.model.centroid_m) < SAME_STAIRWAY_M);
                !mine && !near
            })
            .collect()
    }

    fn verdicts(&self) -> Verdicts {
        let robot = &self.options.robot;
        let config = VerdictConfig::default();
        let mut entries = Vec::new();
        let mut links = Vec::new();
        let own = self.judged.first().map_or(&[][..], |(_, v)| v.as_slice());
        for (i, (p, v)) in self.portals.iter().zip(own).enumerate() {
            let down = stairway_costmap::judge_descent(robot, p, &config);
            links.extend(FloorLink::of(i, p, v, &down));
            entries.push(entry(p.stairway, Source::Own, p, v));
        }
        for (k, f) in self.fleet_only().into_iter().enumerate() {
            let p = f.model.portal(Some(0), None);
            let v = stairway_costmap::judge(robot, &p, &config);
            let down = stairway_costmap::judge_descent(robot, &p, &config);
            links.extend(FloorLink::of(self.portals.len() + k, &p, &v, &down));
            entries.push(entry(f.model.id, Source::Fleet, &p, &v));
        }
        let floors = self.mapper.floors();
        let graph = FloorGraph::new(&floors, &links, self.options.mapper.schedule.floor_merge_m);
        let reachable = graph.costs_from(0).iter().enumerate().filter(|(_, c)| c.is_some()).map(|(i, _)| i).collect();
        Verdicts {
            robot_id: self.options.robot_id.clone(),
            robot: robot.name.clone(),
            verdicts: entries,
            floors_m: graph.floors_m(),
            reachable_floors: reachable,
        }
    }

    /// The models, portals and this robot's verdicts as of the last refresh.
    fn findings<'a>(&'a self, frame_id: &'a str) -> Findings<'a> {
        Findings { frame_id, mapper: &self.mapper, portals: &self.portals, verdicts: &self.judged }
    }

    fn stairway_reports(&self) -> Vec<StairwayReport> {
        let frame_id = self.frame_id();
        let findings = self.findings(&frame_id);
        self.mapper.stairways().into_iter().map(|m| findings.stairway_report(m)).collect()
    }

    fn status(&self) -> Status {
        let inbox = self.shared.inbox();
        let mut sorted: Vec<f64> = self.latencies.iter().copied().collect();
        sorted.sort_by(f64::total_cmp);
        let pick = |q: f64| sorted.get(((sorted.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
        Status {
            robot_id: self.options.robot_id.clone(),
            robot: self.options.robot.name.clone(),
            uptime_s: self.started.elapsed().as_secs_f64(),
            frames_in: inbox.frames_in,
            frames_dropped: inbox.dropped,
            frames_processed: self.processed,
            detections: self.detections,
            skipped: inbox.skipped.counts.clone(),
            input_hz: self.rates.0,
            processed_hz: self.rates.1,
            latency_ms: Latency { median: pick(0.5), p99: pick(0.99), samples: sorted.len() },
            stairways: self.mapper.stairways().len(),
            fleet_stairways: self.fleet_only().len(),
            log: inbox.skipped.lines.iter().cloned().collect(),
        }
    }

    fn state(&self) -> NodeState {
        NodeState {
            robot_id: self.options.robot_id.clone(),
            frame_id: self.frame_id(),
            floors_m: self.mapper.floors(),
            stairways: self.stairway_reports(),
            portals: self.portals.clone(),
            verdicts: self.verdicts(),
            status: self.status(),
        }
    }

    fn put_json<T: serde::Serialize>(&self, publisher: &Publisher<'_>, value: &T, stamp_ns: Option<u64>) {
        let Ok(bytes) = serde_json::to_vec(value) else {
            return;
        };
        let mut put = publisher.put(bytes).encoding(zenoh::bytes::Encoding::APPLICATION_JSON);
        if let Some(ns) = stamp_ns {
            put = put.attachment(ns.to_le_bytes().to_vec());
        }
        if let Err(e) = put.wait() {
            tracing::warn!("{}: {e}", publisher.key_expr());
        }
    }

    /// The stairway array; the stamp of the depth frame that changed it
    /// goes along as an attachment: nanoseconds, 8 bytes, little-endian.
    /// The typed arrays go out beside it on `/stairway/stairways` and `/stairway/verdicts`.
    fn publish_stairways(&self, stamp_ns: Option<u64>) {
        self.put_json(&self.out.stairways, &self.current.stairways, stamp_ns);
        let frame_id = self.frame_id();
        let findings = self.findings(&frame_id);
        let stamp = self.stamp;
        let typed = [
            (
                &self.out.ros_stairways,
                msgs::encode(
                    stairway_msgs::types::STAIRWAY_ARRAY,
                    &stairway_array(&findings, &self.options.robot_id, stamp),
                ),
            ),
            (
                &self.out.ros_verdicts,
                msgs::encode(stairway_msgs::types::VERDICT_ARRAY, &verdict_array(&findings, stamp)),
            ),
        ];
        for (publisher, bytes) in typed {
            put_cdr(publisher, bytes, stamp);
        }
    }

    fn publish_all(&mut self) {
        let now = Instant::now();
        let (t0, in0, done0) = self.rate_mark;
        let frames_in = self.shared.inbox().frames_in;
        let dt = now.duration_since(t0).as_secs_f64().max(1e-3);
        self.rates = ((frames_in - in0) as f64 / dt, (self.processed - done0) as f64 / dt);
        self.rate_mark = (now, frames_in, self.processed);
        self.last_status = now;
        self.publish_stairways(None);
        self.put_json(&self.out.portals, &self.portals, None);
        self.put_json(&self.out.verdicts, &self.current.verdicts, None);
        self.put_json(&self.out.status, &self.status(), None);
    }

    /// Each floor's occupancy (`/stairway/floorN/map`) and this robot's
    /// costmap of it (`/stairway/floorN/costmap`), and the markers, all
    /// transient local.
    fn publish_maps(&mut self) {
        self.last_maps = Instant::now();
        let frame_id = self.frame_id();
        let stamp = self.stamp;
        let findings = self.findings(&frame_id);
        put_cdr(
            &self.out.markers,
            msgs::encode(types::MARKER_ARRAY, &markers(&findings, &self.options.robot.name, stamp)),
            stamp,
        );
        let mut grids = Vec::new();
        for (i, grid) in self.mapper.floor_grids().iter().enumerate() {
            let costmap = Costmap::inflate(grid, &self.options.robot);
            grids.push((
                format!("/stairway/floor{i}/map"),
                msgs::encode(types::OCCUPANCY_GRID, &map_msg(grid, &frame_id, stamp)),
            ));
            let costmap = costmap_msg(grid, &costmap, &frame_id, stamp);
            grids.push((format!("/stairway/floor{i}/costmap"), msgs::encode(types::OCCUPANCY_GRID, &costmap)));
        }
        for (topic, bytes) in grids {
            let publisher = match self.out.grids.entry(topic) {
                Entry::Occupied(e) => e.into_mut(),
                Entry::Vacant(e) => match self.link.publisher(e.key(), types::OCCUPANCY_GRID, Qos::latched()) {
                    Ok(p) => e.insert(p),
                    Err(err) => {
                        tracing::warn!("{}: {err}", e.key());
                        continue;
                    }
                },
            };
            put_cdr(publisher, bytes, stamp);
        }
    }
}

/// Puts one encoded message, or says why it could not.
fn put_cdr(publisher: &RosPublisher, bytes: Result<Vec<u8>, msgs::CdrError>, stamp: Time) {
    let result = bytes.map_err(anyhow::Error::from).and_then(|b| publisher.put(b, stamp.nanos() as i64));
    if let Err(e) = result {
        tracing::warn!("{}: {e}", publisher.key());
    }
}

fn entry(stairway: usize, source: Source, p: &Portal, v: &stairway_costmap::Verdict) -> VerdictEntry {
    VerdictEntry {
        stairway,
        source,
        bottom_z_m: p.bottom_m[2],
        top_z_m: p.top_m[2],
        ok: v.ok,
        reasons: v.reasons.clone(),
        probability: v.probability,
        cost: v.cost,
    }
}
