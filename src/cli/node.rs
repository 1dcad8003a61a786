//! `stairway node`: the plugin live on a robot's ROS 2 traffic over Zenoh.

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use stairway::live::keys::Topics;
use stairway::live::node::{Node, NodeOptions};
use stairway_costmap::RobotProfile;

use super::flags::{init_logging, stop_signal, RosFlags, ZenohFlags};

/// Arguments of `stairway node`.
#[derive(clap::Args)]
pub struct NodeArgs {
    /// The robot's profile (`maps/robots/ROBOT.toml`).
    #[arg(long)]
    robot: PathBuf,
    #[command(flatten)]
    zenoh: ZenohFlags,
    /// The ROS 2 convention, domain, node name and namespace.
    #[command(flatten)]
    ros: RosFlags,
    /// Its id under `stairway/<robot-id>/` (default: the profile's name).
    #[arg(long)]
    robot_id: Option<String>,
    /// Depth image topic.
    #[arg(long, default_value = "/camera/depth/image_raw")]
    depth_topic: String,
    /// Camera info topic.
    #[arg(long, default_value = "/camera/depth/camera_info")]
    info_topic: String,
    /// TF topic.
    #[arg(long, default_value = "/tf")]
    tf_topic: String,
    /// Static TF topic.
    #[arg(long, default_value = "/tf_static")]
    tf_static_topic: String,
    /// The camera's TF frame (default: the images' `frame_id`).
    #[arg(long)]
    frame: Option<String>,
    /// Mapper config (TOML), as `stairway run --config`.
    #[arg(long)]
    mapper_config: Option<PathBuf>,
    /// Keep the node's state in this file: restored at start, replaced
    /// atomically every `--snapshot-period` seconds and at shutdown.
    #[arg(long)]
    snapshot: Option<PathBuf>,
    /// Seconds between snapshots.
    #[arg(long, default_value_t = 2.0)]
    snapshot_period: f64,
    /// Stop after this many seconds (default: run until Ctrl-C or SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
}

/// `stairway node`.
pub fn node(args: &NodeArgs) -> Result<()> {
    init_logging();
    let robot = RobotProfile::load(&args.robot)?;
    let id = args.robot_id.clone().unwrap_or_else(|| robot.name.clone());
    let mut options = NodeOptions::new(&id, robot);
    options.ros = args.ros.options("stairway")?;
    options.topics = Topics {
        depth: args.depth_topic.clone(),
        camera_info: args.info_topic.clone(),
        tf: args.tf_topic.clone(),
        tf_static: args.tf_static_topic.clone(),
    };
    options.frame = args.frame.clone();
    options.snapshot = args.snapshot.clone();
    if !(args.snapshot_period.is_finite() && args.snapshot_period > 0.0) {
        return Err(anyhow!("--snapshot-period {}: give a number of seconds above 0", args.snapshot_period));
    }
    options.snapshot_period = Duration::from_secs_f64(args.snapshot_period);
    options.mapper = super::flags::mapper_config(args.mapper_config.as_deref())?;
    let stop = stop_signal(args.duration)?;
    let session = args.ros.session(&args.zenoh).open()?;
    let node = Node::start(session, options)?;
    let restored = node.restored();
    eprintln!("stairway node {id}: listening; publishing under stairway/{id}/ (Ctrl-C stops)");
    if let Some(path) = &args.snapshot {
        eprintln!("state kept in {} ({restored} stairways restored)", path.display());
    }
    let mut last = Instant::now();
    loop {
        match stop.recv_timeout(Duration::from_millis(200)) {
            Ok(_) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
        if last.elapsed() >= Duration::from_secs(5) {
            last = Instant::now();
            if let Some(s) = node.state() {
                let st = &s.status;
                eprintln!(
                    "{}: {} frames in ({:.1} Hz), {} processed, {} dropped, {} detections, {} stairways, {} from the fleet",
                    id, st.frames_in, st.input_hz, st.frames_processed, st.frames_dropped, st.detections, st.stairways, st.fleet_stairways
                );
            }
        }
    }
    let state = node.shutdown()?;
    let st = &state.status;
    println!(
        "stairway node {id}: stopped. {} frames in, {} processed, {} dropped as stale, {} detections, {} stairways",
        st.frames_in, st.frames_processed, st.frames_dropped, st.detections, st.stairways
    );
    if st.skipped.is_empty() {
        println!("nothing skipped");
    } else {
        println!("skipped: {}", st.skipped.iter().map(|(k, v)| format!("{v} {k}")).collect::<Vec<_>>().join(", "));
        for line in &st.log {
            println!("  {line}");
        }
    }
    Ok(())
}
