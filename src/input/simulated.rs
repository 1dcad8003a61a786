//! A simulated sweep as pipeline input: the bundled office's frames with
//! their true poses, which the demo and the tests run through the pipeline.

use anyhow::Result;
use stairway_sim::building::Building;
use stairway_sim::{SimConfig, SimScratch, Simulation};

use super::{FrameSkip, InputFrame};

/// Every third frame of the 30 Hz sweep: a robot's 10 Hz depth stream.
const STRIDE: usize = 3;

/// The office's frames: its ground-floor sweep, then the upper floor's tour
/// (the robot carried upstairs in between), then the way back down to the
/// main stairway's head ([`way_down`]), with their true poses in `map`.
pub fn office_frames(building: &Building) -> Result<(Vec<Simulation>, usize)> {
    let upper = SimConfig { floor: Some("upper".into()), route: Some("upper-tour".into()), ..SimConfig::default() };
    let sims = Simulation::sequence(building, vec![SimConfig::default(), upper, way_down()])?;
    let count = sims.iter().map(|s| s.len().div_ceil(STRIDE)).sum();
    Ok((sims, count))
}

/// The office's last leg: the upper floor's `main-down` route to the main
/// stairway's head, the camera pitched 35 deg down to see down the flight,
/// creeping at 0.15 m/s: the treads below show only from the last 0.3 m
/// before the head.
pub fn way_down() -> SimConfig {
    let mut config = SimConfig { floor: Some("upper".into()), route: Some("main-down".into()), ..SimConfig::default() };
    config.mount.tilt_deg = 35.0;
    config.trajectory.speed_m_s = 0.15;
    config
}

/// The frames of [`office_frames`]'s simulations, every third, with their true poses.
pub fn office_input(sims: &[Simulation]) -> impl Iterator<Item = Result<InputFrame, FrameSkip>> + '_ {
    sims.iter().flat_map(|sim| {
        let mut scratch = SimScratch::default();
        let camera = sim.config().camera;
        (0..sim.len()).step_by(STRIDE).filter_map(move |k| {
            let f = sim.frame(k, &mut scratch)?;
            Some(Ok(InputFrame { stamp_s: f.stamp_s, depth: f.depth, camera, pose: Some(f.map_from_camera) }))
        })
    })
}
