//! The `stairway` command line: one module per command, and [`flags`],
//! what they share.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::{Parser, Subcommand};

mod demo;
mod detect;
mod eval;
mod explore;
mod flags;
mod fleet;
mod node;
mod octomap;
mod plan;
mod run;
mod sim;

/// Stairway: finds, models and plans over ascending stairways in depth
/// imagery. With no command, runs the demo on the bundled two-floor office.
#[derive(Parser)]
#[command(version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Runs the whole pipeline over a recording: detect, track, model, map, anchor, judge.
    Run(run::RunArgs),
    /// Simulates a depth-camera recording of a building (TUM RGB-D layout).
    Sim(sim::SimArgs),
    /// Runs the stair edge detector (Algorithm 1) alone over a recording.
    Detect(detect::DetectArgs),
    /// The paper's evaluation (Table I, Fig. 5): `paper-trials`, or a simulated recording with `truth.json`.
    Eval(eval::EvalArgs),
    /// Looks into OctoMap files (`.bt`, `.ot`).
    #[command(subcommand)]
    Octomap(octomap::OctomapCommand),
    /// Plans a path across floors for one robot on a building's surveyed maps.
    Plan(plan::PlanArgs),
    /// Explores a simulated building in closed loop, one robot or a fleet over Zenoh, on the pipeline's own maps.
    Explore(explore::ExploreArgs),
    /// Runs the plugin live on a robot's ROS 2 traffic over Zenoh.
    Node(node::NodeArgs),
    /// Merges the stairways of every robot on Zenoh into one fleet map.
    Fleet(fleet::FleetArgs),
    /// Runs the demo: simulates the bundled two-floor office.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
    },
}

/// Parses the command line and runs the command.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    if !matches!(cli.command, Some(Command::Node(_) | Command::Fleet(_) | Command::Run(_))) {
        quit_on_closed_stdout();
    }
    match cli.command {
        Some(Command::Sim(args)) => sim::run(&args),
        Some(Command::Detect(args)) => detect::run(&args),
        Some(Command::Eval(args)) => eval::run(&args),
        Some(Command::Plan(args)) => plan::run(&args),
        Some(Command::Explore(args)) => explore::run(&args),
        Some(Command::Node(args)) => node::node(&args),
        Some(Command::Fleet(args)) => fleet::fleet(&args),
        Some(Command::Run(args)) => run::run(&args),
        Some(Command::Octomap(command)) => octomap::run(&command),
        Some(Command::Demo { out }) => demo::run(&out),
        None => demo::run(Path::new("out/demo")),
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Clap's own checks of every command's flags (unique names, valid defaults), which
    /// otherwise only run when a command is parsed.
    #[test]
    fn every_command_line_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn node_takes_the_ros_flags_beside_the_zenoh_ones() {
        let cli = Cli::try_parse_from([
            "stairway",
            "node",
            "--robot",
            "r.toml",
            "--ros",
            "rmw_zenoh",
            "--domain-id",
            "7",
            "--ros-distro",
            "humble",
            "--node-name",
            "stairs",
            "--namespace",
            "/bot1",
            "--mode",
            "peer",
        ])
        .expect("parses");
        assert!(matches!(cli.command, Some(Command::Node(_))));
        assert!(Cli::try_parse_from(["stairway", "node", "--robot", "r.toml", "--ros", "dds"]).is_err());
    }
}
