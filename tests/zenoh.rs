//! Live on Zenoh: real sessions on 127.0.0.1 (multicast scouting off,
//! explicit endpoints), nodes driven by simulated recordings of the
//! office, the fleet merger, and a Python Zenoh client.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use stairway::live::fleet::{FleetConfig, FleetService};
use stairway::live::keys::topic_key;
use stairway::live::node::{Node, NodeOptions};
use stairway::live::player::{play, wait_for_match, PlayOptions};
use stairway::live::ros_link::{RosLink, RosOptions};
use stairway::live::schema::{FleetState, NodeState, Source};
use stairway::live::session::{ZenohArgs, TLS_BUILT_IN};
use stairway::output::sim_recording;
use stairway::ros::msgs::{self, types, CameraInfo, Header, Image, TfMessage, Time};
use stairway_costmap::RobotProfile;
use stairway_sim::building::Building;
use stairway_sim::{SimConfig, Simulation};
use zenoh::{Session, Wait};

pub(crate) fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port")
}

pub(crate) fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A router on loopback, as `zenohd` would be.
pub(crate) fn router(port: u16) -> Session {
    ZenohArgs::loopback(&[endpoint(port)], &[]).with_mode("router").open().expect("router session")
}

/// A client of the router.
pub(crate) fn client(port: u16) -> Session {
    ZenohArgs::loopback(&[], &[endpoint(port)]).with_mode("client").open().expect("client session")
}

pub(crate) fn office() -> &'static Building {
    super::common::office()
}

/// A simulated rosbag2 recording of one of the office's approaches, made once per test run.
pub(crate) fn recording(route: &str) -> PathBuf {
    static MADE: OnceLock<std::sync::Mutex<Vec<String>>> = OnceLock::new();
    let dir = super::scratch(&format!("zenoh-{route}"));
    let made = MADE.get_or_init(Default::default);
    let mut made = made.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if !made.iter().any(|r| r == route) {
        let config = SimConfig { route: Some(route.into()), ..SimConfig::default() };
        let sim = Simulation::new(office(), config).expect("sim");
        let _ = std::fs::remove_dir_all(&dir);
        sim_recording::write_rosbag(&sim, office(), &dir, &mut |_, _| {}).expect("bag");
        made.push(route.to_owned());
    }
    dir
}

pub(crate) fn spot() -> RobotProfile {
    RobotProfile::load(Path::new("maps/robots/spot.toml")).expect("spot")
}

pub(crate) fn node(port: u16, id: &str) -> Node {
    let mut options = NodeOptions::new(id, spot());
    options.ros.namespace = Some(id.to_owned());
    Node::start(client(port), options).expect("node")
}

pub(crate) fn player(port: u16, id: &str, route: &str) -> std::thread::JoinHandle<()> {
    let dir = recording(route);
    let id = id.to_owned();
    std::thread::spawn(move || {
        let session = client(port);
        let options = PlayOptions { rate: 1.5, ..PlayOptions::default() };
        let report = play(&bridge_link(&session, Some(&id)), &dir, &options).expect("play");
        assert!(report.matched, "{id}: the node's depth subscriber was not found");
        session.close().wait().expect("close");
    })
}

/// A player's link in bridge mode, its topics under `namespace`.
pub(crate) fn bridge_link(session: &Session, namespace: Option<&str>) -> RosLink {
    let options = RosOptions { namespace: namespace.map(str::to_owned), ..RosOptions::default() };
    RosLink::new(session, options).expect("link").blocking()
}

/// Polls `f` until it gives `Some` or `limit` passes.
pub(crate) fn within<T>(limit: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

pub(crate) fn query<T: serde::de::DeserializeOwned>(session: &Session, key: &str) -> Option<T> {
    let replies = session.get(key).timeout(Duration::from_secs(2)).wait().ok()?;
    let reply = replies.recv().ok()?;
    let sample = reply.result().ok()?;
    match serde_json::from_slice(&sample.payload().to_bytes()) {
        Ok(v) => Some(v),
        Err(e) => panic!("{key}: the reply does not parse: {e}"),
    }
}

pub(crate) fn truth(name: &str) -> &'static stairway_sim::building::Stair {
    office().stairs.iter().find(|s| s.name == name).expect("stairs")
}

/// The fleet stairway whose foot lies within 0.8 m of `name`'s.
fn fleet_one<'a>(state: &'a FleetState, name: &str) -> Vec<&'a stairway::live::schema::FleetStairway> {
    let foot = truth(name).foot_m;
    state
        .stairways
        .iter()
        .filter(|s| (s.model.bottom_m[0] - foot[0]).hypot(s.model.bottom_m[1] - foot[1]) < 0.8)
        .collect()
}

fn robots_of(s: &stairway::live::schema::FleetStairway) -> Vec<String> {
    let mut r: Vec<String> = s.robots.iter().map(|c| c.robot_id.clone()).collect();
    r.sort();
    r.dedup();
    r
}

/// The fleet's state once it holds two stairways, the main one seen by
/// exactly `main` and the service stair by exactly `service` (within 60 s:
/// three nodes' last refits and the merger's, on a loaded 2-core machine).
fn settled(fleet: &FleetService, main: &[&str], service: &[&str]) -> Option<FleetState> {
    within(Duration::from_secs(60), || {
        let s = fleet.state();
        let (m, v) = (fleet_one(&s, "main"), fleet_one(&s, "service"));
        let done = s.stairways.len() == 2
            && m.len() == 1
            && v.len() == 1
            && robots_of(m[0]) == main
            && robots_of(v[0]) == service;
        done.then_some(s)
    })
}

#[test]
fn three_robots_share_one_map_a_late_node_learns_it_and_a_robot_that_reconnects_loses_nothing() {
    let port = free_port();
    let hub = router(port);
    let fleet = FleetService::start(client(port), FleetConfig::default()).expect("fleet");
    let nodes: Vec<Node> = ["r1", "r2", "r3"].iter().map(|id| node(port, id)).collect();
    let players = [("r1", "lobby-approach"), ("r2", "corner-approach"), ("r3", "service-approach")]
        .map(|(id, route)| player(port, id, route));
    for p in players {
        p.join().expect("player");
    }
    // Both stairways, each once: the main one from r1 and r2, the service stair from r3.
    let state = settled(&fleet, &["r1", "r2"], &["r3"])
        .unwrap_or_else(|| panic!("fleet map never settled: {:#?}", fleet.state().stairways));
    let main = fleet_one(&state, "main")[0];
    let t = truth("main");
    assert!((main.model.step_height_m - t.rise_m).abs() < 0.01, "main h {}", main.model.step_height_m);
    assert!((main.model.step_depth_m - t.run_m).abs() < 0.02, "main d {}", main.model.step_depth_m);
    let service = fleet_one(&state, "service")[0];
    assert!((service.model.step_height_m - truth("service").rise_m).abs() < 0.01);
    for s in &state.stairways {
        assert!(s.robots.iter().all(|c| c.last_seen_s > 1.7e9), "{:?}", s.robots);
    }

    // A node started now gets the fleet's map by query and costs it for itself:
    // Spot (35 deg) may take the 32 deg main stairway, not the 45 deg service stair.
    let late = node(port, "r4");
    let watcher = client(port);
    let verdicts = within(Duration::from_secs(10), || {
        let s: NodeState = query(&watcher, "stairway/r4/state")?;
        (s.verdicts.verdicts.len() == 2).then_some(s.verdicts)
    })
    .expect("the late node never learnt the fleet's stairways");
    assert!(verdicts.verdicts.iter().all(|v| v.source == Source::Fleet));
    let by_z = |pitchy: bool| {
        verdicts.verdicts.iter().find(|v| (v.top_z_m - v.bottom_z_m > 0.0) && (v.reasons.is_empty() != pitchy))
    };
    assert!(by_z(false).is_some_and(|v| v.ok), "{verdicts:#?}");
    assert!(by_z(true).is_some_and(|v| !v.ok && v.reasons.iter().any(|r| r.contains("pitch"))), "{verdicts:#?}");
    let fleet_state: FleetState = query(&watcher, "stairway/fleet/state").expect("fleet state");
    assert_eq!(fleet_state.stairways.len(), 2);
    let r1: NodeState = query(&watcher, "stairway/r1/state").expect("r1 state");
    assert_eq!(r1.stairways.len(), 1);

    // r3 goes away: the fleet keeps what it published. It comes back (a
    // fresh process) driving past the main stairway: merged, nothing lost.
    let mut nodes = nodes;
    let r3 = nodes.pop().expect("r3");
    r3.shutdown().expect("r3 shutdown");
    assert_eq!(fleet_one(&fleet.state(), "service").len(), 1);
    let r3 = node(port, "r3");
    player(port, "r3", "lobby-approach").join().expect("player");
    let state = settled(&fleet, &["r1", "r2", "r3"], &["r3"])
        .unwrap_or_else(|| panic!("r3's return was not merged: {:#?}", fleet.state().stairways));
    assert_eq!(state.robots.len(), 4, "r1-r3, and r4 with nothing seen");

    for n in nodes.into_iter().chain([r3, late]) {
        n.shutdown().expect("shutdown");
    }
    fleet.shutdown().expect("fleet shutdown");
    watcher.close().wait().expect("close");
    hub.close().wait().expect("close");
}

pub(crate) fn camera_info(stamp: Time) -> CameraInfo {
    CameraInfo::pinhole(Header { stamp, frame_id: "cam".into() }, &stairway_plugin::PinholeCamera::kinect_v1())
}

pub(crate) fn depth_image(stamp: Time, step_extra: u32) -> Image {
    let c = stairway_plugin::PinholeCamera::kinect_v1();
    let depth = stairway_plugin::DepthImage::from_fn(c.width, c.height, |_, _| 2.0);
    let mut image = Image::depth_16uc1(Header { stamp, frame_id: "cam".into() }, &depth);
    image.step += step_extra;
    image
}

#[test]
fn garbage_on_the_input_keys_is_counted_and_the_node_keeps_running() {
    let port = free_port();
    let hub = router(port);
    let node = Node::start(client(port), NodeOptions::new("g1", spot())).expect("node");
    let feeder = client(port);
    let publisher = |topic: &str| feeder.declare_publisher(topic_key(None, topic)).wait().expect("publisher");
    let (depth, info, tf) =
        (publisher("/camera/depth/image_raw"), publisher("/camera/depth/camera_info"), publisher("/tf"));
    assert!(wait_for_match(&depth, Duration::from_secs(10)), "no depth subscriber");
    let stamp = Time::from_seconds(100.0);
    let good = msgs::encode(types::IMAGE, &depth_image(stamp, 0)).expect("encode");
    let info_bytes = msgs::encode(types::CAMERA_INFO, &camera_info(stamp)).expect("encode");
    // Each waits until the node has taken it (one-slot inbox: no drops by speed).
    let skipped =
        |reason: &str| -> u64 { node.state().and_then(|s| s.status.skipped.get(reason).copied()).unwrap_or(0) };
    let send = |p: &zenoh::pubsub::Publisher, bytes: Vec<u8>| p.put(bytes).wait().expect("put");
    send(&info, info_bytes.clone());
    send(&tf, b"\x00\x01\x00\x00garbage".to_vec());
    within(Duration::from_secs(10), || (skipped("bad_tf") == 1).then_some(())).expect("bad tf not counted");
    for (i, bytes) in [
        good[..good.len() / 2].to_vec(),                                     // truncated CDR
        info_bytes.clone(),                                                  // a CameraInfo on the depth key
        msgs::encode(types::IMAGE, &depth_image(stamp, 7)).expect("encode"), // step disagrees with the size
        b"not cdr at all".to_vec(),                                          // garbage
    ]
    .into_iter()
    .enumerate()
    {
        send(&depth, bytes);
        within(Duration::from_secs(10), || (skipped("bad_image") == i as u64 + 1).then_some(()))
            .unwrap_or_else(|| panic!("bad image {i} not counted: {:?}", node.state().map(|s| s.status)));
    }
    // A good frame with its pose still goes through.
    let pose = stairway::ros::bag_writer::transform("map", "cam", stamp, &nalgebra::Isometry3::identity());
    send(&tf, msgs::encode(types::TF, &TfMessage { transforms: vec![pose] }).expect("encode"));
    send(&depth, good);
    let state = within(Duration::from_secs(10), || node.state().filter(|s| s.status.frames_processed == 1))
        .unwrap_or_else(|| panic!("the good frame was not processed: {:?}", node.state().map(|s| s.status)));
    assert_eq!(state.status.frames_in, 5);
    assert!(!state.status.log.is_empty());
    node.shutdown().expect("shutdown");
    feeder.close().wait().expect("close");
    hub.close().wait().expect("close");
}

#[test]
fn a_python_zenoh_client_reads_a_nodes_stairways_state_and_ros_messages() {
    // Peer to peer, no router: the node listens, Python connects to it.
    let port = free_port();
    let mut options = NodeOptions::new("py1", spot());
    options.maps_period = Duration::from_millis(500);
    let node_session = ZenohArgs::loopback(&[endpoint(port)], &[]).open().expect("session");
    let node = Node::start(node_session, options).expect("node");
    let session = ZenohArgs::loopback(&[], &[endpoint(port)]).open().expect("session");
    let options = PlayOptions { rate: 2.0, ..PlayOptions::default() };
    let report = play(&bridge_link(&session, None), &recording("lobby-approach"), &options).expect("play");
    assert!(report.matched);
    within(Duration::from_secs(20), || node.state().filter(|s| !s.stairways.is_empty()))
        .unwrap_or_else(|| panic!("the node found no stairway: {:?}", node.state().map(|s| s.status)));
    super::common::require_python("zenoh", "eclipse-zenoh");
    super::common::require_python("rosbags", "rosbags");
    let out = std::process::Command::new("python3")
        .arg("tests/fixtures/zenoh_client.py")
        .arg(endpoint(port))
        .arg("py1")
        .output()
        .expect("python3");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "python client failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let checked: serde_json::Value = serde_json::from_str(stdout.trim()).expect("the client prints JSON");
    let t = truth("main");
    let h = checked["state_step_height_m"].as_f64().expect("h");
    assert!((h - t.rise_m).abs() < 0.01, "{checked}");
    assert!(checked["subscribed_stairways"].as_u64() >= Some(1), "{checked}");
    assert!(checked["markers"].as_u64() > Some(4), "{checked}");
    assert!(checked["floor0_cells"].as_u64() > Some(1000), "{checked}");
    node.shutdown().expect("shutdown");
    session.close().wait().expect("close");
}

#[test]
fn the_shipped_zenoh_configs_are_valid() {
    let mut seen = 0;
    for entry in std::fs::read_dir("maps/zenoh").expect("maps/zenoh") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|x| x == "json5") {
            let args = ZenohArgs { config: Some(path.clone()), ..ZenohArgs::default() };
            match args.config() {
                Ok(_) => {}
                // A TLS config in a build without the TLS transport: refused, saying so.
                Err(e) if !TLS_BUILT_IN && e.to_string().contains("--features tls") => {}
                Err(e) => panic!("{}: {e}", path.display()),
            }
            seen += 1;
        }
    }
    assert!(seen >= 3);
    let broken = super::scratch("zenoh-broken.json5");
    std::fs::write(&broken, "{ mode: \"peer\", no_such_key: 1 }").expect("write");
    let e = ZenohArgs { config: Some(broken.clone()), ..ZenohArgs::default() }.config().expect_err("refused");
    assert!(e.to_string().contains(&broken.display().to_string()), "{e}");
}

/// A peer session connected to `port`, retried while the node there starts.
fn connect_when_up(port: u16) -> Session {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let mut args = ZenohArgs::loopback(&[], &[endpoint(port)]).with_mode("client");
        args.overrides.push(("connect/timeout_ms".into(), "2000".into()));
        match args.open() {
            Ok(s) => return s,
            Err(e) if Instant::now() > deadline => panic!("the node never came up: {e:#}"),
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    }
}

fn spawn_node(port: u16, snapshot: &Path) -> std::process::Child {
    super::common::stairway_command()
        .args(["node", "--robot", "maps/robots/spot.toml", "--robot-id", "k1", "--no-multicast", "--mode", "peer"])
        .args(["--listen", &endpoint(port), "--snapshot-period", "0.5", "--snapshot"])
        .arg(snapshot)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("stairway node")
}

#[test]
fn a_killed_node_restarts_from_its_last_whole_snapshot_and_sigterm_stops_it_cleanly() {
    use stairway::live::snapshot;
    let dir = super::scratch("kill");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let snap = dir.join("k1.snapshot");
    let port = free_port();
    let bag = recording("lobby-approach");
    let mut node = spawn_node(port, &snap);
    let session = connect_when_up(port);
    // Every stairway array the node publishes, with when it arrived.
    let published = session.declare_subscriber("stairway/k1/stairways").wait().expect("subscriber");
    let player = {
        let session = session.clone();
        // Half speed: 20 s of input, so the kill lands mid-run even on a loaded machine.
        let options = PlayOptions { rate: 0.5, ..PlayOptions::default() };
        std::thread::spawn(move || play(&bridge_link(&session, None), &bag, &options).map(|r| r.images))
    };
    // Read the snapshot over and over while the node writes it: it is always whole.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = read_while_written(snap.clone(), stop.clone());
    // Kill it mid-run, once a snapshot holds a stairway seen a while.
    let stored = within(Duration::from_secs(60), || {
        let s = snapshot::read(&snap).ok()?;
        s.stairways.iter().any(|m| m.observations >= 10).then_some(s)
    })
    .expect("no snapshot with a stairway");
    node.kill().expect("SIGKILL");
    let _ = node.wait();
    let killed_at = stairway::live::fleet::unix_now_s();
    assert!(!player.is_finished(), "the recording ended before the kill: kill earlier");
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let reads = reader.join().expect("every snapshot read was whole");
    assert!(reads > 10, "only {reads} reads");
    let last = snapshot::read(&snap).expect("the last snapshot is whole");
    assert!(last.saved_s >= stored.saved_s && last.saved_s <= killed_at);
    let before = published_before(&published, last.saved_s);
    let _ = player.join();
    session.close().wait().expect("close");

    // Restarted, it has them all back, with their aggregates.
    let mut node = spawn_node(port, &snap);
    let session = connect_when_up(port);
    let Some(state) = within(Duration::from_secs(20), || query::<NodeState>(&session, "stairway/k1/state")) else {
        let _ = node.kill();
        let out = node.wait_with_output().expect("output");
        panic!("no state from the restarted node:\n{}", String::from_utf8_lossy(&out.stderr));
    };
    let ids: std::collections::BTreeSet<usize> = state.stairways.iter().map(|s| s.id).collect();
    let stored_ids: std::collections::BTreeSet<usize> = last.stairways.iter().map(|s| s.id).collect();
    assert!(stored_ids.is_subset(&ids), "restored {ids:?}, the snapshot held {stored_ids:?}");
    assert!(before.iter().all(|id| ids.contains(id)) || before.is_empty(), "published {before:?}, restored {ids:?}");
    for s in &last.stairways {
        let r = state.stairways.iter().find(|r| r.id == s.id).expect("restored");
        assert!(r.observations >= s.observations);
        assert!((r.step_height_m - s.step_height_m).abs() < 0.01, "{} against {}", r.step_height_m, s.step_height_m);
    }
    session.close().wait().expect("close");

    sigterm_stops_with_a_final_snapshot(node, &snap, last.saved_s);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Reads the snapshot over and over until `stop`, panicking on one that is
/// not whole; the count of reads.
fn read_while_written(
    snap: PathBuf,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<usize> {
    std::thread::spawn(move || {
        let mut reads = 0;
        while !stop.load(std::sync::atomic::Ordering::SeqCst) {
            if snap.exists() {
                if let Err(e) = stairway::live::snapshot::read(&snap) {
                    panic!("a half-written snapshot: {e}");
                }
                reads += 1;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        reads
    })
}

/// The ids of every stairway published before `saved_s` (or with no time stamp).
fn published_before(
    published: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    saved_s: f64,
) -> std::collections::BTreeSet<usize> {
    let mut before = std::collections::BTreeSet::new();
    while let Ok(Some(sample)) = published.try_recv() {
        let list: Vec<stairway::live::schema::StairwayReport> =
            serde_json::from_slice(&sample.payload().to_bytes()).expect("stairways");
        let t = sample.timestamp().map(|t| t.get_time().to_system_time());
        let at = t.and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map(|d| d.as_secs_f64());
        if at.is_some_and(|at| at < saved_s) || at.is_none() {
            before.extend(list.iter().map(|s| s.id));
        }
    }
    before
}

/// SIGTERM: a clean stop, a final snapshot no older than `last_saved_s`, exit code 0.
fn sigterm_stops_with_a_final_snapshot(node: std::process::Child, snap: &Path, last_saved_s: f64) {
    let status = std::process::Command::new("kill").args(["-TERM", &node.id().to_string()]).status().expect("kill");
    assert!(status.success());
    let out = node.wait_with_output().expect("wait");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "exit {:?}\n{stdout}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("stopped"), "{stdout}");
    let after = stairway::live::snapshot::read(snap).expect("the final snapshot is whole");
    assert!(after.saved_s >= last_saved_s);
}

/// Puts messages on the node's input keys and waits for the node to take each frame.
struct Feeder<'a> {
    node: &'a Node,
    session: Session,
    publishers: std::collections::HashMap<String, zenoh::pubsub::Publisher<'static>>,
    sent: u64,
}

impl Feeder<'_> {
    fn put(&mut self, topic: &str, bytes: Vec<u8>) {
        let session = &self.session;
        let p = self.publishers.entry(topic.to_owned()).or_insert_with(|| {
            let p = session
                .declare_publisher(topic_key(None, topic))
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .expect("publisher");
            assert!(wait_for_match(&p, Duration::from_secs(10)), "{topic}");
            p
        });
        p.put(bytes).wait().expect("put");
    }

    /// Waits until the node has taken every frame sent (processed or skipped).
    fn taken(&self) -> stairway::live::schema::Status {
        within(Duration::from_secs(10), || {
            let s = self.node.state()?.status;
            (s.frames_processed + s.skipped.values().sum::<u64>() == self.sent).then_some(s)
        })
        .unwrap_or_else(|| panic!("frame {} not taken: {:?}", self.sent, self.node.state().map(|s| s.status)))
    }

    /// The first `frames` frames of the lobby recording, one at a time; the
    /// last one's stamp, TF and depth messages.
    fn first_frames(&mut self, frames: u64) -> (u64, Vec<u8>, Vec<u8>) {
        let mut messages = stairway::input::bag::McapMessages::open(&recording("lobby-approach")).expect("bag");
        let (mut tf, mut last) = (Vec::new(), None);
        while let Some(m) = messages.next_message() {
            let depth = m.channel.topic == "/camera/depth/image_raw";
            match m.channel.topic.as_str() {
                "/tf" => tf = m.data.clone(),
                "/camera/depth/image_raw" => last = Some((m.log_time_ns, tf.clone(), m.data.clone())),
                _ => {}
            }
            self.put(&m.channel.topic, m.data);
            if depth {
                self.sent += 1;
                self.taken();
                if self.sent == frames {
                    break;
                }
            }
        }
        last.expect("frames")
    }

    /// Sends one frame (after its TF and camera info, when given) and
    /// checks that the node skipped it for `reason`.
    fn expect(&mut self, reason: &str, tf: Option<Vec<u8>>, info: Option<Vec<u8>>, depth: Vec<u8>) {
        if let Some(tf) = tf {
            self.put("/tf", tf);
        }
        if let Some(info) = info {
            self.put("/camera/depth/camera_info", info);
        }
        self.put("/camera/depth/image_raw", depth);
        self.sent += 1;
        let s = self.taken();
        assert!(s.skipped.get(reason).copied().unwrap_or(0) >= 1, "{reason}: {:?}", s.skipped);
    }
}

#[test]
fn bad_frames_intrinsics_and_poses_are_skipped_by_reason_and_change_no_model() {
    let port = free_port();
    let hub = router(port);
    let mut options = NodeOptions::new("b1", spot());
    options.status_period = Duration::from_millis(20);
    let node = Node::start(client(port), options).expect("node");
    let mut feeder = Feeder { node: &node, session: client(port), publishers: Default::default(), sent: 0 };
    // The first 200 frames, one at a time: the node models the main stairway.
    let (stamp_ns, tf_bytes, depth_bytes) = feeder.first_frames(200);
    let before = within(Duration::from_secs(10), || node.state().filter(|s| !s.stairways.is_empty()))
        .expect("a stairway from 200 frames")
        .stairways;
    let image: Image = msgs::decode(types::IMAGE, &depth_bytes).expect("image");
    let tf_msg: TfMessage = msgs::decode(types::TF, &tf_bytes).expect("tf");
    let at = |k: u64| Time::from_seconds((stamp_ns + k * 33_000_000) as f64 * 1e-9);
    let frame_at = |t: Time, image: &Image| {
        let mut i = image.clone();
        i.header.stamp = t;
        msgs::encode(types::IMAGE, &i).expect("encode")
    };
    let tf_at = |t: Time, shift_m: f64| {
        let mut m = tf_msg.clone();
        for x in &mut m.transforms {
            x.header.stamp = t;
            if x.child_frame_id == "base_link" {
                x.transform.translation.x += shift_m;
            }
        }
        msgs::encode(types::TF, &m).expect("encode")
    };
    // Depth all NaN, all negative, all infinite (32FC1), all zero (16UC1).
    for (k, value) in [f32::NAN, -1.0, f32::INFINITY].into_iter().enumerate() {
        let mut i = image.clone();
        i.encoding = "32FC1".into();
        i.step = i.width * 4;
        i.data = (0..i.width * i.height).flat_map(|_| value.to_le_bytes()).collect();
        let t = at(k as u64 + 1);
        feeder.expect("no_depth", Some(tf_at(t, 0.0)), None, frame_at(t, &i));
    }
    let mut zero = image.clone();
    zero.data.iter_mut().for_each(|b| *b = 0);
    feeder.expect("no_depth", Some(tf_at(at(4), 0.0)), None, frame_at(at(4), &zero));
    // Intrinsics zero, negative, NaN, absurd: refused by name; then good ones again.
    let info_of = |fx: f64| {
        let mut i = camera_info(at(5));
        i.k[0] = fx;
        msgs::encode(types::CAMERA_INFO, &i).expect("encode")
    };
    for (k, fx) in [0.0, -580.0, f64::NAN, 1e9].into_iter().enumerate() {
        let t = at(5 + k as u64);
        feeder.expect("bad_camera_info", Some(tf_at(t, 0.0)), Some(info_of(fx)), frame_at(t, &image));
    }
    let good_info = msgs::encode(types::CAMERA_INFO, &camera_info(at(9))).expect("encode");
    // Time going backwards, a teleport of 10 m, no pose at all.
    feeder.expect("time_backwards", None, Some(good_info), frame_at(at(0), &image));
    feeder.expect("pose_jump", Some(tf_at(at(10), 10.0)), None, frame_at(at(10), &image));
    feeder.expect("no_pose", None, None, frame_at(at(1000), &image));
    // The model is what it was.
    let after = node.state().expect("state").stairways;
    assert_eq!(after, before, "a bad frame changed a model");
    feeder.session.close().wait().expect("close");
    node.shutdown().expect("shutdown");
    hub.close().wait().expect("close");
}
