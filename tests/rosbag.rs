//! ROS 2 recordings: rosbag2 folders written by the simulator and
//! by the Python `rosbags` package, read back with every frame's pose; cut
//! and corrupt files.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Isometry3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use stairway::input::bag::{BagFrames, BagOptions};
use stairway::output::sim_recording::write_rosbag;
use stairway_sim::building;
use stairway_sim::{SimConfig, SimScratch, Simulation};

fn temp(name: &str) -> PathBuf {
    super::common::fresh(&format!("rosbag-{name}"))
}

fn sim(frames: usize) -> (building::Building, Simulation) {
    let b = building::load(Path::new("maps/paper-trials/building1-front.toml")).unwrap();
    let sim = Simulation::new(&b, SimConfig { max_frames: Some(frames), ..SimConfig::default() }).unwrap();
    (b, sim)
}

fn assert_close(a: &Isometry3<f64>, b: &Isometry3<f64>, what: &str) {
    let dt = (a.translation.vector - b.translation.vector).norm();
    let da = a.rotation.angle_to(&b.rotation).to_degrees();
    assert!(dt < 0.001 && da < 0.01, "{what}: {:.2} mm, {da:.4} deg apart", dt * 1e3);
}

#[test]
fn the_simulators_bag_gives_every_frame_its_true_pose() {
    let (b, sim) = sim(120);
    let dir = temp("sim");
    assert_eq!(write_rosbag(&sim, &b, &dir, &mut |_, _| {}).unwrap(), 120);
    assert!(dir.join("metadata.yaml").exists() && dir.join("truth.json").exists());
    let mut bag = BagFrames::open(&dir, BagOptions::default()).unwrap();
    let mut scratch = SimScratch::default();
    let mut k = 0;
    for item in bag.by_ref() {
        let frame = item.unwrap_or_else(|s| panic!("frame {k} skipped: {}", s.detail));
        let truth = sim.frame(k, &mut scratch).unwrap();
        // map -> odom -> base_link -> camera_link -> camera_depth_optical_frame.
        assert_close(&frame.pose.unwrap(), &truth.map_from_camera, &format!("frame {k}"));
        assert!((frame.stamp_s - truth.stamp_s).abs() < 1e-6);
        assert_eq!(frame.depth.data().len(), truth.depth.data().len());
        let worst = frame.depth.data().iter().zip(truth.depth.data()).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(worst <= 0.0006, "frame {k}: depth differs by {worst} m (16UC1 holds millimetres)");
        k += 1;
    }
    assert_eq!(k, 120);
    assert!(bag.error.is_none());
    assert_eq!(bag.root.as_deref(), Some("map"));
    let _ = std::fs::remove_dir_all(&dir);
}

fn stairway_run(input: &Path, out: &Path) -> (bool, String) {
    let o = super::common::stairway_command().arg("run").arg(input).arg("--out").arg(out).output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn a_cut_or_corrupt_file_keeps_what_was_readable_and_fails_naming_the_file_and_the_loss() {
    let (b, sim) = sim(90);
    let dir = temp("cut");
    write_rosbag(&sim, &b, &dir, &mut |_, _| {}).unwrap();
    let mcap = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let bytes = std::fs::read(&mcap).unwrap();
    for (name, broken) in [
        ("cut", bytes[..bytes.len() * 6 / 10].to_vec()),
        ("corrupt", {
            let mut b = bytes.clone();
            let mid = b.len() / 2;
            b[mid..mid + 4096].iter_mut().for_each(|x| *x = !*x);
            b
        }),
        // The first chunk, which holds the schemas and channels: the summary has them too.
        ("corrupt-first", {
            let mut b = bytes.clone();
            b[200..200 + 4096].iter_mut().for_each(|x| *x = !*x);
            b
        }),
    ] {
        let file = temp(name).with_extension("mcap");
        std::fs::write(&file, &broken).unwrap();
        let out = temp(&format!("{name}-out"));
        let (ok, stderr) = stairway_run(&file, &out);
        assert!(!ok, "{name}: must exit non-zero");
        assert!(
            stderr.contains(file.file_name().unwrap().to_str().unwrap()) && stderr.contains("lost"),
            "{name}: {stderr}"
        );
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
        let frames = report["frames"].as_u64().unwrap();
        if name == "cut" {
            assert!(frames > 20 && frames < 90, "{name}: {frames} frames read before the cut");
        } else {
            // 4 KiB of damage spoil at most two chunks: reading goes on at the next chunk the
            // file's summary lists, and says how many messages were lost.
            assert!((85..90).contains(&frames), "{name}: {frames} frames read around the damage");
            assert!(stderr.contains("read on from the chunk at byte") && stderr.contains("messages lost"), "{stderr}");
        }
        let _ = std::fs::remove_file(&file);
        let _ = std::fs::remove_dir_all(&out);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Writes a bag with the rosbags package and reads it back, checking each
/// frame's stamp, pose, depth and intrinsics against what the writer printed.
fn read_rosbags_bag(name: &str, mode: &[&str], options: BagOptions) {
    super::common::require_python("rosbags", "rosbags");
    let dir = temp(name);
    let out =
        Command::new("python3").arg("tests/fixtures/write_rosbag.py").arg(&dir).arg("12").args(mode).output().unwrap();
    assert!(
        out.status.success(),
        "the rosbags writer failed (`pip install rosbags`; .ci/deps does): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let expected: Vec<serde_json::Value> =
        String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(expected.len(), 12);
    let mut bag = BagFrames::open(&dir, options).unwrap();
    let frames: Vec<_> = bag.by_ref().map(|f| f.unwrap_or_else(|s| panic!("skipped: {}", s.detail))).collect();
    assert!(bag.error.is_none(), "{:?}", bag.error);
    assert_eq!(frames.len(), 12);
    assert_eq!(bag.root.as_deref(), Some("odom"));
    for (k, (f, e)) in frames.iter().zip(&expected).enumerate() {
        assert!((f.stamp_s - e["stamp"].as_f64().unwrap()).abs() < 1e-6);
        assert_close(f.pose.as_ref().unwrap(), &matrix_pose(&e["odom_from_camera"]), &format!("{name} frame {k}"));
        // 16UC1 little-endian on even frames, 32FC1 big-endian with padded rows on odd ones.
        let z = e["depth_m"].as_f64().unwrap() as f32;
        assert_eq!(f.depth.width(), 160);
        assert!(f.depth.data().iter().all(|d| (d - z).abs() < 1e-3), "frame {k}: depth is not {z} m");
        assert_eq!((f.camera.fx, f.camera.cx), (145.0, 79.5));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn matrix_pose(rows: &serde_json::Value) -> Isometry3<f64> {
    let m: Vec<f64> = rows
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
        .collect();
    let m = Matrix4::from_row_slice(&m);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        m.fixed_view::<3, 3>(0, 0).into_owned(),
    ));
    Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), rotation)
}

#[test]
fn a_bag_written_by_rosbags_reads_every_frame_with_its_pose() {
    read_rosbags_bag("py", &[], BagOptions::default());
}

#[test]
fn odometry_with_a_given_mount_gives_the_same_poses() {
    // The fixture's mount, base_link -> camera_link -> camera_depth_optical_frame, given as one transform.
    let base_from_link = Isometry3::from_parts(
        Translation3::new(0.2, 0.0, 0.5),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.15f64.cos(), 0.0, 0.15f64.sin(), 0.0)),
    );
    let link_from_optical = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.5, -0.5, 0.5, -0.5)),
    );
    let options =
        BagOptions { mount: Some(("base_link".into(), base_from_link * link_from_optical)), ..BagOptions::default() };
    read_rosbags_bag("py-odom", &["odometry"], options);
}

#[test]
fn stairway_eval_reads_a_bag_with_its_truth_beside_it() {
    let (b, sim) = sim(300);
    let dir = temp("eval");
    write_rosbag(&sim, &b, &dir, &mut |_, _| {}).unwrap();
    let out = super::common::stairway_command()
        .arg("eval")
        .arg(&dir)
        .arg("--json")
        .arg("--out")
        .arg(dir.join("eval"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let case = &v["recording"][0];
    assert_eq!(case["name"], "building1-front");
    let (estimate, truth) = (case["estimate"].as_array().unwrap(), case["truth"].as_array().unwrap());
    assert!(
        (estimate[0].as_f64().unwrap() - truth[0].as_f64().unwrap()).abs() < 0.01,
        "step height {estimate:?} against {truth:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
