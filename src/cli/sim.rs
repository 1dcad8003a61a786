//! `stairway sim`: a simulated depth recording of a building.

use std::path::Path;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::ProgressBar;
use stairway::output::sim_recording as record;
use stairway_sim::building::Building;
use stairway_sim::{SimConfig, Simulation};

use super::flags::load_building;

#[derive(clap::Args)]
pub struct SimArgs {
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

/// `stairway sim`.
pub fn run(args: &SimArgs) -> Result<()> {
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
    let bar = super::flags::progress_bar(sim.len());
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
