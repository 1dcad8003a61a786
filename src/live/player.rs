//! Plays a recording (MCAP or a rosbag2 folder) into Zenoh as a ROS 2
//! publisher would: each recorded topic on its own key in the link's
//! convention (the bridge's, or rmw_zenoh's with the type hash of the
//! recorded schema and an attachment on every sample), the raw CDR
//! unchanged, so a node with its defaults can be driven from recordings as
//! from a robot.

use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use zenoh::pubsub::Publisher;
use zenoh::Wait;

use super::rmw_zenoh::Qos;
use super::ros_link::{hash_with, RosLink, RosPublisher};
use super::session::wait_for_matching;
use crate::input::bag::{BagError, McapMessages};
use crate::ros::msgs::types;

/// How to play.
#[derive(Clone, Debug)]
pub struct PlayOptions {
    /// Speed: 1 the recorded speed, 2 twice as fast; 0 as fast as the
    /// transport takes it (publishers block rather than drop).
    pub rate: f64,
    /// How long to wait for a subscriber to the depth images before
    /// playing (so a node started at the same time misses nothing).
    pub wait_for_subscriber: Duration,
    /// Latched topics (`/tf_static`) are put again this often, as a
    /// transient-local publisher would serve a late subscriber.
    pub latch_period: Duration,
}

impl Default for PlayOptions {
    fn default() -> Self {
        Self { rate: 1.0, wait_for_subscriber: Duration::from_secs(10), latch_period: Duration::from_secs(1) }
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

/// Plays `path` through `link` (whose publishers should block, not drop: [`RosLink::blocking`]). A cut or corrupt file plays up to the
/// break and then fails with what was lost.
pub fn play(link: &RosLink, path: &Path, options: &PlayOptions) -> Result<PlayReport> {
    let mut messages = McapMessages::open(path)?;
    let mut publishers: HashMap<String, RosPublisher> = HashMap::new();
    let mut latched: HashMap<String, (Vec<u8>, i64)> = HashMap::new();
    let mut report = PlayReport::default();
    let started = Instant::now();
    let mut clock: Option<(u64, Instant)> = None;
    let mut last_latch = Instant::now();
    let distro = link.options().distro;
    while let Some(m) = messages.next_message() {
        if !m.channel.cdr {
            continue;
        }
        let topic = m.channel.topic.clone();
        let is_static = topic.trim_start_matches('/') == "tf_static";
        if !publishers.contains_key(&topic) {
            let c = &m.channel;
            let hash = hash_with(distro, &c.type_name, Some(&c.definition))?;
            let qos = if is_static { Qos::latched() } else { Qos::default() };
            let p = link.publisher_hashed(&topic, &c.type_name, &hash, qos)?;
            if c.type_name == types::IMAGE && !report.matched {
                report.matched = p.wait_for_match(options.wait_for_subscriber);
                clock = None;
            }
            publishers.insert(topic.clone(), p);
        }
        if options.rate > 0.0 {
            let (t0, w0) = *clock.get_or_insert((m.log_time_ns, Instant::now()));
            let due = w0 + Duration::from_secs_f64(m.log_time_ns.saturating_sub(t0) as f64 * 1e-9 / options.rate);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let stamp_ns = i64::try_from(m.log_time_ns).unwrap_or(i64::MAX);
        if is_static {
            latched.insert(topic.clone(), (m.data.clone(), stamp_ns));
        }
        if last_latch.elapsed() >= options.latch_period {
            last_latch = Instant::now();
            for (t, (data, stamp)) in &latched {
                if let Some(p) = publishers.get(t) {
                    p.put(data.clone(), *stamp)?;
                }
            }
        }
        let Some(p) = publishers.get(&topic) else { continue };
        p.put(m.data, stamp_ns)?;
        *report.by_key.entry(p.key()).or_default() += 1;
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
    let matching_now = || publisher.matching_status().wait().is_ok_and(|s| s.matching());
    wait_for_matching(publisher.matching_listener(), matching_now, timeout)
}
