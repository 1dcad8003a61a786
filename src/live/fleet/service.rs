//! The fleet merger as a Zenoh service (a build with the `zenoh` feature).

use super::{parse_stairways, unix_now_s, FleetConfig, FleetMap};
use crate::live::schema::FleetState;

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
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::sync::{Arc, Condvar, Mutex};
        use zenoh::Wait;
        let z = |e: zenoh::Error| anyhow::anyhow!("{e}");
        let shared = Arc::new(FleetShared {
            map: Mutex::new(FleetMap::new(config)),
            dirty: Condvar::new(),
            pending: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let s = shared.clone();
        let subscriber = session
            .declare_subscriber(format!("{}/*/stairways", crate::live::keys::ROOT))
            .callback(move |sample: zenoh::sample::Sample| {
                s.take(sample.key_expr().as_str(), &sample.payload().to_bytes());
            })
            .wait()
            .map_err(z)?;
        let s = shared.clone();
        let key = crate::live::keys::robot_key(crate::live::keys::FLEET, "state");
        let reply_key = key.clone();
        let queryable = session
            .declare_queryable(&key)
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
            .map_err(z)?;
        // The nodes already running.
        let replies = session
            .get(format!("{}/*/state", crate::live::keys::ROOT))
            .timeout(std::time::Duration::from_millis(500))
            .wait()
            .map_err(z)?;
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else {
                continue;
            };
            let key = sample.key_expr().as_str().to_owned();
            if crate::live::keys::robot_of(&key) == Some(crate::live::keys::FLEET) {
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
        let publisher = session
            .declare_publisher(crate::live::keys::robot_key(crate::live::keys::FLEET, "stairways"))
            .wait()
            .map_err(z)?;
        let s = shared.clone();
        let worker = std::thread::Builder::new().name("stairway-fleet".into()).spawn(move || {
            let publish = |s: &FleetShared| {
                let list = s.map().stairways();
                if let Ok(bytes) = serde_json::to_vec(&list) {
                    let put = publisher.put(bytes).encoding(zenoh::bytes::Encoding::APPLICATION_JSON);
                    if let Err(e) = put.wait() {
                        tracing::warn!("{}: {e}", publisher.key_expr());
                    }
                }
            };
            publish(&s);
            let mut last = std::time::Instant::now();
            while !s.stop.load(Ordering::SeqCst) {
                {
                    let guard = s.map();
                    let _unused = s.dirty.wait_timeout(guard, std::time::Duration::from_millis(200));
                }
                // Changes go out at once, and the whole map once a second for late subscribers.
                if s.pending.swap(false, Ordering::SeqCst) || last.elapsed() >= std::time::Duration::from_secs(1) {
                    publish(&s);
                    last = std::time::Instant::now();
                }
            }
            publish(&s);
        })?;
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
            s.undeclare().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        if let Some(q) = self.queryable.take() {
            q.undeclare().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        let state = self.state();
        self.session.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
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
