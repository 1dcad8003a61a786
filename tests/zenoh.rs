//! Live on Zenoh: real sessions on 127.0.0.1 (multicast scouting off,
//! explicit endpoints), nodes driven by simulated recordings of the
//! office, the fleet merger, and a Python Zenoh client.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use stairway::building::{self, Building};
use stairway::live::fleet::{FleetConfig, FleetService};
use stairway::live::keys::topic_key;
use stairway::live::node::{Node, NodeOptions};
use stairway::live::player::{play, wait_for_match, PlayOptions};
use stairway::live::schema::{FleetState, NodeState, Source};
use stairway::live::session::ZenohArgs;
use stairway::record;
use stairway::ros::msgs::{self, types, CameraInfo, Header, Image, TfMessage, Time};
use stairway::sim::{SimConfig, Simulation};
use stairway_costmap::RobotProfile;
use zenoh::{Session, Wait};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port")
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A router on loopback, as `zenohd` would be.
fn router(port: u16) -> Session {
    ZenohArgs::loopback(&[endpoint(port)], &[]).with_mode("router").open().expect("router session")
}

/// A client of the router.
fn client(port: u16) -> Session {
    ZenohArgs::loopback(&[], &[endpoint(port)]).with_mode("client").open().expect("client session")
}

fn office() -> &'static Building {
    static B: OnceLock<Building> = OnceLock::new();
    B.get_or_init(|| building::load(Path::new("maps/two-floor-office/building.toml")).expect("office"))
}

/// A simulated rosbag2 recording of one of the office's approaches, made once per test run.
fn recording(route: &str) -> PathBuf {
    static MADE: OnceLock<std::sync::Mutex<Vec<String>>> = OnceLock::new();
    let dir = std::env::temp_dir().join(format!("stairway-zenoh-{}-{route}", std::process::id()));
    let made = MADE.get_or_init(Default::default);
    let mut made = made.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if !made.iter().any(|r| r == route) {
        let config = SimConfig { route: Some(route.into()), ..SimConfig::default() };
        let sim = Simulation::new(office(), config).expect("sim");
        let _ = std::fs::remove_dir_all(&dir);
        record::write_rosbag(&sim, office(), &dir, &mut |_, _| {}).expect("bag");
        made.push(route.to_owned());
    }
    dir
}

fn spot() -> RobotProfile {
    RobotProfile::load(Path::new("maps/robots/spot.toml")).expect("spot")
}

fn node(port: u16, id: &str) -> Node {
    let mut options = NodeOptions::new(id, spot());
    options.namespace = Some(id.to_owned());
    Node::start(client(port), options).expect("node")
}

fn player(port: u16, id: &str, route: &str) -> std::thread::JoinHandle<()> {
    let dir = recording(route);
    let id = id.to_owned();
    std::thread::spawn(move || {
        let session = client(port);
        let options = PlayOptions { rate: 1.5, namespace: Some(id.clone()), ..PlayOptions::default() };
        let report = play(&session, &dir, &options).expect("play");
        assert!(report.matched, "{id}: the node's depth subscriber was not found");
        session.close().wait().expect("close");
    })
}

/// Polls `f` until it gives `Some` or `limit` passes.
fn within<T>(limit: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn query<T: serde::de::DeserializeOwned>(session: &Session, key: &str) -> Option<T> {
    let replies = session.get(key).timeout(Duration::from_secs(2)).wait().ok()?;
    let reply = replies.recv().ok()?;
    let sample = reply.result().ok()?;
    serde_json::from_slice(&sample.payload().to_bytes()).ok()
}

fn truth(name: &str) -> &'static stairway::building::Stair {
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
    let state = within(Duration::from_secs(20), || {
        let s = fleet.state();
        let main = fleet_one(&s, "main");
        let service = fleet_one(&s, "service");
        let done = s.stairways.len() == 2
            && main.len() == 1
            && service.len() == 1
            && robots_of(main[0]) == ["r1", "r2"]
            && robots_of(service[0]) == ["r3"];
        done.then_some(s)
    })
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
    let state = within(Duration::from_secs(20), || {
        let s = fleet.state();
        let main = fleet_one(&s, "main");
        let service = fleet_one(&s, "service");
        let done = s.stairways.len() == 2
            && main.len() == 1
            && robots_of(main[0]) == ["r1", "r2", "r3"]
            && service.len() == 1
            && robots_of(service[0]) == ["r3"];
        done.then_some(s)
    })
    .unwrap_or_else(|| panic!("r3's return was not merged: {:#?}", fleet.state().stairways));
    assert_eq!(state.robots.len(), 4, "r1-r3, and r4 with nothing seen");

    for n in nodes.into_iter().chain([r3, late]) {
        n.shutdown().expect("shutdown");
    }
    fleet.shutdown().expect("fleet shutdown");
    watcher.close().wait().expect("close");
    hub.close().wait().expect("close");
}

fn camera_info(stamp: Time) -> CameraInfo {
    let c = stairway_plugin::PinholeCamera::kinect_v1();
    CameraInfo {
        header: Header { stamp, frame_id: "cam".into() },
        height: c.height,
        width: c.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        ..CameraInfo::default()
    }
}

fn depth_image(stamp: Time, step_extra: u32) -> Image {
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
    let report = play(&session, &recording("lobby-approach"), &options).expect("play");
    assert!(report.matched);
    within(Duration::from_secs(20), || node.state().filter(|s| !s.stairways.is_empty()))
        .unwrap_or_else(|| panic!("the node found no stairway: {:?}", node.state().map(|s| s.status)));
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
            args.config().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            seen += 1;
        }
    }
    assert!(seen >= 3);
    let broken = std::env::temp_dir().join(format!("stairway-zenoh-broken-{}.json5", std::process::id()));
    std::fs::write(&broken, "{ mode: \"peer\", no_such_key: 1 }").expect("write");
    let e = ZenohArgs { config: Some(broken.clone()), ..ZenohArgs::default() }.config().expect_err("refused");
    assert!(e.to_string().contains(&broken.display().to_string()), "{e}");
}
