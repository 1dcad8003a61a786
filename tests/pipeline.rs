//! The whole pipeline on the simulated two-floor office (the demo's run):
//! its stairways against the ground truth, its floors, portals and plans.

use std::path::Path;

use stairway::input::simulated::{office_frames, office_input};
use stairway::pipeline;
use stairway_costmap::{Costmap, FloorPlanner, RobotProfile, VerdictConfig, Waypoint, LETHAL};
use stairway_plugin::{MapperConfig, Occupancy, OccupancyGrid};
use stairway_sim::building::{self, SurveyedMap};
use stairway_sim::{SimConfig, Simulation};

#[test]
fn the_office_run_finds_both_floors_both_stairways_and_plans_over_them() {
    let b = building::load(Path::new("maps/two-floor-office/building.toml")).unwrap();
    let robots = RobotProfile::load_dir(Path::new("maps/robots")).unwrap();
    let (sims, _) = office_frames(&b).unwrap();
    let result =
        pipeline::run(office_input(&sims), "map", MapperConfig::default(), &robots, &mut |_| {}, &mut |_, _| {})
            .unwrap();
    let floors = result.mapper.floors();
    assert_eq!(floors.len(), 2, "{floors:?}");
    assert!(floors[0].abs() < 0.03 && (floors[1] - 3.5).abs() < 0.03, "{floors:?}");
    let truth = sims[0].truth();
    assert_eq!(result.portals.len(), 2);
    for t in truth {
        let p = result
            .portals
            .iter()
            .find(|p| (p.bottom_m[0] - t.bottom_m[0]).hypot(p.bottom_m[1] - t.bottom_m[1]) < 0.6)
            .unwrap_or_else(|| panic!("{}: no portal at its foot", t.name));
        assert_eq!((p.bottom_floor, p.top_floor), (Some(0), Some(1)), "{}", t.name);
        assert!((p.step_height_m - t.step_height_m).abs() < 0.005, "{}: h {}", t.name, p.step_height_m);
        assert!((p.step_depth_m - t.step_depth_m).abs() < 0.01, "{}: d {}", t.name, p.step_depth_m);
        assert!((p.pitch_deg - t.pitch_deg).abs() < 1.0, "{}: P {}", t.name, p.pitch_deg);
        assert!((p.width_m - t.width_m).abs() < 0.1, "{}: W {}", t.name, p.width_m);
        // The head, carried on at the flight's pitch when the top steps were not seen.
        let head = (p.top_m[0] - t.top_m[0]).hypot(p.top_m[1] - t.top_m[1]);
        assert!(
            head < 0.4 && (p.top_m[2] - t.top_m[2]).abs() < 0.05,
            "{}: head {:?} against {:?}",
            t.name,
            p.top_m,
            t.top_m
        );
    }
    // The last leg looks down the main stairway from its head: the same flight, one stairway,
    // its count taken between the two floors.
    let main_truth = truth.iter().find(|t| t.name == "main").unwrap();
    let main = result
        .mapper
        .stairways()
        .into_iter()
        .find(|m| (m.bottom_m[0] - main_truth.bottom_m[0]).hypot(m.bottom_m[1] - main_truth.bottom_m[1]) < 0.6)
        .unwrap();
    assert_eq!(main.seen_from, stairway_plugin::SeenFrom::Both, "main: {main:?}");
    assert!(main.seen.foot && main.seen.head, "main: {:?}", main.seen);
    assert_eq!(main.step_count, main_truth.step_count, "main: its count between the floors");
    let place = |name: &str, floor: usize| {
        let p = b.places.iter().find(|p| p.name == name).unwrap();
        Waypoint { floor, xy_m: p.position_m }
    };
    let grids = result.mapper.floor_grids();
    assert_drops_lie_off_the_surveyed_floors(&b, &grids);
    for (robot, expect) in [("spot", true), ("packbot", true), ("turtlebot", false), ("wheelchair", false)] {
        let profile = robots.iter().find(|r| r.name == robot).unwrap().clone();
        let mut planner =
            FloorPlanner::new(grids.clone(), result.portals.clone(), profile, VerdictConfig::default()).unwrap();
        let plan = planner.plan(place("start", 0), place("goal", 1)).unwrap();
        assert_eq!(plan.reachable, expect, "{robot}: {:?}", plan.reasons);
        if robot == "spot" {
            let main = &result.portals[plan.stairways[0].portal];
            assert!((main.pitch_deg - 32.0).abs() < 1.0, "Spot took the {:.1} deg flight", main.pitch_deg);
        }
    }
}

/// Drops only where the survey has no floor, or a cell inside its edge (free
/// cells off it are mostly beside furniture, and are only printed).
fn assert_drops_lie_off_the_surveyed_floors(b: &building::Building, grids: &[OccupancyGrid]) {
    let survey = SurveyedMap::of(b, 0.05);
    for grid in grids {
        let truth = nearest(&survey.floors, grid.elevation_m);
        let g = grid.geometry;
        let xy = |i: usize| g.center_of(g.cell_at(i));
        let drops: Vec<usize> = (0..g.len()).filter(|&i| grid.cells[i].drop_m().is_some()).collect();
        let on_floor = drops.iter().filter(|&&i| to_surveyed(truth, xy(i), false, 0.1) > 0.051).count();
        let free = (0..g.len()).filter(|&i| grid.cells[i] == Occupancy::Free).count();
        let off_floor = (0..g.len())
            .filter(|&i| grid.cells[i] == Occupancy::Free && to_surveyed(truth, xy(i), true, 0.1) > 0.051)
            .count();
        println!(
            "floor {:.2}: {free} free, {off_floor} off the survey; {} drops, {on_floor} on its floor",
            grid.elevation_m,
            drops.len()
        );
        assert!(on_floor * 100 <= drops.len().max(100), "{on_floor} of {} drops on the floor", drops.len());
    }
}

#[test]
fn the_lab_splits_into_its_floors_and_anchors_each_flight_between_the_right_two() {
    let b = building::load(Path::new("maps/three-floor-lab/building.toml")).unwrap();
    // The robot sweeps the street, the ground floor and the first floor in turn
    // (carried between them); the second floor, behind the locked door, it never sees.
    let configs = ["street", "ground", "first"].map(|f| SimConfig { floor: Some(f.into()), ..SimConfig::default() });
    let sims = Simulation::sequence(&b, configs.to_vec()).unwrap();
    let result =
        pipeline::run(office_input(&sims), "map", MapperConfig::default(), &[], &mut |_| {}, &mut |_, _| {}).unwrap();
    let floors = result.mapper.floors();
    let expected = [0.0, 0.51, 4.11];
    assert_eq!(floors.len(), 3, "{floors:?}");
    for (f, e) in floors.iter().zip(expected) {
        assert!((f - e).abs() < 0.03, "floors {floors:?} against {expected:?}");
    }
    let by_name = |name: &str| {
        let s = b.stairs.iter().find(|s| s.name == name).unwrap();
        result
            .portals
            .iter()
            .find(|p| (p.bottom_m[0] - s.foot_m[0]).hypot(p.bottom_m[1] - s.foot_m[1]) < 0.6)
            .unwrap_or_else(|| panic!("{name}: no portal at its foot; portals {:?}", result.portals))
    };
    assert_eq!((by_name("entrance").bottom_floor, by_name("entrance").top_floor), (Some(0), Some(1)));
    assert_eq!((by_name("lobby").bottom_floor, by_name("lobby").top_floor), (Some(1), Some(2)));
    // Nothing was seen beyond the blocked flight's door: its head is a frontier, not a floor.
    assert_eq!((by_name("blocked").bottom_floor, by_name("blocked").top_floor), (Some(2), None));
}

/// The grid of `grids` nearest elevation `z`.
fn nearest(grids: &[OccupancyGrid], z: f64) -> &OccupancyGrid {
    grids.iter().min_by(|a, b| (a.elevation_m - z).abs().total_cmp(&(b.elevation_m - z).abs())).unwrap()
}

/// The distance from `xy` to the nearest cell of `truth` that is floor (`floor`) or is
/// not, looked for up to `reach` \[m\].
fn to_surveyed(truth: &OccupancyGrid, xy: [f64; 2], floor: bool, reach: f64) -> f64 {
    let res = truth.geometry.resolution_m;
    let n = (reach / res).ceil() as i32;
    let mut best = f64::INFINITY;
    for dy in -n..=n {
        for dx in -n..=n {
            let (ox, oy) = (f64::from(dx) * res, f64::from(dy) * res);
            if (truth.at([xy[0] + ox, xy[1] + oy]) == Occupancy::Free) == floor {
                best = best.min(ox.hypot(oy));
            }
        }
    }
    best
}

#[test]
fn drops_seen_from_above_are_cliffs_for_robots_that_cannot_step_down_them() {
    // The five drops of the descent negatives, each swept from the floor above and driven
    // to 0.5 m from its edge with the camera pitched 40 deg down. Against the surveyed
    // floor: free cells only on it (or one cell past its edge), drops only off it (or one
    // cell inside its edge), and each drop lethal for every robot that may not step down
    // as far as the truth drops. The mezzanine's hall lies beyond the sensor's reach: no
    // reading comes back from it, so past its railing the map stays unknown.
    let robots = RobotProfile::load_dir(Path::new("maps/robots")).unwrap();
    // The depth each scene drops by, from its file; the ramp is floor all the way down.
    let scenes = [
        ("loading-dock", Some(1.2f64)),
        ("mezzanine", None),
        ("ramp-down", None),
        ("single-step", Some(0.17)),
        ("sunken-floor", Some(0.15)),
    ];
    for (name, drop) in scenes {
        let path = Path::new("maps/negatives-down").join(format!("{name}.toml"));
        let b = building::load(&path).unwrap();
        let mut config = SimConfig::default();
        config.mount.tilt_deg = 40.0;
        config.trajectory.near_m = 0.5;
        let sims = [Simulation::new(&b, config).unwrap()];
        let z = sims[0].floor_z();
        let result =
            pipeline::run(office_input(&sims), "map", MapperConfig::default(), &robots, &mut |_| {}, &mut |_, _| {})
                .unwrap();
        let survey = SurveyedMap::of(&b, 0.05);
        let grids = result.mapper.floor_grids();
        let (grid, truth) = (nearest(&grids, z), nearest(&survey.floors, z));
        let g = grid.geometry;
        let xy = |i: usize| g.center_of(g.cell_at(i));
        let drops: Vec<usize> = (0..g.len()).filter(|&i| grid.cells[i].drop_m().is_some()).collect();
        let on_floor = drops.iter().filter(|&&i| to_surveyed(truth, xy(i), false, 0.1) > 0.051).count();
        let off_floor = (0..g.len())
            .filter(|&i| grid.cells[i] == Occupancy::Free && to_surveyed(truth, xy(i), true, 0.1) > 0.051)
            .count();
        println!("{name}: {} drops, {on_floor} on the surveyed floor; {off_floor} free cells off it", drops.len());
        assert!(on_floor * 100 <= drops.len(), "{name}: {on_floor} of {} drops on the floor", drops.len());
        if name != "ramp-down" {
            assert!(off_floor <= 5, "{name}: {off_floor} free cells more than a cell past the floor");
        }
        let Some(truth_drop) = drop else {
            continue;
        };
        // At least a metre of the edge, two cells deep, none said shallower than it is (by
        // more than the octree's leaf; drops past the probe's depth are said to reach it).
        assert!(drops.len() >= 40, "{name}: {} drops", drops.len());
        let shallowest = drops.iter().filter_map(|&i| grid.cells[i].drop_m()).fold(f64::INFINITY, f64::min);
        let probe = stairway_plugin::map::octree::DROP_PROBE_M;
        assert!(shallowest + 0.05 >= truth_drop.min(probe), "{name}: a drop of {shallowest} m for {truth_drop} m");
        for robot in &robots {
            let cost = Costmap::inflate(grid, robot);
            let lethal = drops.iter().filter(|&&i| cost.cost(i) == LETHAL).count();
            let step = robot.descent_step_height_m();
            println!("  {}: step {step:.2} m, {lethal} of {} lethal", robot.name, drops.len());
            if truth_drop > step {
                assert_eq!(lethal, drops.len(), "{name}: {} may not step down {truth_drop} m", robot.name);
            } else if truth_drop + 0.1 < step {
                // A drop whose floor below went unseen is a cliff for every robot.
                assert!(lethal * 2 <= drops.len(), "{name}: {} may step down {truth_drop} m", robot.name);
            }
        }
    }
}

#[test]
fn the_lab_entrance_seen_from_its_landing_is_seen_from_above() {
    // From the lobby out through the front door to the entrance's head: on its small landing
    // the street below fills more of the map around the robot than the floor it stands on.
    let b = building::load(Path::new("maps/three-floor-lab/building.toml")).unwrap();
    let mut config =
        SimConfig { floor: Some("ground".into()), route: Some("entrance-down".into()), ..SimConfig::default() };
    config.mount.tilt_deg = 30.0;
    config.trajectory.speed_m_s = 0.15;
    let sims = Simulation::sequence(&b, vec![config]).unwrap();
    let truth = sims[0].truth().iter().find(|t| t.name == "entrance").unwrap().clone();
    let result =
        pipeline::run(office_input(&sims), "map", MapperConfig::default(), &[], &mut |_| {}, &mut |_, _| {}).unwrap();
    let floors = result.mapper.floors();
    assert!(floors.iter().all(|z| (z - 0.51).abs() < 0.03), "the robot stood on the ground floor only: {floors:?}");
    let stairways = result.mapper.stairways();
    let m = stairways
        .iter()
        .find(|m| (m.top_m[0] - truth.top_m[0]).hypot(m.top_m[1] - truth.top_m[1]) < 0.5)
        .unwrap_or_else(|| panic!("no model at the entrance's head; models {stairways:?}"));
    assert_eq!(m.seen_from, stairway_plugin::SeenFrom::Above, "{m:?}");
    assert!(m.seen.head && (m.top_m[2] - truth.top_m[2]).abs() < 0.03, "head at {:?}", m.top_m);
    assert!((m.step_height_m - truth.step_height_m).abs() < 0.01, "h {}", m.step_height_m);
}
