//! A subscriber printing every robot's stairways, in the style of zenoh's
//! `z_sub`: it listens to `stairway/*/stairways` (each node's report
//! array) and `stairway/fleet/stairways` (the fleet map) and prints one
//! line per stairway per update.
//!
//! Run: `cargo run --release --example z_sub_stairways -- [-e tcp/127.0.0.1:7447] [--seconds 30]`

use std::time::Duration;

use stairway::live::schema::{FleetStairway, StairwayReport};
use stairway::live::session::ZenohArgs;
use zenoh::Wait;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let connect: Vec<String> = flag("-e").into_iter().collect();
    let seconds: f64 = flag("--seconds").map_or(Ok(30.0), |s| s.parse())?;
    let session = ZenohArgs { connect, no_multicast: flag("-e").is_some(), ..ZenohArgs::default() }.open()?;
    println!("Subscribing to stairway/*/stairways for {seconds} s...");
    let subscriber = session.declare_subscriber("stairway/*/stairways").wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    let deadline = std::time::Instant::now() + Duration::from_secs_f64(seconds);
    while let Ok(Some(sample)) = subscriber.recv_deadline(deadline) {
        let key = sample.key_expr().as_str().to_owned();
        let bytes = sample.payload().to_bytes();
        if key == "stairway/fleet/stairways" {
            match serde_json::from_slice::<Vec<FleetStairway>>(&bytes) {
                Ok(list) => {
                    for s in list {
                        let robots: Vec<&str> = s.robots.iter().map(|c| c.robot_id.as_str()).collect();
                        println!(
                            "[{key}] fleet stairway {}: h {:.3} m, d {:.3} m, pitch {:.1} deg, seen by {}",
                            s.model.id,
                            s.model.step_height_m,
                            s.model.step_depth_m,
                            s.model.pitch_deg,
                            robots.join(", ")
                        );
                    }
                }
                Err(e) => println!("[{key}] not a fleet stairway array: {e}"),
            }
            continue;
        }
        match serde_json::from_slice::<Vec<StairwayReport>>(&bytes) {
            Ok(list) if list.is_empty() => println!("[{key}] no stairway yet"),
            Ok(list) => {
                for s in list {
                    println!(
                        "[{key}] stairway {}: {} observations, h {:.3} m, d {:.3} m, W {:.2} m, pitch {:.1} deg",
                        s.id, s.observations, s.step_height_m, s.step_depth_m, s.size_m.width, s.pitch_deg
                    );
                }
            }
            Err(e) => println!("[{key}] not a stairway array: {e}"),
        }
    }
    session.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
