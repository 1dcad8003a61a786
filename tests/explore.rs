//! Closed-loop exploration of the simulated office, scored against the
//! building's truth: the area each robot could reach by its own limits.

use std::path::Path;

use stairway::explore::{explore, ExploreSetup, Policy};
use stairway_sim::building::{self, SurveyedMap};

use crate::common::{file_in, fresh, office, robot, stairway, stairway_ok};

#[test]
fn spot_climbs_to_the_upper_floor_and_the_flat_policy_stays_below() {
    // Four simulated minutes from the office's start, knowing nothing: coverage is scored
    // against the area Spot could truly reach on each floor.
    let b = office();
    let start = SurveyedMap::of(b, 0.05).place("start").unwrap();
    let setup = ExploreSetup { max_time_s: 240.0, ..ExploreSetup::new(robot("spot"), start) };
    let r = explore(b, &setup, &mut |_, _| {}).unwrap().report;
    println!("{}", serde_json::to_string_pretty(&r).unwrap());
    assert!(r.floors.iter().all(|f| f.reachable_m2 > 100.0), "{:?}", r.floors);
    assert!(r.floors.iter().all(|f| f.first_visit_s.is_some()), "both floors visited: {:?}", r.floors);
    let (explored, reachable) = r.floors.iter().fold((0.0, 0.0), |a, f| (a.0 + f.explored_m2, a.1 + f.reachable_m2));
    assert!(explored >= 0.4 * reachable, "{explored:.0} of {reachable:.0} m2");
    // Spot climbs the main flight (32 deg); the service one (45 deg, over its 35) it never uses.
    let main = r.stairways.iter().find(|s| s.truth_name.as_deref() == Some("main")).expect("main mapped");
    assert_eq!(main.used_by, vec!["spot".to_owned()]);
    for s in r.stairways.iter().filter(|s| s.truth_name.as_deref() != Some("main")) {
        assert!(s.used_by.is_empty(), "{s:?}");
    }
    assert!(r.sim_time_s <= setup.max_time_s + 10.0 && r.robots[0].distance_m > 20.0, "{:?}", r.robots);
    // Four minutes do not finish the office: the run goes on to its limit, not boxed in by a
    // door it drove through and then mapped narrower (the cells its body swept stay free).
    assert!(r.sim_time_s >= setup.max_time_s, "stopped at {:.0} s: {:?}", r.sim_time_s, r.floors);
    // Its frames were aligned to the walls it mapped, and its belief stayed near the truth:
    // with no loop closure the error grows with the way driven; here within 1 % of it.
    let spot = &r.robots[0];
    assert!(spot.alignments > 0 && spot.pose_error_m < 0.01 * spot.distance_m, "{:?}", r.robots);

    let flat = ExploreSetup { policy: Policy::Flat, ..setup };
    let r = explore(b, &flat, &mut |_, _| {}).unwrap().report;
    assert!(r.floors[0].explored_fraction >= 0.6, "ground: {:.2}", r.floors[0].explored_fraction);
    assert!(r.floors[1].first_visit_s.is_none() && r.floors[1].explored_m2 < 1.0, "{:?}", r.floors[1]);
    assert!(r.stairways.iter().all(|s| s.used_by.is_empty()));
}

#[test]
fn a_start_inside_a_wall_or_on_no_floor_is_an_error_naming_it() {
    let b = building::load(Path::new("maps/two-floor-office/building.toml")).unwrap();
    let bad = stairway_costmap::Waypoint { floor: 0, xy_m: [-50.0, -50.0] };
    let err = explore(&b, &ExploreSetup::new(robot("spot"), bad), &mut |_, _| {}).err().expect("an error");
    assert!(err.to_string().contains("inside a wall or off the floor"), "{err}");
    let none = stairway_costmap::Waypoint { floor: 7, xy_m: [10.0, 4.0] };
    let err = explore(&b, &ExploreSetup::new(robot("spot"), none), &mut |_, _| {}).err().expect("an error");
    assert!(err.to_string().contains("floor 7 does not exist"), "{err}");
}

#[test]
fn a_bad_mapper_config_is_an_error_naming_it() {
    // In the library: a detector config out of range, named.
    let start = SurveyedMap::of(office(), 0.05).place("start").unwrap();
    let mut setup = ExploreSetup::new(robot("spot"), start);
    setup.mapper.detector.canny_low = -1.0;
    let err = explore(office(), &setup, &mut |_, _| {}).err().expect("an error");
    assert!(format!("{err:#}").contains("canny_low"), "{err:#}");
    // On the command line: an unknown key, with its file.
    let file = file_in("explore-config", "mapper.toml");
    std::fs::write(&file, "[detector]\nnoise_weighted_seed = true\n").unwrap();
    let out = stairway(
        &["explore", "maps/two-floor-office", "--robot", "maps/robots/spot.toml", "--config"]
            .into_iter()
            .chain([file.to_str().unwrap(), "--max-time", "5"])
            .collect::<Vec<_>>(),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("mapper.toml") && stderr.contains("noise_weighted_seed"),
        "{stderr}"
    );
}

#[test]
fn a_fleet_run_logs_to_standard_error_and_its_json_stays_whole() {
    // Zenoh logs at info level as its sessions open and close: every line of it must go to
    // standard error, and standard output hold the report alone.
    let fleet = "maps/robots/spot.toml,maps/robots/wheelchair.toml";
    let args = ["explore", "maps/two-floor-office", "--fleet", fleet, "--max-time", "2", "--json"];
    let out = crate::common::stairway_command().args(args).env("RUST_LOG", "info").output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("INFO"), "nothing logged: {stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(r["robots"].as_array().map(Vec::len), Some(2), "{r}");
}

#[test]
fn the_oracle_cli_writes_its_report_coverage_and_floor_maps() {
    // Forty simulated seconds of the oracle's tour: the true maps, the true pose, the same
    // camera and pipeline scoring what it saw.
    let out = file_in("explore-oracle", "report.json").parent().unwrap().to_path_buf();
    let dir = out.to_str().unwrap();
    let args = ["explore", "maps/two-floor-office", "--robot", "maps/robots/spot.toml", "--policy", "oracle"];
    let json = stairway_ok(&[&args[..], &["--max-time", "40", "--out", dir, "--json"]].concat());
    let r: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(r["policy"], "oracle");
    assert!(r["robots"][0]["pose_error_m"].as_f64().unwrap() < 1e-6, "the oracle knows where it is");
    let ground = r["floors"][0]["explored_m2"].as_f64().unwrap();
    assert!(ground > 20.0 && r["floors"][1]["first_visit_s"].is_null(), "{}", r["floors"]);
    let csv = std::fs::read_to_string(out.join("coverage.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("sim_time_s,ground_m2,upper_m2"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    // One row per stop; the last leg and look around may run past the limit.
    assert!(rows.len() >= 2 && rows.iter().all(|r| r.len() == 3 && r[0] <= 60.0), "{csv}");
    assert!(rows.windows(2).all(|w| w[0][0] < w[1][0]), "{csv}");
    let chart = image::open(out.join("coverage.png")).unwrap();
    assert_eq!((chart.width(), chart.height()), (720, 360));
    let floor = image::open(out.join("floor_0.png")).unwrap().to_rgb8();
    // The path is drawn, in the plan colour, on the ground floor's map.
    assert!(floor.pixels().filter(|p| p.0 == [40, 90, 230]).count() > 50);
    // The Foxglove file: per plan the believed pose on /tf, the true one, the goal; at the
    // end the floor's grid and both paths, one pose per plan.
    let bytes = std::fs::read(out.join("results.mcap")).unwrap();
    let mut topics = std::collections::BTreeMap::<String, Vec<serde_json::Value>>::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let value = if message.channel.message_encoding == "json" {
            serde_json::from_slice(&message.data).unwrap()
        } else {
            serde_json::Value::Null
        };
        topics.entry(message.channel.topic.clone()).or_default().push(value);
    }
    let count = |t: &str| topics.get(t).map_or(0, Vec::len);
    assert_eq!(count("/tf"), rows.len(), "{:?}", topics.keys());
    assert_eq!(count("/explore/truth"), rows.len());
    assert!(count("/explore/goal") >= rows.len() - 1, "a goal at every plan but the last");
    assert_eq!(count("/stairway/floor0/grid"), 1);
    let path = &topics["/explore/path"][0]["poses"];
    assert_eq!(path.as_array().unwrap().len(), rows.len());
    // The oracle knows its pose: the believed path is the true one.
    let believed = topics["/explore/believed_path"][0]["poses"].as_array().unwrap();
    for (b, t) in believed.iter().zip(path.as_array().unwrap()) {
        for axis in ["x", "y", "z"] {
            let (b, t) = (b["position"][axis].as_f64().unwrap(), t["position"][axis].as_f64().unwrap());
            assert!((b - t).abs() < 1e-9, "{axis}: believed {b}, true {t}");
        }
    }
    let goal = &topics["/explore/goal"][0]["pose"]["position"];
    let start = &path[0]["position"];
    assert!(goal["x"] != start["x"] || goal["y"] != start["y"], "the first goal is a stop away from the start");
}

#[test]
fn a_spot_and_a_wheelchair_share_the_office_over_zenoh_and_the_wheelchair_learns_the_floor_above() {
    use stairway::explore::fleet::{explore_fleet, FleetNet};
    // Each robot its own mapper and Zenoh session on the run's own router on loopback, the
    // fleet merger on another; four simulated minutes from the office's start.
    let b = office();
    let start = SurveyedMap::of(b, 0.05).place("start").unwrap();
    let setup =
        |name: &str, seed: u64| ExploreSetup { max_time_s: 240.0, seed, ..ExploreSetup::new(robot(name), start) };
    let fleet = explore_fleet(b, &[setup("spot", 1), setup("wheelchair", 2)], &FleetNet::default()).unwrap();
    let r = &fleet.report;
    println!("{}", serde_json::to_string_pretty(r).unwrap());
    let ids: Vec<&str> = r.robots.iter().map(|r| r.robot_id.as_str()).collect();
    assert_eq!(ids, ["spot-1", "wheelchair-2"]);
    // The fleet's coverage, scored against the area the robot that reaches most of each floor
    // could truly reach: both floors mapped, at least half of them (Spot alone: 0.60; this fleet
    // 0.59-0.75 over three runs, which vary with the sessions' timing).
    let (explored, reachable) = r.floors.iter().fold((0.0, 0.0), |a, f| (a.0 + f.explored_m2, a.1 + f.reachable_m2));
    assert!(r.floors.iter().all(|f| f.reachable_m2 > 100.0 && f.first_visit_s.is_some()), "{:?}", r.floors);
    assert!(r.floors.iter().all(|f| f.explored_fraction > 0.4), "{:?}", r.floors);
    assert!(explored >= 0.5 * reachable, "{explored:.0} of {reachable:.0} m2");
    // Spot climbs the main flight; the wheelchair refuses every flight it mapped, with reasons.
    let main = r.stairways.iter().find(|s| s.truth_name.as_deref() == Some("main")).expect("main mapped");
    assert_eq!(main.used_by, ["spot-1"]);
    let chair = &fleet.runs[1].report;
    assert!(chair.floors[1].first_visit_s.is_none(), "the wheelchair stays on the ground floor");
    assert!(!chair.stairways.is_empty(), "the wheelchair maps a flight itself");
    for s in &chair.stairways {
        let refusal = s.refused_by.iter().find(|f| f.robot_id == "wheelchair-2");
        assert!(refusal.is_some_and(|f| !f.reasons.is_empty()) && s.used_by.is_empty(), "{s:?}");
    }
    // From Spot's maps over the fleet, it knows the floor above, which it cannot reach.
    assert_eq!(chair.robots[0].floors_known, ["ground", "upper"]);
    assert_eq!(chair.robots[0].floors_not_reached, ["upper"]);
    // The merger fused the robots' stairways: the main flight once.
    let on_main = fleet.fleet.stairways.iter().filter(|s| {
        let t = b.stairs.iter().find(|t| t.name == "main").unwrap();
        (s.model.bottom_m[0] - t.foot_m[0]).hypot(s.model.bottom_m[1] - t.foot_m[1]) < 1.0
    });
    assert_eq!(on_main.count(), 1, "{:?}", fleet.fleet.stairways);
}

#[test]
fn a_fleet_of_zero_robots_or_with_a_bad_start_is_an_error_naming_it() {
    use stairway::explore::fleet::{explore_fleet, FleetNet};
    let b = office();
    let err = explore_fleet(b, &[], &FleetNet::default()).err().expect("an error");
    assert!(err.to_string().contains("a fleet of zero robots"), "{err}");
    let good = SurveyedMap::of(b, 0.05).place("start").unwrap();
    let bad = stairway_costmap::Waypoint { floor: 0, xy_m: [-50.0, -50.0] };
    let setups = [ExploreSetup::new(robot("spot"), good), ExploreSetup::new(robot("spot"), bad)];
    let err = explore_fleet(b, &setups, &FleetNet::default()).err().expect("an error");
    assert!(err.to_string().contains("robot 2") && err.to_string().contains("inside a wall"), "{err}");
}

#[test]
fn two_spots_recover_from_a_router_restart_a_cut_session_and_a_restarted_robot() {
    use stairway::explore::fleet::{explore_fleet, Faults, FleetNet};
    // Four simulated minutes of two Spots in the office, through three faults: the first
    // robot's process killed at 45 s (while both still explore; one may stop early once its
    // floor is done) and restarted from its snapshot file, the run's router closed and opened
    // again at 60 s, and the second robot's session cut at 90 s for 10 s.
    let b = office();
    let start = SurveyedMap::of(b, 0.05).place("start").unwrap();
    let setup = |seed: u64| ExploreSetup { max_time_s: 240.0, seed, ..ExploreSetup::new(robot("spot"), start) };
    let faults = Faults {
        router_restart_at_s: Some(60.0),
        cut: Some((1, 90.0, 10.0)),
        restart: Some((0, 45.0, fresh("fleet-snapshots"))),
    };
    let net = FleetNet { faults, ..FleetNet::default() };
    let fleet = explore_fleet(b, &[setup(1), setup(2)], &net).unwrap();
    println!("{}", serde_json::to_string_pretty(&fleet.faults).unwrap());
    println!("{}", serde_json::to_string_pretty(&fleet.report).unwrap());
    let event = |fault: &str| fleet.faults.iter().find(|e| e.fault == fault).unwrap_or_else(|| panic!("no {fault}"));
    let (router, cut, restart) = (event("router_restart"), event("cut"), event("restart"));
    assert!(router.at_s >= 60.0 && router.back_s >= router.at_s, "{router:?}");
    assert_eq!(cut.robot_id.as_deref(), Some("spot-2"));
    assert!(cut.at_s >= 90.0 && cut.back_s - cut.at_s > 9.8 && cut.back_s - cut.at_s < 11.0, "{cut:?}");
    assert_eq!(restart.robot_id.as_deref(), Some("spot-1"));
    assert!(restart.at_s >= 45.0, "{restart:?}");
    // The restored mapper holds what it held when killed, but for what its last plan's few
    // seconds added. (At 45-55 s the robot had mapped 1 stairway in three runs and 0 in one.)
    let (before, after) = restart.stairways.expect("the restart's stairways");
    assert!(after + 1 >= before, "{restart:?}");
    // Both robots were heard by the merger after each fault that struck them.
    let heard = |id: &str| fleet.fleet.robots.get(id).copied().unwrap_or(0.0);
    assert!(heard("spot-1") > router.back_unix_s && heard("spot-1") > restart.back_unix_s, "{:?}", fleet.fleet.robots);
    assert!(heard("spot-2") > router.back_unix_s && heard("spot-2") > cut.back_unix_s, "{:?}", fleet.fleet.robots);
    // The fleet still covers 0.4 of the office against its truth: two Spots with no fault map
    // 0.68-0.89 of it, through these faults 0.47-0.61 (what a fault costs varies with the
    // sessions' timing: both robots may end on one floor).
    let r = &fleet.report;
    let (explored, reachable) = r.floors.iter().fold((0.0, 0.0), |a, f| (a.0 + f.explored_m2, a.1 + f.reachable_m2));
    assert!(explored >= 0.4 * reachable, "{explored:.0} of {reachable:.0} m2");
    // No stairway lost: every true flight a robot's own maps hold at the end is in the fleet
    // map (a robot's false fragments are its own).
    let main = b.stairs.iter().find(|t| t.name == "main").unwrap();
    let on_main = |bottom: [f64; 3]| (bottom[0] - main.foot_m[0]).hypot(bottom[1] - main.foot_m[1]) < 1.0;
    assert_eq!(
        fleet.fleet.stairways.iter().filter(|s| on_main(s.model.bottom_m)).count(),
        1,
        "{:?}",
        fleet.fleet.stairways
    );
    for run in &fleet.runs {
        let portals = run.mapper.portals();
        for s in run.report.stairways.iter().filter(|s| s.truth_name.is_some()) {
            let p = portals.iter().find(|p| p.stairway == s.id).expect("the report's portal");
            let kept = fleet.fleet.stairways.iter().any(|f| {
                let d = |a: [f64; 3], b: [f64; 3]| (a[0] - b[0]).hypot(a[1] - b[1]);
                // The fleet's fusion may know more of the flight than this robot: the same foot, or the same head.
                d(f.model.bottom_m, p.bottom_m) < 1.0 || d(f.model.top_m, p.top_m) < 1.0
            });
            let id = &run.report.robots[0].robot_id;
            assert!(kept, "{id}: {:?} ({p:?}) not in the fleet map {:?}", s.truth_name, fleet.fleet.stairways);
        }
    }
}
