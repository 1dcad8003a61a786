//! Times the detector alone in a way that a shared, noisy machine disturbs
//! little, to compare two builds: Algorithm 1 over 150 simulated frames of
//! the Building 1 Front sweep (every 6th of 900, held in memory), one
//! thread, ROUNDS times (default 10), keeping each frame's fastest time; it
//! prints the median and the mean of those. Interference from other jobs
//! only ever adds time, so the per-frame minimum is the figure that repeats
//! from run to run (within about 3 % here, against 10-30 % for one pass).
//! `stairway detect --bench` gives the figure a user sees: each frame once,
//! after its decoding.
//!
//! Run: `cargo run --release --example detector_speed [ROUNDS]`

use std::path::Path;
use std::time::Instant;

use stairway_plugin::{DetectorConfig, StairEdgeDetector};
use stairway_sim::{SimConfig, SimScratch, Simulation};

fn main() -> anyhow::Result<()> {
    let rounds: usize = match std::env::args().nth(1) {
        Some(a) => a.parse().map_err(|_| anyhow::anyhow!("ROUNDS: {a:?} is not a whole number"))?,
        None => 10,
    };
    let building = stairway_sim::building::load(Path::new("maps/paper-trials/building1-front.toml"))?;
    let sim = Simulation::new(&building, SimConfig { max_frames: Some(900), ..SimConfig::default() })?;
    let mut scratch = SimScratch::default();
    let frames: Vec<_> = (0..sim.len()).step_by(6).filter_map(|k| sim.frame(k, &mut scratch)).collect();
    let camera = sim.config().camera;
    let ups: Vec<_> = frames.iter().map(|f| f.map_from_camera.rotation.inverse() * nalgebra::Vector3::z()).collect();
    let mut detector = StairEdgeDetector::new(DetectorConfig::default())?;
    println!(
        "detector alone on {} frames of Building 1 Front, {rounds} rounds, the fastest of each frame",
        frames.len()
    );
    let mut fastest = vec![f64::INFINITY; frames.len()];
    let mut detections = 0;
    for round in 0..rounds.max(1) {
        for ((frame, up), best) in frames.iter().zip(&ups).zip(&mut fastest) {
            let started = Instant::now();
            let found = detector.detect(&frame.depth, &camera, Some(*up))?.is_some();
            *best = best.min(started.elapsed().as_secs_f64() * 1e3);
            detections += usize::from(found && round == 0);
        }
    }
    fastest.sort_by(f64::total_cmp);
    let mean = fastest.iter().sum::<f64>() / fastest.len().max(1) as f64;
    let median = fastest.get(fastest.len() / 2).copied().unwrap_or(0.0);
    println!("{detections} frames with a stairway; per frame: median {median:.3} ms, mean {mean:.3} ms");
    Ok(())
}
