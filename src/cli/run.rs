//! `stairway run`: the whole pipeline over a recording.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Result};
use indicatif::{ProgressBar, ProgressStyle};
use stairway::engine;
use stairway::input::bag::{BagFrames, BagOptions};
use stairway::input::tum::TumRecording;
use stairway::live::player::{play, PlayOptions};
use stairway::live::ros_link::RosLink;
use stairway::pipeline::RunResult;
use stairway_costmap::RobotProfile;
use stairway_plugin::MapperConfig;

use super::flags::{init_logging, mapper_config, progress_bar, robots, ZenohFlags};

/// Arguments of `stairway run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// An MCAP file, a rosbag2 folder (`metadata.yaml` and `.mcap`), or a TUM RGB-D folder.
    input: PathBuf,
    /// Depth image topic (default: the one `sensor_msgs/msg/Image` topic, or the one named `*depth*`).
    #[arg(long)]
    depth_topic: Option<String>,
    /// Camera info topic (default: any `sensor_msgs/msg/CameraInfo`).
    #[arg(long)]
    info_topic: Option<String>,
    /// Odometry topic (`nav_msgs/msg/Odometry`), for recordings without a TF chain to the camera.
    #[arg(long)]
    odom_topic: Option<String>,
    /// The camera's TF frame (default: the images' `frame_id`).
    #[arg(long)]
    frame: Option<String>,
    /// A fixed camera mount for odometry input: `BASE,x,y,z,qx,qy,qz,qw` (`BASE_from_camera`).
    #[arg(long)]
    mount: Option<String>,
    /// Output folder: `report.json`, `octree.bt`, a picture of each floor per robot.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Robot profiles to judge the stairways for (default: every file in `maps/robots/`).
    #[arg(long)]
    robot: Vec<PathBuf>,
    /// Use `odometry.txt` (frame `odom`) instead of `groundtruth.txt` (frame `map`).
    #[arg(long)]
    odometry: bool,
    /// Mapper config (TOML: `[detector]`, `[model]`, `[octree]`, `[elevation]`, `[schedule]`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Force the detector's vector path: avx512, avx2 or baseline (default: the widest the
    /// CPU has, or `STAIRWAY_SIMD`'s).
    #[arg(long, value_name = "PATH")]
    simd: Option<stairway_plugin::SimdPath>,
    /// Print the report as JSON instead of a summary.
    #[arg(long)]
    json: bool,
    /// Play the recording into Zenoh instead, as a ROS 2 publisher would (`--ros` says whose
    /// keys), for a `stairway node` to take.
    #[arg(long)]
    publish: bool,
    /// With `--publish`: speed, 1 as recorded, 0 as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// With `--publish`: the ROS 2 convention, domain, node name and the namespace to put the
    /// topics under.
    #[command(flatten)]
    ros: super::flags::RosFlags,
    /// With `--publish`: Zenoh endpoint to connect to (repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// With `--publish`: Zenoh endpoint to listen on (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// With `--publish`: a Zenoh config file (JSON5).
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// With `--publish`: turn multicast scouting off.
    #[arg(long)]
    no_multicast: bool,
    /// With `--publish`: certificates for `tls/` endpoints.
    #[command(flatten)]
    tls: super::flags::TlsFlags,
}

/// `stairway run`.
pub fn run(args: &RunArgs) -> Result<()> {
    if let Some(path) = args.simd {
        stairway_plugin::simd::force(path)?;
    }
    if args.publish {
        let zenoh = super::flags::ZenohFlags {
            zenoh_config: args.zenoh_config.clone(),
            connect: args.connect.clone(),
            listen: args.listen.clone(),
            no_multicast: args.no_multicast,
            mode: None,
            tls: args.tls.clone(),
        };
        return publish(&args.input, &zenoh, &args.ros, args.rate);
    }
    let robots = robots(&args.robot)?;
    let config = mapper_config(args.config.as_deref())?;
    if !args.input.exists() {
        bail!("{}: no such file or folder", args.input.display());
    }
    let is_tum = args.input.is_dir() && args.input.join("depth.txt").exists();
    if !is_tum && (args.input.is_file() || args.input.join("metadata.yaml").exists() || has_mcap(&args.input)) {
        return run_bag(args, config, &robots);
    }
    let rec = TumRecording::open(&args.input)?;
    let (frames, len, frame_id) = rec.input_frames(args.odometry);
    if len == 0 {
        bail!("{}: depth.txt lists no frames", args.input.display());
    }
    let bar = progress_bar(len);
    let result =
        engine::run_into(frames, frame_id, config, &robots, args.out.as_deref(), &mut |n| bar.set_position(n as u64))?
            .finish()?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result.report())?);
    } else {
        print_summary(&result);
        if let Some(out) = &args.out {
            println!("wrote {}/report.json, results.mcap (Foxglove), octree.bt and the floor pictures", out.display());
        }
    }
    Ok(())
}

fn has_mcap(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .is_ok_and(|mut e| e.any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "mcap"))))
}

fn parse_mount(text: &str) -> Result<(String, nalgebra::Isometry3<f64>)> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let numbers: Option<Vec<f64>> =
        parts.iter().skip(1).map(|p| p.parse::<f64>().ok().filter(|v| v.is_finite())).collect();
    match (parts.first(), numbers) {
        (Some(base), Some(n)) if n.len() == 7 && !base.is_empty() => {
            let q = nalgebra::Quaternion::new(n[6], n[3], n[4], n[5]);
            if q.norm() < 1e-6 {
                bail!("--mount {text:?}: the quaternion is zero");
            }
            let rotation = nalgebra::UnitQuaternion::from_quaternion(q);
            Ok((
                (*base).to_owned(),
                nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(n[0], n[1], n[2]), rotation),
            ))
        }
        _ => bail!("--mount {text:?}: expected BASE,x,y,z,qx,qy,qz,qw"),
    }
}

fn run_bag(args: &RunArgs, config: MapperConfig, robots: &[RobotProfile]) -> Result<()> {
    let options = BagOptions {
        depth_topic: args.depth_topic.clone(),
        info_topic: args.info_topic.clone(),
        odom_topic: args.odom_topic.clone(),
        frame: args.frame.clone(),
        mount: args.mount.as_deref().map(parse_mount).transpose()?,
    };
    let mut bag = BagFrames::open(&args.input, options)?;
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} {pos} frames {per_sec}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    // The root frame is known once the first pose is looked up; the report says which.
    let mut recording =
        engine::run_into(&mut bag, "map", config, robots, args.out.as_deref(), &mut |n| bar.set_position(n as u64))?;
    bar.finish_and_clear();
    recording.result.frame_id = bag.root.clone().unwrap_or_else(|| "map".to_owned());
    let result = recording.finish()?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result.report())?);
    } else {
        print_summary(&result);
        if bag.undecodable() > 0 {
            println!("{} messages were not valid CDR of their type and were ignored", bag.undecodable());
        }
        if let Some(out) = &args.out {
            println!("wrote {}/report.json, results.mcap (Foxglove), octree.bt and the floor pictures", out.display());
        }
    }
    match bag.error.take() {
        Some(e) => Err(e.into()),
        None => Ok(()),
    }
}

/// The run in a few lines: counts, speed, skips, each stairway with its verdicts.
pub fn print_summary(r: &RunResult) {
    println!(
        "{} frames, {} detections, {:.0} frames/s end to end (simd {}), {} into the octree; floors at {:?} m",
        r.frames,
        r.detections,
        r.frames_per_s(),
        stairway_plugin::SimdPath::active(),
        r.mapper.octree_frames(),
        r.mapper.floors().iter().map(|z| (z * 100.0).round() / 100.0).collect::<Vec<_>>()
    );
    if !r.skipped.counts.is_empty() {
        println!("skipped: {:?}", r.skipped.counts);
        for line in r.skipped.lines.iter().take(5) {
            println!("  {line}");
        }
    }
    for (i, p) in r.portals.iter().enumerate() {
        let ok: Vec<&str> = r.verdicts.iter().filter(|(_, v)| v[i].ok).map(|(robot, _)| robot.name.as_str()).collect();
        let floor = |f: Option<usize>| f.map_or("an unexplored floor".to_owned(), |f| format!("floor {f}"));
        let (from, to) = (floor(p.bottom_floor), floor(p.top_floor));
        println!(
            "stairway {}: h {:.3} m, d {:.3} m, W {:.2} m, P {:.1} deg, {} steps, {from} -> {to}; usable by: {}",
            p.stairway,
            p.step_height_m,
            p.step_depth_m,
            p.width_m,
            p.pitch_deg,
            p.step_count,
            if ok.is_empty() { "none".to_owned() } else { ok.join(", ") }
        );
    }
}

/// `stairway run RECORDING --publish`: plays the recording into Zenoh.
pub fn publish(input: &std::path::Path, zenoh: &ZenohFlags, ros: &super::flags::RosFlags, rate: f64) -> Result<()> {
    init_logging();
    if !(rate.is_finite() && rate >= 0.0) {
        return Err(anyhow!("--rate {rate}: give a speed factor, at least 0 (0: as fast as possible)"));
    }
    let session = ros.session(zenoh).open()?;
    let options = PlayOptions { rate, ..PlayOptions::default() };
    let result = RosLink::new(&session, ros.options("stairway_player")?)
        .and_then(|link| play(&link.blocking(), input, &options));
    let closed = zenoh::Wait::wait(session.close());
    let report = result?;
    closed.map_err(|e| anyhow!("{e}"))?;
    let mut keys: Vec<_> = report.by_key.iter().collect();
    keys.sort();
    println!(
        "played {} in {:.1} s{}:",
        input.display(),
        report.seconds,
        if report.matched { "" } else { " (no depth subscriber was there)" }
    );
    for (k, n) in keys {
        println!("  {k}: {n} messages");
    }
    Ok(())
}
