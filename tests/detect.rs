//! The stair edge detector (Algorithm 1) on simulated sequences, against the
//! scenes' ground truth, and on the real Kinect v2 frames.

use std::path::Path;

use stairway_plugin::{DetectorConfig, StairEdgeDetector};
use stairway_sim::building;
use stairway_sim::visibility::{EdgeVisibility, StairInView};
use stairway_sim::{SimConfig, SimScratch, Simulation};

/// Per sequence: frames that qualify, of those detected, frames with any detection.
struct Rates {
    qualifying: usize,
    detected: usize,
    any: usize,
    frames: usize,
}

/// Runs the detector over every `stride`-th frame of `map`, with gravity from the true pose.
/// For tuning: `STAIRWAY_DETECTOR_TOML` holds detector config keys to try instead of the
/// defaults, and `STAIRWAY_DEBUG=1` prints each missed qualifying frame with what it shows and
/// why the detector rejected it.
fn run(map: &str, stride: usize, max_frames: usize) -> Rates {
    let b = building::load(Path::new(map)).unwrap_or_else(|e| panic!("{map}: {e}"));
    let sim = Simulation::new(&b, SimConfig { max_frames: Some(max_frames), ..SimConfig::default() }).unwrap();
    let camera = sim.config().camera;
    let config = match std::env::var("STAIRWAY_DETECTOR_TOML") {
        Ok(text) => toml::from_str(&text).unwrap(),
        Err(_) => DetectorConfig::default(),
    };
    let mut detector = StairEdgeDetector::new(config).unwrap();
    let visibility = EdgeVisibility::default();
    let mut scratch = SimScratch::default();
    let mut rates = Rates { qualifying: 0, detected: 0, any: 0, frames: 0 };
    for k in (0..sim.len()).step_by(stride) {
        let frame = sim.frame(k, &mut scratch).unwrap();
        let up = frame.map_from_camera.rotation.inverse() * nalgebra::Vector3::z();
        let found = detector.detect(&frame.depth, &camera, Some(up)).unwrap().is_some();
        let view = visibility.in_view(sim.truth(), &camera, &frame.map_from_camera, scratch.ideal(), &frame.depth);
        let qualifies = view.iter().any(StairInView::qualifies);
        rates.frames += 1;
        rates.any += usize::from(found);
        if qualifies {
            if !found && std::env::var_os("STAIRWAY_DEBUG").is_some() {
                println!("miss {map} frame {k}: {:?} {:?}", view, detector.rejection());
            }
            rates.qualifying += 1;
            rates.detected += usize::from(found);
        }
    }
    rates
}

/// The issue's target: a detection in 95 % of the frames that show three
/// edges, over the five trials together.
const DETECTION_TARGET: f64 = 0.95;
/// And no single trial below this (they reach 95.1-96.9 %; the misses are
/// flights 3.5-4.5 m away seen through a narrow opening, where the Kinect's
/// depth step is 4-6 cm and one of three or four short edges breaks up).
const TRIAL_FLOOR: f64 = 0.93;

#[test]
fn paper_trials_are_detected_in_95_percent_of_the_frames_that_show_three_edges() {
    let mut failures = Vec::new();
    let (mut qualifying, mut detected) = (0, 0);
    for trial in ["building1-front", "building1-rear", "building3", "davis-hall-front", "davis-hall-rear"] {
        let r = run(&format!("maps/paper-trials/{trial}.toml"), 3, 900);
        let rate = r.detected as f64 / r.qualifying.max(1) as f64;
        println!(
            "{trial}: {} of {} qualifying frames detected ({:.1} %), {} of {} frames in all",
            r.detected,
            r.qualifying,
            100.0 * rate,
            r.any,
            r.frames
        );
        (qualifying, detected) = (qualifying + r.qualifying, detected + r.detected);
        if r.qualifying < 50 {
            failures.push(format!("{trial}: only {} frames show three edges", r.qualifying));
        }
        if rate < TRIAL_FLOOR {
            failures.push(format!("{trial}: {:.1} % detected", 100.0 * rate));
        }
    }
    let rate = detected as f64 / qualifying.max(1) as f64;
    println!("all trials: {detected} of {qualifying} qualifying frames detected ({:.1} %)", 100.0 * rate);
    if rate < DETECTION_TARGET {
        failures.push(format!("all trials: {:.1} % detected", 100.0 * rate));
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// The system allocator, counting each thread's allocations (a test's own
/// allocations, whatever other tests do on their threads meanwhile).
struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

fn count_one() {
    // A const-initialised Cell has no destructor, so this holds even while a thread exits.
    let _counted = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

// SAFETY: every call goes unchanged to the system allocator, which upholds
// `GlobalAlloc`'s contract; the counter is a thread-local Cell that allocates nothing.
#[allow(unsafe_code)]
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        count_one();
        // SAFETY: the caller's layout, as `alloc` requires.
        unsafe { std::alloc::System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: `ptr` came from `System` with `layout`.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: as for `dealloc`, and `new_size` is the caller's.
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

#[test]
fn a_warm_detector_allocates_only_the_observations_it_returns() {
    let b = building::load(Path::new("maps/paper-trials/building1-front.toml")).unwrap();
    let sim = Simulation::new(&b, SimConfig { max_frames: Some(600), ..SimConfig::default() }).unwrap();
    let camera = sim.config().camera;
    let mut scratch = SimScratch::default();
    let frames: Vec<_> = (0..sim.len()).step_by(15).filter_map(|k| sim.frame(k, &mut scratch)).collect();
    let ups: Vec<_> = frames.iter().map(|f| f.map_from_camera.rotation.inverse() * nalgebra::Vector3::z()).collect();
    let mut detector = StairEdgeDetector::new(DetectorConfig::default()).unwrap();
    // Two passes size the buffers.
    for _ in 0..2 {
        for (f, up) in frames.iter().zip(&ups) {
            detector.detect(&f.depth, &camera, Some(*up)).unwrap();
        }
    }
    let (mut with, mut without) = (Vec::with_capacity(frames.len()), Vec::with_capacity(frames.len()));
    for (f, up) in frames.iter().zip(&ups) {
        let before = ALLOCATIONS.with(std::cell::Cell::get);
        let seen = detector.detect(&f.depth, &camera, Some(*up)).unwrap().is_some();
        let made = ALLOCATIONS.with(std::cell::Cell::get) - before;
        if seen { &mut with } else { &mut without }.push(made);
    }
    assert!(
        with.len() >= 10 && without.len() >= 5,
        "{} frames with a detection, {} without",
        with.len(),
        without.len()
    );
    assert!(without.iter().all(|&n| n == 0), "allocations in frames without a detection: {without:?}");
    // The observation's points and its lines, nothing else.
    assert!(with.iter().all(|&n| n == 2), "allocations per detection: {with:?}");
}

/// Seen from its head, a flight's axis is the way down: frames looking down
/// it qualify as frames looking up it from the foot do.
#[test]
fn frames_looking_down_from_the_head_qualify_against_the_way_down() {
    let jobs = stairway::eval::families::descending_jobs(
        stairway::eval::families::DescendingSet::Walled,
        Path::new("maps/paper-trials"),
    )
    .unwrap();
    let (name, b, config) = &jobs[0];
    let sim = Simulation::new(b, SimConfig { max_frames: Some(900), ..config.clone() }).unwrap();
    let camera = sim.config().camera;
    let truth = &sim.truth()[0];
    let ascent = nalgebra::Vector3::new(truth.yaw_rad.cos(), truth.yaw_rad.sin(), 0.0);
    let mut scratch = SimScratch::default();
    let (mut from_head, mut qualifying) = (0, 0);
    for k in (0..sim.len()).step_by(3) {
        let frame = sim.frame(k, &mut scratch).unwrap();
        let past_head = (frame.map_from_camera.translation.vector - nalgebra::Vector3::from(truth.top_m)).dot(&ascent);
        let view = EdgeVisibility::default().in_view(
            sim.truth(),
            &camera,
            &frame.map_from_camera,
            scratch.ideal(),
            &frame.depth,
        );
        if past_head > 0.0 && view[0].edges >= 3 {
            from_head += 1;
            qualifying += usize::from(view[0].qualifies());
        }
    }
    println!("{name}: {qualifying} of {from_head} frames from the head that see three edges qualify");
    assert!(from_head >= 20, "{name}: only {from_head} frames from the head see three edges");
    assert!(2 * qualifying >= from_head, "{name}: {qualifying} of {from_head} qualify");
}

/// A bare floor 0.5-1 m below a camera pitched 40 deg down, where the
/// Kinect's noise in inverse depth is up to three times what it is at 2-4 m:
/// with the seeds weighted by the sensor's noise, it gives a fraction of the
/// noise lines it gives unweighted, and no detection either way.
#[test]
fn a_near_floor_seen_steeply_gives_few_lines_of_noise() {
    let corners = [[0.0, 0.0], [12.0, 0.0], [12.0, 12.0], [0.0, 12.0]];
    let walls: String = (0..4)
        .map(|i| format!("[[walls]]\nfloor = \"hall\"\nfrom_m = {:?}\nto_m = {:?}\n", corners[i], corners[(i + 1) % 4]))
        .collect();
    let text = format!(
        r#"name = "hall"
description = "a bare hall"
[[floors]]
name = "hall"
elevation_m = 0.0
height_m = 3.0
[[paths]]
name = "across"
floor = "hall"
waypoints_m = [[2.0, 2.0], [10.0, 2.0], [10.0, 10.0], [2.0, 10.0]]
{walls}"#
    );
    let b = building::parse(&text, Path::new("hall.toml")).unwrap();
    let route = Some("across".to_string());
    let mut config = SimConfig { max_frames: Some(150), route, ..SimConfig::default() };
    config.mount.tilt_deg = 40.0;
    let sim = Simulation::new(&b, config).unwrap();
    let camera = sim.config().camera;
    let weighted = DetectorConfig { noise_weighted_seeds: true, ..DetectorConfig::default() };
    let mut detectors = [weighted, DetectorConfig::default()].map(|c| StairEdgeDetector::new(c).unwrap());
    let mut scratch = SimScratch::default();
    let (mut lines, mut detections) = ([0usize; 2], 0);
    for k in 0..sim.len() {
        let frame = sim.frame(k, &mut scratch).unwrap();
        let up = frame.map_from_camera.rotation.inverse() * nalgebra::Vector3::z();
        for (i, d) in detectors.iter_mut().enumerate() {
            let found = d.detect(&frame.depth, &camera, Some(up)).unwrap().is_some();
            lines[i] += d.stages().candidates.len();
            detections += usize::from(found);
        }
    }
    println!("{} frames: {} lines weighted, {} unweighted; {detections} detections", sim.len(), lines[0], lines[1]);
    assert!(sim.len() >= 100, "{} frames", sim.len());
    assert!(4 * lines[0] <= lines[1], "{} lines weighted against {} unweighted", lines[0], lines[1]);
    assert_eq!(detections, 0, "a bare floor is no stairway");
}
