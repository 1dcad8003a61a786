//! The whole pipeline on the simulated two-floor office (the demo's run):
//! its stairways against the ground truth, its floors, portals and plans.

use std::path::Path;

use stairway::input::simulated::{office_frames, office_input};
use stairway::pipeline;
use stairway_costmap::{FloorPlanner, RobotProfile, VerdictConfig, Waypoint};
use stairway_plugin::MapperConfig;
use stairway_sim::building;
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
