//! The detector on the real Kinect v2 frames of `../shared/data/real/kinect2-mock-stairs/`.

use std::path::Path;

use nalgebra::Vector3;
use stairway::input::pcd::OrganizedCloud;
use stairway::input::tum::read_depth_png;
use stairway_plugin::{DetectorConfig, EdgeObservation, PinholeCamera, StairEdgeDetector};

const DIR: &str = "../shared/data/real/kinect2-mock-stairs";

/// The intrinsics fitted to frame 0001's organized cloud (data README).
fn kinect2() -> PinholeCamera {
    PinholeCamera { width: 512, height: 424, fx: 364.3, fy: 367.7, cx: 257.0, cy: 214.0 }
}

/// Detects on frame `n`, with gravity from its cloud: the cloud's frame is
/// gravity-aligned with +x down (x holds the cloud's strongest planes, and
/// with -x as up the floor lies 0.59 m below the camera, as the data README
/// estimates). With `STAIRWAY_PICTURES=DIR` it writes the stage picture there.
pub fn detect_real(n: u32) -> (Option<EdgeObservation>, Vector3<f64>, String) {
    let depth = read_depth_png(&Path::new(DIR).join(format!("{n:04}_depth.png")), 1000.0).unwrap();
    let cloud = OrganizedCloud::read(&Path::new(DIR).join(format!("{n:04}_cloud.pcd"))).unwrap();
    let camera = kinect2();
    let cloud_from_camera = cloud.rotation_from_camera(&depth, &camera).expect("rotation");
    let up = cloud_from_camera.inverse() * -Vector3::x();
    let mut detector = StairEdgeDetector::new(DetectorConfig::default()).unwrap();
    detector.keep_stages(true);
    let found = detector.detect(&depth, &camera, Some(up)).unwrap();
    if let Some(dir) = std::env::var_os("STAIRWAY_PICTURES") {
        let picture =
            stairway::output::draw::detector_stages(&depth, detector.stages(), found.as_ref().map(|o| o.bbox_px));
        picture.save(Path::new(&dir).join(format!("real_{n:04}_stages.png"))).unwrap();
    }
    (found, up, format!("{:?}", detector.rejection()))
}

#[test]
fn frame_0001_shows_the_staircase_with_at_least_three_edges() {
    let (found, up, why) = detect_real(1);
    let o = found.unwrap_or_else(|| panic!("no detection on frame 0001 (up {up:?}): {why}"));
    println!("frame 0001: {} edges, pitch {:.1} deg, up {up:?}", o.lines.len(), o.pitch_rad.to_degrees());
    assert!(o.lines.len() >= 3);
    // The camera looks down (up has a negative optical y), and five steps of
    // 9-10 cm: the edges rise in steps of that order.
    assert!(up.y < -0.5, "up {up:?}");
    let heights: Vec<f64> =
        o.lines.iter().map(|l| nalgebra::center(&l.ends_in_camera[0], &l.ends_in_camera[1]).coords.dot(&up)).collect();
    let rises: Vec<f64> = heights.windows(2).map(|w| w[0] - w[1]).collect();
    println!("edge heights {heights:?}, rises {rises:?}");
    // Step edges: at least three rises of a plausible riser (the data README
    // estimates 9-10 cm); lines in the floor's noise near the camera may add small ones.
    let risers = rises.iter().filter(|&&r| (0.06..=0.14).contains(&r)).count();
    assert!(risers >= 3, "rises {rises:?}");
}

/// The camera's height over the floor: the cloud is gravity-aligned with +x
/// down, and the floor is the height most of its points share (2 cm bins).
/// Frame 0001 gives 0.59-0.61 m, where the data README estimates 0.59.
fn camera_height(n: u32) -> f64 {
    let cloud = OrganizedCloud::read(&Path::new(DIR).join(format!("{n:04}_cloud.pcd"))).unwrap();
    let mut bins = std::collections::BTreeMap::<i64, u32>::new();
    for p in cloud.points.iter().filter(|p| p.iter().all(|c| c.is_finite()) && p[2] != 0.0) {
        *bins.entry((f64::from(p[0]) / 0.02).floor() as i64).or_default() += 1;
    }
    let (bin, _) = bins.into_iter().max_by_key(|&(_, n)| n).expect("a cloud with points");
    (bin as f64 + 0.5) * 0.02
}

#[test]
fn the_floor_under_frame_0001_is_where_the_data_readme_estimates() {
    let h = camera_height(1);
    assert!((0.55..=0.63).contains(&h), "camera {h:.2} m over the floor");
}

/// Frame 0000 looks down at a foot on the first step, with the second and
/// third treads beyond it (`0000_color.png`). Placed at the camera's height
/// over the floor (from the cloud), its lines are the staircase's first
/// nosings: one frame is never enough to report a stairway, and the same
/// observation seen as often as the tracker asks is reported as a flight
/// with the README's riser of about 9-10 cm.
#[test]
fn frame_0000_sees_the_first_steps_and_one_frame_is_never_reported() {
    let (found, up, why) = detect_real(0);
    let o = found.unwrap_or_else(|| panic!("frame 0000 gave no detection ({why})"));
    println!("frame 0000: {} edges", o.lines.len());
    assert!(o.lines.len() >= 3, "a detection has at least three edges");
    // The camera pose: only gravity is known, so the rotation that takes `up` to the map's z.
    let rotation = nalgebra::UnitQuaternion::rotation_between(&up, &Vector3::z()).expect("up is not down");
    let height = camera_height(0);
    let pose = nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(0.0, 0.0, height), rotation);
    // Refit at every observation, so that the count is the only gate.
    let config = stairway_plugin::ModelConfig { refit_every: 1, ..Default::default() };
    let min = config.min_observations;
    let mut tracker = stairway_plugin::StairwayTracker::new(config).unwrap();
    tracker.observe(&o, &pose, 0.0);
    assert!(tracker.tracked()[0].model().is_some(), "the lone frame fits a flight");
    assert!(min > 1 && tracker.stairways().is_empty(), "one frame is not enough support to report a stairway");
    for _ in 1..min {
        tracker.observe(&o, &pose, 0.0);
    }
    let reported = tracker.stairways();
    assert_eq!(reported.len(), 1, "the same observation {min} times is reported");
    let m = reported[0];
    println!("camera {height:.2} m over the floor: {} steps of {:.3} m", m.step_count, m.step_height_m);
    assert!(m.step_count >= 2, "{} steps", m.step_count);
    assert!((0.07..=0.13).contains(&m.step_height_m), "riser {:.3} m", m.step_height_m);
}
