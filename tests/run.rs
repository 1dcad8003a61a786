//! `stairway run` over a simulated recording: the report against the scene's truth.

use std::path::PathBuf;

use stairway::output::sim_recording::TruthFile;

fn stairway(args: &[&str]) -> (bool, String, String) {
    let out = super::common::stairway(args);
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn temp(name: &str) -> PathBuf {
    super::common::fresh(&format!("run-{name}"))
}

#[test]
fn run_reports_the_simulated_stairway_with_verdicts_for_every_robot() {
    let rec = temp("rec");
    let out = temp("out");
    let (ok, _, err) =
        stairway(&["sim", "maps/paper-trials/building1-front.toml", "--frames", "600", "--out", rec.to_str().unwrap()]);
    assert!(ok, "{err}");
    // One unreadable frame: skipped and counted, the rest still used.
    let depth_txt = std::fs::read_to_string(rec.join("depth.txt")).unwrap();
    let victim = depth_txt.lines().find(|l| !l.starts_with('#')).and_then(|l| l.split_whitespace().nth(1)).unwrap();
    std::fs::write(rec.join(victim), b"not a png").unwrap();
    let (ok, _, err) = stairway(&["run", rec.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["frame_id"], "map");
    assert_eq!(report["frames"], 600);
    assert_eq!(report["skipped"]["unreadable_image"], 1);
    assert!(report["frames_per_s"].as_f64().unwrap() > 0.0);
    assert!(report["detections"].as_u64().unwrap() > 100);
    let truth: TruthFile = serde_json::from_str(&std::fs::read_to_string(rec.join("truth.json")).unwrap()).unwrap();
    let t = &truth.stairways[0];
    let stairways = report["stairways"].as_array().unwrap();
    assert_eq!(stairways.len(), 1, "{stairways:?}");
    let s = &stairways[0];
    let close = |key: &str, truth: f64, tol: f64| {
        let v = s[key].as_f64().unwrap();
        assert!((v - truth).abs() <= tol, "{key}: {v} against {truth}");
    };
    close("step_height_m", t.step_height_m, 0.01);
    close("step_depth_m", t.step_depth_m, 0.02);
    close("pitch_deg", t.pitch_deg, 2.0);
    // The first 600 frames (20 s) see the flight from two of the sweep's five
    // headings, so its width is the least constrained of the four (the whole
    // sweep gives 0.976 m against 0.965 m; see the README).
    assert!((s["size_m"]["width"].as_f64().unwrap() - t.width_m).abs() < 0.15, "width {}", s["size_m"]["width"]);
    assert!((s["bottom_m"][2].as_f64().unwrap() - t.bottom_m[2]).abs() < 0.05);
    assert_eq!(s["bottom_floor"], 0);
    for robot in ["packbot", "spot", "turtlebot", "wheelchair", "humanoid"] {
        assert!(s["traversable"][robot]["ok"].is_boolean(), "{robot}: {}", s["traversable"]);
    }
    // 19.6 cm risers at 37.6 deg: the PackBot may, the TurtleBot may not.
    assert_eq!(s["traversable"]["packbot"]["ok"], true, "{}", s["traversable"]["packbot"]);
    assert_eq!(s["traversable"]["turtlebot"]["ok"], false);
    assert!(s["traversable"]["turtlebot"]["reasons"][0].as_str().unwrap().starts_with("step height"));
    assert!(out.join("octree.bt").exists() && out.join("spot-floor0.png").exists());
    assert!(std::fs::read(out.join("floor0.pgm")).unwrap().starts_with(b"P5\n"));
    assert!(std::fs::read_to_string(out.join("floor0.yaml")).unwrap().contains("image: floor0.pgm"));
    check_results_mcap(&out);
    let (ok, info, _) = stairway(&["octomap", "info", out.join("octree.bt").to_str().unwrap(), "--json"]);
    assert!(ok && info.contains("\"resolution_m\": 0.05"), "{info}");
    let _ = std::fs::remove_dir_all(&rec);
    let _ = std::fs::remove_dir_all(&out);
}

/// The Foxglove file of that run (599 readable frames of 600): input depth, a scene per
/// robot, the portal graph, the edge points; then read back by a reader this project did
/// not write.
fn check_results_mcap(out: &std::path::Path) {
    let bytes = std::fs::read(out.join("results.mcap")).unwrap();
    let mut topics = std::collections::BTreeMap::<String, usize>::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        *topics.entry(message.channel.topic.clone()).or_default() += 1;
        if message.channel.topic == "/stairway/scene/spot" {
            assert_eq!(message.channel.schema.as_ref().unwrap().name, "foxglove.SceneUpdate");
            let scene: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
            let entity = &scene["entities"][0];
            assert_eq!(entity["cubes"].as_array().unwrap().len(), 2, "box and plane");
            let points = entity["lines"][0]["points"].as_array().unwrap().len();
            assert!(points >= 6 && points % 2 == 0, "step edges as a line list: {points} points");
            assert!(entity["texts"][0]["text"].as_str().unwrap().contains("spot: "));
        }
    }
    assert_eq!(topics.get("/camera/depth/image_raw"), Some(&60), "every 10th of 599 readable frames: {topics:?}");
    for t in ["/stairway/scene/packbot", "/stairway/portals", "/stairway/edge_points"] {
        assert_eq!(topics.get(t), Some(&1), "{t}: {topics:?}");
    }
    // What Foxglove plays, read back by a reader this project did not write.
    super::common::require_python("mcap", "mcap");
    super::common::require_python("rosbags", "rosbags");
    let read = std::process::Command::new("python3")
        .args(["tests/fixtures/read_results_mcap.py", out.join("results.mcap").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(read.status.success(), "read_results_mcap.py: {}", String::from_utf8_lossy(&read.stderr));
    let channels: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    let schema_of = |topic: &str| (channels[topic]["schema"].clone(), channels[topic]["encoding"].clone());
    for (topic, schema, encoding, count) in [
        ("/camera/depth/image_raw", "sensor_msgs/msg/Image", "cdr", 60),
        ("/camera/depth/calibration", "foxglove.CameraCalibration", "json", 60),
        ("/tf", "tf2_msgs/msg/TFMessage", "cdr", 599),
        ("/stairway/floor0/grid", "foxglove.Grid", "json", 1),
        ("/camera/path", "foxglove.PosesInFrame", "json", 1),
        ("/stairway/scene/spot", "foxglove.SceneUpdate", "json", 1),
    ] {
        assert_eq!(schema_of(topic), (schema.into(), encoding.into()), "{topic}: {channels}");
        assert_eq!(channels[topic]["count"], count, "{topic}: {channels}");
    }
    assert_eq!(channels["/tf"]["frames"], serde_json::json!(["map", "camera_depth_optical_frame"]), "{channels}");
    assert_eq!(channels["/camera/path"]["poses"], 599, "{channels}");
    assert_eq!(channels["/stairway/floor0/grid"]["cells_ok"], true, "{channels}");
    // The model forms over several refits, each an update, and never more than frames.
    let updates = channels["/stairway/models"]["count"].as_u64().unwrap();
    assert!((3..599).contains(&updates), "{updates} model updates: {channels}");
    assert_eq!(channels["/stairway/models"]["entities"], 1, "{channels}");
}

#[test]
fn run_refuses_what_is_not_a_recording() {
    let (ok, _, err) = stairway(&["run", "/nonexistent/rec"]);
    assert!(!ok && err.contains("/nonexistent/rec"), "{err}");
    let empty = temp("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let (ok, _, err) = stairway(&["run", empty.to_str().unwrap()]);
    assert!(!ok && err.contains("intrinsics.json"), "{err}");
    let _ = std::fs::remove_dir_all(&empty);
}
