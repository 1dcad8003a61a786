//! Measures the node and the fleet merger on real Zenoh sessions over
//! loopback (a router, as `zenohd`, and clients):
//!
//! 1. latency from a depth message in to the stairway update out (median
//!    and 99th percentile), with 640 x 480 depth at 30 Hz: each update
//!    carries the stamp of the frame that changed it as an attachment;
//! 2. the input rate one node sustains: the same frames at 30, 60 and
//!    120 Hz and as fast as the transport takes them, with the frames
//!    processed and dropped as stale at each;
//! 3. stairway updates per second the fleet merger takes with ten robots
//!    publishing their stairway arrays (two stairways each), each robot at
//!    10 to 1000 updates per second, with the share merged.
//!
//! Run: `cargo run --release --example live_bench`

use std::collections::HashMap;
use std::net::TcpListener;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use stairway::input::bag::McapMessages;
use stairway::live::fleet::{FleetConfig, FleetService};
use stairway::live::node::{Node, NodeOptions};
use stairway::live::player::wait_for_match;
use stairway::live::session::ZenohArgs;
use stairway_costmap::RobotProfile;
use stairway_sim::{SimConfig, Simulation};
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

fn open(mode: &str, listen: &[String], connect: &[String]) -> anyhow::Result<Session> {
    ZenohArgs::loopback(listen, connect).with_mode(mode).open()
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted.get(((sorted.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN)
}

struct Run {
    processed: u64,
    dropped: u64,
    frames_in: u64,
    seconds: f64,
    latencies_ms: Vec<f64>,
}

/// Times each stairway update from its depth frame's stamp (the update's
/// attachment) to its arrival, into `latencies`.
fn time_updates(
    session: &Session,
    id: &str,
    sent: Arc<Mutex<HashMap<u64, Instant>>>,
    latencies: Arc<Mutex<Vec<f64>>>,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    session
        .declare_subscriber(format!("stairway/{id}/stairways"))
        .callback(move |sample: zenoh::sample::Sample| {
            let Some(a) = sample.attachment() else { return };
            let bytes = a.to_bytes();
            let Ok(stamp) = <[u8; 8]>::try_from(bytes.as_ref()) else { return };
            let ns = u64::from_le_bytes(stamp);
            let at = sent.lock().ok().and_then(|m| m.get(&ns).copied());
            if let (Some(at), Ok(mut l)) = (at, latencies.lock()) {
                l.push(at.elapsed().as_secs_f64() * 1e3);
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The node's state once it has taken all `frames` (or after 10 s).
fn wait_until_taken(node: &Node, frames: u32) -> Option<stairway::live::schema::NodeState> {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut state = node.state();
    while Instant::now() < deadline {
        state = node.state();
        let s = state.as_ref().map(|s| &s.status);
        if s.is_some_and(|s| {
            s.frames_in == u64::from(frames)
                && s.frames_processed + s.frames_dropped + s.skipped.values().sum::<u64>() >= s.frames_in
        }) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    state
}

/// Plays `messages` into a fresh node at `hz` depth frames per second (0: unpaced).
fn run_node(endpoint: &str, messages: &[(String, u64, Vec<u8>)], hz: f64, id: &str) -> anyhow::Result<Run> {
    let spot = RobotProfile::load(Path::new("maps/robots/spot.toml"))?;
    let node = Node::start(open("client", &[], &[endpoint.to_owned()])?, NodeOptions::new(id, spot))?;
    let session = open("client", &[], &[endpoint.to_owned()])?;
    let sent: Arc<Mutex<HashMap<u64, Instant>>> = Arc::default();
    let latencies: Arc<Mutex<Vec<f64>>> = Arc::default();
    let subscriber = time_updates(&session, id, sent.clone(), latencies.clone())?;
    let mut publishers = HashMap::new();
    for (topic, _, _) in messages {
        if !publishers.contains_key(topic) {
            let p = session
                .declare_publisher(topic.trim_start_matches('/').to_owned())
                .congestion_control(CongestionControl::Block)
                .wait()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            publishers.insert(topic.clone(), p);
        }
    }
    let depth = publishers.get("/camera/depth/image_raw").ok_or_else(|| anyhow::anyhow!("no depth topic"))?;
    if !wait_for_match(depth, Duration::from_secs(10)) {
        anyhow::bail!("the node's subscriber never matched");
    }
    let started = Instant::now();
    let mut frame = 0u32;
    for (topic, stamp_ns, data) in messages {
        if topic == "/camera/depth/image_raw" {
            if hz > 0.0 {
                let due = started + Duration::from_secs_f64(f64::from(frame) / hz);
                if let Some(w) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(w);
                }
            }
            frame += 1;
            if let Ok(mut m) = sent.lock() {
                m.insert(*stamp_ns, Instant::now());
            }
        }
        if let Some(p) = publishers.get(topic) {
            p.put(data.clone()).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
        }
    }
    let state = wait_until_taken(&node, frame);
    let seconds = started.elapsed().as_secs_f64();
    drop(subscriber);
    let status = state.map(|s| s.status).unwrap_or_default();
    node.shutdown()?;
    session.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut latencies_ms = latencies.lock().map(|l| l.clone()).unwrap_or_default();
    latencies_ms.sort_by(f64::total_cmp);
    Ok(Run {
        processed: status.frames_processed,
        dropped: status.frames_dropped,
        frames_in: status.frames_in,
        seconds,
        latencies_ms,
    })
}

fn main() -> anyhow::Result<()> {
    println!("Simulating the office's lobby approach (640 x 480 depth, 30 Hz) into a rosbag2 folder...");
    let building = stairway_sim::building::load(Path::new("maps/two-floor-office/building.toml"))?;
    let sim = Simulation::new(&building, SimConfig { route: Some("lobby-approach".into()), ..SimConfig::default() })?;
    let dir = std::env::temp_dir().join(format!("stairway-live-bench-{}", std::process::id()));
    stairway::output::sim_recording::write_rosbag(&sim, &building, &dir, &mut |_, _| {})
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut reader = McapMessages::open(&dir)?;
    let mut messages = Vec::new();
    while let Some(m) = reader.next_message() {
        messages.push((m.channel.topic, m.log_time_ns, m.data));
    }
    let _removed = std::fs::remove_dir_all(&dir);
    let frames = messages.iter().filter(|m| m.0 == "/camera/depth/image_raw").count();

    let port = TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let router = open("router", std::slice::from_ref(&endpoint), &[])?;

    println!("\n1-2. One node, {frames} frames, at several input rates:");
    println!(
        "{:>10} {:>10} {:>10} {:>10} {:>12} {:>14} {:>12}",
        "input Hz", "frames in", "processed", "dropped", "processed/s", "latency p50 ms", "p99 ms"
    );
    for (k, hz) in [30.0, 60.0, 120.0, 0.0].into_iter().enumerate() {
        let r = run_node(&endpoint, &messages, hz, &format!("bench{k}"))?;
        let label = if hz > 0.0 { format!("{hz:.0}") } else { "unpaced".into() };
        println!(
            "{label:>10} {:>10} {:>10} {:>10} {:>12.1} {:>14.2} {:>12.2}",
            r.frames_in,
            r.processed,
            r.dropped,
            r.processed as f64 / r.seconds,
            percentile(&r.latencies_ms, 0.5),
            percentile(&r.latencies_ms, 0.99)
        );
    }

    fleet_bench(&endpoint)?;
    router.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// The fleet merger with ten robots publishing their stairway arrays at rising rates.
fn fleet_bench(endpoint: &str) -> anyhow::Result<()> {
    println!("\n3. The fleet merger with ten robots publishing their stairway arrays at rising rates...");
    let fleet = FleetService::start(open("client", &[], &[endpoint.to_owned()])?, FleetConfig::default())?;
    let robots: Vec<Robot> = (0..10)
        .map(|i| -> anyhow::Result<_> {
            let s = open("client", &[], &[endpoint.to_owned()])?;
            let p = s
                .declare_publisher(format!("stairway/robot{i}/stairways"))
                .congestion_control(CongestionControl::Block)
                .wait()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            // Two stairways per robot, the same two for all, each robot's a little off.
            let list = serde_json::json!([
                stairway_json(0, [5.0 + 0.05 * f64::from(i), 1.0, 1.7], 0.175, std::f64::consts::PI),
                stairway_json(1, [21.0, 11.0 + 0.05 * f64::from(i), 1.7], 0.206, 0.0),
            ]);
            Ok((s, p, serde_json::to_vec(&list)?))
        })
        .collect::<anyhow::Result<_>>()?;
    for (_, p, _) in &robots {
        if !wait_for_match(p, Duration::from_secs(10)) {
            anyhow::bail!("{}: the fleet's subscriber never matched", p.key_expr());
        }
    }
    println!("{:>14} {:>14} {:>14} {:>10} {:>13}", "per robot Hz", "offered/s", "merged/s", "merged %", "robots heard");
    for hz in [10.0, 30.0, 100.0, 300.0, 1000.0] {
        let before = fleet.state().updates;
        let run_for = Duration::from_secs(3);
        let sent = offer(&robots, hz, run_for);
        // Until the merger has taken what was sent (or a second more).
        let settle = Instant::now();
        while fleet.state().updates - before < sent && settle.elapsed() < Duration::from_secs(1) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let state = fleet.state();
        let merged = state.updates - before;
        let secs = run_for.as_secs_f64();
        println!(
            "{hz:>14.0} {:>14.0} {:>14.0} {:>10.1} {:>13}",
            sent as f64 / secs,
            merged as f64 / secs,
            100.0 * merged as f64 / sent.max(1) as f64,
            state.robots.len()
        );
    }
    fleet.shutdown()?;
    for (s, p, _) in robots {
        drop(p);
        s.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    Ok(())
}

type Robot = (Session, zenoh::pubsub::Publisher<'static>, Vec<u8>);

/// Every robot puts its array at `hz` for `run_for`, each on its own thread; the count put.
fn offer(robots: &[Robot], hz: f64, run_for: Duration) -> u64 {
    let started = Instant::now();
    std::thread::scope(|scope| {
        let threads: Vec<_> = robots
            .iter()
            .map(|(_, p, bytes)| {
                scope.spawn(move || {
                    let mut n = 0u64;
                    while started.elapsed() < run_for {
                        let due = started + Duration::from_secs_f64(n as f64 / hz);
                        if let Some(w) = due.checked_duration_since(Instant::now()) {
                            std::thread::sleep(w);
                        }
                        if p.put(bytes.clone()).wait().is_ok() {
                            n += 1;
                        }
                    }
                    n
                })
            })
            .collect();
        threads.into_iter().map(|t| t.join().unwrap_or(0)).sum()
    })
}

fn stairway_json(id: usize, c: [f64; 3], h: f64, yaw: f64) -> serde_json::Value {
    serde_json::json!({
        "id": id, "observations": 100, "centroid_m": c,
        "size_m": { "height": 3.5, "width": 1.2, "depth": 5.6 },
        "yaw_rad": yaw, "pitch_deg": 32.0, "step_height_m": h, "step_depth_m": 0.28, "step_count": 20,
        "bottom_m": [c[0] - 2.8, c[1], 0.0], "top_m": [c[0] + 2.8, c[1], 3.5],
        "std_error": { "step_height_m": 0.001, "step_depth_m": 0.002, "width_m": 0.02, "pitch_deg": 0.3 },
        "converged": true
    })
}
