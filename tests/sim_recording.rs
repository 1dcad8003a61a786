//! `stairway sim` writes a TUM folder that reads back whole.

use std::path::Path;

use stairway::input::tum::TumRecording;
use stairway::output::sim_recording::TruthFile;

/// `stairway sim` of Davis Hall Front (seed 3), `frames` frames into a fresh scratch folder `name`.
fn simulate_davis_hall_front(name: &str, frames: usize) -> std::path::PathBuf {
    let out = super::scratch(name);
    let _ = std::fs::remove_dir_all(&out);
    let status = super::common::stairway_command()
        .args([
            "sim",
            "maps/paper-trials/davis-hall-front.toml",
            "--frames",
            &frames.to_string(),
            "--seed",
            "3",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .status()
        .expect("stairway runs");
    assert!(status.success());
    out
}

#[test]
fn sim_writes_a_tum_folder_that_reads_back() {
    let out = simulate_davis_hall_front("sim-test", 45);
    let rec = TumRecording::open(&out).expect("reads back");
    assert_eq!(rec.frames.len(), 45);
    assert_eq!(rec.groundtruth.len(), 45);
    assert_eq!(rec.odometry.len(), 45);
    for (k, f) in rec.frames.iter().enumerate() {
        assert!((f.stamp_s - rec.groundtruth[k].stamp_s).abs() < 1e-6, "frame {k}: depth and truth stamps differ");
        assert!((f.stamp_s - rec.odometry[k].stamp_s).abs() < 1e-6, "frame {k}: depth and odometry stamps differ");
        if k > 0 {
            let dt = f.stamp_s - rec.frames[k - 1].stamp_s;
            assert!((dt - 1.0 / 30.0).abs() < 1e-5, "frame {k}: {dt} s after the last");
        }
    }
    let depth = rec.load_depth(&rec.frames[20]).expect("depth png");
    assert_eq!((depth.width(), depth.height()), (640, 480));
    assert!(depth.valid_count() > 50_000);
    let truth: TruthFile =
        serde_json::from_str(&std::fs::read_to_string(out.join("truth.json")).expect("truth")).expect("json");
    assert_eq!(truth.frames, 45);
    assert_eq!(truth.stairways.len(), 1);
    let s = &truth.stairways[0];
    assert!((s.step_height_m - 0.181).abs() < 1e-9 && (s.width_m - 1.226).abs() < 1e-9);
    assert_eq!(s.edges_m.len(), 9);
    for name in ["plan.png", "depth_preview.png"] {
        assert!(out.join(name).exists(), "{name} missing");
    }
    assert!(Path::new(&out).join("intrinsics.json").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_closed_stdout_ends_detect_quietly() {
    use std::process::Stdio;
    let out = simulate_davis_hall_front("sim-pipe", 30);
    // `stairway detect REC | head -0`: the reading end closed before the first line is written.
    let mut child = super::common::stairway_command()
        .arg("detect")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("stairway runs");
    drop(child.stdout.take());
    let output = child.wait_with_output().expect("it ends");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_ne!(output.status.code(), Some(101), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}

/// Rewrites `file` (TUM poses: `t tx ty tz qx qy qz qw`) with a sample
/// half-way between each two, interpolated, so that the poses run at twice
/// the frames' rate; the frames' own stamps keep their exact poses.
fn double_pose_rate(file: &Path) {
    let rec_dir = file.parent().expect("folder");
    let rec = TumRecording::open(rec_dir).expect("reads");
    let poses = if file.ends_with("odometry.txt") { &rec.odometry } else { &rec.groundtruth };
    let line = |t: f64, p: &nalgebra::Isometry3<f64>| {
        let (v, q) = (p.translation.vector, p.rotation.coords);
        format!("{t:.6} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}\n", v.x, v.y, v.z, q.x, q.y, q.z, q.w)
    };
    let mut text = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for pair in poses.windows(2) {
        text += &line(pair[0].stamp_s, &pair[0].pose);
        let mid = stairway::input::pose::blend(&pair[0].pose, &pair[1].pose, 0.5);
        text += &line(0.5 * (pair[0].stamp_s + pair[1].stamp_s), &mid);
    }
    if let Some(last) = poses.last() {
        text += &line(last.stamp_s, &last.pose);
    }
    std::fs::write(file, text).expect("pose file");
}

/// The poses as written, rounded as the rewrite rounds them, so that the
/// two recordings differ only in their pose rate.
fn rewrite_at_same_rate(file: &Path) {
    let rec = TumRecording::open(file.parent().expect("folder")).expect("reads");
    let poses = if file.ends_with("odometry.txt") { &rec.odometry } else { &rec.groundtruth };
    let mut text = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for s in poses {
        let (v, q) = (s.pose.translation.vector, s.pose.rotation.coords);
        text += &format!(
            "{:.6} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}\n",
            s.stamp_s, v.x, v.y, v.z, q.x, q.y, q.z, q.w
        );
    }
    std::fs::write(file, text).expect("pose file");
}

#[test]
fn detect_and_eval_take_each_frames_pose_at_its_stamp_when_the_pose_rate_differs() {
    let same = simulate_davis_hall_front("pose-rate-same", 240);
    let doubled = simulate_davis_hall_front("pose-rate-doubled", 240);
    for name in ["groundtruth.txt", "odometry.txt"] {
        rewrite_at_same_rate(&same.join(name));
        double_pose_rate(&doubled.join(name));
    }
    let rec = TumRecording::open(&doubled).expect("reads");
    assert_eq!(rec.odometry.len(), 2 * rec.frames.len() - 1, "the poses run at twice the frames' rate");
    let detect = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&super::common::stairway_ok(&["detect", dir.to_str().expect("path"), "--json"]))
            .expect("JSON")
    };
    let (a, b) = (detect(&same), detect(&doubled));
    assert!(a["detections"].as_u64().expect("detections") > 20, "the sweep shows its flight: {}", a["detections"]);
    assert_eq!(a["per_frame"], b["per_frame"], "the same frames, the same gravity, the same detections");
    let plots = super::common::scratch("pose-rate-plots");
    let eval = |dir: &Path| -> serde_json::Value {
        let (dir, plots) = (dir.to_str().expect("path"), plots.to_str().expect("path"));
        serde_json::from_str(&super::common::stairway_ok(&["eval", dir, "--json", "--out", plots])).expect("JSON")
    };
    let (a, b) = (eval(&same), eval(&doubled));
    let cases = a["recording"].as_array().expect("cases");
    assert!(!cases.is_empty());
    for (x, y) in cases.iter().zip(b["recording"].as_array().expect("cases")) {
        for k in 0..4 {
            let (u, v) = (x["estimate"][k].as_f64().expect("estimate"), y["estimate"][k].as_f64().expect("estimate"));
            assert!((u - v).abs() < 1e-6, "estimate {k}: {u} at the frames' rate, {v} at twice it");
        }
    }
}
