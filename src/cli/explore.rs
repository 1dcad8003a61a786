//! `stairway explore`: one robot, or a fleet sharing its maps over Zenoh,
//! that knows nothing of a building maps it in closed loop, in simulation,
//! floor by floor.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use stairway::explore::fleet::{explore_fleet, FleetNet};
use stairway::explore::{explore, ExploreReport, ExploreRun, ExploreSetup, Policy};
use stairway_costmap::{RobotProfile, Waypoint};
use stairway_sim::building::{Building, SurveyedMap};

use super::flags::{init_logging, load_building, mapper_config, progress_bar_with};

/// Arguments of `stairway explore`.
#[derive(clap::Args)]
pub struct ExploreArgs {
    /// A building file, or a folder holding exactly one.
    building: PathBuf,
    /// The robot's profile (TOML).
    #[arg(long, required_unless_present = "fleet", conflicts_with = "fleet")]
    robot: Option<PathBuf>,
    /// Where it starts: a place the building names, or `X,Y,FLOOR` (metres; floor by name or index).
    #[arg(long, default_value = "start")]
    start: String,
    /// A fleet instead of one robot: its robots' profiles, comma-separated
    /// (`maps/robots/spot.toml,maps/robots/wheelchair.toml`), each with its own
    /// mapper and Zenoh session, sharing stairways, floor maps and goals.
    #[arg(long, value_delimiter = ',')]
    fleet: Vec<PathBuf>,
    /// The fleet's starts, one per robot, separated by `;` (`start;lobby`, or
    /// `1,6,ground;start`); default: every robot at `--start`.
    #[arg(long, requires = "fleet")]
    starts: Option<String>,
    /// A fleet's sessions connect to this Zenoh router (`tcp/127.0.0.1:7447`)
    /// instead of the run's own.
    #[arg(long, requires = "fleet", conflicts_with = "listen")]
    connect: Option<String>,
    /// The run's own router listens here (default: a free port on 127.0.0.1).
    #[arg(long, requires = "fleet")]
    listen: Option<String>,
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
    /// Mapper config for every robot (TOML: `[detector]`, `[model]`, `[octree]`,
    /// `[elevation]`, `[schedule]`), as `stairway run` takes.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Folder for `report.json`.
    #[arg(long, default_value = "out/explore")]
    out: PathBuf,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `stairway explore`.
pub fn run(args: &ExploreArgs) -> Result<()> {
    // The fleet's and the links' warnings (a share refused, a merger stopping without a robot's
    // last share) to standard error, as `stairway node` and `stairway fleet` print theirs.
    init_logging();
    let building = load_building(&args.building)?;
    let survey = SurveyedMap::of(&building, 0.05);
    if !(args.max_time.is_finite() && args.max_time >= 0.0) {
        bail!("--max-time {}: must be a number of seconds, at least 0", args.max_time);
    }
    let mapper = mapper_config(args.config.as_deref())?;
    let setup_of = |robot: &PathBuf, start: &str| -> Result<ExploreSetup> {
        let robot = RobotProfile::load(robot)?;
        let start = super::plan::place_or(&survey, start, true).with_context(|| format!("start {start:?}"))?;
        let mut setup = ExploreSetup {
            max_time_s: args.max_time,
            seed: args.seed,
            policy: args.policy,
            mapper: mapper.clone(),
            ..ExploreSetup::new(robot, start)
        };
        if args.no_align {
            setup.align = None;
        }
        if args.no_drift {
            setup.odometry = stairway_sim::odometry::OdometryConfig::perfect();
        }
        Ok(setup)
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    if let Some(robot) = &args.robot {
        let setup = setup_of(robot, &args.start).context("--start")?;
        return run_one(args, &building, &survey, &setup);
    }
    let starts: Vec<String> = match &args.starts {
        Some(list) => list.split(';').map(|s| s.trim().to_owned()).collect(),
        None => vec![args.start.clone(); args.fleet.len()],
    };
    if starts.len() != args.fleet.len() {
        bail!("--starts: {} starts for a fleet of {} robots", starts.len(), args.fleet.len());
    }
    let setups = args
        .fleet
        .iter()
        .zip(&starts)
        .enumerate()
        .map(|(i, (robot, start))| {
            let setup =
                setup_of(robot, start).with_context(|| format!("--fleet robot {} ({})", i + 1, robot.display()))?;
            // Each robot its own errors: its odometry drifts its own way.
            Ok(ExploreSetup { seed: args.seed.wrapping_add(i as u64), ..setup })
        })
        .collect::<Result<Vec<_>>>()?;
    run_fleet(args, &building, &survey, &setups)
}

/// One robot's run and its outputs.
fn run_one(args: &ExploreArgs, building: &Building, survey: &SurveyedMap, setup: &ExploreSetup) -> Result<()> {
    let bar = (!args.json)
        .then(|| progress_bar_with(args.max_time.ceil() as usize, "{bar:30} {pos}/{len} s simulated, {msg}"));
    let run = explore(building, setup, &mut |t, fraction| {
        if let Some(bar) = &bar {
            bar.set_position(t as u64);
            bar.set_message(format!("{:.0} % explored", 100.0 * fraction));
        }
    })?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let json = serde_json::to_string_pretty(&run.report)?;
    let path = args.out.join("report.json");
    std::fs::write(&path, &json).with_context(|| format!("{}: cannot write", path.display()))?;
    let written = write_outputs(&run, survey, &setup.robot, &args.out)?;
    if args.json {
        println!("{json}");
        return Ok(());
    }
    print_summary(&run.report);
    println!("report: {}; also: {}", path.display(), written.join(", "));
    Ok(())
}

/// A fleet's run: the fleet's report, and each robot's outputs in a folder named by its id.
fn run_fleet(args: &ExploreArgs, building: &Building, survey: &SurveyedMap, setups: &[ExploreSetup]) -> Result<()> {
    let net = FleetNet {
        connect: args.connect.iter().cloned().collect(),
        listen: args.listen.iter().cloned().collect(),
        ..FleetNet::default()
    };
    if !args.json {
        println!("a fleet of {} robots, {:.0} s simulated at most ...", setups.len(), args.max_time);
    }
    let fleet = explore_fleet(building, setups, &net)?;
    let json = serde_json::to_string_pretty(&fleet.report)?;
    let path = args.out.join("report.json");
    std::fs::write(&path, &json).with_context(|| format!("{}: cannot write", path.display()))?;
    let mut written = Vec::new();
    for (run, setup) in fleet.runs.iter().zip(setups) {
        let id = &run.report.robots[0].robot_id;
        let folder = args.out.join(id);
        std::fs::create_dir_all(&folder).with_context(|| format!("{}: cannot create", folder.display()))?;
        let own = serde_json::to_string_pretty(&run.report)?;
        let own_path = folder.join("report.json");
        std::fs::write(&own_path, own).with_context(|| format!("{}: cannot write", own_path.display()))?;
        written.push(own_path.display().to_string());
        written.extend(write_outputs(run, survey, &setup.robot, &folder)?);
    }
    if args.json {
        println!("{json}");
        return Ok(());
    }
    print_summary(&fleet.report);
    println!("fleet map: {} stairways, {} updates merged", fleet.fleet.stairways.len(), fleet.fleet.updates);
    println!("report: {}; each robot's in its folder: {}", path.display(), written.join(", "));
    Ok(())
}

/// A run's pictures and `results.mcap` in `out`; returns what it wrote.
fn write_outputs(
    run: &ExploreRun,
    survey: &SurveyedMap,
    robot: &RobotProfile,
    out: &std::path::Path,
) -> Result<Vec<String>> {
    let grids = run.mapper.floor_grids();
    let mut written = write_pictures(run, &grids, survey, robot, out)?;
    let mcap = out.join("results.mcap");
    stairway::output::results::write_explore(&mcap, &run.moments, &grids)?;
    written.push(mcap.display().to_string());
    Ok(written)
}

/// The run's summary on the terminal: the robot, each floor's coverage, each stairway.
fn print_summary(r: &ExploreReport) {
    println!("{:?} policy: {:.0} s simulated in {:.1} s", r.policy, r.sim_time_s, r.wall_time_s);
    for robot in &r.robots {
        let beyond = if robot.floors_not_reached.is_empty() {
            String::new()
        } else {
            format!("; knows of but never stood on {}", robot.floors_not_reached.join(", "))
        };
        println!(
            "  {} ({}): {:.1} m driven, ended {:.2} m from where it believed ({} alignments){beyond}",
            robot.robot_id, robot.robot, robot.distance_m, robot.pose_error_m, robot.alignments
        );
    }
    if let Some(t) = r.explored_95_s {
        println!("  95 % of the reachable area explored at {t:.0} s");
    }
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
        let model = s.model.as_ref().map_or(String::new(), |m| {
            let seen = format!("foot {}, head {}, sides {}", m.seen.foot, m.seen.head, m.seen.sides);
            let truth = m
                .truth
                .as_ref()
                .map_or(String::new(), |t| format!(" (truth {} steps, W {:.2} m)", t.step_count, t.width_m));
            format!(
                " [h {:.3} m, d {:.3} m, W {:.2} m, P {:.1} deg, {} steps{truth}; seen {seen}]",
                m.step_height_m, m.step_depth_m, m.width_m, m.pitch_deg, m.step_count
            )
        });
        let used = if s.used_by.is_empty() { "not used" } else { "used" };
        let refused = s.refused_by.iter().flat_map(|r| r.reasons.iter().cloned()).collect::<Vec<_>>().join("; ");
        let nowhere = if s.leads_nowhere { ", leads nowhere mapped" } else { "" };
        println!(
            "  stairway {} on {name}{model}: {used}{nowhere}{}",
            s.id,
            if refused.is_empty() { String::new() } else { format!(", refused: {refused}") }
        );
    }
}

/// Floor colours of the coverage chart, lowest floor first.
const FLOOR_COLOURS: [[u8; 3]; 5] = [[40, 90, 230], [230, 120, 30], [40, 160, 70], [150, 60, 180], [200, 40, 60]];

/// `coverage.png` and `coverage.csv` (explored area over simulated time, per
/// floor), and each mapped floor's costmap (`grids`) with the robot's true
/// path (`floor_N.png`); returns what it wrote.
fn write_pictures(
    run: &stairway::explore::ExploreRun,
    grids: &[stairway_plugin::OccupancyGrid],
    survey: &SurveyedMap,
    robot: &RobotProfile,
    out: &std::path::Path,
) -> Result<Vec<String>> {
    let floors = survey.floor_names.len();
    let most = run.moments.iter().flat_map(|m| m.explored_m2.iter().copied()).fold(1.0_f64, f64::max);
    let series: Vec<_> = (0..floors)
        .map(|f| {
            let points = run.moments.iter().map(|m| [m.time_s, m.explored_m2.get(f).copied().unwrap_or(0.0)]).collect();
            (points, image::Rgb(FLOOR_COLOURS[f % FLOOR_COLOURS.len()]))
        })
        .collect();
    let end = run.report.sim_time_s.max(1.0);
    let chart = out.join("coverage.png");
    stairway::output::draw::curves(&series, end, 60.0, most * 1.05)
        .save(&chart)
        .with_context(|| format!("{}: cannot write", chart.display()))?;
    let mut csv =
        format!("sim_time_s,{}\n", survey.floor_names.iter().map(|n| format!("{n}_m2")).collect::<Vec<_>>().join(","));
    for m in &run.moments {
        let cells: Vec<String> = m.explored_m2.iter().map(|v| format!("{v:.2}")).collect();
        csv.push_str(&format!("{:.1},{}\n", m.time_s, cells.join(",")));
    }
    let table = out.join("coverage.csv");
    std::fs::write(&table, csv).with_context(|| format!("{}: cannot write", table.display()))?;
    // The true path on the pipeline's floors: a building floor is the mapped one at its elevation.
    let levels = run.mapper.floors();
    let on_map = |f: usize| {
        let z = survey.floors.get(f)?.elevation_m;
        levels.iter().position(|l| (l - z).abs() < 0.25)
    };
    let path: Vec<Waypoint> =
        run.path.iter().filter_map(|w| on_map(w.floor).map(|floor| Waypoint { floor, xy_m: w.xy_m })).collect();
    let mut written = vec![chart.display().to_string(), table.display().to_string()];
    if !grids.is_empty() {
        let planner = stairway_costmap::FloorPlanner::new(
            grids.to_vec(),
            run.mapper.portals(),
            robot.clone(),
            stairway_costmap::VerdictConfig::default(),
        )?;
        let route = stairway_costmap::Plan {
            reachable: true,
            length_m: run.report.robots.first().map_or(0.0, |r| r.distance_m),
            cost: 0.0,
            path,
            stairways: Vec::new(),
            reasons: Vec::new(),
            expanded: 0,
        };
        written
            .extend(stairway::output::floors::save_floors(&planner, Some(&route), out, |f| format!("floor_{f}.png"))?);
    }
    Ok(written)
}
