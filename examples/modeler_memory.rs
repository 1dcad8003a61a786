//! Feeds 10,000 observations of one simulated stairway to the tracker and
//! prints, every 1,000, the aggregate's voxel count and the process's peak
//! memory ("memory stays flat"). Both level off: a voxel holds one
//! running mean however many points fall in it, and a voxel that no
//! observation has hit for `prune_after_observations` (100) observations
//! per point it holds is pruned at the next refit, so the strays of each
//! frame do not pile up. The 10,000 are the detections of 400 simulated
//! frames fed over and over, each time with fresh 1 cm Gaussian noise on
//! every point, as new frames of the same flight would bring.
//!
//! Run: `cargo run --release --example modeler_memory`

use std::path::Path;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64Mcg;
use stairway_plugin::{DetectorConfig, ModelConfig, StairEdgeDetector, StairwayTracker};
use stairway_sim::{SimConfig, SimScratch, Simulation};

/// Peak resident memory of this process \[KiB\], from /proc (Linux).
fn peak_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() -> anyhow::Result<()> {
    println!("Simulating Building 1 Front and detecting its stair edges in 400 frames...");
    let building = stairway_sim::building::load(Path::new("maps/paper-trials/building1-front.toml"))?;
    let sim = Simulation::new(&building, SimConfig { max_frames: Some(400), ..SimConfig::default() })?;
    let mut detector = StairEdgeDetector::new(DetectorConfig::default())?;
    let mut scratch = SimScratch::default();
    let mut observed = Vec::new();
    for k in 0..sim.len() {
        let Some(frame) = sim.frame(k, &mut scratch) else { break };
        let up = frame.map_from_camera.rotation.inverse() * Vector3::z();
        if let Some(o) = detector.detect(&frame.depth, &sim.config().camera, Some(up))? {
            observed.push((o, frame.odom_from_camera));
        }
    }
    anyhow::ensure!(!observed.is_empty(), "no detection in the simulated frames");
    println!("{} observations; feeding 10,000 of them (cycling) to the tracker:", observed.len());
    let mut tracker = StairwayTracker::new(ModelConfig::default())?;
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let noise = Normal::new(0.0, 0.01)?;
    for n in 1..=10_000 {
        let (o, pose) = &observed[n % observed.len()];
        let mut o = o.clone();
        for p in o.points_in_camera.iter_mut() {
            *p += Vector3::new(noise.sample(&mut rng), noise.sample(&mut rng), noise.sample(&mut rng));
        }
        tracker.observe(&o, pose, sim.floor_z());
        if n % 1000 == 0 {
            let voxels: usize = tracker.tracked().iter().map(|s| s.grid().len()).sum();
            let peak = peak_kib().map_or("unknown".to_string(), |k| format!("{:.1} MiB", k as f64 / 1024.0));
            println!(
                "{n:6} observations: {voxels:7} voxels in {} stairway(s), peak memory {peak}",
                tracker.tracked().len()
            );
        }
    }
    Ok(())
}
