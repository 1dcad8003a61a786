//! `stairway sim` writes a TUM folder that reads back whole.

use std::path::Path;
use std::process::Command;

use stairway::record::TruthFile;
use stairway::tum::TumRecording;

/// `stairway sim` of Davis Hall Front (seed 3), `frames` frames into a fresh scratch folder `name`.
fn simulate_davis_hall_front(name: &str, frames: usize) -> std::path::PathBuf {
    let out = super::scratch(name);
    let _ = std::fs::remove_dir_all(&out);
    let status = Command::new(env!("CARGO_BIN_EXE_stairway"))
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
    let mut child = Command::new(env!("CARGO_BIN_EXE_stairway"))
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
