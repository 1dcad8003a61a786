//! `stairway_msgs` against rosbags, a ROS 2 message library this project
//! did not write: the type hashes it computes from the package's `.msg`
//! files, and a `StairwayArray` of a stairway modelled from the real Kinect
//! v2 frame, decoded from our CDR.

use std::process::Command;

use stairway::ros::msgs::{self, Header, Time};
use stairway::ros::stairway_msgs::{self, types, StairwayArray};
use stairway::ros::type_hash::type_hash;

#[test]
fn rosbags_reads_our_messages_with_our_hashes_and_our_values() {
    super::common::require_python("rosbags", "rosbags");
    // A model of the real staircase: frame 0001's observation, given the
    // tracker's minimum support, on a camera whose up is the map's z.
    let (found, up, why) = super::real_data::detect_real(1);
    let o = found.unwrap_or_else(|| panic!("no detection on frame 0001: {why}"));
    let rotation = nalgebra::UnitQuaternion::rotation_between(&up, &nalgebra::Vector3::z()).expect("up");
    let pose = nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(0.0, 0.0, 0.59), rotation);
    let config = stairway_plugin::ModelConfig::default();
    let mut tracker = stairway_plugin::StairwayTracker::new(config.clone()).expect("tracker");
    for _ in 0..config.min_observations.max(5) {
        tracker.observe(&o, &pose, 0.0);
    }
    tracker.refit_all();
    let model = tracker.stairways().first().copied().cloned().expect("a model");
    let stairway = stairway_msgs::stairway(&model, (Some(0), None), vec!["k2".into()]);
    let array = StairwayArray {
        header: Header { stamp: Time::from_seconds(12.5), frame_id: "map".into() },
        robot_id: "k2".into(),
        stairways: vec![stairway],
    };
    let cdr = super::common::file_in("ros-msgs", "stairways.cdr");
    std::fs::write(&cdr, msgs::encode(types::STAIRWAY_ARRAY, &array).expect("CDR")).expect("writes");

    let out = Command::new("python3")
        .arg("tests/fixtures/check_stairway_msgs.py")
        .arg("ros2/stairway_msgs/msg")
        .arg(&cdr)
        .output()
        .expect("python3");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let theirs: serde_json::Value = serde_json::from_str(stdout.trim()).expect("JSON");
    for name in [types::STEP_EDGE, types::STAIRWAY, types::STAIRWAY_ARRAY, types::VERDICT, types::VERDICT_ARRAY] {
        let ours = type_hash(name, &stairway_msgs::definition(name).expect("definition")).expect("hash");
        assert_eq!(theirs["hashes"][name].as_str(), Some(ours.as_str()), "{name}");
    }
    assert_eq!((theirs["robot_id"].as_str(), theirs["frame_id"].as_str()), (Some("k2"), Some("map")));
    let s = &theirs["stairways"][0];
    let close = |v: &serde_json::Value, want: f64| (v.as_f64().expect("number") - want).abs() < 1e-9;
    assert!(close(&s["step_height_m"], model.step_height_m) && close(&s["width_m"], model.width_m()));
    assert!(close(&s["pitch_rad"], model.pitch_deg.to_radians()));
    assert_eq!(s["step_count"].as_u64(), Some(u64::from(model.step_count)));
    assert_eq!(s["top_floor"].as_i64(), Some(-1), "no floor mapped at its head");
    let edges = s["edges"].as_array().expect("edges");
    assert_eq!(edges.len(), model.edges_m.len());
    for (e, [a, b]) in edges.iter().zip(&model.edges_m) {
        let want = [a[0], a[1], a[2], b[0], b[1], b[2]];
        for (k, w) in want.iter().enumerate() {
            assert!(close(&e[k], *w), "edge {e} against {want:?}");
        }
    }
    assert_eq!(s["start_covariance"].as_array().map(Vec::len), Some(9));
    assert_eq!(s["contributing_robots"][0].as_str(), Some("k2"));
    let seen = serde_json::json!([model.seen.foot, model.seen.head, model.seen.sides, "below"]);
    assert_eq!(s["seen"], seen, "what was seen of it, and from where");
}
