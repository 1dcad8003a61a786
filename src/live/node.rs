//! The plugin as a Zenoh node: a thin adapter around [`StairwayMapper`].
//!
//! Subscriber callbacks only copy: the newest depth message waits in a
//! one-slot inbox (a newer one replaces it and the older is counted as
//! dropped, so input faster than the mapper never queues), camera info
//! and TF are decoded into the inbox. One worker thread takes the newest
//! depth message, looks up its camera pose (waiting a bounded while for
//! TF to catch up with its stamp), feeds the mapper, and publishes.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use nalgebra::Isometry3;
use stairway_costmap::{Costmap, FloorGraph, FloorLink, RobotProfile, VerdictConfig};
use stairway_plugin::{MapperConfig, MapperError, Portal, StairwayMapper};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::query::Queryable;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use super::fleet::{distance, parse_fleet, FleetConfig};
use super::keys::{robot_key, topic_key, valid_id, Topics, FLEET};
use super::ros_out::{costmap_msg, map_msg, markers};
use super::schema::{FleetStairway, Latency, NodeState, Source, StairwayReport, Status, VerdictEntry, Verdicts};
use super::snapshot::{self, Stored};
use crate::pipeline::{judge_all, Findings, FrameSkip, PoseGate};
use crate::ros::bag::{camera_of, depth_of};
use crate::ros::msgs::{self, types, CameraInfo, Image, TfMessage, Time};
use crate::ros::tf::TfBuffer;

/// How a node runs.
#[derive(Clone, Debug)]
pub struct NodeOptions {
    /// Its id in `stairway/<robot-id>/...`.
    pub robot_id: String,
    /// The robot it costs stairways for.
    pub robot: RobotProfile,
    /// The bridge namespace of the robot's topics (and of the ROS outputs).
    pub namespace: Option<String>,
    /// The topics it listens to.
    pub topics: Topics,
    /// The mapper's settings.
    pub mapper: MapperConfig,
    /// The camera's frame (default: each image's `frame_id`).
    pub frame: Option<String>,
    /// How often status, portals and verdicts go out. Default 1 s.
    pub status_period: Duration,
    /// How often the floor grids and markers go out. Default 5 s.
    pub maps_period: Duration,
    /// How long a depth frame waits for TF to reach its stamp. Default 0.2 s.
    pub tf_wait: Duration,
    /// TF kept for lookups \[s\]. Default 10 (tf2's cache).
    pub tf_cache_s: f64,
    /// Limits on the fleet's messages.
    pub fleet: FleetConfig,
    /// Where the node keeps its state across restarts: restored at start,
    /// replaced atomically every `snapshot_period` and at shutdown.
    pub snapshot: Option<std::path::PathBuf>,
    /// How often the snapshot is written (when something changed). Default 2 s.
    pub snapshot_period: Duration,
    /// Depth messages larger than this are refused unread \[bytes\]. Default 64 MiB.
    pub max_image_bytes: usize,
}

impl NodeOptions {
    /// Defaults for `robot` as `robot_id`.
    pub fn new(robot_id: &str, robot: RobotProfile) -> Self {
        Self {
            robot_id: robot_id.to_owned(),
            robot,
            namespace: None,
            topics: Topics::default(),
            mapper: MapperConfig::default(),
            frame: None,
            status_period: Duration::from_secs(1),
            maps_period: Duration::from_secs(5),
            tf_wait: Duration::from_millis(200),
            tf_cache_s: 10.0,
            fleet: FleetConfig::default(),
            snapshot: None,
            snapshot_period: Duration::from_secs(2),
            max_image_bytes: 64 << 20,
        }
    }
}

struct Arrival {
    at: Instant,
    payload: Vec<u8>,
}

#[derive(Default)]
struct Inbox {
    depth: Option<Arrival>,
    info: Option<CameraInfo>,
    tf: TfBuffer,
    fleet: Option<Vec<u8>>,
    frames_in: u64,
    dropped: u64,
    skipped: BTreeMap<String, u64>,
    log: VecDeque<String>,
}

impl Inbox {
    fn skip(&mut self, reason: &str, detail: String) {
        let n = self.skipped.entry(reason.to_owned()).or_default();
        *n += 1;
        if *n <= 5 || n.is_power_of_two() {
            tracing::warn!("{detail} (skipped: {reason}, {n} so far)");
        }
        if self.log.len() >= 20 {
            self.log.pop_front();
        }
        self.log.push_back(detail);
    }
}

struct Shared {
    inbox: Mutex<Inbox>,
    wake: Condvar,
    stop: AtomicBool,
    /// The current [`NodeState`] as JSON, for the queryable.
    state: Mutex<Arc<Vec<u8>>>,
}

impl Shared {
    fn inbox(&self) -> MutexGuard<'_, Inbox> {
        self.inbox.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// A running node.
pub struct Node {
    shared: Arc<Shared>,
    worker: Option<JoinHandle<NodeState>>,
    session: Session,
    subscribers: Vec<Subscriber<()>>,
    queryable: Option<Queryable<()>>,
    robot_id: String,
    restored: usize,
}

impl Node {
    /// Starts a node on `session`: declares its subscribers, publishers and
    /// queryable, asks the fleet for its map, and starts the worker.
    pub fn start(session: Session, options: NodeOptions) -> Result<Self> {
        valid_id(&options.robot_id).map_err(|e| anyhow!(e))?;
        if options.robot_id == FLEET {
            return Err(anyhow!("robot id {FLEET:?} is the fleet merger's"));
        }
        let mapper = match options.snapshot.as_deref().filter(|p| p.exists()) {
            Some(path) => {
                let stored = snapshot::read(path)?;
                if stored.robot_id != options.robot_id {
                    return Err(anyhow!(
                        "{}: a snapshot of robot {:?}, not {:?}",
                        path.display(),
                        stored.robot_id,
                        options.robot_id
                    ));
                }
                StairwayMapper::restore(options.mapper.clone(), stored.mapper)
                    .map_err(|e| anyhow!("{}: {e}", path.display()))?
            }
            None => StairwayMapper::new(options.mapper.clone())?,
        };
        let shared = Arc::new(Shared {
            inbox: Mutex::new(Inbox::default()),
            wake: Condvar::new(),
            stop: AtomicBool::new(false),
            state: Mutex::new(Arc::new(Vec::new())),
        });
        let ns = options.namespace.as_deref();
        let z = |e: zenoh::Error| anyhow!("{e}");
        let mut subscribers = Vec::new();

        let s = shared.clone();
        let key = topic_key(ns, &options.topics.camera_info);
        subscribers.push(
            session
                .declare_subscriber(&key)
                .callback(move |sample: Sample| {
                    let decoded = msgs::decode::<CameraInfo>(types::CAMERA_INFO, &sample.payload().to_bytes());
                    let mut inbox = s.inbox();
                    match decoded {
                        Ok(info) => inbox.info = Some(info),
                        Err(e) => inbox.skip("bad_camera_info", format!("{}: {e}", sample.key_expr())),
                    }
                })
                .wait()
                .map_err(z)?,
        );
        for (topic, is_static) in [(&options.topics.tf, false), (&options.topics.tf_static, true)] {
            let s = shared.clone();
            let key = topic_key(ns, topic);
            subscribers.push(
                session
                    .declare_subscriber(&key)
                    .callback(move |sample: Sample| {
                        let decoded = msgs::decode::<TfMessage>(types::TF, &sample.payload().to_bytes());
                        let mut inbox = s.inbox();
                        match decoded {
                            Ok(m) => {
                                let bad = inbox.tf.add(&m.transforms, is_static);
                                if bad > 0 {
                                    inbox.skip(
                                        "bad_transform",
                                        format!("{}: {bad} unusable transforms", sample.key_expr()),
                                    );
                                }
                            }
                            Err(e) => inbox.skip("bad_tf", format!("{}: {e}", sample.key_expr())),
                        }
                        drop(inbox);
                        s.wake.notify_all();
                    })
                    .wait()
                    .map_err(z)?,
            );
        }
        let s = shared.clone();
        let limit = options.fleet.max_payload_bytes;
        subscribers.push(
            session
                .declare_subscriber(robot_key(FLEET, "stairways"))
                .callback(move |sample: Sample| {
                    let mut inbox = s.inbox();
                    if sample.payload().len() > limit {
                        inbox.skip(
                            "fleet_too_large",
                            format!("{}: {} bytes", sample.key_expr(), sample.payload().len()),
                        );
                    } else {
                        inbox.fleet = Some(sample.payload().to_bytes().into_owned());
                    }
                })
                .wait()
                .map_err(z)?,
        );
        // Depth last: a player that waits for this subscriber finds the others declared.
        let s = shared.clone();
        let max_image = options.max_image_bytes;
        let key = topic_key(ns, &options.topics.depth);
        subscribers.push(
            session
                .declare_subscriber(&key)
                .callback(move |sample: Sample| {
                    if sample.payload().len() > max_image {
                        let detail = format!(
                            "{}: {} bytes, over the limit of {max_image}",
                            sample.key_expr(),
                            sample.payload().len()
                        );
                        let mut inbox = s.inbox();
                        inbox.frames_in += 1;
                        return inbox.skip("too_large", detail);
                    }
                    let payload = sample.payload().to_bytes().into_owned();
                    let mut inbox = s.inbox();
                    inbox.frames_in += 1;
                    if inbox.depth.replace(Arrival { at: Instant::now(), payload }).is_some() {
                        inbox.dropped += 1;
                    }
                    drop(inbox);
                    s.wake.notify_all();
                })
                .wait()
                .map_err(z)?,
        );
        let restored = mapper.stairways().len();
        let mut worker = Worker::new(session.clone(), options.clone(), mapper, shared.clone())?;
        // The state exists before the queryable that answers it.
        worker.refresh();
        let s = shared.clone();
        let state_key = robot_key(&options.robot_id, "state");
        let reply_key = state_key.clone();
        let queryable = session
            .declare_queryable(&state_key)
            .callback(move |query| {
                let state = s.state.lock().map(|g| g.clone()).unwrap_or_default();
                let replied = if state.is_empty() {
                    query.reply_err("no state yet").wait()
                } else {
                    query.reply(&reply_key, state.as_slice()).wait()
                };
                if let Err(e) = replied {
                    tracing::warn!("{reply_key}: reply failed: {e}");
                }
            })
            .wait()
            .map_err(z)?;

        let robot_id = options.robot_id.clone();
        let worker =
            std::thread::Builder::new().name(format!("stairway-node-{robot_id}")).spawn(move || worker.run())?;
        Ok(Self { shared, worker: Some(worker), session, subscribers, queryable: Some(queryable), robot_id, restored })
    }

    /// The current state, as the queryable answers it.
    pub fn state(&self) -> Option<NodeState> {
        let bytes = self.shared.state.lock().ok()?.clone();
        serde_json::from_slice(&bytes).ok()
    }

    /// Stairways restored from the snapshot at start.
    pub fn restored(&self) -> usize {
        self.restored
    }

    /// The robot id.
    pub fn robot_id(&self) -> &str {
        &self.robot_id
    }

    /// Stops the worker (after a last publication of everything),
    /// undeclares the node's subscribers and queryable, and closes the
    /// session; returns the final state.
    pub fn shutdown(mut self) -> Result<NodeState> {
        let state = self.stop_worker();
        for s in self.subscribers.drain(..) {
            s.undeclare().wait().map_err(|e| anyhow!("{e}"))?;
        }
        if let Some(q) = self.queryable.take() {
            q.undeclare().wait().map_err(|e| anyhow!("{e}"))?;
        }
        self.session.close().wait().map_err(|e| anyhow!("{e}"))?;
        state.ok_or_else(|| anyhow!("the node's worker thread panicked"))
    }

    fn stop_worker(&mut self) -> Option<NodeState> {
        self.shared.stop.store(true, Ordering::SeqCst);
        self.shared.wake.notify_all();
        self.worker.take().and_then(|w| w.join().ok())
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        self.stop_worker();
    }
}

struct Outputs {
    stairways: Publisher<'static>,
    portals: Publisher<'static>,
    verdicts: Publisher<'static>,
    status: Publisher<'static>,
    markers: Publisher<'static>,
    grids: HashMap<String, Publisher<'static>>,
}

struct Worker {
    session: Session,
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
    fn new(session: Session, options: NodeOptions, mapper: StairwayMapper, shared: Arc<Shared>) -> Result<Self> {
        let id = options.robot_id.clone();
        let ns = options.namespace.as_deref();
        let publisher = |key: String| -> Result<Publisher<'static>> {
            session.declare_publisher(key).wait().map_err(|e| anyhow!("{e}"))
        };
        let out = Outputs {
            stairways: publisher(robot_key(&id, "stairways"))?,
            portals: publisher(robot_key(&id, "portals"))?,
            verdicts: publisher(robot_key(&id, "verdicts"))?,
            status: publisher(robot_key(&id, "status"))?,
            markers: publisher(topic_key(ns, "/stairway/markers"))?,
            grids: HashMap::new(),
        };
        let now = Instant::now();
        Ok(Self {
            session,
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

    fn run(mut self) -> NodeState {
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
                saved_s: super::fleet::unix_now_s(),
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
        let Ok(replies) = self.session.get(robot_key(FLEET, "state")).timeout(Duration::from_millis(500)).wait() else {
            return;
        };
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else {
                continue;
            };
            match serde_json::from_slice::<super::schema::FleetState>(&sample.payload().to_bytes()) {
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
                let key = topic_key(self.options.namespace.as_deref(), &self.options.topics.depth);
                return self.skip(FrameSkip { reason: "bad_image", detail: format!("{key}: {e}") });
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
            Err(e) => {
                let reason = match e {
                    MapperError::Pose => "bad_pose",
                    MapperError::NoDepth => "no_depth",
                    _ => "bad_image",
                };
                return self.skip(FrameSkip { reason, detail: format!("frame at {stamp_s:.3} s: {e}") });
            }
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
    fn refresh(&mut self) {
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
            links.extend(FloorLink::of(i, p, v, robot.may_descend));
            entries.push(entry(p.stairway, Source::Own, p, v));
        }
        for (k, f) in self.fleet_only().into_iter().enumerate() {
            let p = f.model.portal(0, None);
            let v = stairway_costmap::judge(robot, &p, &config);
            links.extend(FloorLink::of(self.portals.len() + k, &p, &v, robot.may_descend));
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
            skipped: inbox.skipped.clone(),
            input_hz: self.rates.0,
            processed_hz: self.rates.1,
            latency_ms: Latency { median: pick(0.5), p99: pick(0.99), samples: sorted.len() },
            stairways: self.mapper.stairways().len(),
            fleet_stairways: self.fleet_only().len(),
            log: inbox.log.iter().cloned().collect(),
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
    fn publish_stairways(&self, stamp_ns: Option<u64>) {
        self.put_json(&self.out.stairways, &self.current.stairways, stamp_ns);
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

    /// Each floor's occupancy (`stairway/floorN/map`) and this robot's
    /// costmap of it (`stairway/floorN/costmap`), and the markers.
    fn publish_maps(&mut self) {
        self.last_maps = Instant::now();
        let frame_id = self.frame_id();
        let stamp = self.stamp;
        let findings = self.findings(&frame_id);
        let array = markers(&findings, &self.options.robot.name, stamp);
        let mut messages = vec![(self.out.markers.key_expr().to_string(), msgs::encode(types::MARKER_ARRAY, &array))];
        let ns = self.options.namespace.as_deref();
        for (i, grid) in self.mapper.floor_grids().iter().enumerate() {
            let costmap = Costmap::inflate(grid, &self.options.robot);
            messages.push((
                topic_key(ns, &format!("/stairway/floor{i}/map")),
                msgs::encode(types::OCCUPANCY_GRID, &map_msg(grid, &frame_id, stamp)),
            ));
            messages.push((
                topic_key(ns, &format!("/stairway/floor{i}/costmap")),
                msgs::encode(types::OCCUPANCY_GRID, &costmap_msg(grid, &costmap, &frame_id, stamp)),
            ));
        }
        for (key, bytes) in messages {
            let bytes = match bytes {
                Ok(b) => b,
                Err(e) => {
                    tracing::warn!("{key}: {e}");
                    continue;
                }
            };
            let result = if key == self.out.markers.key_expr().as_str() {
                self.out.markers.put(bytes).wait()
            } else {
                if !self.out.grids.contains_key(&key) {
                    match self.session.declare_publisher(key.clone()).wait() {
                        Ok(p) => {
                            self.out.grids.insert(key.clone(), p);
                        }
                        Err(e) => {
                            tracing::warn!("{key}: {e}");
                            continue;
                        }
                    }
                }
                match self.out.grids.get(&key) {
                    Some(p) => p.put(bytes).wait(),
                    None => continue,
                }
            };
            if let Err(e) = result {
                tracing::warn!("{key}: {e}");
            }
        }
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
