//! The fleet merger as a Zenoh service (a build with the `zenoh` feature).

use crate::live::session::zenoh_error;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use zenoh::Wait;

use super::{parse_stairways, unix_now_s, FleetConfig, FleetMap};
use crate::live::keys::{robot_key, robot_of, FLEET, ROOT};
use crate::live::schema::FleetState;

/// The queryable of `stairway/fleet/state`.
fn declare_state(session: &zenoh::Session, shared: &Arc<FleetShared>) -> anyhow::Result<zenoh::query::Queryable<()>> {
    let s = shared.clone();
    let key = robot_key(FLEET, "state");
    let reply_key = key.clone();
    session
        .declare_queryable(key)
        .callback(move |query| {
            let state = s.map().state();
            match serde_json::to_vec(&state) {
                Ok(bytes) => {
                    if let Err(e) = query.reply(&reply_key, bytes).wait() {
                        tracing::warn!("{reply_key}: {e}");
                    }
                }
                Err(e) => tracing::warn!("{reply_key}: {e}"),
            }
        })
        .wait()
        .map_err(zenoh_error)
}

/// Asks the nodes already running for their state and takes their stairways.
fn take_running_nodes(session: &zenoh::Session, shared: &FleetShared) -> anyhow::Result<()> {
    // Long enough for the nodes on a network to answer, short enough not to hold up a start.
    const WAIT: Duration = Duration::from_millis(500);
    let replies = session.get(format!("{ROOT}/*/state")).timeout(WAIT).wait().map_err(zenoh_error)?;
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else {
            continue;
        };
        let key = sample.key_expr().as_str().to_owned();
        if robot_of(&key) == Some(FLEET) {
            continue;
        }
        match serde_json::from_slice::<serde_json::Value>(&sample.payload().to_bytes()) {
            Ok(v) => {
                let stairways = serde_json::to_vec(&v["stairways"]).unwrap_or_default();
                shared.take(&key, &stairways);
            }
            Err(e) => tracing::warn!("{key}: not a node state: {e}"),
        }
    }
    Ok(())
}

/// The worker: publishes each change at once (coalesced), and the whole map
/// once a second for late subscribers, until stopped; then once more.
fn publish_loop(s: &FleetShared, publisher: &zenoh::pubsub::Publisher<'_>) {
    let publish = |s: &FleetShared| {
        let list = s.map().stairways();
        if let Ok(bytes) = serde_json::to_vec(&list) {
            let put = publisher.put(bytes).encoding(zenoh::bytes::Encoding::APPLICATION_JSON);
            if let Err(e) = put.wait() {
                tracing::warn!("{}: {e}", publisher.key_expr());
            }
        }
    };
    publish(s);
    let mut last = Instant::now();
    while !s.stop.load(Ordering::SeqCst) {
        {
            let guard = s.map();
            let _unused = s.dirty.wait_timeout(guard, Duration::from_millis(200));
        }
        if s.pending.swap(false, Ordering::SeqCst) || last.elapsed() >= Duration::from_secs(1) {
            publish(s);
            last = Instant::now();
        }
    }
    publish(s);
}

struct FleetShared {
    map: std::sync::Mutex<FleetMap>,
    dirty: std::sync::Condvar,
    pending: std::sync::atomic::AtomicBool,
    stop: std::sync::atomic::AtomicBool,
}

impl FleetShared {
    fn map(&self) -> std::sync::MutexGuard<'_, FleetMap> {
        self.map.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Takes one robot's message on `key`.
    fn take(&self, key: &str, payload: &[u8]) {
        use std::sync::atomic::Ordering;
        let Some(robot) = crate::live::keys::robot_of(key).filter(|r| *r != crate::live::keys::FLEET) else {
            return;
        };
        let mut map = self.map();
        let parsed = parse_stairways(robot, payload, map.config());
        match parsed {
            Ok(list) => map.update(robot, list, unix_now_s()),
            Err(why) => {
                tracing::warn!("{key}: refused: {why}");
                map.refuse(&why);
            }
        }
        drop(map);
        self.pending.store(true, Ordering::SeqCst);
        self.dirty.notify_all();
    }
}

/// The fleet merger on Zenoh: subscribes to `stairway/*/stairways`,
/// publishes the fused map on `stairway/fleet/stairways` (after every
/// change, coalesced) and answers `stairway/fleet/state`.
pub struct FleetService {
    shared: std::sync::Arc<FleetShared>,
    worker: Option<std::thread::JoinHandle<()>>,
    subscriber: Option<zenoh::pubsub::Subscriber<()>>,
    queryable: Option<zenoh::query::Queryable<()>>,
    session: zenoh::Session,
}

impl FleetService {
    /// Starts the merger on `session`; first asks every node for its state
    /// (`stairway/*/state`), so a merger started late has the fleet at once.
    pub fn start(session: zenoh::Session, config: FleetConfig) -> anyhow::Result<Self> {
        let shared = Arc::new(FleetShared {
            map: Mutex::new(FleetMap::new(config)),
            dirty: Condvar::new(),
            pending: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let s = shared.clone();
        let subscriber = session
            .declare_subscriber(format!("{ROOT}/*/stairways"))
            .callback(move |sample: zenoh::sample::Sample| {
                s.take(sample.key_expr().as_str(), &sample.payload().to_bytes());
            })
            .wait()
            .map_err(zenoh_error)?;
        let queryable = declare_state(&session, &shared)?;
        take_running_nodes(&session, &shared)?;
        let publisher = session.declare_publisher(robot_key(FLEET, "stairways")).wait().map_err(zenoh_error)?;
        let s = shared.clone();
        let worker =
            std::thread::Builder::new().name("stairway-fleet".into()).spawn(move || publish_loop(&s, &publisher))?;
        Ok(Self { shared, worker: Some(worker), subscriber: Some(subscriber), queryable: Some(queryable), session })
    }

    /// The fleet's state now.
    pub fn state(&self) -> FleetState {
        self.shared.map().state()
    }

    /// Stops publishing, undeclares, closes the session.
    pub fn shutdown(mut self) -> anyhow::Result<FleetState> {
        use zenoh::Wait;
        self.stop_worker();
        if let Some(s) = self.subscriber.take() {
            s.undeclare().wait().map_err(zenoh_error)?;
        }
        if let Some(q) = self.queryable.take() {
            q.undeclare().wait().map_err(zenoh_error)?;
        }
        let state = self.state();
        self.session.close().wait().map_err(zenoh_error)?;
        Ok(state)
    }

    fn stop_worker(&mut self) {
        self.shared.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        self.shared.dirty.notify_all();
        if let Some(w) = self.worker.take() {
            let _joined = w.join();
        }
    }
}

impl Drop for FleetService {
    fn drop(&mut self) {
        self.stop_worker();
    }
}
