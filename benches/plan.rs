#![allow(missing_docs)]
//! Planner speed: 10 floors of 200 x 200 cells (400,000 nodes)
//! joined by 20 portals; an A* query from a corner of the ground floor to
//! the far corner of the top floor; one portal re-cost (new parameters,
//! same place) and one portal move (a refit that shifts the flight).

use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use stairway_costmap::{FloorPlanner, RobotProfile, VerdictConfig, Waypoint};
use stairway_plugin::{CellIndex, GridGeometry, Occupancy, OccupancyGrid, Portal, StdErrors};

const SIDE: usize = 200;
const RES: f64 = 0.1;

/// A floor split by three walls along y (at x = 5, 10 and 15 m), each
/// with two doorways at random places.
fn floor(rng: &mut Pcg64Mcg, level: usize) -> OccupancyGrid {
    let g = GridGeometry { origin_m: [0.0, 0.0], resolution_m: RES, cols: SIDE, rows: SIDE };
    let mut grid =
        OccupancyGrid { geometry: g, elevation_m: 3.0 * level as f64, cells: vec![Occupancy::Free; g.len()] };
    for col in [50, 100, 150] {
        let doors: Vec<usize> = (0..2).map(|_| rng.random_range(10..190)).collect();
        for row in (0..SIDE).filter(|r| doors.iter().all(|d| r.abs_diff(*d) > 6)) {
            grid.set(CellIndex { col, row }, Occupancy::Occupied);
        }
    }
    grid
}

fn portal(id: usize, floor: usize, rng: &mut Pcg64Mcg) -> Portal {
    let (x, y) = (rng.random_range(2.0..12.0), rng.random_range(2.0..18.0));
    Portal {
        stairway: id,
        name: None,
        bottom_floor: Some(floor),
        top_floor: Some(floor + 1),
        bottom_m: [x, y, 3.0 * floor as f64],
        top_m: [x + 4.5, y, 3.0 * (floor + 1) as f64],
        step_height_m: 0.18,
        step_depth_m: 0.28,
        width_m: 1.2,
        pitch_deg: 32.7,
        step_count: 17,
        std_error: StdErrors { step_height_m: 0.002, step_depth_m: 0.003, width_m: 0.02, pitch_deg: 0.3 },
        seen: stairway_plugin::Seen::WHOLE,
    }
}

fn planner() -> FloorPlanner {
    let mut rng = Pcg64Mcg::seed_from_u64(11);
    let floors: Vec<OccupancyGrid> = (0..10).map(|f| floor(&mut rng, f)).collect();
    // Two portals between each pair of consecutive floors, and two more.
    let mut portals: Vec<Portal> = (0..18).map(|i| portal(i, i / 2, &mut rng)).collect();
    portals.extend((18..20).map(|i| portal(i, rng.random_range(0..9), &mut rng)));
    let robot = RobotProfile {
        max_step_height_m: 0.30,
        max_pitch_deg: 40.0,
        min_width_m: 0.6,
        min_step_depth_m: 0.2,
        length_m: 0.4,
        width_m: 0.4,
        ..RobotProfile::default()
    };
    FloorPlanner::new(floors, portals, robot, VerdictConfig::default()).expect("valid floors")
}

fn bench(c: &mut Criterion) {
    let mut p = planner();
    let (nodes, edges) = p.size();
    let start = Waypoint { floor: 0, xy_m: [0.55, 0.55] };
    let goal = Waypoint { floor: 9, xy_m: [19.45, 19.45] };
    let plan = p.plan(start, goal).expect("valid query");
    println!(
        "{nodes} nodes, {edges} edges; plan reachable {}, {:.1} m, {} floor changes, {} nodes expanded",
        plan.reachable,
        plan.length_m,
        plan.floor_changes(),
        plan.expanded
    );
    assert!(plan.reachable, "{:?}", plan.reasons);
    c.bench_function("plan_astar_10_floors_400k_nodes", |b| b.iter(|| p.plan(start, goal).expect("valid query")));
    let original = p.portals()[7].portal.clone();
    let mut flip = false;
    c.bench_function("plan_portal_recost", |b| {
        b.iter(|| {
            flip = !flip;
            let h = if flip { 0.19 } else { 0.18 };
            p.update_portal(7, Portal { step_height_m: h, ..original.clone() })
        })
    });
    // A refit that moves the flight by 30 cm: its landings move, so the two
    // cost fields of its floors are recomputed too.
    c.bench_function("plan_portal_move", |b| {
        b.iter(|| {
            flip = !flip;
            let dx = if flip { 0.3 } else { 0.0 };
            let shift = |p: [f64; 3]| [p[0] + dx, p[1], p[2]];
            let moved = Portal { bottom_m: shift(original.bottom_m), top_m: shift(original.top_m), ..original.clone() };
            p.update_portal(7, moved)
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
