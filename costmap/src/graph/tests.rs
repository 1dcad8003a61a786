use petgraph::visit::EdgeRef;
use proptest::prelude::*;
use stairway_plugin::{GridGeometry, StdErrors};

use super::*;

fn floor(cols: usize, rows: usize, elevation_m: f64, cells: Vec<Occupancy>) -> OccupancyGrid {
    let geometry = GridGeometry { origin_m: [0.0, 0.0], resolution_m: 0.5, cols, rows };
    OccupancyGrid { geometry, elevation_m, cells }
}

fn portal(bottom_floor: usize, top_floor: usize, from: [f64; 2], to: [f64; 2], h: f64) -> Portal {
    Portal {
        stairway: bottom_floor * 10 + top_floor,
        name: None,
        bottom_floor: Some(bottom_floor),
        top_floor: Some(top_floor),
        bottom_m: [from[0], from[1], 0.0],
        top_m: [to[0], to[1], 3.0],
        step_height_m: h,
        step_depth_m: 0.28,
        width_m: 1.0,
        pitch_deg: (h / 0.28f64).atan().to_degrees(),
        step_count: 15,
        std_error: StdErrors { step_height_m: 0.0, step_depth_m: 0.0, width_m: 0.0, pitch_deg: 0.0 },
        seen: stairway_plugin::Seen::WHOLE,
    }
}

fn robot(max_step_height_m: f64, may_descend: bool) -> RobotProfile {
    RobotProfile {
        max_step_height_m,
        max_pitch_deg: 45.0,
        may_descend,
        length_m: 0.2,
        width_m: 0.2,
        inflation_radius_m: 0.6,
        ..RobotProfile::default()
    }
}

/// petgraph's own Dijkstra over the same graph and costs.
fn reference_cost(planner: &FloorPlanner, s: usize, t: usize) -> f64 {
    let costs = petgraph::algo::dijkstra(&planner.graph, NodeIndex::new(s), Some(NodeIndex::new(t)), |e| {
        planner.edge_cost(e.source().index(), e.target().index(), *e.weight()).unwrap_or(f64::INFINITY)
    });
    costs.get(&NodeIndex::new(t)).copied().unwrap_or(f64::INFINITY)
}

fn random_case() -> impl Strategy<Value = (Vec<OccupancyGrid>, Vec<Portal>, RobotProfile, [usize; 4])> {
    (2usize..4, 5usize..14, 5usize..14, any::<u64>()).prop_map(|(floors, cols, rows, seed)| {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let grids: Vec<OccupancyGrid> = (0..floors)
            .map(|f| {
                let cells = (0..cols * rows)
                    .map(|_| match rng.random_range(0..10) {
                        0 | 1 => Occupancy::Occupied,
                        2 => Occupancy::Unknown,
                        _ => Occupancy::Free,
                    })
                    .collect();
                floor(cols, rows, 3.0 * f as f64, cells)
            })
            .collect();
        let xy = |rng: &mut rand_pcg::Pcg64| {
            [rng.random_range(0.0..cols as f64 * 0.5), rng.random_range(0.0..rows as f64 * 0.5)]
        };
        let portals = (0..rng.random_range(1..6))
            .map(|_| {
                let a = rng.random_range(0..floors - 1);
                let b = rng.random_range(a + 1..floors);
                let h = rng.random_range(0.10..0.25);
                portal(a, b, xy(&mut rng), xy(&mut rng), h)
            })
            .collect();
        let ends = [
            rng.random_range(0..floors),
            rng.random_range(0..cols * rows),
            rng.random_range(0..floors),
            rng.random_range(0..cols * rows),
        ];
        (grids, portals, robot(0.2, rng.random_bool(0.5)), ends)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn astar_costs_what_dijkstra_costs((grids, portals, robot, ends) in random_case()) {
        let geometry = grids[0].geometry;
        let mut planner = FloorPlanner::new(grids, portals, robot, VerdictConfig::default()).unwrap();
        let start = Waypoint { floor: ends[0], xy_m: geometry.center_of(geometry.cell_at(ends[1])) };
        let goal = Waypoint { floor: ends[2], xy_m: geometry.center_of(geometry.cell_at(ends[3])) };
        let (Ok(a), Ok(d)) = (planner.plan(start, goal), planner.plan_dijkstra(start, goal)) else {
            return Ok(());
        };
        let s = planner.node_of("start", start).unwrap();
        let t = planner.node_of("goal", goal).unwrap();
        let reference = reference_cost(&planner, s, t);
        prop_assert_eq!(a.reachable, reference.is_finite());
        prop_assert_eq!(d.reachable, reference.is_finite());
        if a.reachable {
            prop_assert!((a.cost - reference).abs() < 1e-9, "A* {} vs petgraph Dijkstra {}", a.cost, reference);
            prop_assert!((d.cost - reference).abs() < 1e-9);
            prop_assert!(a.expanded <= d.expanded);
            prop_assert_eq!(a.path.first().map(|w| w.floor), Some(start.floor));
            prop_assert_eq!(a.path.last().map(|w| w.floor), Some(goal.floor));
        }
    }
}

fn two_floors() -> (Vec<OccupancyGrid>, Portal) {
    let free = |e| floor(20, 10, e, vec![Occupancy::Free; 200]);
    (vec![free(0.0), free(3.0)], portal(0, 1, [2.0, 2.5], [8.0, 2.5], 0.15))
}

#[test]
fn a_refit_across_the_limit_flips_the_plan_in_place() {
    let (grids, p) = two_floors();
    let mut planner = FloorPlanner::new(grids, vec![p.clone()], robot(0.2, true), VerdictConfig::default()).unwrap();
    let (start, goal) = (Waypoint { floor: 0, xy_m: [1.0, 1.0] }, Waypoint { floor: 1, xy_m: [9.0, 4.0] });
    let edges = planner.size().1;
    assert!(planner.plan(start, goal).unwrap().reachable);
    planner.update_portal(0, Portal { step_height_m: 0.21, ..p.clone() });
    let refused = planner.plan(start, goal).unwrap();
    assert!(!refused.reachable);
    assert!(refused.reasons[0].contains("step height 0.210 m exceeds 0.200 m"), "{:?}", refused.reasons);
    assert_eq!(planner.size().1, edges - 2, "only the portal's two edges went");
    planner.update_portal(0, p);
    let plan = planner.plan(start, goal).unwrap();
    assert!(plan.reachable && plan.stairways.len() == 1 && plan.stairways[0].up);
    assert_eq!(planner.size().1, edges);
}

#[test]
fn a_robot_that_may_not_descend_gets_no_way_down() {
    let (grids, p) = two_floors();
    let mut planner = FloorPlanner::new(grids, vec![p], robot(0.2, false), VerdictConfig::default()).unwrap();
    let (low, high) = (Waypoint { floor: 0, xy_m: [1.0, 1.0] }, Waypoint { floor: 1, xy_m: [9.0, 4.0] });
    assert!(planner.plan(low, high).unwrap().reachable);
    assert!(!planner.plan(high, low).unwrap().reachable);
    planner.set_robot(robot(0.2, true));
    let down = planner.plan(high, low).unwrap();
    assert!(down.reachable && !down.stairways[0].up);
}

#[test]
fn bad_queries_are_errors_not_panics() {
    let (grids, p) = two_floors();
    let mut planner = FloorPlanner::new(grids, vec![p], robot(0.2, true), VerdictConfig::default()).unwrap();
    let ok = Waypoint { floor: 0, xy_m: [1.0, 1.0] };
    assert!(matches!(planner.plan(ok, Waypoint { floor: 5, xy_m: [1.0, 1.0] }), Err(PlanError::NoFloor { .. })));
    assert!(matches!(planner.plan(ok, Waypoint { floor: 1, xy_m: [99.0, 1.0] }), Err(PlanError::Outside { .. })));
    assert!(matches!(planner.plan(ok, Waypoint { floor: 1, xy_m: [f64::NAN, 1.0] }), Err(PlanError::Outside { .. })));
    let bad = floor(3, 3, 0.0, vec![Occupancy::Free; 4]);
    assert!(FloorPlanner::new(vec![bad], vec![], robot(0.2, true), VerdictConfig::default()).is_err());
}

#[test]
fn frontiers_and_an_unexplored_floor_compete_by_cost() {
    let mut cells = vec![Occupancy::Free; 200];
    for c in cells.iter_mut().skip(180) {
        *c = Occupancy::Unknown;
    }
    let mut p = portal(0, 1, [2.0, 1.0], [8.0, 1.0], 0.15);
    p.top_floor = None;
    let explore = |cells: Vec<Occupancy>| {
        let grids = vec![floor(20, 10, 0.0, cells)];
        FloorPlanner::new(grids, vec![p.clone()], robot(0.2, true), VerdictConfig::default()).unwrap()
    };
    let mut planner = explore(cells);
    let fronts = planner.frontiers(1);
    assert_eq!(fronts.len(), 1);
    assert_eq!(fronts[0].cells, 20);
    let from = Waypoint { floor: 0, xy_m: [1.5, 0.6] };
    // The frontier is 3.5 m of floor away; the climb alone costs over 20.
    let near = planner.next_goal(from, 1).unwrap().unwrap();
    assert!(matches!(near.target, crate::frontier::FrontierTarget::Cells(_)), "{near:?}");
    assert!((near.cost - 3.5).abs() < 1e-9 && near.plan.reachable);
    // With the floor fully known, the unexplored floor above is what is left.
    let mut planner = explore(vec![Occupancy::Free; 200]);
    let up = planner.next_goal(from, 1).unwrap().unwrap();
    assert!(matches!(up.target, crate::frontier::FrontierTarget::UnexploredFloor { .. }), "{up:?}");
    let climb = planner.portals()[0].verdict.cost.unwrap();
    assert!((up.cost - (up.plan.cost + climb)).abs() < 1e-9);
    assert_eq!(up.stairway.map(|s| s.portal), Some(0));
}

#[test]
fn the_view_tour_sees_every_reachable_cell_of_both_floors_and_none_beyond() {
    // Two 10 x 5 m floors joined by a flight; on the lower one a wall with no gap cuts off a
    // room at x > 8 m, which no tour can reach.
    let mut low = vec![Occupancy::Free; 200];
    for row in 0..10 {
        low[row * 20 + 15] = Occupancy::Occupied;
    }
    let grids = vec![floor(20, 10, 0.0, low), floor(20, 10, 3.0, vec![Occupancy::Free; 200])];
    let p = portal(0, 1, [2.0, 2.5], [6.0, 2.5], 0.15);
    let mut planner = FloorPlanner::new(grids, vec![p], robot(0.2, true), VerdictConfig::default()).unwrap();
    let start = Waypoint { floor: 0, xy_m: [1.0, 1.0] };
    let radius = 2.0;
    let tour = planner.view_tour(start, radius).unwrap();
    let reachable = planner.reachable(start).unwrap();
    assert!(tour.iter().any(|w| w.floor == 1) && tour.iter().any(|w| w.floor == 0), "{tour:?}");
    for (f, reach) in reachable.iter().enumerate() {
        let g = planner.grid(f).unwrap().geometry;
        let cells: Vec<[f64; 2]> = (0..g.len()).filter(|&i| reach[i]).map(|i| g.center_of(g.cell_at(i))).collect();
        let seen = cells
            .iter()
            .filter(|c| tour.iter().any(|w| w.floor == f && (w.xy_m[0] - c[0]).hypot(w.xy_m[1] - c[1]) <= radius))
            .count();
        assert!(seen as f64 >= 0.95 * cells.len() as f64, "floor {f}: {seen} of {}", cells.len());
    }
    // Every stop is a reachable cell; none lies past the wall.
    for w in &tour {
        let g = planner.grid(w.floor).unwrap().geometry;
        assert!(reachable[w.floor][g.index(g.cell_of(w.xy_m).unwrap())], "{w:?}");
        assert!(w.floor == 1 || w.xy_m[0] < 7.5, "{w:?}");
    }
    // Nearest first: the lower floor is finished before the climb, the upper one after it.
    let climbs = tour.windows(2).filter(|p| p[0].floor != p[1].floor).count();
    assert_eq!(climbs, 1, "{tour:?}");
}

#[test]
fn a_robot_that_may_descend_goes_to_look_over_a_drop_no_flight_explains() {
    use crate::explore::{ExploreConfig, ExploreTarget, Explorer};
    // A known 10 x 5 m floor whose last 2 m fall away 40 cm: no frontier is left.
    let mut cells = vec![Occupancy::Free; 200];
    for row in 0..10 {
        for col in 16..20 {
            cells[row * 20 + col] = Occupancy::Drop(40);
        }
    }
    let grids = || vec![floor(20, 10, 0.0, cells.clone())];
    let from = Waypoint { floor: 0, xy_m: [1.0, 2.5] };
    let next = |planner: &mut FloorPlanner, explorer: &mut Explorer| explorer.next(planner, from).unwrap();

    let mut planner = FloorPlanner::new(grids(), vec![], robot(0.2, true), VerdictConfig::default()).unwrap();
    let mut explorer = Explorer::new(ExploreConfig::default());
    // The edge runs the floor's 5 m (4.5 m between its end cells' centres): five looks, each
    // over a piece of it, and then it is done.
    let mut looks = 0;
    while let Some(goal) = next(&mut planner, &mut explorer) {
        let ExploreTarget::Overlook { length_m } = goal.target else { panic!("{goal:?}") };
        assert!(length_m <= crate::explore::OVERLOOK_SPAN_M, "a piece of {length_m} m");
        assert!((goal.goal.xy_m[0] - 7.75).abs() < 1e-9 && goal.plan.reachable, "{goal:?}");
        assert!(goal.look_at_m[0] > 7.5, "it looks towards the drop: {goal:?}");
        explorer.tried(&goal);
        looks += 1;
        assert!(looks <= 5, "{goal:?}");
    }
    assert_eq!(looks, 5);

    // A robot that never descends has no reason to look.
    let mut planner = FloorPlanner::new(grids(), vec![], robot(0.2, false), VerdictConfig::default()).unwrap();
    assert_eq!(next(&mut planner, &mut Explorer::new(ExploreConfig::default())), None);

    // A flight whose head is the middle of that edge explains the drop there: the pieces
    // within a metre of it get no look, the floor below is a goal, and the edge's far ends,
    // which that flight does not explain, are looked over.
    let mut down = portal(0, 0, [9.5, 2.5], [7.8, 2.5], 0.15);
    down.bottom_floor = None;
    (down.bottom_m[2], down.top_m[2]) = (-3.0, 0.0);
    let mut planner = FloorPlanner::new(grids(), vec![down], robot(0.2, true), VerdictConfig::default()).unwrap();
    let mut explorer = Explorer::new(ExploreConfig::default());
    let mut looked = Vec::new();
    let goal = loop {
        let goal = next(&mut planner, &mut explorer).expect("the floor below");
        let ExploreTarget::Overlook { .. } = goal.target else { break goal };
        assert!((goal.look_at_m[1] - 2.5).abs() > 1.0, "a look beside the flight: {goal:?}");
        explorer.tried(&goal);
        looked.push(goal.look_at_m);
        assert!(looked.len() <= 2, "{looked:?}");
    };
    assert!(matches!(goal.target, ExploreTarget::NewFloor { up: false, .. }), "{goal:?}");
}

#[test]
fn an_unseen_lip_between_the_floor_and_a_drop_still_makes_its_edge() {
    use crate::explore::{ExploreConfig, ExploreTarget, Explorer};
    // As above, but the floor's last 0.5 m before the drop was never seen: its cells are
    // unknown. That strip is no wider than the lip, so the edge is still worth a look
    // down, and it is worth more than the strip as a frontier.
    let mut cells = vec![Occupancy::Free; 200];
    for row in 0..10 {
        cells[row * 20 + 15] = Occupancy::Unknown;
        for col in 16..20 {
            cells[row * 20 + col] = Occupancy::Drop(40);
        }
    }
    let fine = |cells: Vec<Occupancy>| {
        let mut grid = floor(20, 10, 0.0, cells);
        grid.geometry.resolution_m = crate::frontier::OVERLOOK_LIP_M;
        grid
    };
    let edges = crate::frontier::drop_edges(&fine(cells.clone()), 0, 1);
    assert_eq!(edges.iter().map(|e| e.cells).sum::<usize>(), 10, "{edges:?}");
    // Two unknown cells are wider than the lip: the free cells are a frontier only.
    let mut wide = cells.clone();
    (0..10).for_each(|row| wide[row * 20 + 14] = Occupancy::Unknown);
    assert!(crate::frontier::drop_edges(&fine(wide), 0, 1).is_empty());

    let from = Waypoint { floor: 0, xy_m: [0.3, 0.75] };
    let mut planner = FloorPlanner::new(vec![fine(cells)], vec![], robot(0.1, true), VerdictConfig::default()).unwrap();
    let mut explorer = Explorer::new(ExploreConfig::default());
    // The edge is 1.5 m long: a look at each of its two pieces, then the strip's frontier.
    for _ in 0..2 {
        let goal = explorer.next(&mut planner, from).unwrap().expect("a goal");
        assert!(matches!(goal.target, ExploreTarget::Overlook { .. }), "{goal:?}");
        explorer.tried(&goal);
    }
    let goal = explorer.next(&mut planner, from).unwrap().expect("the strip's frontier");
    assert!(matches!(goal.target, ExploreTarget::Frontier { .. }), "{goal:?}");
}

#[test]
fn a_drop_too_deep_to_step_down_is_looked_over_from_where_the_body_clears_it() {
    use crate::explore::{ExploreConfig, ExploreTarget, Explorer};
    // A known 6 x 3 m floor in 5 cm cells whose last metre falls away 51 cm (a doorway over
    // three steps down), for a Spot-sized body (inscribed radius 0.25 m, steps up to 0.30 m).
    // The drop is a cliff to it: every cell beside the drop is impassable to its centre, so
    // the goal is the cheapest cell within reach of the edge that it may stand on.
    let geometry = GridGeometry { origin_m: [0.0, 0.0], resolution_m: 0.05, cols: 120, rows: 60 };
    let cells =
        (0..geometry.len()).map(|i| if i % 120 >= 100 { Occupancy::Drop(51) } else { Occupancy::Free }).collect();
    let grid = OccupancyGrid { geometry, elevation_m: 0.0, cells };
    let spot = RobotProfile { length_m: 1.1, width_m: 0.5, ..robot(0.3, true) };
    let mut planner = FloorPlanner::new(vec![grid], vec![], spot, VerdictConfig::default()).unwrap();
    let from = Waypoint { floor: 0, xy_m: [1.0, 1.5] };
    let goal = Explorer::new(ExploreConfig::default()).next(&mut planner, from).unwrap().expect("a look over the edge");
    assert!(matches!(goal.target, ExploreTarget::Overlook { .. }) && goal.plan.reachable, "{goal:?}");
    // The edge's cells are centred at x 4.975 m; the drop starts at 5.0.
    let short_m = 5.0 - goal.goal.xy_m[0];
    assert!((0.25..=0.25 + 0.1 + 0.025).contains(&short_m), "{short_m:.3} m short of the drop: {goal:?}");
}

/// A 10 x 5 m floor known but for its first and last columns, so with two frontiers at its west
/// and its east ends, and a robot nearer the east one.
fn two_frontiers() -> (FloorPlanner, Waypoint) {
    let mut cells = vec![Occupancy::Free; 200];
    for row in 0..10 {
        cells[row * 20] = Occupancy::Unknown;
        cells[row * 20 + 19] = Occupancy::Unknown;
    }
    let planner =
        FloorPlanner::new(vec![floor(20, 10, 0.0, cells)], vec![], robot(0.2, false), VerdictConfig::default())
            .unwrap();
    (planner, Waypoint { floor: 0, xy_m: [7.0, 2.5] })
}

#[test]
fn a_frontier_outside_the_area_to_explore_is_no_goal() {
    use crate::explore::{ExploreConfig, Explorer};
    // Bounded to the floor's west half, only the west frontier is a goal; bounded to a strip
    // that leaves fewer cells of either than a frontier needs, none is.
    let (mut planner, from) = two_frontiers();
    let bounded = |area_m| Explorer::new(ExploreConfig { area_m: Some(area_m), ..ExploreConfig::default() });
    let west = bounded([0.0, 0.0, 5.0, 5.0]).next(&mut planner, from).unwrap().expect("the west frontier");
    assert!(west.goal.xy_m[0] < 2.0, "{west:?}");
    assert_eq!(bounded([0.0, 0.0, 10.0, 1.0]).next(&mut planner, from).unwrap(), None);
    let east = Explorer::new(ExploreConfig::default()).next(&mut planner, from).unwrap().expect("a frontier");
    assert!(east.goal.xy_m[0] > 8.0, "unbounded, the nearer: {east:?}");
}

#[test]
fn a_goal_another_robot_has_claimed_is_left_to_it_while_another_is_left() {
    use crate::explore::{ExploreConfig, ExploreTarget, Explorer};
    let (mut planner, from) = two_frontiers();
    let mut explorer = Explorer::new(ExploreConfig::default());
    let east = explorer.next(&mut planner, from).unwrap().expect("a frontier");
    assert!(matches!(east.target, ExploreTarget::Frontier { .. }) && east.goal.xy_m[0] > 8.0, "{east:?}");
    // Another robot goes east: this one goes west.
    explorer.set_claims(vec![Waypoint { floor: 0, xy_m: [9.5, 2.0] }]);
    let west = explorer.next(&mut planner, from).unwrap().expect("a frontier");
    assert!(west.goal.xy_m[0] < 2.0, "{west:?}");
    // A claim on another floor is no claim here.
    explorer.set_claims(vec![Waypoint { floor: 1, xy_m: [9.5, 2.0] }]);
    assert_eq!(explorer.next(&mut planner, from).unwrap().map(|g| g.goal), Some(east.goal));
    // Both claimed: the best of them, as if neither were.
    explorer.set_claims(vec![Waypoint { floor: 0, xy_m: [9.5, 2.0] }, Waypoint { floor: 0, xy_m: [0.5, 2.5] }]);
    assert_eq!(explorer.next(&mut planner, from).unwrap().map(|g| g.goal), Some(east.goal));
}

#[test]
fn a_robot_whose_floor_another_robot_explores_turns_sooner_to_a_floor_no_one_does() {
    use crate::explore::{ExploreConfig, ExploreTarget, Explorer};
    // A 20 x 5 m floor known but for an 8 m strip along its north edge (a frontier worth
    // 8 m), and 4 m from the robot the foot of a flight to a floor no one has mapped (worth
    // 20 m, less the climb's cost: 4.2 here, less than the frontier's 6.5 alone).
    let mut cells = vec![Occupancy::Free; 400];
    for col in 20..36 {
        cells[9 * 40 + col] = Occupancy::Unknown;
    }
    let mut up = portal(0, 1, [18.0, 1.0], [18.0, 4.0], 0.15);
    up.top_floor = None;
    let grids = vec![floor(40, 10, 0.0, cells)];
    let mut planner = FloorPlanner::new(grids, vec![up], robot(0.2, false), VerdictConfig::default()).unwrap();
    let from = Waypoint { floor: 0, xy_m: [14.0, 1.0] };
    let mut explorer = Explorer::new(ExploreConfig::default());
    let alone = explorer.next(&mut planner, from).unwrap().expect("a goal");
    assert!(matches!(alone.target, ExploreTarget::Frontier { .. }), "alone, the frontier: {alone:?}");
    // Another robot goes for a goal at the floor's far west end, away from the frontier and
    // the flight: the frontier's worth is shared (4 m, 2.5 less its way), the floor above is worth more.
    explorer.set_claims(vec![Waypoint { floor: 0, xy_m: [0.5, 0.5] }]);
    let shared = explorer.next(&mut planner, from).unwrap().expect("a goal");
    assert!(matches!(shared.target, ExploreTarget::NewFloor { up: true, .. }), "shared, the new floor: {shared:?}");
    // Another robot goes for the flight's foot: the floor beyond is its to explore, and this one
    // keeps to the frontier.
    let foot = vec![Waypoint { floor: 0, xy_m: [18.0, 1.0] }];
    explorer.set_claims(foot.clone());
    explorer.set_crossings(foot.clone());
    let beyond = explorer.next(&mut planner, from).unwrap().expect("a goal");
    assert!(matches!(beyond.target, ExploreTarget::Frontier { .. }), "the frontier: {beyond:?}");
    // Which it has to itself: a robot leaving the floor maps none of it.
    assert!((beyond.utility - alone.utility).abs() < 1e-9, "{beyond:?} against {alone:?}");
    // A robot that only stands at the foot (to look at the flight it may not climb) takes
    // nothing of the floor beyond: this one climbs.
    explorer.set_crossings(Vec::new());
    let climb = explorer.next(&mut planner, from).unwrap().expect("a goal");
    assert!(matches!(climb.target, ExploreTarget::NewFloor { up: true, .. }), "the new floor: {climb:?}");
}

#[test]
fn looks_at_a_flight_from_its_foot_do_not_use_up_the_tries_to_climb_it() {
    use crate::explore::{ExploreConfig, ExploreGoal, ExploreTarget, Explorer};
    // A fully known 20 x 5 m floor and a flight from it to a floor no one has mapped, its
    // head not seen: a look at it and the climb both go to its foot.
    let mut up = portal(0, 1, [18.0, 1.0], [18.0, 4.0], 0.15);
    up.top_floor = None;
    up.seen.head = false;
    let up_id = up.stairway;
    let grids = vec![floor(40, 10, 0.0, vec![Occupancy::Free; 400])];
    let mut planner = FloorPlanner::new(grids, vec![up], robot(0.2, false), VerdictConfig::default()).unwrap();
    let from = Waypoint { floor: 0, xy_m: [14.0, 1.0] };
    let config = ExploreConfig { new_floor_gain_m: 5.0, ..ExploreConfig::default() };
    let mut explorer = Explorer::new(config.clone());
    let look = explorer.next(&mut planner, from).unwrap().expect("a goal");
    assert!(matches!(look.target, ExploreTarget::Inspect { .. }), "first a look: {look:?}");
    // The look was tried as often as gives a place up (the robot stopped short, say).
    for _ in 0..config.give_up_after {
        explorer.tried(&look);
    }
    assert!(explorer.given_up(&look.goal) && !explorer.crossing_given_up(up_id, true));
    let climb = explorer.next(&mut planner, from).unwrap().expect("the climb is still offered");
    assert!(matches!(climb.target, ExploreTarget::NewFloor { up: true, .. }), "{climb:?}");
    assert!((climb.goal.xy_m[0] - look.goal.xy_m[0]).hypot(climb.goal.xy_m[1] - look.goal.xy_m[1]) < 0.75);
    // Tries to cross it give the crossing up, wherever its foot was then, and then nothing
    // is left.
    for k in 0..config.give_up_after {
        let moved = Waypoint { floor: 0, xy_m: [climb.goal.xy_m[0] + k as f64, climb.goal.xy_m[1]] };
        explorer.tried(&ExploreGoal { goal: moved, ..climb.clone() });
    }
    assert!(explorer.crossing_given_up(up_id, true) && !explorer.crossing_given_up(up_id, false));
    assert_eq!(explorer.next(&mut planner, from).unwrap(), None);
    // A crossing that led nowhere is given up at once.
    let mut explorer = Explorer::new(config);
    explorer.led_nowhere(up_id, true);
    let goal = explorer.next(&mut planner, from).unwrap().expect("a look");
    assert!(matches!(goal.target, ExploreTarget::Inspect { .. }), "{goal:?}");
}

#[test]
fn a_long_drop_edge_is_looked_down_at_piece_by_piece() {
    use crate::explore::{ExploreConfig, ExploreTarget, Explorer};
    // A drop along the east side of a floor 3 m long (60 rows of 5 cm): one edge, three pieces.
    let (cols, rows) = (20, 60);
    let mut cells = vec![Occupancy::Free; cols * rows];
    for row in 0..rows {
        for col in 16..cols {
            cells[row * cols + col] = Occupancy::Drop(40);
        }
    }
    let mut grid = floor(cols, rows, 0.0, cells);
    grid.geometry.resolution_m = 0.05;
    let g = grid.geometry;
    let edges = crate::frontier::drop_edges(&grid, 0, 1);
    assert_eq!(edges.len(), 1, "{edges:?}");
    let pieces = edges[0].pieces(g, crate::explore::OVERLOOK_SPAN_M);
    assert_eq!(pieces.len(), 3, "{pieces:?}");
    assert_eq!(pieces.iter().map(|p| p.cells).sum::<usize>(), edges[0].cells);
    for p in &pieces {
        let ys: Vec<f64> = p.indices.iter().map(|&i| g.center_of(g.cell_at(i))[1]).collect();
        let (lo, hi) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| (a.min(y), b.max(y)));
        assert!(hi - lo <= crate::explore::OVERLOOK_SPAN_M, "a piece {lo}..{hi} m");
        assert!((p.centroid_m[1] - (lo + hi) / 2.0).abs() < 0.03, "{p:?}");
    }
    // The explorer looks at one piece, then at another, not at the same one twice.
    let mut planner = FloorPlanner::new(vec![grid], vec![], robot(0.1, true), VerdictConfig::default()).unwrap();
    let mut explorer = Explorer::new(ExploreConfig::default());
    let from = Waypoint { floor: 0, xy_m: [0.3, 1.5] };
    let mut looked = Vec::new();
    while let Some(goal) = explorer.next(&mut planner, from).unwrap() {
        if !matches!(goal.target, ExploreTarget::Overlook { .. }) || looked.len() > 3 {
            break;
        }
        explorer.tried(&goal);
        looked.push(goal.look_at_m);
    }
    assert_eq!(looked.len(), 3, "{looked:?}");
    for (k, a) in looked.iter().enumerate() {
        for b in &looked[k + 1..] {
            assert!((a[1] - b[1]).abs() > 0.5, "{looked:?}");
        }
    }
}
