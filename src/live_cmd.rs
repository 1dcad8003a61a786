//! `stairway node`, `stairway fleet`, and `stairway run --publish`.

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use stairway::live::fleet::{FleetConfig, FleetService};
use stairway::live::keys::Topics;
use stairway::live::node::{Node, NodeOptions};
use stairway::live::player::{play, PlayOptions};
use stairway::live::session::{TlsFiles, ZenohArgs};
use stairway_costmap::RobotProfile;

/// How to reach the other peers (shared by the Zenoh commands).
#[derive(clap::Args, Clone, Debug)]
pub struct ZenohFlags {
    /// Zenoh config file (JSON5), e.g. `maps/zenoh/peer.json5`.
    #[arg(long = "config", value_name = "ZENOH_JSON5")]
    pub zenoh_config: Option<PathBuf>,
    /// Endpoint to connect to, e.g. `tcp/127.0.0.1:7447` (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. `tcp/0.0.0.0:7448` (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Turn multicast scouting off: meet peers only through the endpoints.
    #[arg(long)]
    pub no_multicast: bool,
    /// Zenoh mode: peer (default), client (through a router), or router.
    #[arg(long)]
    pub mode: Option<String>,
    #[command(flatten)]
    pub tls: TlsFlags,
}

/// Certificates for TLS endpoints (a build with `--features tls`).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct TlsFlags {
    /// PEM certificate of the fleet's certificate authority: TLS links (mutual) with peers it signed.
    #[arg(long, value_name = "PEM", requires_all = ["tls_cert", "tls_key"])]
    pub tls_ca: Option<PathBuf>,
    /// PEM certificate of this session (its common name is the id the access rules know it by).
    #[arg(long, value_name = "PEM", requires = "tls_ca")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key of this session.
    #[arg(long, value_name = "PEM", requires = "tls_ca")]
    pub tls_key: Option<PathBuf>,
}

impl TlsFlags {
    fn files(&self) -> Option<TlsFiles> {
        match (&self.tls_ca, &self.tls_cert, &self.tls_key) {
            (Some(ca), Some(cert), Some(key)) => {
                Some(TlsFiles { ca: ca.clone(), cert: cert.clone(), key: key.clone() })
            }
            _ => None,
        }
    }
}

impl ZenohFlags {
    fn args(&self) -> ZenohArgs {
        ZenohArgs {
            config: self.zenoh_config.clone(),
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            no_multicast: self.no_multicast,
            mode: self.mode.clone(),
            overrides: Vec::new(),
            tls: self.tls.files(),
        }
    }
}

/// Arguments of `stairway node`.
#[derive(clap::Args)]
pub struct NodeArgs {
    /// The robot's profile (`maps/robots/ROBOT.toml`).
    #[arg(long)]
    robot: PathBuf,
    #[command(flatten)]
    zenoh: ZenohFlags,
    /// The bridge namespace of the robot's topics (`zenoh-bridge-ros2dds -n`).
    #[arg(long)]
    namespace: Option<String>,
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

/// Arguments of `stairway fleet`.
#[derive(clap::Args)]
pub struct FleetArgs {
    #[command(flatten)]
    zenoh: ZenohFlags,
    /// Fleet config (TOML: `merge_m`, `merge_yaw_deg`, `max_payload_bytes`, `max_stairways`).
    #[arg(long)]
    fleet_config: Option<PathBuf>,
    /// Stop after this many seconds (default: run until Ctrl-C or SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
}

/// A channel that receives once on SIGINT or SIGTERM, or after `duration` s.
fn stop_signal(duration: Option<f64>) -> Result<mpsc::Receiver<&'static str>> {
    let (tx, rx) = mpsc::channel();
    let signal = tx.clone();
    ctrlc::set_handler(move || {
        let _sent = signal.send("signal");
    })
    .context("installing the SIGINT/SIGTERM handler")?;
    if let Some(d) = duration {
        if !(d.is_finite() && d >= 0.0) {
            return Err(anyhow!("--duration {d}: give a number of seconds, at least 0"));
        }
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(d));
            let _sent = tx.send("duration");
        });
    }
    Ok(rx)
}

fn init_logging() {
    zenoh::init_log_from_env_or("warn");
}

/// `stairway node`.
pub fn node(args: &NodeArgs) -> Result<()> {
    init_logging();
    let robot = RobotProfile::load(&args.robot)?;
    let id = args.robot_id.clone().unwrap_or_else(|| robot.name.clone());
    let mut options = NodeOptions::new(&id, robot);
    options.namespace = args.namespace.clone();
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
    options.mapper = crate::run_cmd::mapper_config(args.mapper_config.as_deref())?;
    let stop = stop_signal(args.duration)?;
    let session = args.zenoh.args().open()?;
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

/// `stairway fleet`.
pub fn fleet(args: &FleetArgs) -> Result<()> {
    init_logging();
    let config = match &args.fleet_config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            toml::from_str(&text).with_context(|| format!("{}: not a fleet config", p.display()))?
        }
        None => FleetConfig::default(),
    };
    let stop = stop_signal(args.duration)?;
    let session = args.zenoh.args().open()?;
    let service = FleetService::start(session, config)?;
    eprintln!("stairway fleet: merging stairway/*/stairways into stairway/fleet/ (Ctrl-C stops)");
    let _stopped = stop.recv();
    let state = service.shutdown()?;
    println!(
        "stairway fleet: stopped. {} updates from {} robots, {} stairways, refused {:?}",
        state.updates,
        state.robots.len(),
        state.stairways.len(),
        state.refused
    );
    Ok(())
}

/// `stairway run RECORDING --publish`: plays the recording into Zenoh.
pub fn publish(input: &std::path::Path, zenoh: &ZenohFlags, rate: f64, namespace: Option<String>) -> Result<()> {
    init_logging();
    if !(rate.is_finite() && rate >= 0.0) {
        return Err(anyhow!("--rate {rate}: give a speed factor, at least 0 (0: as fast as possible)"));
    }
    let session = zenoh.args().open()?;
    let options = PlayOptions { rate, namespace, ..PlayOptions::default() };
    let result = play(&session, input, &options);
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
