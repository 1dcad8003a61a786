#![allow(missing_docs)]
//! Detector speed: Algorithm 1 on simulated 640 x 480 Kinect frames
//! of the paper trial Building 1 Front, one thread, over 60 frames of the
//! sweep (with and without stairs in view). Two figures: the mean time per
//! frame (cycling over the frames), and the median frame's time (each
//! sample times every frame of the sweep once and gives their median), the
//! statistic of the 1 ms target and of `stairway detect --bench`: with each
//! frame read cold from memory, and just written (copied into place before
//! it is timed), as a live pipeline hands it over.

use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use stairway_plugin::{DetectorConfig, StairEdgeDetector};
use stairway_sim::{SimConfig, SimScratch, Simulation};

fn detect(c: &mut Criterion) {
    let building = stairway_sim::building::load(Path::new("maps/paper-trials/building1-front.toml")).expect("trial");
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
    // Each frame as it lies in memory (read cold), or just copied into place untimed, as a
    // camera driver or a decoder leaves the frame it hands over (read from the cache).
    let mut times = Vec::with_capacity(frames.len());
    let mut fresh = frames[0].depth.clone();
    for (name, copied) in [("median frame", false), ("median frame, just written", true)] {
        c.bench_function(&format!("detector 640x480 (Alg. 1), building1-front sweep, {name}"), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    times.clear();
                    for (frame, up) in frames.iter().zip(&ups) {
                        let depth = if copied {
                            fresh.clone_from(&frame.depth);
                            &fresh
                        } else {
                            &frame.depth
                        };
                        let started = Instant::now();
                        std::hint::black_box(detector.detect(depth, &camera, Some(*up)).ok().flatten());
                        times.push(started.elapsed());
                    }
                    times.sort();
                    total += times[times.len() / 2];
                }
                total
            })
        });
    }
}

criterion_group!(benches, detect);
criterion_main!(benches);
