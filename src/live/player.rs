//! Plays a recording (MCAP or a rosbag2 folder) into Zenoh: each recorded
//! topic on its own key (the topic without its leading slash, under an
//! optional namespace), the raw CDR unchanged, so a node with its
//! defaults can be driven from recordings as from a robot's bridge.

use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use super::keys::topic_key;
use crate::ros::bag::{BagError, McapMessages};
use crate::ros::msgs::types;

/// How to play.
#[derive(Clone, Debug)]
pub struct PlayOptions {
    /// Speed: 1 the recorded speed, 2 twice as fast; 0 as fast as the
    /// transport takes it (publishers block rather than drop).
    pub rate: f64,
    /// Bridge namespace to put the topics under.
    pub namespace: Option<String>,
    /// How long to wait for a subscriber to the depth images before
    /// playing (so a node started at the same time misses nothing).
    pub wait_for_subscriber: Duration,
    /// Latched topics (`/tf_static`) are put again this often, as a
    /// transient-local publisher would serve a late subscriber.
    pub latch_period: Duration,
}

impl Default for PlayOptions {
    fn default() -> Self {
        Self {
            rate: 1.0,
            namespace: None,
            wait_for_subscriber: Duration::from_secs(10),
            latch_period: Duration::from_secs(1),
        }
    }
}

/// What was played.
#[derive(Clone, Debug, Default)]
pub struct PlayReport {
    /// Messages put, by key.
    pub by_key: HashMap<String, usize>,
    /// Depth images put.
    pub images: usize,
    /// Wall time \[s\].
    pub seconds: f64,
    /// Whether a depth subscriber was there when playing started.
    pub matched: bool,
}

/// Plays `path` into `session`. A cut or corrupt file plays up to the
/// break and then fails with what was lost.
pub fn play(session: &Session, path: &Path, options: &PlayOptions) -> Result<PlayReport> {
    let mut messages = McapMessages::open(path)?;
    let mut publishers: HashMap<String, Publisher<'static>> = HashMap::new();
    let mut latched: HashMap<String, Vec<u8>> = HashMap::new();
    let mut report = PlayReport::default();
    let started = Instant::now();
    let mut clock: Option<(u64, Instant)> = None;
    let mut last_latch = Instant::now();
    while let Some(m) = messages.next_message() {
        if !m.channel.cdr {
            continue;
        }
        let key = topic_key(options.namespace.as_deref(), &m.channel.topic);
        if !publishers.contains_key(&key) {
            let p = session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Block)
                .wait()
                .map_err(|e| anyhow!("{key}: {e}"))?;
            if m.channel.type_name == types::IMAGE && !report.matched {
                report.matched = wait_for_match(&p, options.wait_for_subscriber);
                clock = None;
            }
            publishers.insert(key.clone(), p);
        }
        if options.rate > 0.0 {
            let (t0, w0) = *clock.get_or_insert((m.log_time_ns, Instant::now()));
            let due = w0 + Duration::from_secs_f64(m.log_time_ns.saturating_sub(t0) as f64 * 1e-9 / options.rate);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        if m.channel.topic.trim_start_matches('/') == "tf_static" {
            latched.insert(key.clone(), m.data.clone());
        }
        if last_latch.elapsed() >= options.latch_period {
            last_latch = Instant::now();
            for (k, data) in &latched {
                if let Some(p) = publishers.get(k) {
                    p.put(data.clone()).wait().map_err(|e| anyhow!("{k}: {e}"))?;
                }
            }
        }
        if let Some(p) = publishers.get(&key) {
            p.put(m.data).wait().map_err(|e| anyhow!("{key}: {e}"))?;
        }
        *report.by_key.entry(key).or_default() += 1;
        report.images += usize::from(m.channel.type_name == types::IMAGE);
    }
    report.seconds = started.elapsed().as_secs_f64();
    match messages.error.take() {
        Some(BagError::Corrupt { path, offset, message, .. }) => Err(anyhow!(
            "{}: unreadable after byte {offset} ({message}); {} messages ({} depth images) were played before it, the rest is lost",
            path.display(),
            messages.messages,
            report.images
        )),
        Some(e) => Err(e.into()),
        None => Ok(report),
    }
}

/// Waits (bounded) until `publisher` has a matching subscriber, on
/// Zenoh's matching listener (no polling).
pub fn wait_for_match(publisher: &Publisher<'_>, timeout: Duration) -> bool {
    let deadline = Instant::now() + timeout;
    let Ok(listener) = publisher.matching_listener().wait() else {
        return false;
    };
    if publisher.matching_status().wait().is_ok_and(|s| s.matching()) {
        return true;
    }
    loop {
        match listener.recv_deadline(deadline) {
            Ok(Some(status)) if status.matching() => return true,
            Ok(Some(_)) => continue,
            _ => return false,
        }
    }
}
