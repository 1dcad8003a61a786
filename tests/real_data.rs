//! The detector on the real Kinect v2 frames of `../shared/data/real/kinect2-mock-stairs/`.

use std::path::Path;

use nalgebra::Vector3;
use stairway::pcd::OrganizedCloud;
use stairway::tum::read_depth_png;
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
        let picture = stairway::picture::detector_stages(&depth, detector.stages(), found.as_ref().map(|o| o.bbox_px));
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

#[test]
fn frame_0000_looking_down_at_a_foot() {
    // Recorded for the README: what frame 0000 gives (see there for why).
    let (found, _, why) = detect_real(0);
    println!("frame 0000: {}", found.map_or(format!("no detection ({why})"), |o| format!("{} edges", o.lines.len())));
}
