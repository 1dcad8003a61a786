//! `stairway fleet`: merges every robot's stairways into one fleet map.

use std::path::PathBuf;

use anyhow::Result;
use stairway::live::fleet::{FleetConfig, FleetService};

use super::flags::{init_logging, stop_signal, ZenohFlags};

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

/// `stairway fleet`.
pub fn fleet(args: &FleetArgs) -> Result<()> {
    init_logging();
    let config: FleetConfig = super::flags::config_file(args.fleet_config.as_deref(), "fleet")?;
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
