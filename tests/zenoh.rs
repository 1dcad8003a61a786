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
use stairway::live::session::{ZenohArgs, TLS_BUILT_IN};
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
    let dir = super::scratch(&format!("zenoh-{route}"));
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
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn query<T: serde::de::DeserializeOwned>(session: &Session, key: &str) -> Option<T> {
    let replies = session.get(key).timeout(Duration::from_secs(2)).wait().ok()?;
    let reply = replies.recv().ok()?;
    let sample = reply.result().ok()?;
    match serde_json::from_slice(&sample.payload().to_bytes()) {
        Ok(v) => Some(v),
        Err(e) => panic!("{key}: the reply does not parse: {e}"),
    }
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

/// The fleet's state once it holds two stairways, the main one seen by
/// exactly `main` and the service stair by exactly `service` (within 20 s).
fn settled(fleet: &FleetService, main: &[&str], service: &[&str]) -> Option<FleetState> {
    within(Duration::from_secs(20), || {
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

fn camera_info(stamp: Time) -> CameraInfo {
    CameraInfo::pinhole(Header { stamp, frame_id: "cam".into() }, &stairway_plugin::PinholeCamera::kinect_v1())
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

fn stairway_list(ids_and_x: &[(usize, f64)]) -> Vec<u8> {
    let list: Vec<serde_json::Value> = ids_and_x
        .iter()
        .map(|&(id, x)| {
            serde_json::json!({
                "id": id, "observations": 50, "centroid_m": [x, 1.0, 1.0],
                "size_m": { "height": 2.0, "width": 1.2, "depth": 3.0 },
                "yaw_rad": 0.0, "pitch_deg": 32.0, "step_height_m": 0.175, "step_depth_m": 0.28, "step_count": 10,
                "bottom_m": [x - 1.5, 1.0, 0.0], "top_m": [x + 1.5, 1.0, 2.0],
                "std_error": { "step_height_m": 0.001, "step_depth_m": 0.002, "width_m": 0.02, "pitch_deg": 0.3 },
                "converged": true
            })
        })
        .collect();
    serde_json::to_vec(&list).expect("json")
}

/// The fleet's access rules at work, whichever way sessions prove who they are:
/// `sign_in(id)` opens the session of robot `id` (or the fleet merger, or a viewer).
/// r1 writes its own stairways, forges r2's and the fleet's (the router drops both),
/// and r2 still writes its own.
fn each_robot_writes_only_its_own_keys(sign_in: impl Fn(&str) -> Session) {
    let fleet = FleetService::start(sign_in("fleet"), FleetConfig::default()).expect("fleet");

    // A viewer sees every put that the router lets through, in the order r1 sent them.
    let viewer = sign_in("viewer");
    let seen = viewer.declare_subscriber("stairway/**").wait().expect("subscriber");
    // The merger's queryable answers once the router has its declarations, and a session's
    // declarations reach the router in order: its subscriber is known by then. Without this a
    // slow machine could let r1's puts through before the router routes them to the merger.
    within(Duration::from_secs(10), || query::<FleetState>(&viewer, "stairway/fleet/state"))
        .expect("the fleet merger's state never answered");
    let r1 = sign_in("r1");
    let put = |key: &str, bytes: Vec<u8>| {
        let p = r1.declare_publisher(key.to_owned()).wait().expect("publisher");
        assert!(wait_for_match(&p, Duration::from_secs(10)), "{key}: no subscriber matched");
        p.put(bytes).wait().expect("put");
    };
    put("stairway/r1/stairways", stairway_list(&[(0, 5.0)]));
    // r1 forges r2's stairways and the fleet's map: the router's access control drops both.
    put("stairway/r2/stairways", stairway_list(&[(7, 40.0)]));
    put("stairway/fleet/stairways", stairway_list(&[(999, 60.0)]));
    // Then its own, which must arrive after them if they had got through.
    put("stairway/r1/stairways", stairway_list(&[(0, 5.0), (1, 30.0)]));
    let mut forged = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut barrier = false;
    while let Ok(Some(sample)) = seen.recv_deadline(deadline) {
        let key = sample.key_expr().as_str().to_owned();
        let text = String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned();
        if key == "stairway/r2/stairways" || (key == "stairway/fleet/stairways" && text.contains("\"id\":999")) {
            forged.push(key.clone());
        }
        if key == "stairway/r1/stairways" && text.contains("30.0") {
            barrier = true;
            break;
        }
    }
    assert!(barrier, "r1's own update never arrived");
    assert!(forged.is_empty(), "forged puts got through: {forged:?}");
    let state = within(Duration::from_secs(10), || {
        let s = fleet.state();
        (s.stairways.len() == 2).then_some(s)
    })
    .unwrap_or_else(|| panic!("the fleet never took r1's update; it holds {:?}", fleet.state()));
    assert_eq!(state.robots.keys().collect::<Vec<_>>(), ["r1"]);
    assert!(state.stairways.iter().all(|s| s.robots.iter().all(|c| c.robot_id == "r1")));

    // r2 still writes its own.
    let r2 = sign_in("r2");
    let p = r2.declare_publisher("stairway/r2/stairways").wait().expect("publisher");
    assert!(wait_for_match(&p, Duration::from_secs(10)));
    p.put(stairway_list(&[(0, 45.0)])).wait().expect("put");
    within(Duration::from_secs(10), || fleet.state().robots.contains_key("r2").then_some(()))
        .expect("r2's update never merged");
    assert_eq!(fleet.state().stairways.len(), 3);
    drop(p);
    fleet.shutdown().expect("shutdown");
    for s in [viewer, r1, r2] {
        s.close().wait().expect("close");
    }
}

#[test]
fn only_signed_in_robots_write_and_only_their_own_keys() {
    let port = free_port();
    let router = ZenohArgs {
        config: Some("maps/zenoh/secure-router.json5".into()),
        listen: vec![endpoint(port)],
        ..ZenohArgs::default()
    }
    .open()
    .expect("secure router");
    let sign_in = |user: &str, password: &str| {
        ZenohArgs::loopback(&[], &[endpoint(port)]).with_mode("client").with_credentials(user, password).open()
    };
    each_robot_writes_only_its_own_keys(|user| sign_in(user, &format!("change-me-{user}")).expect("signed in"));
    // No credentials, or a wrong password: no session at all.
    assert!(ZenohArgs::loopback(&[], &[endpoint(port)]).with_mode("client").open().is_err());
    assert!(sign_in("r2", "guess").is_err());
    router.close().wait().expect("close");
}

/// Certificates made by the shipped script: a fleet CA with `ids`, in a fresh folder.
#[cfg(feature = "tls")]
fn certificates(name: &str, ids: &[&str]) -> PathBuf {
    let dir = super::scratch(&format!("certs-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    let out = std::process::Command::new("maps/zenoh/make-certs.sh")
        .arg(&dir)
        .arg("localhost")
        .args(ids)
        .output()
        .expect("run maps/zenoh/make-certs.sh (needs openssl)");
    assert!(out.status.success(), "make-certs.sh: {}", String::from_utf8_lossy(&out.stderr));
    dir
}

#[cfg(feature = "tls")]
#[test]
fn over_mutual_tls_only_robots_certified_by_the_fleet_ca_connect_and_write_their_own_keys() {
    use stairway::live::session::TlsFiles;
    let certs = certificates("fleet", &["r1", "r2", "fleet", "viewer"]);
    // A stranger with its own CA, which even calls its certificate r1.
    let rogue = certificates("rogue", &["r1"]);
    let files = |dir: &Path, id: &str| TlsFiles {
        ca: dir.join("ca.pem"),
        cert: dir.join(format!("{id}.pem")),
        key: dir.join(format!("{id}.key")),
    };
    let port = free_port();
    let tls = format!("tls/127.0.0.1:{port}");
    let router = ZenohArgs {
        config: Some("maps/zenoh/tls-router.json5".into()),
        listen: vec![tls.clone()],
        tls: Some(files(&certs, "router")),
        ..ZenohArgs::default()
    }
    .open()
    .expect("TLS router");
    let connect = |tls_files: Option<TlsFiles>| {
        let args = ZenohArgs::loopback(&[], std::slice::from_ref(&tls)).with_mode("client");
        match tls_files {
            Some(f) => args.with_tls(f),
            None => args,
        }
        .open()
    };
    each_robot_writes_only_its_own_keys(|id| connect(Some(files(&certs, id))).expect("certified session"));

    // The stranger's r1, signed by another CA: no session.
    assert!(connect(Some(files(&rogue, "r1"))).is_err(), "a certificate of another CA was accepted");
    // A real r1 certificate, but trusting only the stranger's CA: it refuses the router.
    let mistrusting = TlsFiles { ca: rogue.join("ca.pem"), ..files(&certs, "r1") };
    assert!(connect(Some(mistrusting)).is_err(), "the client accepted a router its CA did not sign");
    // No certificate at all: the router asks for one (mutual TLS), so no session.
    let no_cert =
        ZenohArgs::loopback(&[], std::slice::from_ref(&tls)).with_mode("client").open().map(|s| s.close().wait());
    assert!(no_cert.is_err(), "a TLS client without a certificate got a session");
    // Plain TCP to the TLS port: no session either.
    assert!(client_of(&endpoint(port)).is_err());
    // A file that is not a certificate: an error naming it, before any connection.
    let bogus = certs.join("r1.key.txt");
    std::fs::write(&bogus, "not a certificate").expect("write");
    let e = connect(Some(TlsFiles { cert: bogus.clone(), ..files(&certs, "r1") })).expect_err("refused");
    assert!(e.to_string().contains(&bogus.display().to_string()), "{e}");
    router.close().wait().expect("close");
    let _ = std::fs::remove_dir_all(certs);
    let _ = std::fs::remove_dir_all(rogue);
}

/// A client session to `endpoint`, or why there is none.
#[cfg(feature = "tls")]
fn client_of(endpoint: &str) -> anyhow::Result<Session> {
    ZenohArgs::loopback(&[], &[endpoint.to_owned()]).with_mode("client").open()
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
    std::process::Command::new(env!("CARGO_BIN_EXE_stairway"))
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
        std::thread::spawn(move || play(&session, &bag, &options).map(|r| r.images))
    };
    // Read the snapshot over and over while the node writes it: it is always whole.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = {
        let (snap, stop) = (snap.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut reads = 0;
            while !stop.load(std::sync::atomic::Ordering::SeqCst) {
                if snap.exists() {
                    if let Err(e) = snapshot::read(&snap) {
                        panic!("a half-written snapshot: {e}");
                    }
                    reads += 1;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            reads
        })
    };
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
    // Every stairway published before the last snapshot was written.
    let mut before = std::collections::BTreeSet::new();
    while let Ok(Some(sample)) = published.try_recv() {
        let list: Vec<stairway::live::schema::StairwayReport> =
            serde_json::from_slice(&sample.payload().to_bytes()).expect("stairways");
        let t = sample.timestamp().map(|t| t.get_time().to_system_time());
        let at = t.and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map(|d| d.as_secs_f64());
        if at.is_some_and(|at| at < last.saved_s) || at.is_none() {
            before.extend(list.iter().map(|s| s.id));
        }
    }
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

    // SIGTERM: a clean stop, a final snapshot, exit code 0.
    let status = std::process::Command::new("kill").args(["-TERM", &node.id().to_string()]).status().expect("kill");
    assert!(status.success());
    let out = node.wait_with_output().expect("wait");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "exit {:?}\n{stdout}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("stopped"), "{stdout}");
    let after = snapshot::read(&snap).expect("the final snapshot is whole");
    assert!(after.saved_s >= last.saved_s);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_frames_intrinsics_and_poses_are_skipped_by_reason_and_change_no_model() {
    use stairway::ros::bag::McapMessages;
    let port = free_port();
    let hub = router(port);
    let mut options = NodeOptions::new("b1", spot());
    options.status_period = Duration::from_millis(20);
    let node = Node::start(client(port), options).expect("node");
    let feeder = client(port);
    let mut messages = McapMessages::open(&recording("lobby-approach")).expect("bag");
    let mut publishers = std::collections::HashMap::new();
    let done = |n: &Node| n.state().map_or(0, |s| s.status.frames_processed + s.status.skipped.values().sum::<u64>());
    let mut sent = 0u64;
    let mut last: Option<(u64, Vec<u8>, Vec<u8>)> = None; // stamp, tf, depth of the last frame
    let mut put = |topic: &str, bytes: Vec<u8>| {
        let p = publishers.entry(topic.to_owned()).or_insert_with(|| {
            let p = feeder
                .declare_publisher(topic_key(None, topic))
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .expect("publisher");
            assert!(wait_for_match(&p, Duration::from_secs(10)), "{topic}");
            p
        });
        p.put(bytes).wait().expect("put");
    };
    // The first 200 frames, one at a time: the node models the main stairway.
    let mut tf = Vec::new();
    while let Some(m) = messages.next_message() {
        match m.channel.topic.as_str() {
            "/tf" => tf = m.data.clone(),
            "/camera/depth/image_raw" => {
                last = Some((m.log_time_ns, tf.clone(), m.data.clone()));
                sent += 1;
            }
            _ => {}
        }
        put(&m.channel.topic, m.data);
        if m.channel.topic == "/camera/depth/image_raw" {
            within(Duration::from_secs(10), || (done(&node) == sent).then_some(()))
                .unwrap_or_else(|| panic!("frame {sent} not taken: {:?}", node.state().map(|s| s.status)));
            if sent == 200 {
                break;
            }
        }
    }
    let before = within(Duration::from_secs(10), || node.state().filter(|s| !s.stairways.is_empty()))
        .expect("a stairway from 200 frames")
        .stairways;
    let (stamp_ns, tf_bytes, depth_bytes) = last.expect("frames");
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
    let mut expect = |reason: &str, tf: Option<Vec<u8>>, info: Option<Vec<u8>>, depth: Vec<u8>| {
        if let Some(tf) = tf {
            put("/tf", tf);
        }
        if let Some(info) = info {
            put("/camera/depth/camera_info", info);
        }
        put("/camera/depth/image_raw", depth);
        sent += 1;
        let s = within(Duration::from_secs(10), || {
            let s = node.state()?.status;
            (s.frames_processed + s.skipped.values().sum::<u64>() == sent).then_some(s)
        })
        .unwrap_or_else(|| panic!("{reason}: not taken"));
        assert!(s.skipped.get(reason).copied().unwrap_or(0) >= 1, "{reason}: {:?}", s.skipped);
    };
    // Depth all NaN, all negative, all infinite (32FC1), all zero (16UC1).
    for (k, value) in [f32::NAN, -1.0, f32::INFINITY].into_iter().enumerate() {
        let mut i = image.clone();
        i.encoding = "32FC1".into();
        i.step = i.width * 4;
        i.data = (0..i.width * i.height).flat_map(|_| value.to_le_bytes()).collect();
        let t = at(k as u64 + 1);
        expect("no_depth", Some(tf_at(t, 0.0)), None, frame_at(t, &i));
    }
    let mut zero = image.clone();
    zero.data.iter_mut().for_each(|b| *b = 0);
    expect("no_depth", Some(tf_at(at(4), 0.0)), None, frame_at(at(4), &zero));
    // Intrinsics zero, negative, NaN, absurd: refused by name; then good ones again.
    let info_of = |fx: f64| {
        let mut i = camera_info(at(5));
        i.k[0] = fx;
        msgs::encode(types::CAMERA_INFO, &i).expect("encode")
    };
    for (k, fx) in [0.0, -580.0, f64::NAN, 1e9].into_iter().enumerate() {
        let t = at(5 + k as u64);
        expect("bad_camera_info", Some(tf_at(t, 0.0)), Some(info_of(fx)), frame_at(t, &image));
    }
    let good_info = msgs::encode(types::CAMERA_INFO, &camera_info(at(9))).expect("encode");
    // Time going backwards, a teleport of 10 m, no pose at all.
    expect("time_backwards", None, Some(good_info), frame_at(at(0), &image));
    expect("pose_jump", Some(tf_at(at(10), 10.0)), None, frame_at(at(10), &image));
    expect("no_pose", None, None, frame_at(at(1000), &image));
    // The model is what it was.
    let after = node.state().expect("state").stairways;
    assert_eq!(after, before, "a bad frame changed a model");
    node.shutdown().expect("shutdown");
    feeder.close().wait().expect("close");
    hub.close().wait().expect("close");
}
