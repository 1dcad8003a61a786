#![allow(missing_docs)]
//! Simulator speed: one 640 x 480 frame of the two-floor office (about 300
//! boxes), ray cast alone and with the full Kinect noise model, one core.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use stairway_plugin::DepthImage;
use stairway_sim::render::IdealFrame;
use stairway_sim::{SimConfig, SimScratch, Simulation};

fn office() -> Simulation {
    let building = stairway_sim::building::load(Path::new("maps/two-floor-office/building.toml")).expect("office");
    Simulation::new(&building, SimConfig { max_frames: Some(600), ..SimConfig::default() }).expect("sim")
}

fn render(c: &mut Criterion) {
    let sim = office();
    let camera = sim.config().camera;
    let (poses, _) = sim.base_poses();
    let mount = sim.base_from_camera();
    let mut ideal = IdealFrame::default();
    let mut k = 0;
    c.bench_function(&format!("ray cast 640x480, {} boxes", sim.renderer().box_count()), |b| {
        b.iter(|| {
            k = (k + 37) % poses.len();
            sim.renderer().render(&camera, &(poses[k].isometry() * mount), &mut ideal);
        })
    });
    let mut depth = DepthImage::empty(camera.width, camera.height);
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    c.bench_function("kinect noise model 640x480", |b| {
        b.iter(|| sim.config().noise.apply(&ideal, &camera, &mut rng, &mut depth))
    });
    let mut scratch = SimScratch::default();
    c.bench_function("simulated frame 640x480 (ray cast + noise)", |b| {
        b.iter(|| {
            k = (k + 37) % poses.len();
            sim.frame(k, &mut scratch)
        })
    });
}

criterion_group!(benches, render);
criterion_main!(benches);
