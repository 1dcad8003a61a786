//! A publisher of recorded depth, in the style of zenoh's `z_pub`: it
//! plays a rosbag2 folder or MCAP file into Zenoh, each topic on its key
//! (the topic without its leading slash), at the recorded speed. Without
//! a recording it first simulates one (the office's lobby approach).
//! Start `stairway node --robot maps/robots/spot.toml` and
//! `cargo run --example z_sub_stairways` beside it to see stairways appear.
//!
//! Run: `cargo run --release --example z_pub_depth -- [RECORDING] [-e tcp/127.0.0.1:7447]`

use std::path::PathBuf;

use stairway::live::player::{play, PlayOptions};
use stairway::live::ros_link::{RosLink, RosOptions};
use stairway::live::session::ZenohArgs;
use stairway_sim::{SimConfig, Simulation};
use zenoh::Wait;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let connect: Vec<String> = flag("-e").into_iter().collect();
    let recording = match args.first().filter(|a| !a.starts_with('-')) {
        Some(path) => PathBuf::from(path),
        None => {
            let dir = std::env::temp_dir().join("stairway-z-pub-lobby");
            println!("No recording given: simulating the office's lobby approach into {}...", dir.display());
            let building = stairway_sim::building::load(std::path::Path::new("maps/two-floor-office/building.toml"))?;
            let sim =
                Simulation::new(&building, SimConfig { route: Some("lobby-approach".into()), ..SimConfig::default() })?;
            stairway::output::sim_recording::write_rosbag(&sim, &building, &dir, &mut |_, _| {})
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            dir
        }
    };
    let session = ZenohArgs { connect, no_multicast: flag("-e").is_some(), ..ZenohArgs::default() }.open()?;
    println!("Playing {} into Zenoh (waiting up to 10 s for a depth subscriber)...", recording.display());
    let link = RosLink::new(&session, RosOptions { node_name: "z_pub_depth".into(), ..RosOptions::default() })?;
    let report = play(&link.blocking(), &recording, &PlayOptions::default())?;
    let mut keys: Vec<_> = report.by_key.into_iter().collect();
    keys.sort();
    for (key, n) in keys {
        println!("put {n} messages on {key}");
    }
    println!("{} depth images in {:.1} s", report.images, report.seconds);
    session.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
