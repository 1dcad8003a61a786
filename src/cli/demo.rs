//! The demo: the bundled two-floor office, simulated, run through the whole
//! pipeline, and compared with its ground truth.

use std::path::Path;

use anyhow::{Context, Result};
use stairway_costmap::{FloorPlanner, RobotProfile, VerdictConfig, Waypoint};
use stairway_plugin::MapperConfig;

use stairway::input::simulated::{office_frames, office_input};
use stairway::pipeline::RunResult;
use stairway_sim::building::{self, Building, StairTruth};

/// The model of `truth`: the stairway whose foot is nearest its foot (within 1 m).
fn matching<'a>(result: &'a RunResult, truth: &StairTruth) -> Option<&'a stairway_plugin::StairwayModel> {
    let dist = |m: &stairway_plugin::StairwayModel| {
        (m.bottom_m[0] - truth.bottom_m[0]).hypot(m.bottom_m[1] - truth.bottom_m[1])
    };
    result.mapper.stairways().into_iter().filter(|m| dist(m) < 1.0).min_by(|a, b| dist(a).total_cmp(&dist(b)))
}

/// Runs the demo into `out`.
pub fn run(out: &Path) -> Result<()> {
    let path = Path::new("maps/two-floor-office/building.toml");
    let building = building::load(path)?;
    let robots = RobotProfile::load_dir(Path::new("maps/robots"))?;
    let (sims, count) = office_frames(&building)?;
    println!(
        "demo: simulating {} ({} floors, {} stairways) with a Kinect-like camera at 10 Hz: {count} frames, the ground floor swept, then the upper floor driven",
        building.name,
        building.floors.len(),
        building.stairs.len()
    );
    let bar = indicatif::ProgressBar::new(count as u64);
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let result = stairway::engine::run_into(
        office_input(&sims),
        "map",
        MapperConfig::default(),
        &robots,
        Some(out),
        &mut |n| bar.set_position(n as u64),
    )?
    .finish()?;
    bar.finish_and_clear();
    println!(
        "pipeline: {} frames, {} detections, {:.0} frames/s (rendering included); floors found at {:?} m",
        result.frames,
        result.detections,
        result.frames_per_s(),
        result.mapper.floors().iter().map(|z| (z * 100.0).round() / 100.0).collect::<Vec<_>>()
    );
    print_table(&result, sims[0].truth());
    print_from_above(&sims, &robots)?;
    print_verdicts(&result);
    plans(&result, &building, out)?;
    println!(
        "wrote {0}/report.json, {0}/results.mcap (open it in Foxglove), {0}/octree.bt and the pictures {0}/*.png",
        out.display()
    );
    Ok(())
}

fn print_table(result: &RunResult, truth: &[StairTruth]) {
    println!(
        "\n{:<10} {:>22} {:>22} {:>22} {:>22}",
        "stairway", "step height [cm]", "step depth [cm]", "width [cm]", "pitch [deg]"
    );
    for t in truth {
        let cell = |est: Option<f64>, tru: f64| match est {
            Some(e) => format!("{e:6.1} ({tru:5.1}, {:+5.1})", e - tru),
            None => format!("    - ({tru:5.1})"),
        };
        let m = matching(result, t);
        println!(
            "{:<10} {:>22} {:>22} {:>22} {:>22}",
            t.name,
            cell(m.map(|m| 100.0 * m.step_height_m), 100.0 * t.step_height_m),
            cell(m.map(|m| 100.0 * m.step_depth_m), 100.0 * t.step_depth_m),
            cell(m.map(|m| 100.0 * m.width_m()), 100.0 * t.width_m),
            cell(m.map(|m| m.pitch_deg), t.pitch_deg),
        );
    }
    println!("(estimate (truth, error)); {} stairways reported in all", result.mapper.stairways().len());
    for t in truth {
        if let Some(m) = matching(result, t) {
            let from = match m.seen_from {
                stairway_plugin::SeenFrom::Below => "below",
                stairway_plugin::SeenFrom::Above => "above",
                stairway_plugin::SeenFrom::Both => "below and above",
            };
            println!("{}: {} steps ({}), seen from {from}", t.name, m.step_count, t.step_count);
        }
    }
}

/// The way back down on its own: the main stairway as the last leg alone
/// models it, seen only from its head, beside its truth, and who may go down it.
fn print_from_above(sims: &[stairway_sim::Simulation], robots: &[RobotProfile]) -> Result<()> {
    let Some(down) = sims.last() else { return Ok(()) };
    let detector = stairway_plugin::DetectorConfig::default();
    let result = stairway::eval::run_sequence(down, &detector, &Default::default(), usize::MAX, false)?;
    let Some(truth) = down.truth().iter().find(|t| t.name == "main") else { return Ok(()) };
    let Some(m) = result.models.iter().max_by_key(|m| m.observations) else {
        println!(
            "
the way down: no model of the main stairway from its head"
        );
        return Ok(());
    };
    println!(
        "
the way down, the main stairway seen from its head only ({} observations, seen from {:?}):",
        m.observations, m.seen_from
    );
    println!(
        "  h {:.1} ({:.1}) cm, d {:.1} ({:.1}) cm, W {:.1} ({:.1}) cm, P {:.1} ({:.1}) deg; {} steps ({}, {})",
        100.0 * m.step_height_m,
        100.0 * truth.step_height_m,
        100.0 * m.step_depth_m,
        100.0 * truth.step_depth_m,
        100.0 * m.width_m(),
        100.0 * truth.width_m,
        m.pitch_deg,
        truth.pitch_deg,
        m.step_count,
        truth.step_count,
        if m.seen.foot { "the foot seen" } else { "a lower bound: the foot was not seen" },
    );
    let portal = stairway_plugin::Portal::from_model(m, None, Some(1));
    let config = VerdictConfig::default();
    let down: Vec<String> = robots
        .iter()
        .map(|r| {
            let v = stairway_costmap::judge_descent(r, &portal, &config);
            let why =
                if v.ok { "ok".to_owned() } else { format!("no ({})", v.reasons.first().cloned().unwrap_or_default()) };
            format!("{} {why}", r.name)
        })
        .collect();
    println!("  going down: {}", down.join("; "));
    Ok(())
}

fn print_verdicts(result: &RunResult) {
    println!();
    for (robot, verdicts) in &result.verdicts {
        let cells: Vec<String> = result
            .portals
            .iter()
            .zip(verdicts)
            .map(|(p, v)| {
                let state = if v.ok {
                    "ok".to_owned()
                } else {
                    format!("no ({})", v.reasons.first().cloned().unwrap_or_default())
                };
                format!("stairway {}: {state}", p.stairway)
            })
            .collect();
        println!("{:<11} {}", robot.name, cells.join("; "));
    }
}

fn plans(result: &RunResult, building: &Building, out: &Path) -> Result<()> {
    let floors = result.mapper.floors();
    let grids = result.floor_grids();
    let place = |name: &str| -> Option<Waypoint> {
        let p = building.places.iter().find(|p| p.name == name)?;
        let z = building.floors.iter().find(|f| f.name == p.floor)?.elevation_m;
        let floor = floors.iter().position(|f| (f - z).abs() < 0.3)?;
        Some(Waypoint { floor, xy_m: p.position_m })
    };
    let (Some(start), Some(goal)) = (place("start"), place("goal")) else {
        println!("\nno plans: the pipeline did not map both the start's and the goal's floors");
        return Ok(());
    };
    println!("\nplans from `start` (ground floor) to `goal` (upper floor), on the pipeline's own maps:");
    for (robot, verdicts) in &result.verdicts {
        if !verdicts.iter().any(|v| v.ok) {
            println!("  {:<11} cannot climb any stairway found", robot.name);
            continue;
        }
        let mut planner =
            FloorPlanner::new(grids.to_vec(), result.portals.clone(), robot.clone(), VerdictConfig::default())?;
        match planner.plan(start, goal) {
            Ok(plan) => {
                let used: Vec<String> = plan.stairways.iter().map(|s| s.label.clone()).collect();
                if plan.reachable {
                    println!(
                        "  {:<11} {:.1} m, cost {:.1}, by {}",
                        robot.name,
                        plan.length_m,
                        plan.cost,
                        used.join(", ")
                    );
                } else {
                    println!("  {:<11} {}", robot.name, plan.reasons.join("; "));
                }
                stairway::output::floors::save_floors(&planner, Some(&plan), out, |f| {
                    format!("plan-{}-floor{f}.png", robot.name)
                })?;
            }
            Err(e) => println!("  {:<11} no plan: {e}", robot.name),
        }
    }
    Ok(())
}
