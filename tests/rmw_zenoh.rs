//! The node in rmw_zenoh mode: its keys, tokens and attachments, read by
//! clients this project did not write, its transient-local maps in both
//! modes, and bad input on rmw_zenoh keys.

use std::time::Duration;

use stairway::live::node::{Node, NodeOptions};
use stairway::live::player::{play, PlayOptions};
use stairway::live::rmw_zenoh::{Attachment, Distro, HUMBLE_HASH};
use stairway::live::ros_link::{hash_of, RosLink, RosMode, RosOptions};
use stairway::live::schema::NodeState;
use stairway::ros::msgs::{self, types, TfMessage, Time};
use stairway::ros::stairway_msgs::{self, StairwayArray};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};
use zenoh_ext::{AdvancedSubscriberBuilderExt, HistoryConfig};

use super::zenoh::{camera_info, client, depth_image, endpoint, free_port, recording, router, spot, within};

/// The rmw_zenoh options of a node or player on `domain`.
fn rmw(domain: u32, name: &str) -> RosOptions {
    RosOptions { mode: RosMode::RmwZenoh, domain_id: domain, node_name: name.into(), ..RosOptions::default() }
}

/// `topic`'s rmw_zenoh data key on `domain` for Jazzy, spelled out as rmw_zenoh's design
/// document gives it: `<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<hash>`.
fn jazzy_key(domain: u32, topic: &str, package: &str, name: &str) -> String {
    let hash = hash_of(Distro::Jazzy, &format!("{package}/msg/{name}")).expect("hash");
    format!("{domain}/{}/{package}::msg::dds_::{name}_/{hash}", topic.trim_matches('/'))
}

fn play_lobby(port: u16, ros: RosOptions, rate: f64) -> std::thread::JoinHandle<bool> {
    std::thread::spawn(move || {
        let session = client(port);
        let link = RosLink::new(&session, ros).expect("link").blocking();
        let report = play(&link, &recording("lobby-approach"), &PlayOptions { rate, ..PlayOptions::default() });
        let matched = report.expect("play").matched;
        session.close().wait().expect("close");
        matched
    })
}

fn state_with_stairways(node: &Node) -> NodeState {
    within(Duration::from_secs(30), || node.state().filter(|s| !s.stairways.is_empty()))
        .unwrap_or_else(|| panic!("the node found no stairway: {:?}", node.state().map(|s| s.status)))
}

/// Every sample on `key` that reaches a plain subscriber.
fn collect(session: &Session, key: &str) -> zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<Sample>> {
    session.declare_subscriber(key.to_owned()).wait().expect("subscriber")
}

#[test]
fn a_node_in_rmw_zenoh_mode_takes_and_gives_rmw_zenoh_keys_tokens_and_attachments() {
    let (port, domain) = (free_port(), 3);
    let hub = router(port);
    let watcher = client(port);
    // Declared before the node: the first stairway array it puts has sequence number 1.
    let arrays = collect(&watcher, &jazzy_key(domain, "/stairway/stairways", "stairway_msgs", "StairwayArray"));
    let mut options = NodeOptions::new("r1", spot());
    options.ros = rmw(domain, "stairway");
    options.maps_period = Duration::from_millis(500);
    let node = Node::start(client(port), options).expect("node");
    assert!(play_lobby(port, rmw(domain, "player"), 2.0).join().expect("player"), "the node's depth subscriber");
    let state = state_with_stairways(&node);
    // The typed array: attachment first (sequence 1, a GID), then the values of the report.
    let first = arrays.recv_timeout(Duration::from_secs(10)).expect("recv").expect("a stairway array");
    let attachment = Attachment::parse(first.attachment().map(|a| a.to_bytes()).as_deref()).expect("attachment");
    assert_eq!(attachment.sequence, 1, "{attachment:?}");
    let mut last = first;
    while let Ok(Some(s)) = arrays.try_recv() {
        last = s;
    }
    let array: StairwayArray =
        msgs::decode(stairway_msgs::types::STAIRWAY_ARRAY, &last.payload().to_bytes()).expect("decode");
    let reported = node.state().expect("state").stairways;
    assert_eq!(array.robot_id, "r1");
    assert_eq!(array.stairways.len(), reported.len(), "{array:?}");
    for (typed, report) in array.stairways.iter().zip(&reported) {
        let centroid = [typed.centroid.x, typed.centroid.y, typed.centroid.z];
        for (a, b) in centroid.iter().zip(report.centroid_m) {
            assert!((a - b).abs() < 1e-3, "centroid {centroid:?} against {:?}", report.centroid_m);
        }
        assert!((typed.step_height_m - report.step_height_m).abs() < 1e-3);
        assert!((typed.width_m - report.size_m.width).abs() < 1e-3);
        assert_eq!(typed.step_count, report.step_count);
    }
    // A Python client with no ROS reads the tokens, the attachments and the markers.
    super::common::require_python("zenoh", "eclipse-zenoh");
    super::common::require_python("rosbags", "rosbags");
    let out = std::process::Command::new("python3")
        .args(["tests/fixtures/rmw_zenoh_client.py", &endpoint(port), &domain.to_string(), "stairway"])
        .output()
        .expect("python3");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "rmw_zenoh_client.py: {stderr}");
    let checked: serde_json::Value = serde_json::from_slice(&out.stdout).expect("its JSON");
    println!("{checked}");
    assert_eq!(checked["nodes"], 1, "the player's node is gone, the stairway node remains: {checked}");
    let publishers = &checked["publishers"];
    for (topic, transient) in
        [("/stairway/markers", true), ("/stairway/floor0/map", true), ("/stairway/stairways", false)]
    {
        assert_eq!(publishers[topic]["transient_local"], transient, "{topic}: {checked}");
    }
    assert_eq!(
        publishers["/stairway/stairways"]["hash"],
        hash_of(Distro::Jazzy, stairway_msgs::types::STAIRWAY_ARRAY).expect("hash"),
        "{checked}"
    );
    for (topic, transient) in
        [("/camera/depth/image_raw", false), ("/camera/depth/camera_info", false), ("/tf", false), ("/tf_static", true)]
    {
        assert_eq!(checked["subscriptions"][topic]["transient_local"], transient, "{topic}: {checked}");
    }
    assert!(checked["markers"].as_u64() > Some(4), "{checked}");
    // Every sample the player put passed the checks of rmw_zenoh's keys and attachments.
    for reason in ["bad_attachment", "wrong_type", "wrong_type_hash", "humble_hash"] {
        assert!(!state.status.skipped.contains_key(reason), "{:?}", state.status.skipped);
    }
    node.shutdown().expect("shutdown");
    for s in [watcher, hub] {
        s.close().wait().expect("close");
    }
}

/// The floor map and the markers reach a subscriber that comes after they
/// were put, at once, as rmw_zenoh's transient-local subscriptions ask
/// for them (a history query to each publisher, and to those that come
/// later). The maps go out every 3 s: a watcher sees one put, and the late
/// subscriber, declared just after, must have both well before the next.
fn late_subscriber_gets_the_maps_at_once(ros: RosOptions, map_key: &str, markers_key: &str) {
    const PERIOD: Duration = Duration::from_secs(3);
    let port = free_port();
    let hub = router(port);
    let mut options = NodeOptions::new("late1", spot());
    options.ros = ros.clone();
    options.maps_period = PERIOD;
    let node = Node::start(client(port), options).expect("node");
    assert!(play_lobby(port, RosOptions { node_name: "player".into(), ..ros }, 2.0).join().expect("player"));
    state_with_stairways(&node);
    let watcher = client(port);
    let watched = collect(&watcher, markers_key);
    watched.recv_timeout(PERIOD * 2).expect("recv").expect("the markers go out every period");
    let put_at = std::time::Instant::now();
    let late = client(port);
    for (key, kind) in [(map_key, types::OCCUPANCY_GRID), (markers_key, types::MARKER_ARRAY)] {
        let subscriber = late
            .declare_subscriber(key.to_owned())
            .advanced()
            .history(HistoryConfig::default().detect_late_publishers())
            .wait()
            .expect("advanced subscriber");
        let left = (put_at + PERIOD * 2 / 3).saturating_duration_since(std::time::Instant::now());
        let sample = subscriber.recv_timeout(left).expect("recv");
        let sample = sample.unwrap_or_else(|| panic!("{key}: nothing from the cache within 2 s of the last put"));
        let bytes = sample.payload().to_bytes();
        let decoded = if kind == types::OCCUPANCY_GRID {
            msgs::decode::<msgs::OccupancyGridMsg>(kind, &bytes).map(|m| m.data.len())
        } else {
            msgs::decode::<msgs::MarkerArray>(kind, &bytes).map(|m| m.markers.len())
        };
        assert!(decoded.is_ok_and(|n| n > 0), "{key}: not a {kind} with content");
    }
    node.shutdown().expect("shutdown");
    for s in [late, watcher, hub] {
        s.close().wait().expect("close");
    }
}

#[test]
fn a_late_subscriber_gets_the_floor_map_and_the_markers_at_once_in_rmw_zenoh_mode() {
    late_subscriber_gets_the_maps_at_once(
        rmw(0, "stairway"),
        &jazzy_key(0, "/stairway/floor0/map", "nav_msgs", "OccupancyGrid"),
        &jazzy_key(0, "/stairway/markers", "visualization_msgs", "MarkerArray"),
    );
}

#[test]
fn a_late_subscriber_gets_the_floor_map_and_the_markers_at_once_in_bridge_mode() {
    late_subscriber_gets_the_maps_at_once(RosOptions::default(), "stairway/floor0/map", "stairway/markers");
}

#[test]
fn bad_samples_on_rmw_zenoh_keys_are_counted_and_the_node_goes_on() {
    let port = free_port();
    let hub = router(port);
    let mut options = NodeOptions::new("b1", spot());
    options.ros = rmw(0, "stairway");
    let node = Node::start(client(port), options).expect("node");
    let feeder = client(port);
    let image_key = jazzy_key(0, "/camera/depth/image_raw", "sensor_msgs", "Image");
    let info_key = jazzy_key(0, "/camera/depth/camera_info", "sensor_msgs", "CameraInfo");
    let tf_key = jazzy_key(0, "/tf", "tf2_msgs", "TFMessage");
    let stamp = Time::from_seconds(100.0);
    let image = msgs::encode(types::IMAGE, &depth_image(stamp, 0)).expect("encode");
    let info = msgs::encode(types::CAMERA_INFO, &camera_info(stamp)).expect("encode");
    let pose = stairway::ros::bag_writer::transform("map", "cam", stamp, &nalgebra::Isometry3::identity());
    let tf = msgs::encode(types::TF, &TfMessage { transforms: vec![pose] }).expect("encode");
    let sequence = std::cell::Cell::new(0);
    let attached = || {
        sequence.set(sequence.get() + 1);
        let a = Attachment { sequence: sequence.get(), timestamp_ns: stamp.nanos() as i64, gid: [7; 16] };
        a.to_bytes().to_vec()
    };
    let put = |key: &str, bytes: &[u8], attachment: Option<Vec<u8>>| {
        let mut put = feeder.put(key.to_owned(), bytes.to_vec());
        if let Some(a) = attachment {
            put = put.attachment(a);
        }
        put.wait().expect("put");
    };
    let skipped = |reason: &str| node.state().and_then(|s| s.status.skipped.get(reason).copied()).unwrap_or(0);
    let counted = |reason: &str, n: u64| {
        within(Duration::from_secs(10), || (skipped(reason) == n).then_some(()))
            .unwrap_or_else(|| panic!("{reason} not counted {n} times: {:?}", node.state().map(|s| s.status)));
    };
    // Wait for the node's subscriptions: a matching publisher on the image key.
    let probe = feeder.declare_publisher(image_key.clone()).wait().expect("publisher");
    assert!(stairway::live::player::wait_for_match(&probe, Duration::from_secs(10)));
    put(&info_key, &info, Some(attached()));
    put(&tf_key, &tf, Some(attached()));
    put(&image_key, &image, None);
    counted("bad_attachment", 1);
    put(&image_key, &image, Some(vec![1, 2, 3]));
    counted("bad_attachment", 2);
    let wrong_type = jazzy_key(0, "/camera/depth/image_raw", "sensor_msgs", "CameraInfo");
    put(&wrong_type, &info, Some(attached()));
    counted("wrong_type", 1);
    let humble = format!("0/camera/depth/image_raw/sensor_msgs::msg::dds_::Image_/{HUMBLE_HASH}");
    put(&humble, &image, Some(attached()));
    counted("humble_hash", 1);
    // A good frame after all that is still taken.
    put(&image_key, &image, Some(attached()));
    let state = within(Duration::from_secs(10), || node.state().filter(|s| s.status.frames_processed == 1))
        .unwrap_or_else(|| panic!("the good frame was not processed: {:?}", node.state().map(|s| s.status)));
    assert_eq!(state.status.frames_in, 5, "{:?}", state.status);
    node.shutdown().expect("shutdown");
    for s in [feeder, hub] {
        s.close().wait().expect("close");
    }
}

/// A ROS 2 context of hiroz (a Zenoh-native ROS 2 stack this project did
/// not write), a client of the router on `port`, on `domain`.
fn hiroz_context(port: u16, domain: usize) -> hiroz::context::ZContext {
    use hiroz::Builder;
    hiroz::context::ZContextBuilder::default()
        .with_domain_id(domain)
        .disable_multicast_scouting()
        .with_mode("client")
        .with_connect_endpoints([endpoint(port)])
        .build()
        .expect("hiroz context")
}

/// Puts the lobby approach's depth, calibration and TF through hiroz
/// publishers of the three input types, each with hiroz's own type name and
/// hash, carrying the recording's CDR as it was recorded. Returns how many
/// messages it put.
fn feed_through_hiroz(ctx: &hiroz::context::ZContext) -> usize {
    use hiroz::Builder;
    use hiroz_msgs::{sensor_msgs, tf2_msgs};
    let feeder = ctx.create_node("feeder").build().expect("feeder node");
    let images = feeder.create_pub::<sensor_msgs::Image>("/camera/depth/image_raw").build().expect("pub");
    let infos = feeder.create_pub::<sensor_msgs::CameraInfo>("/camera/depth/camera_info").build().expect("pub");
    let tf = feeder.create_pub::<tf2_msgs::TFMessage>("/tf").build().expect("pub");
    let tf_static = feeder.create_pub::<tf2_msgs::TFMessage>("/tf_static").build().expect("pub");
    let mut messages = stairway::input::bag::McapMessages::open(&recording("lobby-approach")).expect("bag");
    let mut put = 0;
    while let Some(m) = messages.next_message() {
        let image = m.channel.topic == "/camera/depth/image_raw";
        let sent = match m.channel.topic.as_str() {
            "/camera/depth/image_raw" => images.publish_serialized(m.data),
            "/camera/depth/camera_info" => infos.publish_serialized(m.data),
            "/tf" => tf.publish_serialized(m.data),
            "/tf_static" => tf_static.publish_serialized(m.data),
            _ => continue,
        };
        sent.expect("hiroz put");
        put += 1;
        if image {
            // 60 frames a second: twice the camera's rate, so the mapper keeps up.
            std::thread::sleep(Duration::from_millis(16));
        }
    }
    put
}

/// hiroz's graph lists the node and its topics with their types (as DDS
/// names, as the liveliness tokens carry them).
fn assert_graph_lists_the_node(graph: &hiroz::graph::Graph) {
    let nodes = graph.get_node_names();
    assert!(nodes.iter().any(|(name, _)| name == "stairway"), "{nodes:?}");
    let topics = graph.get_topic_names_and_types();
    for (topic, kind) in [
        ("/stairway/stairways", "stairway_msgs::msg::dds_::StairwayArray_"),
        ("/stairway/markers", "visualization_msgs::msg::dds_::MarkerArray_"),
        ("/stairway/floor0/map", "nav_msgs::msg::dds_::OccupancyGrid_"),
        ("/camera/depth/image_raw", "sensor_msgs::msg::dds_::Image_"),
    ] {
        assert!(topics.iter().any(|(t, k)| t == topic && k == kind), "{topic} {kind}: {topics:?}");
    }
}

#[test]
fn hiroz_feeds_a_node_in_rmw_zenoh_mode_and_reads_its_topics_and_graph() {
    use hiroz::qos::{QosDurability, QosProfile};
    use hiroz::Builder;
    use hiroz_msgs::{nav_msgs, visualization_msgs};

    let (port, domain) = (free_port(), 5);
    let hub = router(port);
    let mut options = NodeOptions::new("h1", spot());
    options.ros = rmw(domain as u32, "stairway");
    options.maps_period = Duration::from_millis(500);
    let node = Node::start(client(port), options).expect("node");
    let ctx = hiroz_context(port, domain);
    // The watcher: hiroz subscribers of the node's outputs, the maps transient local.
    let watcher = ctx.create_node("watcher").build().expect("watcher node");
    let latched = QosProfile { durability: QosDurability::TransientLocal, ..QosProfile::default() };
    let markers = watcher
        .create_sub::<visualization_msgs::MarkerArray>("/stairway/markers")
        .with_qos(latched)
        .build()
        .expect("sub");
    let map =
        watcher.create_sub::<nav_msgs::OccupancyGrid>("/stairway/floor0/map").with_qos(latched).build().expect("sub");
    let array_hash = hash_of(Distro::Jazzy, stairway_msgs::types::STAIRWAY_ARRAY).expect("hash");
    let array_type = hiroz::TypeInfo::new(
        "stairway_msgs::msg::dds_::StairwayArray_",
        hiroz::TypeHash::from_rihs_string(&array_hash).expect("a RIHS01 hash"),
    );
    let arrays = watcher
        .create_sub_impl::<hiroz_msgs::std_msgs::String>("/stairway/stairways", Some(array_type))
        .build()
        .expect("sub");
    // hiroz's graph sees the node's depth subscription before anything is put.
    let graph = watcher.graph().clone();
    within(Duration::from_secs(10), || {
        (graph.count(hiroz::entity::EndpointKind::Subscription, "/camera/depth/image_raw") > 0).then_some(())
    })
    .expect("hiroz never saw the node's depth subscription");
    let put = feed_through_hiroz(&ctx);
    assert!(put > 100, "{put} messages put");
    let state = state_with_stairways(&node);
    // What hiroz receives of the node.
    let grid = map.recv_timeout(Duration::from_secs(10)).expect("an OccupancyGrid");
    assert_eq!(grid.data.len(), (grid.info.width * grid.info.height) as usize);
    assert!(grid.data.len() > 1000, "{} cells", grid.data.len());
    // The first may be from before the stairway (a DELETEALL alone); the maps go out every 0.5 s.
    let drawn = within(Duration::from_secs(10), || {
        markers.recv_timeout(Duration::from_secs(1)).ok().filter(|a| a.markers.len() > 4)
    });
    assert!(drawn.is_some(), "no MarkerArray with the stairway through hiroz");
    // The array goes out once a second: the newest within 3 s.
    let deadline = std::time::Instant::now() + Duration::from_secs(3);
    let sample = std::iter::from_fn(|| {
        arrays.recv_serialized_timeout(deadline.checked_duration_since(std::time::Instant::now())?).ok()
    })
    .last()
    .expect("a StairwayArray through hiroz");
    let typed: StairwayArray =
        msgs::decode(stairway_msgs::types::STAIRWAY_ARRAY, &sample.payload().to_bytes()).expect("decode");
    let reported = node.state().expect("state").stairways;
    assert_eq!(typed.stairways.len(), reported.len());
    for (t, r) in typed.stairways.iter().zip(&reported) {
        assert!((t.step_height_m - r.step_height_m).abs() < 1e-3 && (t.width_m - r.size_m.width).abs() < 1e-3);
        assert!((t.bottom.x - r.bottom_m[0]).abs() < 1e-3 && (t.bottom.y - r.bottom_m[1]).abs() < 1e-3);
    }
    assert_graph_lists_the_node(&graph);
    // That hiroz's frames went through the pipeline, not how fast: a loaded machine processes fewer.
    assert!(state.status.frames_processed >= 10, "{:?}", state.status);
    node.shutdown().expect("shutdown");
    let _ = ctx.shutdown();
    hub.close().wait().expect("close");
}

#[test]
fn stairway_run_publish_plays_a_recording_on_rmw_zenoh_keys_of_ros_domain_id() {
    let (port, domain) = (free_port(), 4);
    let hub = router(port);
    let mut options = NodeOptions::new("c1", spot());
    options.ros = rmw(domain, "stairway");
    let node = Node::start(client(port), options).expect("node");
    let bag = recording("lobby-approach");
    let out = super::common::stairway_command()
        .args(["run", bag.to_str().expect("utf-8"), "--publish", "--ros", "rmw_zenoh", "--rate", "2"])
        .args(["--connect", &endpoint(port), "--no-multicast"])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .output()
        .expect("stairway run --publish");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    // The keys it names are rmw_zenoh's on domain 4, and the node took the frames.
    assert!(stdout.contains("4/camera/depth/image_raw/sensor_msgs::msg::dds_::Image_/RIHS01_"), "{stdout}");
    assert!(!stdout.contains("no depth subscriber"), "{stdout}");
    let state = state_with_stairways(&node);
    // That hiroz's frames went through the pipeline, not how fast: a loaded machine processes fewer.
    assert!(state.status.frames_processed >= 10, "{:?}", state.status);
    node.shutdown().expect("shutdown");
    hub.close().wait().expect("close");
}
