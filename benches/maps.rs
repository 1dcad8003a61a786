#![allow(missing_docs)]
//! Map update speed: one simulated 640 x 480 Kinect frame of the
//! two-floor office into the OctoMap tree (the default `OctreeConfig`:
//! every 6th pixel each way, one ray per leaf, rays to 4.5 m, as
//! `octomap_server` gets a voxel-filtered cloud) and into the elevation grid
//! (every 4th pixel), one thread, cycling over 40 frames of the sweep into
//! maps that already hold them.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use stairway_plugin::{ElevationConfig, ElevationMap, GridGeometry, OctreeConfig, OctreeMap};
use stairway_sim::{SimConfig, SimScratch, Simulation};

fn maps(c: &mut Criterion) {
    let building = stairway_sim::building::load(Path::new("maps/two-floor-office/building.toml")).expect("office");
    let sim = Simulation::new(&building, SimConfig::default()).expect("sim");
    let mut scratch = SimScratch::default();
    let frames: Vec<_> = (0..sim.len()).step_by(sim.len() / 40).filter_map(|k| sim.frame(k, &mut scratch)).collect();
    let camera = sim.config().camera;
    let mut octree = OctreeMap::new(OctreeConfig::default()).expect("config");
    let grid = GridGeometry::covering([-1.0, -1.0, 25.0, 15.0], 0.05);
    let mut elevation = ElevationMap::new(grid, ElevationConfig::default());
    for f in &frames {
        octree.insert_depth(&f.depth, &camera, &f.map_from_camera).expect("insert");
        elevation.fuse(&f.depth, &camera, &f.map_from_camera);
    }
    eprintln!(
        "{} frames; octree {} leaves, {:.1} MB",
        frames.len(),
        octree.tree().leaf_count(),
        octree.tree().memory_bytes() as f64 / 1e6
    );
    let mut k = 0;
    c.bench_function("octree insert 640x480 frame (stride 6, a ray per leaf, 4.5 m)", |b| {
        b.iter(|| {
            k = (k + 1) % frames.len();
            octree.insert_depth(&frames[k].depth, &camera, &frames[k].map_from_camera).expect("insert")
        })
    });
    c.bench_function("elevation fuse 640x480 frame (stride 4)", |b| {
        b.iter(|| {
            k = (k + 1) % frames.len();
            elevation.fuse(&frames[k].depth, &camera, &frames[k].map_from_camera)
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = maps
}
criterion_main!(benches);
