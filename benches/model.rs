#![allow(missing_docs)]
//! Modeler speed: one refit (Algorithm 2: outlier removal, RANSAC,
//! cross-section clusters, lattice fit) of a 100 000-voxel aggregate, one thread.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use stairway_plugin::model::{fit_model, voxel::VoxelGrid};
use stairway_plugin::ModelConfig;

/// Edge points of a 14-step flight, 2 m wide, each edge a 6 x 6 cm bundle
/// of points, plus 1 % scattered outliers: about 100 000 occupied 1 cm voxels.
fn aggregate() -> VoxelGrid {
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let mut grid = VoxelGrid::new(0.01);
    let (h, d) = (0.18, 0.28);
    let mut points = Vec::new();
    for n in 0..14 {
        for _ in 0..60_000 {
            let (s, z) =
                (n as f64 * d + rng.random_range(-0.03..0.03), (n + 1) as f64 * h + rng.random_range(-0.03..0.03));
            points.push(Point3::new(s + 3.0, rng.random_range(-1.0..1.0), z));
        }
    }
    for _ in 0..5000 {
        points.push(Point3::new(rng.random_range(2.0..7.0), rng.random_range(-2.0..2.0), rng.random_range(0.0..3.0)));
    }
    grid.insert(points);
    grid
}

fn refit(c: &mut Criterion) {
    let grid = aggregate();
    let config = ModelConfig::default();
    let model = fit_model(&grid, 0.0, &config, 1).expect("a model");
    eprintln!(
        "{} voxels: h {:.4} d {:.4} W {:.3} ({} edges)",
        grid.len(),
        model.step_height_m,
        model.step_depth_m,
        model.width_m(),
        model.edges_m.len()
    );
    c.bench_function(&format!("refit of a {}-voxel aggregate", grid.len()), |b| {
        b.iter(|| fit_model(&grid, 0.0, &config, 1))
    });
}

criterion_group!(benches, refit);
criterion_main!(benches);
