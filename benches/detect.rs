#![allow(missing_docs)]
//! Detector speed (issue 3): Algorithm 1 on simulated 640 x 480 Kinect frames
//! of the paper trial Building 1 Front, one thread, cycling over 60 frames of
//! the sweep (with and without stairs in view).

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use stairway::sim::{SimConfig, SimScratch, Simulation};
use stairway_plugin::{DetectorConfig, StairEdgeDetector};

fn detect(c: &mut Criterion) {
    let building = stairway::building::load(Path::new("maps/paper-trials/building1-front.toml")).expect("trial");
    let sim = Simulation::new(&building, SimConfig { max_frames: Some(600), ..SimConfig::default() }).expect("sim");
    let mut scratch = SimScratch::default();
    let frames: Vec<_> = (0..sim.len()).step_by(10).filter_map(|k| sim.frame(k, &mut scratch)).collect();
    let camera = sim.config().camera;
    let mut detector = StairEdgeDetector::new(DetectorConfig::default()).expect("config");
    let ups: Vec<_> = frames.iter().map(|f| f.map_from_camera.rotation.inverse() * nalgebra::Vector3::z()).collect();
    let hits = frames
        .iter()
        .zip(&ups)
        .filter(|(f, up)| detector.detect(&f.depth, &camera, Some(**up)).ok().flatten().is_some())
        .count();
    eprintln!("{} frames, {hits} with a stairway", frames.len());
    let mut k = 0;
    c.bench_function("detector 640x480 (Alg. 1), building1-front sweep", |b| {
        b.iter(|| {
            k = (k + 1) % frames.len();
            detector.detect(&frames[k].depth, &camera, Some(ups[k])).ok().flatten().map(|o| o.lines.len())
        })
    });
}

criterion_group!(benches, detect);
criterion_main!(benches);
