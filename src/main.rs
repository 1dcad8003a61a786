//! The `stairway` command line.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use stairway::building::{self, Building};
use stairway::record;
use stairway::sim::{SimConfig, Simulation};

mod detect;
mod evaluate;
mod live_cmd;
mod octomap_cmd;
mod plan;
mod run_cmd;

/// Stairway: finds, models and plans over ascending stairways in depth
/// imagery. With no command, runs the demo on the bundled two-floor office.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Runs the whole pipeline over a recording: detect, track, model, map, anchor, judge.
    Run(run_cmd::RunArgs),
    /// Simulates a depth-camera recording of a building (TUM RGB-D layout).
    Sim(SimArgs),
    /// Runs the stair edge detector (Algorithm 1) alone over a recording.
    Detect(DetectArgs),
    /// The paper's evaluation (Table I, Fig. 5): `paper-trials`, or a simulated recording with `truth.json`.
    Eval(evaluate::EvalArgs),
    /// Looks into OctoMap files (`.bt`, `.ot`).
    #[command(subcommand)]
    Octomap(octomap_cmd::OctomapCommand),
    /// Plans a path across floors for one robot on a building's surveyed maps.
    Plan(plan::PlanArgs),
    /// Runs the plugin live on a robot's ROS 2 traffic over Zenoh.
    Node(live_cmd::NodeArgs),
    /// Merges the stairways of every robot on Zenoh into one fleet map.
    Fleet(live_cmd::FleetArgs),
    /// Runs the demo: simulates the bundled two-floor office.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
    },
}

#[derive(clap::Args)]
struct DetectArgs {
    /// A TUM RGB-D folder.
    recording: PathBuf,
    /// Folder for pictures of the detector's stages (like the paper's Fig. 2).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Frames to picture with `--out`, e.g. `--frames 10,250` (default: every 30th).
    #[arg(long, value_delimiter = ',')]
    frames: Option<Vec<usize>>,
    /// Time the detector alone: median and 90th percentile per frame, one thread, after a warm-up.
    #[arg(long)]
    bench: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Detector config (TOML; see `DetectorConfig`).
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(clap::Args)]
struct SimArgs {
    /// A building file, or a folder holding exactly one.
    building: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Simulator config (TOML; see `SimConfig`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Random seed (overrides the config's).
    #[arg(long)]
    seed: Option<u64>,
    /// Keep at most this many frames.
    #[arg(long)]
    frames: Option<usize>,
    /// With rosbag2 output: drive the route this many times one after the other (each lap
    /// with its own noise, stamps increasing), for a long recording.
    #[arg(long, default_value_t = 1)]
    laps: usize,
    /// Floor to sweep.
    #[arg(long)]
    floor: Option<String>,
    /// Drive this named route instead of sweeping.
    #[arg(long)]
    route: Option<String>,
    /// Camera height above the floor \[m\].
    #[arg(long)]
    camera_height: Option<f64>,
    /// Camera tilt downward \[deg\].
    #[arg(long)]
    camera_tilt: Option<f64>,
    /// Turn the sensor noise off.
    #[arg(long)]
    no_noise: bool,
    /// What to write: a TUM folder, a rosbag2 folder (MCAP, CDR), or both (the bag in `OUT/rosbag2`).
    #[arg(long, value_enum, default_value = "tum")]
    format: SimFormat,
}

/// Recording layouts `stairway sim` writes.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SimFormat {
    /// TUM RGB-D folder.
    Tum,
    /// rosbag2 folder with MCAP storage.
    Rosbag2,
    /// Both.
    Both,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if !matches!(cli.command, Some(Command::Node(_) | Command::Fleet(_) | Command::Run(_))) {
        quit_on_closed_stdout();
    }
    match cli.command {
        Some(Command::Sim(args)) => sim(&args),
        Some(Command::Detect(args)) => detect::run(&args),
        Some(Command::Eval(args)) => evaluate::run(&args),
        Some(Command::Plan(args)) => plan::run(&args),
        Some(Command::Node(args)) => live_cmd::node(&args),
        Some(Command::Fleet(args)) => live_cmd::fleet(&args),
        Some(Command::Run(args)) => run_cmd::run(&args),
        Some(Command::Octomap(command)) => octomap_cmd::run(&command),
        Some(Command::Demo { out }) => demo(&out),
        None => demo(Path::new("out/demo")),
    }
}

/// Lets a closed standard output (`stairway detect REC | head`) end the
/// process quietly, as it ends other Unix tools, where `println!` would
/// panic. Rust ignores SIGPIPE so that a socket whose peer has gone is an
/// error to handle, not a signal that kills: the node, the fleet and `run`
/// (which may publish) talk to sockets, so they keep Rust's way.
#[allow(unsafe_code)]
fn quit_on_closed_stdout() {
    #[cfg(unix)]
    // SAFETY: `signal` with SIG_DFL only restores the default disposition;
    // no handler runs, and no thread has started yet.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Reads a building file, or the one building file in a folder.
fn load_building(path: &Path) -> Result<Building> {
    if path.is_dir() {
        let mut all = building::load_dir(path)?;
        if all.len() != 1 {
            let names: Vec<String> = all.iter().map(|(p, _)| p.display().to_string()).collect();
            bail!("{}: holds {} building files ({}); name one", path.display(), all.len(), names.join(", "));
        }
        return Ok(all.remove(0).1);
    }
    Ok(building::load(path)?)
}

fn sim(args: &SimArgs) -> Result<()> {
    let building = load_building(&args.building)?;
    let mut config = match &args.config {
        Some(path) => SimConfig::load(path)?,
        None => SimConfig::default(),
    };
    config.seed = args.seed.unwrap_or(config.seed);
    config.max_frames = args.frames.or(config.max_frames);
    config.floor = args.floor.clone().or(config.floor);
    config.route = args.route.clone().or(config.route);
    config.mount.height_m = args.camera_height.unwrap_or(config.mount.height_m);
    config.mount.tilt_deg = args.camera_tilt.unwrap_or(config.mount.tilt_deg);
    if args.no_noise {
        config.noise.enabled = false;
    }
    if args.format == SimFormat::Tum {
        return simulate(&building, config, &args.out);
    }
    let bag_dir = if args.format == SimFormat::Both { args.out.join("rosbag2") } else { args.out.clone() };
    if args.format == SimFormat::Both {
        simulate(&building, config.clone(), &args.out)?;
    }
    if args.laps == 0 {
        anyhow::bail!("--laps 0: give at least one lap");
    }
    let laps: Vec<SimConfig> =
        (0..args.laps as u64).map(|lap| SimConfig { seed: config.seed.wrapping_add(lap), ..config.clone() }).collect();
    let sims = Simulation::sequence(&building, laps).with_context(|| format!("simulating {}", building.name))?;
    let bar = ProgressBar::new(sims.iter().map(Simulation::len).sum::<usize>() as u64);
    let frames = record::write_rosbag_laps(&sims, &building, &bag_dir, &mut |done, _| bar.set_position(done as u64))
        .map_err(|e| anyhow::anyhow!("{}: {e}", bag_dir.display()))?;
    bar.finish_and_clear();
    println!("wrote a rosbag2 folder of {frames} frames (MCAP, CDR) -> {}", bag_dir.display());
    Ok(())
}

fn simulate(building: &Building, config: SimConfig, out: &Path) -> Result<()> {
    let sim = Simulation::new(building, config).with_context(|| format!("simulating {}", building.name))?;
    println!(
        "simulating {:?}: {} boxes, {} frames, {} stairways -> {}",
        building.name,
        sim.renderer().box_count(),
        sim.len(),
        sim.truth().len(),
        out.display()
    );
    let bar = ProgressBar::new(sim.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let summary = record::write_recording(&sim, building, out, &mut |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    println!(
        "wrote {} frames ({:.1} m driven) in {:.1} s ({:.0} frames/s with PNG encoding)",
        summary.frames,
        summary.distance_m,
        secs,
        summary.frames as f64 / secs.max(1e-9)
    );
    for t in sim.truth() {
        println!(
            "  stairway {:?}: {} steps, rise {:.3} m, run {:.3} m, width {:.2} m, pitch {:.1} deg",
            t.name, t.step_count, t.step_height_m, t.step_depth_m, t.width_m, t.pitch_deg
        );
    }
    println!("  {}/truth.json, {}/plan.png, {}/depth_preview.png", out.display(), out.display(), out.display());
    Ok(())
}

fn demo(out: &Path) -> Result<()> {
    stairway::demo::run(out)
}
