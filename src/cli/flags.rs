//! What the commands share: the building and robot files, the mapper's
//! config, progress bars, and the Zenoh and TLS flags.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use stairway::live::rmw_zenoh::Distro;
use stairway::live::ros_link::{RosMode, RosOptions};
use stairway::live::session::{TlsFiles, ZenohArgs};
use stairway_costmap::RobotProfile;
use stairway_plugin::MapperConfig;
use stairway_sim::building::{self, Building};

/// Reads a building file, or the one building file in a folder.
pub fn load_building(path: &Path) -> Result<Building> {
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

/// The profiles shipped in `maps/robots/`, built into the binary for runs outside the repository.
const SHIPPED: [(&str, &str); 5] = [
    ("humanoid.toml", include_str!("../../maps/robots/humanoid.toml")),
    ("packbot.toml", include_str!("../../maps/robots/packbot.toml")),
    ("spot.toml", include_str!("../../maps/robots/spot.toml")),
    ("turtlebot.toml", include_str!("../../maps/robots/turtlebot.toml")),
    ("wheelchair.toml", include_str!("../../maps/robots/wheelchair.toml")),
];

/// The robots of `--robot`, or every profile in `maps/robots/` (the shipped
/// ones, built in, when there is no such folder here).
pub fn robots(paths: &[PathBuf]) -> Result<Vec<RobotProfile>> {
    if paths.is_empty() {
        let dir = Path::new("maps/robots");
        if dir.is_dir() {
            return Ok(RobotProfile::load_dir(dir)?);
        }
        return SHIPPED.iter().map(|(name, text)| Ok(RobotProfile::parse(text, Path::new(name))?)).collect();
    }
    paths.iter().map(|p| Ok(RobotProfile::load(p)?)).collect()
}

/// Reads a mapper config file, unknown keys refused.
pub fn mapper_config(path: Option<&Path>) -> Result<MapperConfig> {
    config_file(path, "mapper")
}

/// Reads the TOML config file at `path` (the defaults without one), naming
/// the file and `what` config it is not when it does not parse.
pub fn config_file<T: serde::de::DeserializeOwned + Default>(path: Option<&Path>, what: &str) -> Result<T> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    toml::from_str(&text).with_context(|| format!("{}: not a {what} config", path.display()))
}

/// A progress bar of `len` frames.
pub fn progress_bar(len: usize) -> ProgressBar {
    progress_bar_with(len, "{bar:40} {pos}/{len} frames {per_sec} eta {eta}")
}

/// A progress bar of `len` steps, drawn by `indicatif`'s `template`.
pub fn progress_bar_with(len: usize, template: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()));
    bar
}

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
    pub fn files(&self) -> Option<TlsFiles> {
        match (&self.tls_ca, &self.tls_cert, &self.tls_key) {
            (Some(ca), Some(cert), Some(key)) => {
                Some(TlsFiles { ca: ca.clone(), cert: cert.clone(), key: key.clone() })
            }
            _ => None,
        }
    }
}

impl ZenohFlags {
    pub fn args(&self) -> ZenohArgs {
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

/// How the ROS 2 topics meet Zenoh (`stairway node`, `stairway run --publish`).
#[derive(clap::Args, Clone, Debug)]
pub struct RosFlags {
    /// `bridge`: the keys of zenoh-bridge-ros2dds; `rmw_zenoh`: ROS 2's own Zenoh middleware
    /// (keys with type hashes, liveliness tokens, attachments), with no bridge.
    #[arg(long = "ros", id = "ros", default_value = "bridge", value_parser = clap::value_parser!(RosMode))]
    pub ros_mode: RosMode,
    /// ROS_DOMAIN_ID of the rmw_zenoh keys (default: the environment's ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub domain_id: Option<u32>,
    /// The type hashes the rmw_zenoh keys carry: jazzy (and later) or humble.
    #[arg(long, default_value = "jazzy", value_parser = clap::value_parser!(Distro))]
    pub ros_distro: Distro,
    /// The node's name in the ROS graph (default: `stairway`, and `stairway_player` for
    /// `run --publish`).
    #[arg(long)]
    pub node_name: Option<String>,
    /// The namespace of the robot's topics and of the outputs (`/bot1`).
    #[arg(long)]
    pub namespace: Option<String>,
}

impl RosFlags {
    /// The options, `ROS_DOMAIN_ID` read when `--domain-id` is not given,
    /// and the node named `default_name` when `--node-name` is not.
    pub fn options(&self, default_name: &str) -> Result<RosOptions> {
        let domain_id = match (self.domain_id, std::env::var("ROS_DOMAIN_ID")) {
            (Some(d), _) => d,
            (None, Ok(v)) if !v.trim().is_empty() => {
                v.trim().parse().map_err(|_| anyhow!("ROS_DOMAIN_ID={v:?}: give a whole number"))?
            }
            _ => 0,
        };
        Ok(RosOptions {
            mode: self.ros_mode,
            domain_id,
            distro: self.ros_distro,
            node_name: self.node_name.clone().unwrap_or_else(|| default_name.to_owned()),
            namespace: self.namespace.clone(),
        })
    }

    /// The session's arguments: rmw_zenoh's own defaults (a peer that
    /// connects to the router at `tcp/localhost:7447`) when rmw_zenoh mode
    /// is given no endpoint and no config.
    pub fn session(&self, zenoh: &ZenohFlags) -> ZenohArgs {
        let mut args = zenoh.args();
        let bare = args.config.is_none() && args.connect.is_empty() && args.listen.is_empty();
        if self.ros_mode == RosMode::RmwZenoh && bare {
            args.connect.push(RMW_ZENOH_ROUTER.to_owned());
        }
        args
    }
}

/// Where rmw_zenoh's sessions find their router by default.
pub const RMW_ZENOH_ROUTER: &str = "tcp/localhost:7447";

/// A channel that receives once on SIGINT or SIGTERM, or after `duration` s.
pub fn stop_signal(duration: Option<f64>) -> Result<mpsc::Receiver<&'static str>> {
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

/// Logs to standard error, at `RUST_LOG`'s levels, else warnings only. (Zenoh's
/// own `init_log_from_env_or` writes to standard output, where `--json` goes.)
pub fn init_logging() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn"));
    // A second call finds the logger set and changes nothing.
    let _already = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
