//! `stairway explore`: one robot that knows nothing of a building maps it
//! in closed loop, in simulation, floor by floor.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use stairway::explore::{explore, ExploreSetup, Policy};
use stairway_costmap::{RobotProfile, Waypoint};
use stairway_sim::building::SurveyedMap;

use super::flags::{load_building, progress_bar_with};

/// Arguments of `stairway explore`.
#[derive(clap::Args)]
pub struct ExploreArgs {
    /// A building file, or a folder holding exactly one.
    building: PathBuf,
    /// The robot's profile (TOML).
    #[arg(long)]
    robot: PathBuf,
    /// Where it starts: a place the building names, or `X,Y,FLOOR` (metres; floor by name or index).
    #[arg(long, default_value = "start")]
    start: String,
    /// Simulated time it may take \[s\].
    #[arg(long, default_value_t = 900.0)]
    max_time: f64,
    /// Seed of the odometry's and the sensor's errors.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// How it chooses goals.
    #[arg(long, value_enum, default_value_t = Policy::Explore)]
    policy: Policy,
    /// Odometry without drift (the pose a localiser would give): a baseline for the drift's cost.
    #[arg(long)]
    no_drift: bool,
    /// Feed the odometry's poses as they are, without aligning frames to the walls mapped.
    #[arg(long)]
    no_align: bool,
    /// Folder for `report.json`.
    #[arg(long, default_value = "out/explore")]
    out: PathBuf,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `stairway explore`.
pub fn run(args: &ExploreArgs) -> Result<()> {
    let building = load_building(&args.building)?;
    let robot = RobotProfile::load(&args.robot)?;
    let survey = SurveyedMap::of(&building, 0.05);
    let start = parse_start(&survey, &args.start)?;
    if !(args.max_time.is_finite() && args.max_time >= 0.0) {
        bail!("--max-time {}: must be a number of seconds, at least 0", args.max_time);
    }
    let mut setup = ExploreSetup {
        max_time_s: args.max_time,
        seed: args.seed,
        policy: args.policy,
        ..ExploreSetup::new(robot, start)
    };
    if args.no_align {
        setup.align = None;
    }
    if args.no_drift {
        setup.odometry = stairway_sim::odometry::OdometryConfig::perfect();
    }
    let bar = (!args.json)
        .then(|| progress_bar_with(args.max_time.ceil() as usize, "{bar:30} {pos}/{len} s simulated, {msg}"));
    let run = explore(&building, &setup, &mut |t, fraction| {
        if let Some(bar) = &bar {
            bar.set_position(t as u64);
            bar.set_message(format!("{:.0} % explored", 100.0 * fraction));
        }
    })?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    let json = serde_json::to_string_pretty(&run.report)?;
    let path = args.out.join("report.json");
    std::fs::write(&path, &json).with_context(|| format!("{}: cannot write", path.display()))?;
    if args.json {
        println!("{json}");
        return Ok(());
    }
    let r = &run.report;
    println!(
        "{} ({:?}): {:.0} s simulated in {:.1} s, {:.1} m driven, ended {:.2} m from where it believed ({} alignments)",
        r.robots[0].robot,
        r.policy,
        r.sim_time_s,
        r.wall_time_s,
        r.robots[0].distance_m,
        r.robots[0].pose_error_m,
        r.robots[0].alignments
    );
    for f in &r.floors {
        let visit = f.first_visit_s.map_or("never visited".to_owned(), |t| format!("first visited at {t:.0} s"));
        println!(
            "  {:<12} {:>6.1} of {:>6.1} m2 reachable explored ({:>3.0} %), {visit}",
            f.name,
            f.explored_m2,
            f.reachable_m2,
            100.0 * f.explored_fraction
        );
    }
    for s in &r.stairways {
        let name = s.truth_name.as_deref().unwrap_or("(no true flight)");
        let used = if s.used_by.is_empty() { "not used" } else { "used" };
        let refused = s.refused_by.iter().flat_map(|r| r.reasons.iter().cloned()).collect::<Vec<_>>().join("; ");
        let nowhere = if s.leads_nowhere { ", leads nowhere mapped" } else { "" };
        println!(
            "  stairway {} on {name}: {used}{nowhere}{}",
            s.id,
            if refused.is_empty() { String::new() } else { format!(", refused: {refused}") }
        );
    }
    println!("report: {}", path.display());
    Ok(())
}

/// A place name, or `X,Y,FLOOR`.
fn parse_start(map: &SurveyedMap, text: &str) -> Result<Waypoint> {
    if let Some(w) = map.place(text) {
        return Ok(w);
    }
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [x, y, floor] = parts.as_slice() else {
        let names: Vec<&str> = map.places.iter().map(|(n, _)| n.as_str()).collect();
        bail!("--start {text:?}: neither X,Y,FLOOR nor a place of this building ({})", names.join(", "));
    };
    super::plan::waypoint(map, text, floor, x, y).context("--start")
}
