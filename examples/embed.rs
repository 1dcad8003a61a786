//! The plugin embedded in a Rust mapping stack, with no Zenoh, no files
//! and no ROS: feed depth frames with their intrinsics and camera poses,
//! read back the stairways, their portals between floors, and a robot's
//! verdict on each. Here the frames come from the simulator driving up to
//! the office's main stairway; a real stack passes its own camera's
//! frames and its localisation's poses the same way.
//!
//! Run: `cargo run --release --example embed`

use std::path::Path;

use stairway_costmap::{judge, RobotProfile, VerdictConfig};
use stairway_plugin::{MapperConfig, StairwayMapper};
use stairway_sim::{SimConfig, SimScratch, Simulation};

fn main() -> anyhow::Result<()> {
    println!("Simulating a depth camera driving up to the office's main stairway...");
    let building = stairway_sim::building::load(Path::new("maps/two-floor-office/building.toml"))?;
    let config = SimConfig { route: Some("lobby-approach".into()), ..SimConfig::default() };
    let sim = Simulation::new(&building, config)?;
    let camera = sim.config().camera;

    // The plugin's whole API: a mapper, fed frame by frame.
    let mut mapper = StairwayMapper::new(MapperConfig::default())?;
    let mut scratch = SimScratch::default();
    let mut detections = 0;
    for k in 0..sim.len() {
        let Some(frame) = sim.frame(k, &mut scratch) else { continue };
        // depth image (metres), pinhole intrinsics, map_from_camera (optical frame)
        let outcome = mapper.feed(&frame.depth, &camera, &frame.map_from_camera)?;
        detections += usize::from(outcome.detected);
    }
    mapper.finish();
    println!("Fed {} frames; Algorithm 1 saw a stairway in {detections}.", sim.len());

    let spot = RobotProfile::load(Path::new("maps/robots/spot.toml"))?;
    let portals = mapper.portals();
    for m in mapper.stairways() {
        println!(
            "stairway {}: {} observations, step height {:.3} m, depth {:.3} m, width {:.2} m, pitch {:.1} deg, foot at ({:.2}, {:.2}, {:.2})",
            m.id, m.observations, m.step_height_m, m.step_depth_m, m.size_m.width, m.pitch_deg, m.bottom_m[0], m.bottom_m[1], m.bottom_m[2]
        );
        match portals.iter().find(|p| p.stairway == m.id) {
            Some(p) => {
                let v = judge(&spot, p, &VerdictConfig::default());
                let floor =
                    |f: Option<usize>| f.map_or_else(|| "an unexplored floor".to_owned(), |t| format!("floor {t}"));
                let (from, to) = (floor(p.bottom_floor), floor(p.top_floor));
                let why = if v.ok { "may climb it".to_owned() } else { format!("may not: {}", v.reasons.join("; ")) };
                println!("  portal from {from} to {to}; {}: {why}", spot.name);
            }
            None => println!("  rests on no mapped floor yet"),
        }
    }
    let truth = building.stairs.iter().find(|s| s.name == "main").map(|s| (s.rise_m, s.run_m));
    if let Some((rise, run)) = truth {
        println!("Ground truth of the main stairway: step height {rise:.3} m, depth {run:.3} m.");
    }
    Ok(())
}
