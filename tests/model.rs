//! The tracker and modeler (Algorithm 2) against the simulated scenes' ground
//! truth, and on the real Kinect v2 frame.

use std::path::Path;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use stairway::eval::{self, Case, Figures};
use stairway_plugin::model::{fit_model, voxel::VoxelGrid};
use stairway_plugin::{DetectorConfig, ModelConfig};
use stairway_sim::building;
use stairway_sim::{SimConfig, Simulation};

fn print(cases: &[Case]) {
    for c in cases {
        println!("{}: {} obs, estimate {:?}, truth {:?}", c.name, c.observations, c.estimate, c.truth);
    }
}

/// Mean absolute errors over a set, checked against `limits`.
fn check(set: &str, cases: &[Case], limits: Figures) {
    print(cases);
    assert!(cases.iter().all(|c| c.estimate.is_some() && c.observations < 100), "{set}: a case without a model");
    let (mean, _) = eval::summary(cases).unwrap();
    println!(
        "{set}: mean abs error h {:.4} m, d {:.4} m, W {:.4} m, P {:.3} deg",
        mean.step_height_m, mean.step_depth_m, mean.width_m, mean.pitch_deg
    );
    let names = ["step height", "step depth", "width", "pitch"];
    for ((name, m), limit) in names.iter().zip(mean.columns()).zip(limits.columns()) {
        assert!(m <= limit, "{set}: mean abs error of {name} is {m:.4}, limit {limit}");
    }
}

/// Table I's targets: 0.5 cm, 0.5 cm, 3 cm, 0.5 deg (the paper: 1.7 cm, 1.2 cm, 17.3 cm, 2.3 deg).
const TABLE_ONE_TARGET: Figures = Figures { step_height_m: 0.005, step_depth_m: 0.005, width_m: 0.03, pitch_deg: 0.5 };

#[test]
fn table_one_on_the_paper_trials_beats_the_paper() {
    let cases = eval::paper_trials(Path::new("maps/paper-trials"), &ModelConfig::default()).unwrap();
    check("trials", &cases, TABLE_ONE_TARGET);
}

#[test]
fn twenty_random_flights_beat_the_paper() {
    let cases = eval::random_set(&ModelConfig::default()).unwrap();
    check("random", &cases, TABLE_ONE_TARGET);
}

/// Models reported over a whole simulated sequence (at 10 Hz), with the drifting odometry poses.
fn models_of(map: &str) -> Vec<stairway_plugin::StairwayModel> {
    let b = building::load(Path::new(map)).unwrap();
    let sim = Simulation::new(&b, SimConfig::default()).unwrap();
    println!("{map}: {} frames", sim.len());
    eval::run_sequence(&sim, &DetectorConfig::default(), &ModelConfig::default(), usize::MAX, true).unwrap().models
}

#[test]
fn the_two_floor_office_gives_exactly_its_two_stairways() {
    let models = models_of("maps/two-floor-office/building.toml");
    let b = building::load(Path::new("maps/two-floor-office/building.toml")).unwrap();
    let sim = Simulation::new(&b, SimConfig { max_frames: Some(10), ..SimConfig::default() }).unwrap();
    for m in &models {
        println!(
            "model at {:?}: h {:.3} d {:.3} W {:.3} obs {}",
            m.centroid_m,
            m.step_height_m,
            m.step_depth_m,
            m.width_m(),
            m.observations
        );
    }
    assert_eq!(models.len(), 2, "{} models", models.len());
    // Each flight has a model whose foot lies within 0.6 m of its foot and whose
    // ascent points its way (the long main flight is seen only up to the
    // ceiling, so its centroid and top are not compared).
    for t in sim.truth() {
        let matches = models.iter().any(|m| {
            let foot = (nalgebra::Point3::from(m.bottom_m) - nalgebra::Point3::from(t.bottom_m)).norm();
            let yaw = (m.yaw_rad - t.yaw_rad).sin().abs().asin().to_degrees();
            println!("{} vs model {}: foot {foot:.2} m apart, yaw {yaw:.1} deg apart", t.name, m.id);
            foot < 0.6 && yaw < 10.0 && (m.yaw_rad - t.yaw_rad).cos() > 0.0
        });
        assert!(matches, "no model of stairway {} (foot {:?})", t.name, t.bottom_m);
    }
}

/// The evaluated flights `picks` of the scene families, by family and seed.
fn family_cases(picks: &[(stairway::eval::families::Family, u64)]) -> Vec<Case> {
    let jobs = picks
        .iter()
        .map(|&(family, seed)| {
            let (text, config) = stairway::eval::families::flight(family, seed);
            let name = format!("{}-{seed}", family.key());
            (name.clone(), building::parse(&text, Path::new(&name)).unwrap(), config)
        })
        .collect();
    eval::evaluate_all(jobs, &ModelConfig::default()).unwrap()
}

#[test]
fn open_sides_balusters_and_a_tall_flight_say_what_was_seen() {
    use stairway::eval::families::{self, Family};
    let picks = [(Family::OneSideOpen, 1), (Family::Balustrade, 3), (Family::Tall, 2)];
    let cases = family_cases(&picks);
    print(&cases);
    for c in &cases {
        let (e, seen, steps) = (c.errors().unwrap(), c.seen.unwrap(), c.step_count.unwrap());
        println!("{}: seen {seen:?}, {steps} steps of {}", c.name, c.truth_step_count);
        // The tall flight's far treads lie 3-4.5 m away, where one disparity step is 3-6 cm:
        // its step depth came out 0.9 and 1.2 cm off under two draws of the sensor's noise.
        assert!(e.step_height_m < 0.01 && e.step_depth_m < 0.015, "{}: h, d off by {e:?}", c.name);
        // Every approach ends a metre from the foot, over open floor.
        assert!(seen.foot, "{}: the floor before the first riser is in every view", c.name);
        if seen.sides == 2 {
            let (width, truth) = (c.estimate.unwrap().width_m, c.truth.width_m);
            assert!(e.width_m <= 0.06, "{}: width {width:.3} m, truth {truth:.3} m", c.name);
        }
        if seen.head {
            assert_eq!(steps, c.truth_step_count, "{}: the head was seen, so the count is whole", c.name);
        } else {
            assert!(steps <= c.truth_step_count, "{}: an unseen head leaves a lower bound", c.name);
        }
    }
    // A wall on one side and open space on the other, and balusters at the ends: both sides end in view.
    assert!(cases[..2].iter().all(|c| c.seen.unwrap().sides == 2), "both sides of the open flights");
    // The tall flight's head lies beyond the sensor's 4.5 m from the nearest approach (1 m before the foot).
    let (text, _) = families::flight(Family::Tall, 2);
    let tall = building::parse(&text, Path::new("tall")).unwrap();
    let truth = stairway_sim::building::StairTruth::of(&tall.stairs[0], 0.0);
    assert!(truth.size_m.depth + 1.0 > 4.5, "the scene is what the test says");
    assert!(!cases[2].seen.unwrap().head, "the head out of range is not seen");
}

/// At a tread's height a frame shows the nosing or the crease at the tread's
/// back, a step depth behind, and the step chain takes one of the two. Low
/// risers seen from well above (`tall-7`: 10 cm risers, the camera 0.79 m
/// up and 28 deg down), balusters (`balustrade-1`) and a tall flight's far
/// treads (`tall-13`) show mostly creases. Taken for nosings they put the
/// model's edges a step back: `tall-13` came out 44.8 cm deep for 30.7.
#[test]
fn creases_behind_the_treads_are_not_taken_for_nosings() {
    use stairway::eval::families::Family;
    let picks = [(Family::Tall, 7), (Family::Tall, 13), (Family::Balustrade, 1)];
    let cases = family_cases(&picks);
    print(&cases);
    for c in &cases {
        let e = c.errors().unwrap_or_else(|| panic!("{}: no model", c.name));
        assert!(e.step_height_m <= 0.01 && e.step_depth_m <= 0.01, "{}: h, d off by {e:?}", c.name);
        assert!(e.pitch_deg <= 1.0, "{}: pitch off by {:.2} deg", c.name, e.pitch_deg);
    }
}

#[test]
fn every_frame_of_every_negative_gives_no_stairway() {
    // Each scene's whole default sweep, every frame of it (30 Hz), through the detector and
    // the tracker with the drifting odometry poses, a thread a scene. Single-frame
    // detections are counted (the README gives them); none may add up to a stairway.
    let mut dir: Vec<_> = std::fs::read_dir("maps/negatives").unwrap().map(|e| e.unwrap().path()).collect();
    dir.retain(|p| p.extension().is_some_and(|e| e == "toml"));
    dir.sort();
    let results: Vec<_> = std::thread::scope(|s| {
        let runs: Vec<_> = dir
            .iter()
            .map(|path| {
                s.spawn(move || {
                    let b = building::load(path).unwrap();
                    let sim = Simulation::new(&b, SimConfig::default()).unwrap();
                    let (detector, model) = (DetectorConfig::default(), ModelConfig::default());
                    let frames = eval::sim_frames(&sim, 1, true);
                    let r =
                        eval::run_frames(frames, &sim.config().camera, sim.floor_z(), &detector, &model, usize::MAX);
                    (sim.len(), r.unwrap())
                })
            })
            .collect();
        runs.into_iter().map(|run| run.join().unwrap()).collect()
    });
    let (mut frames, mut detections, mut failures) = (0, 0, Vec::new());
    for (path, (length, r)) in dir.iter().zip(&results) {
        println!(
            "{}: {} single-frame detections in {} frames, {} stairways",
            path.display(),
            r.detections,
            r.frames,
            r.models.len()
        );
        assert_eq!(r.frames, *length, "{}: every frame is read", path.display());
        (frames, detections) = (frames + r.frames, detections + r.detections);
        if !r.models.is_empty() {
            failures.push(format!("{}: {} stairways", path.display(), r.models.len()));
        }
    }
    println!("all negatives: {detections} single-frame detections in {frames} frames");
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn drops_seen_from_above_give_no_stairway() {
    // A mezzanine's railed edge over a hall 3 m down, a loading dock, one step down, a
    // ramp down and a sunken floor, each swept whole from the floor above, driven to
    // 0.5 m from its edge with the camera pitched 40 deg down as for a flight's head.
    let mut dir: Vec<_> = std::fs::read_dir("maps/negatives-down").unwrap().map(|e| e.unwrap().path()).collect();
    dir.sort();
    assert_eq!(dir.iter().filter(|p| p.extension().is_some_and(|e| e == "toml")).count(), 5);
    for path in dir.iter().filter(|p| p.extension().is_some_and(|e| e == "toml")) {
        let b = building::load(path).unwrap();
        let mut config = SimConfig::default();
        config.mount.tilt_deg = 40.0;
        config.trajectory.near_m = 0.5;
        let sim = Simulation::new(&b, config).unwrap();
        assert!(sim.floor_z() > 0.1, "{}: swept from the floor above", path.display());
        // The drop is in view: some frames read the floor below the robot's, or (a drop
        // deeper than the sensor reaches from the edge) nothing where the floor ends.
        let mut scratch = stairway_sim::SimScratch::default();
        let camera = sim.config().camera;
        let over_the_edge = (0..sim.len()).step_by(30).filter(|&k| {
            let f = sim.frame(k, &mut scratch).unwrap();
            let (w, h) = (f.depth.width(), f.depth.height());
            let samples: Vec<(u32, u32)> =
                (0..h).step_by(8).flat_map(|v| (0..w).step_by(8).map(move |u| (u, v))).collect();
            let heights: Vec<f64> = samples
                .iter()
                .filter_map(|&(u, v)| {
                    let z = f.depth.get(u, v)?;
                    Some((f.map_from_camera * camera.back_project(f64::from(u), f64::from(v), f64::from(z))).z)
                })
                .collect();
            let under = heights.iter().filter(|&&z| z < sim.floor_z() - 0.1).count();
            under >= 100 || 10 * (samples.len() - heights.len()) >= samples.len()
        });
        assert!(over_the_edge.count() >= 3, "{}: the drop never came into view", path.display());
        let result =
            eval::run_sequence(&sim, &DetectorConfig::default(), &ModelConfig::default(), usize::MAX, true).unwrap();
        println!("{}: {} frames, {} detections", path.display(), result.frames, result.detections);
        assert!(result.models.is_empty(), "{}: {} stairways", path.display(), result.models.len());
    }
}

#[test]
fn one_real_observation_gives_a_plausible_step_height() {
    let (found, up, why) = super::real_data::detect_real(1);
    let observation = found.unwrap_or_else(|| panic!("no detection: {why}"));
    // A map frame with z against gravity (the rotation taking the camera's up
    // to +z), the floor at z = 0 and the camera 0.59 m above it (the data README's estimate).
    let rotation = UnitQuaternion::rotation_between(&up, &Vector3::z()).unwrap_or_else(UnitQuaternion::identity);
    let map_from_camera = Isometry3::from_parts(nalgebra::Translation3::new(0.0, 0.0, 0.59), rotation);
    let config = ModelConfig::default();
    let mut grid = VoxelGrid::new(config.voxel_m);
    grid.insert(observation.points_in_camera.iter().map(|p| map_from_camera * p));
    let model = fit_model(&grid, 0.0, &config, 1).expect("a model");
    println!(
        "real 0001: h {:.3} m, d {:.3} m, W {:.3} m, P {:.1} deg, {} edges, {:?}",
        model.step_height_m,
        model.step_depth_m,
        model.width_m(),
        model.pitch_deg,
        model.edges_m.len(),
        model.estimate
    );
    assert!((0.06..=0.14).contains(&model.step_height_m), "h {}", model.step_height_m);
}

#[test]
fn flights_seen_from_their_heads_are_modeled_going_up_and_anchored_at_the_head() {
    use stairway::eval::families::{descending_jobs, DescendingSet};
    use stairway_plugin::SeenFrom;
    let walled = descending_jobs(DescendingSet::Walled, Path::new("maps/paper-trials")).unwrap();
    let open = descending_jobs(DescendingSet::Open, Path::new("maps/paper-trials")).unwrap();
    // A random walled flight and a flight with one side open, each seen only from the floor above it,
    // and a balustraded one of which one detection of 99 has its centroid a centimetre over the
    // robot's floor (the head's nosing and its neighbours): it is seen from above all the same, and
    // the flight is not taken for one whose foot is the head's own floor.
    assert_eq!(open[16].0, "balustrade-down-7");
    for (name, b, config) in [walled[6].clone(), open[0].clone(), open[16].clone()] {
        let sim = stairway_sim::Simulation::new(&b, config).unwrap();
        let truth = sim.truth()[0].clone();
        assert!(sim.floor_z() > truth.bottom_m[2] + 0.2, "{name}: the robot drives on the floor above");
        let result = eval::run_sequence(
            &sim,
            &stairway_plugin::DetectorConfig::default(),
            &ModelConfig::default(),
            eval::MAX_OBSERVATIONS,
            true,
        )
        .unwrap();
        assert_eq!(result.models.len(), 1, "{name}: one flight, one model");
        let m = &result.models[0];
        println!("{name}: {m:?}");
        assert_eq!(m.seen_from, SeenFrom::Above, "{name}");
        assert!((m.step_height_m - truth.step_height_m).abs() < 0.01, "{name}: h {}", m.step_height_m);
        assert!((m.step_depth_m - truth.step_depth_m).abs() < 0.01, "{name}: d {}", m.step_depth_m);
        assert!((m.pitch_deg - truth.pitch_deg).abs() < 1.0, "{name}: pitch {}", m.pitch_deg);
        // The direction of ascent is the physical one, towards the robot above.
        let yaw_gap = (m.yaw_rad - truth.yaw_rad).sin().abs().asin().to_degrees();
        assert!(
            yaw_gap < 5.0 && (m.yaw_rad - truth.yaw_rad).cos() > 0.0,
            "{name}: yaw {} vs {}",
            m.yaw_rad,
            truth.yaw_rad
        );
        // The head stands on the robot's floor; the count is whole only where the foot was seen.
        assert!(m.seen.head && (m.top_m[2] - truth.top_m[2]).abs() < 0.03, "{name}: head at {:?}", m.top_m);
        if m.seen.foot {
            assert_eq!(m.step_count, truth.step_count, "{name}");
        } else {
            assert!(m.step_count <= truth.step_count, "{name}: without the foot a lower bound");
        }
        if m.seen.sides == 2 {
            assert!((m.width_m() - truth.width_m).abs() <= 0.06, "{name}: width {} of {}", m.width_m(), truth.width_m);
        }
    }
}
