//! Robot profiles, verdicts and the multi-floor planner on the
//! bundled buildings' surveyed maps.

use std::path::Path;

use stairway_costmap::{FloorPlanner, Plan, RobotProfile, VerdictConfig};
use stairway_sim::building::{self, SurveyedMap};

fn robot(name: &str) -> RobotProfile {
    super::common::robot(name)
}

fn office() -> SurveyedMap {
    SurveyedMap::of(&building::load(Path::new("maps/two-floor-office/building.toml")).unwrap(), 0.05)
}

fn plan(map: &SurveyedMap, robot: RobotProfile, from: &str, to: &str) -> (FloorPlanner, Plan) {
    let mut planner =
        FloorPlanner::new(map.floors.clone(), map.portals.clone(), robot, VerdictConfig::default()).unwrap();
    let plan = planner.plan(map.place(from).unwrap(), map.place(to).unwrap()).unwrap();
    (planner, plan)
}

fn used(plan: &Plan) -> Vec<&str> {
    plan.stairways.iter().map(|s| s.label.as_str()).collect()
}

#[test]
fn every_shipped_profile_loads_and_the_required_robots_are_there() {
    let all = RobotProfile::load_dir(Path::new("maps/robots")).unwrap();
    let names: Vec<&str> = all.iter().map(|r| r.name.as_str()).collect();
    for required in ["packbot", "spot", "turtlebot", "wheelchair", "humanoid"] {
        assert!(names.contains(&required), "{required} missing from {names:?}");
    }
    for r in &all {
        let text = std::fs::read_to_string(format!("maps/robots/{}.toml", r.name)).unwrap();
        assert!(text.starts_with('#'), "{}: the file must open with a comment naming its source", r.name);
    }
}

#[test]
fn spot_climbs_the_main_stairway_and_never_the_service_stair() {
    let map = office();
    let (planner, plan) = plan(&map, robot("spot"), "start", "goal");
    assert!(plan.reachable, "{:?}", plan.reasons);
    assert_eq!(used(&plan), ["main"]);
    let service = planner.portals().iter().find(|p| p.portal.name.as_deref() == Some("service")).unwrap();
    assert!(!service.verdict.ok);
    assert!(
        service.verdict.reasons.iter().any(|r| r.starts_with("pitch 45.0 deg exceeds 35.0 deg")),
        "{:?}",
        service.verdict.reasons
    );
    // Even with the main stairway gone, Spot does not take the service stair.
    let only_service: Vec<_> = map.portals.iter().filter(|p| p.name.as_deref() == Some("service")).cloned().collect();
    let mut planner =
        FloorPlanner::new(map.floors.clone(), only_service, robot("spot"), VerdictConfig::default()).unwrap();
    let none = planner.plan(map.place("start").unwrap(), map.place("goal").unwrap()).unwrap();
    assert!(!none.reachable);
    assert!(none.reasons.iter().any(|r| r.starts_with("service: pitch 45.0 deg")), "{:?}", none.reasons);
}

#[test]
fn the_packbot_may_use_either_stairway() {
    let map = office();
    let (planner, plan) = plan(&map, robot("packbot"), "start", "goal");
    assert!(plan.reachable && plan.floor_changes() == 1, "{:?}", plan.reasons);
    assert!(planner.portals().iter().all(|p| p.verdict.ok && p.anchor_problem.is_none()));
    for name in ["main", "service"] {
        let one: Vec<_> = map.portals.iter().filter(|p| p.name.as_deref() == Some(name)).cloned().collect();
        let mut planner =
            FloorPlanner::new(map.floors.clone(), one, robot("packbot"), VerdictConfig::default()).unwrap();
        let p = planner.plan(map.place("start").unwrap(), map.place("goal").unwrap()).unwrap();
        assert!(p.reachable, "{name}: {:?}", p.reasons);
        assert_eq!(used(&p), [name]);
        assert!(p.length_m > 15.0 && p.cost >= p.length_m, "{name}: {} m, cost {}", p.length_m, p.cost);
    }
}

#[test]
fn the_turtlebot_and_the_wheelchair_get_no_path_with_reasons() {
    let map = office();
    for (name, limit) in [("turtlebot", "0.010 m"), ("wheelchair", "0.013 m")] {
        let (_, plan) = plan(&map, robot(name), "start", "goal");
        assert!(!plan.reachable, "{name}");
        for stair in ["main", "service"] {
            let reason = plan.reasons.iter().find(|r| r.starts_with(&format!("{stair}: step height"))).unwrap();
            assert!(reason.contains(&format!("exceeds {limit}")), "{name}: {reason}");
        }
        assert!(plan.reasons.iter().any(|r| r.starts_with("no path")), "{name}: {:?}", plan.reasons);
    }
    let (_, wheelchair) = plan(&map, robot("wheelchair"), "start", "goal");
    assert!(
        wheelchair.reasons.iter().any(|r| r.contains("width 0.800 m is under 0.915 m")),
        "{:?}",
        wheelchair.reasons
    );
}

#[test]
fn a_refit_across_the_limit_flips_spots_plan_and_a_new_robot_reuses_the_graph() {
    let map = office();
    let (mut planner, before) = plan(&map, robot("spot"), "start", "goal");
    assert!(before.reachable);
    let (start, goal) = (map.place("start").unwrap(), map.place("goal").unwrap());
    let main = planner.portals().iter().position(|p| p.portal.name.as_deref() == Some("main")).unwrap();
    let original = planner.portals()[main].portal.clone();
    let (nodes, edges) = planner.size();
    planner.update_portal(main, stairway_plugin::Portal { step_height_m: 0.31, ..original.clone() });
    let after = planner.plan(start, goal).unwrap();
    assert!(!after.reachable);
    assert!(
        after.reasons.iter().any(|r| r.starts_with("main: step height 0.310 m exceeds 0.300 m")),
        "{:?}",
        after.reasons
    );
    planner.update_portal(main, original);
    assert_eq!(planner.plan(start, goal).unwrap().cost, before.cost);
    planner.set_robot(robot("packbot"));
    assert!(planner.plan(start, goal).unwrap().reachable);
    planner.set_robot(robot("turtlebot"));
    assert!(!planner.plan(start, goal).unwrap().reachable);
    assert_eq!(planner.size().0, nodes, "the grid graph was not rebuilt");
    assert!(planner.size().1 <= edges);
}

#[test]
fn the_blocked_flight_of_the_lab_leads_nowhere() {
    let lab = SurveyedMap::of(&building::load(Path::new("maps/three-floor-lab/building.toml")).unwrap(), 0.05);
    let (_, first) = plan(&lab, robot("packbot"), "street", "first");
    assert!(first.reachable, "{:?}", first.reasons);
    assert_eq!(used(&first), ["entrance", "lobby"]);
    let (_, second) = plan(&lab, robot("packbot"), "street", "second");
    assert!(!second.reachable);
    assert!(
        second.reasons.iter().any(|r| r.starts_with("blocked: its top landing does not reach")),
        "{:?}",
        second.reasons
    );
}

#[test]
fn stairway_plan_prints_json_and_pictures() {
    let out = super::scratch("plan");
    let run = |robot: &str, extra: &[&str]| {
        let output = super::common::stairway_command()
            .args(["plan", "--building", "maps/two-floor-office", "--robot", robot, "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        (
            output.status.success(),
            String::from_utf8_lossy(&output.stdout).into_owned(),
            String::from_utf8_lossy(&output.stderr).into_owned(),
        )
    };
    let (ok, stdout, stderr) = run("maps/robots/spot.toml", &["--from", "start", "--to", "goal", "--json"]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["reachable"], true);
    assert_eq!(v["stairways"], serde_json::json!(["main"]));
    assert!(v["length_m"].as_f64().unwrap() > 15.0 && v["cost"].as_f64().unwrap() > 0.0);
    assert!(v["reasons"].as_array().unwrap().iter().any(|r| r.as_str().unwrap().starts_with("service:")));
    assert!(out.join("spot-upper.png").exists() && out.join("spot-ground.png").exists());
    let (ok, stdout, _) = run("maps/robots/turtlebot.toml", &["--from", "ground,10,4", "--to", "upper,12,7", "--json"]);
    assert!(ok);
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["reachable"], false);
    assert!(v["length_m"].is_null());
    let (ok, _, stderr) = run("maps/robots/spot.toml", &["--from", "attic,1,1", "--to", "goal"]);
    assert!(!ok && stderr.contains("no floor \"attic\""), "{stderr}");
    let (ok, _, stderr) = run("maps/robots/spot.toml", &["--from", "ground,0.0,0.0", "--to", "goal"]);
    assert!(!ok && stderr.contains("not free for this robot"), "{stderr}");
    std::fs::remove_dir_all(&out).ok();
}
