//! The plugin as a Zenoh node: a thin adapter around [`StairwayMapper`].
//!
//! Subscriber callbacks only copy: the newest depth message waits in a
//! one-slot inbox (a newer one replaces it and the older is counted as
//! dropped, so input faster than the mapper never queues), camera info
//! and TF are decoded into the inbox. One worker thread takes the newest
//! depth message, looks up its camera pose (waiting a bounded while for
//! TF to catch up with its stamp), feeds the mapper, and publishes.

use crate::live::session::zenoh_error;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use stairway_costmap::RobotProfile;
use stairway_plugin::{MapperConfig, StairwayMapper};
use zenoh::pubsub::Subscriber;
use zenoh::query::Queryable;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

mod worker;
use worker::Worker;

use super::fleet::FleetConfig;
use super::keys::{robot_key, valid_id, Topics, FLEET};
use super::rmw_zenoh::Qos;
use super::ros_link::{Refused, RosLink, RosOptions, RosSubscription};
use super::schema::NodeState;
use super::snapshot::{self};
use crate::input::tf::TfBuffer;
use crate::input::FrameSkip;
use crate::pipeline::SkipLog;
use crate::ros::msgs::{self, types, CameraInfo, TfMessage};

/// How a node runs.
#[derive(Clone, Debug)]
pub struct NodeOptions {
    /// Its id in `stairway/<robot-id>/...`.
    pub robot_id: String,
    /// The robot it costs stairways for.
    pub robot: RobotProfile,
    /// How its ROS 2 topics meet Zenoh, the node's ROS name and the
    /// namespace of the robot's topics (and of the ROS outputs).
    pub ros: RosOptions,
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
            ros: RosOptions::default(),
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
    skipped: SkipLog,
}

impl Inbox {
    fn skip(&mut self, reason: &'static str, detail: String) {
        let n = self.skipped.counts.get(reason).copied().unwrap_or(0) + 1;
        if n <= 5 || n.is_power_of_two() {
            tracing::warn!("{detail} (skipped: {reason}, {n} so far)");
        }
        self.skipped.record(FrameSkip { reason, detail });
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

/// The mapper of `options.snapshot` when that file exists (it must be this
/// robot's), else a new one.
fn restore_mapper(options: &NodeOptions) -> Result<StairwayMapper> {
    let Some(path) = options.snapshot.as_deref().filter(|p| p.exists()) else {
        return Ok(StairwayMapper::new(options.mapper.clone())?);
    };
    let stored = snapshot::read(path)?;
    if stored.robot_id != options.robot_id {
        return Err(anyhow!(
            "{}: a snapshot of robot {:?}, not {:?}",
            path.display(),
            stored.robot_id,
            options.robot_id
        ));
    }
    StairwayMapper::restore(options.mapper.clone(), stored.mapper).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// The camera info subscriber: the newest intrinsics, or a skip.
fn subscribe_camera_info(link: &RosLink, shared: &Arc<Shared>, topic: &str) -> Result<RosSubscription> {
    let s = shared.clone();
    link.subscribe(topic, types::CAMERA_INFO, Qos::default(), move |sample: Result<&Sample, Refused>| {
        let decoded = sample.map(|sample| {
            let key = sample.key_expr().to_string();
            (msgs::decode::<CameraInfo>(types::CAMERA_INFO, &sample.payload().to_bytes()), key)
        });
        let mut inbox = s.inbox();
        match decoded {
            Ok((Ok(info), _)) => inbox.info = Some(info),
            Ok((Err(e), key)) => inbox.skip("bad_camera_info", format!("{key}: {e}")),
            Err(r) => inbox.skip(r.reason, r.detail),
        }
    })
}

/// A TF subscriber (`tf` or `tf_static`): transforms into the buffer, and
/// the worker woken, as a frame may be waiting for them.
/// `tf_static` is transient local, as tf2's static listener asks for it.
fn subscribe_tf(link: &RosLink, shared: &Arc<Shared>, topic: &str, is_static: bool) -> Result<RosSubscription> {
    let s = shared.clone();
    let qos = if is_static { Qos::latched() } else { Qos::default() };
    link.subscribe(topic, types::TF, qos, move |sample: Result<&Sample, Refused>| {
        let mut inbox = s.inbox();
        let sample = match sample {
            Ok(sample) => sample,
            Err(r) => return inbox.skip(r.reason, r.detail),
        };
        match msgs::decode::<TfMessage>(types::TF, &sample.payload().to_bytes()) {
            Ok(m) => {
                let bad = inbox.tf.add(&m.transforms, is_static);
                if bad > 0 {
                    inbox.skip("bad_transform", format!("{}: {bad} unusable transforms", sample.key_expr()));
                }
            }
            Err(e) => inbox.skip("bad_tf", format!("{}: {e}", sample.key_expr())),
        }
        drop(inbox);
        s.wake.notify_all();
    })
}

/// The fleet map's subscriber: the newest list, unread, when within `limit` bytes.
fn subscribe_fleet(session: &Session, shared: &Arc<Shared>, limit: usize) -> Result<Subscriber<()>> {
    let s = shared.clone();
    session
        .declare_subscriber(robot_key(FLEET, "stairways"))
        .callback(move |sample: Sample| {
            let mut inbox = s.inbox();
            if sample.payload().len() > limit {
                inbox.skip("fleet_too_large", format!("{}: {} bytes", sample.key_expr(), sample.payload().len()));
            } else {
                inbox.fleet = Some(sample.payload().to_bytes().into_owned());
            }
        })
        .wait()
        .map_err(zenoh_error)
}

/// The depth subscriber: only copies. The newest message waits in a
/// one-slot inbox, and a newer one replaces it (counted as dropped).
fn subscribe_depth(link: &RosLink, shared: &Arc<Shared>, topic: &str, max_image: usize) -> Result<RosSubscription> {
    let s = shared.clone();
    link.subscribe(topic, types::IMAGE, Qos::default(), move |sample: Result<&Sample, Refused>| {
        let sample = match sample {
            Ok(sample) => sample,
            Err(r) => {
                let mut inbox = s.inbox();
                inbox.frames_in += 1;
                return inbox.skip(r.reason, r.detail);
            }
        };
        if sample.payload().len() > max_image {
            let detail =
                format!("{}: {} bytes, over the limit of {max_image}", sample.key_expr(), sample.payload().len());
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
}

/// The queryable on `state_key` that answers with the current state.
fn declare_state(session: &Session, shared: &Arc<Shared>, state_key: String) -> Result<Queryable<()>> {
    let s = shared.clone();
    let reply_key = state_key.clone();
    session
        .declare_queryable(state_key)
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
        .map_err(zenoh_error)
}

/// A running node.
pub struct Node {
    shared: Arc<Shared>,
    worker: Option<JoinHandle<NodeState>>,
    session: Session,
    subscribers: Vec<RosSubscription>,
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
        let mapper = restore_mapper(&options)?;
        let shared = Arc::new(Shared {
            inbox: Mutex::new(Inbox { skipped: SkipLog::keeping_latest(), ..Inbox::default() }),
            wake: Condvar::new(),
            stop: AtomicBool::new(false),
            state: Mutex::new(Arc::new(Vec::new())),
        });
        let link = Arc::new(RosLink::new(&session, options.ros.clone())?);
        let topics = &options.topics;
        let mut subscribers = vec![subscribe_camera_info(&link, &shared, &topics.camera_info)?];
        for (topic, is_static) in [(&topics.tf, false), (&topics.tf_static, true)] {
            subscribers.push(subscribe_tf(&link, &shared, topic, is_static)?);
        }
        subscribers.push(RosSubscription::Plain(subscribe_fleet(&session, &shared, options.fleet.max_payload_bytes)?));
        // Depth last: a player that waits for this subscriber finds the others declared.
        subscribers.push(subscribe_depth(&link, &shared, &topics.depth, options.max_image_bytes)?);
        let restored = mapper.stairways().len();
        let mut worker = Worker::new(link.clone(), options.clone(), mapper, shared.clone())?;
        // The state exists before the queryable that answers it.
        worker.refresh();
        let queryable = declare_state(&session, &shared, robot_key(&options.robot_id, "state"))?;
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
            s.undeclare()?;
        }
        if let Some(q) = self.queryable.take() {
            q.undeclare().wait().map_err(zenoh_error)?;
        }
        self.session.close().wait().map_err(zenoh_error)?;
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
