//! The coarse multi-floor graph: one node per floor, one directed edge per
//! usable portal direction, costed by the robot's verdict. It answers
//! "which floors can this robot reach, and over which stairways" before
//! any floor is mapped cell by cell (a stairway learnt from the fleet, on
//! a floor this robot has never seen, becomes an edge to a new floor).

use petgraph::algo::dijkstra;
use petgraph::graph::{DiGraph, NodeIndex};
use petgraph::visit::EdgeRef;
use stairway_plugin::Portal;

use crate::verdict::Verdict;

/// A portal as an edge between floor elevations, one way or both.
#[derive(Clone, Debug, PartialEq)]
pub struct FloorLink {
    /// The caller's index of the portal.
    pub portal: usize,
    /// Elevation of its foot \[m\].
    pub bottom_z: f64,
    /// Elevation of its head \[m\].
    pub top_z: f64,
    /// Cost of going up it; `None` where the robot may not.
    pub up_cost: Option<f64>,
    /// Cost of going down it; `None` where the robot may not.
    pub down_cost: Option<f64>,
}

impl FloorLink {
    /// The link of a portal by the robot's verdicts on going `up` and
    /// `down` it; `None` when both refuse it. A flight the robot may only
    /// descend (steeper up than its climbing limit, or learnt from above)
    /// is a link down alone.
    pub fn of(index: usize, portal: &Portal, up: &Verdict, down: &Verdict) -> Option<Self> {
        let cost = |v: &Verdict| v.cost.filter(|_| v.ok);
        let (up_cost, down_cost) = (cost(up), cost(down));
        (up_cost.is_some() || down_cost.is_some()).then(|| Self {
            portal: index,
            bottom_z: portal.bottom_m[2],
            top_z: portal.top_m[2],
            up_cost,
            down_cost,
        })
    }
}

/// Floors and the portals between them.
#[derive(Clone, Debug, Default)]
pub struct FloorGraph {
    graph: DiGraph<f64, (usize, f64)>,
}

impl FloorGraph {
    /// The graph of `floors_m` (known floor elevations) and `links`; a
    /// link end more than `merge_m` from every floor adds a floor there.
    pub fn new(floors_m: &[f64], links: &[FloorLink], merge_m: f64) -> Self {
        let mut graph = DiGraph::new();
        for &z in floors_m {
            graph.add_node(z);
        }
        let node = |graph: &mut DiGraph<f64, (usize, f64)>, z: f64| {
            let near = graph.node_indices().find(|&n| (graph[n] - z).abs() <= merge_m);
            near.unwrap_or_else(|| graph.add_node(z))
        };
        for l in links {
            let (a, b) = (node(&mut graph, l.bottom_z), node(&mut graph, l.top_z));
            if a == b {
                continue;
            }
            if let Some(cost) = l.up_cost {
                graph.add_edge(a, b, (l.portal, cost));
            }
            if let Some(cost) = l.down_cost {
                graph.add_edge(b, a, (l.portal, cost));
            }
        }
        Self { graph }
    }

    /// Every floor's elevation, in node order (the known floors first).
    pub fn floors_m(&self) -> Vec<f64> {
        self.graph.node_indices().map(|n| self.graph[n]).collect()
    }

    /// The floor nearest elevation `z`.
    pub fn floor_at(&self, z: f64) -> Option<usize> {
        self.graph
            .node_indices()
            .min_by(|a, b| (self.graph[*a] - z).abs().total_cmp(&(self.graph[*b] - z).abs()))
            .map(NodeIndex::index)
    }

    /// The cheapest cost to reach each floor from `from` (by floor index;
    /// `None` where unreachable).
    pub fn costs_from(&self, from: usize) -> Vec<Option<f64>> {
        let mut out = vec![None; self.graph.node_count()];
        if from >= out.len() {
            return out;
        }
        for (n, c) in dijkstra(&self.graph, NodeIndex::new(from), None, |e| e.weight().1) {
            out[n.index()] = Some(c);
        }
        out
    }

    /// The portals of the cheapest route from floor `from` to floor `to`, in order.
    pub fn route(&self, from: usize, to: usize) -> Option<Vec<usize>> {
        let n = self.graph.node_count();
        if from >= n || to >= n {
            return None;
        }
        let costs = self.costs_from(from);
        costs[to]?;
        let mut path = Vec::new();
        let mut at = NodeIndex::new(to);
        while at.index() != from {
            let edge = self
                .graph
                .edges_directed(at, petgraph::Direction::Incoming)
                .filter_map(|e| Some((e, costs[e.source().index()]?)))
                .find(|(e, c)| (c + e.weight().1 - costs[at.index()].unwrap_or(f64::NAN)).abs() < 1e-9)?;
            path.push(edge.0.weight().0);
            at = edge.0.source();
        }
        path.reverse();
        Some(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link(portal: usize, a: f64, b: f64, cost: f64, descend: bool) -> FloorLink {
        FloorLink { portal, bottom_z: a, top_z: b, up_cost: Some(cost), down_cost: descend.then_some(cost) }
    }

    #[test]
    fn routes_take_the_cheapest_stairways_and_new_floors_appear() {
        // Floors 0 and 3.5 known; a portal from the fleet reaches 7.0.
        let links = [link(0, 0.0, 3.5, 10.0, true), link(1, 0.05, 3.45, 4.0, false), link(2, 3.5, 7.0, 5.0, false)];
        let g = FloorGraph::new(&[0.0, 3.5], &links, 0.25);
        assert_eq!(g.floors_m(), vec![0.0, 3.5, 7.0]);
        assert_eq!(g.route(0, 2), Some(vec![1, 2]));
        assert_eq!(g.costs_from(0), vec![Some(0.0), Some(4.0), Some(9.0)]);
        // Down only where the robot may descend.
        assert_eq!(g.route(1, 0), Some(vec![0]));
        assert_eq!(g.route(2, 0), None);
        assert_eq!(g.floor_at(3.3), Some(1));
    }

    #[test]
    fn a_flight_the_robot_may_only_descend_links_its_floors_downward_alone() {
        use crate::{judge, judge_descent, RobotProfile, VerdictConfig};
        // A 40 deg flight from 0 to 3.0 m: over a climbing limit of 35 deg, within a
        // descending one of 45 deg.
        let portal = Portal {
            stairway: 0,
            name: None,
            bottom_floor: Some(0),
            top_floor: Some(1),
            bottom_m: [0.0, 0.0, 0.0],
            top_m: [3.34, 0.0, 3.0],
            step_height_m: 0.2,
            step_depth_m: 0.238,
            width_m: 1.0,
            pitch_deg: 40.0,
            step_count: 15,
            std_error: stairway_plugin::StdErrors {
                step_height_m: 0.002,
                step_depth_m: 0.002,
                width_m: 0.01,
                pitch_deg: 0.2,
            },
            seen: stairway_plugin::Seen::WHOLE,
        };
        let robot = RobotProfile {
            max_step_height_m: 0.3,
            max_pitch_deg: 35.0,
            min_width_m: 0.6,
            min_step_depth_m: 0.2,
            may_descend: true,
            max_descent_pitch_deg: Some(45.0),
            ..RobotProfile::default()
        };
        let config = VerdictConfig::default();
        let (up, down) = (judge(&robot, &portal, &config), judge_descent(&robot, &portal, &config));
        assert!(!up.ok && down.ok, "up {:?}, down {:?}", up.reasons, down.reasons);
        let link = FloorLink::of(0, &portal, &up, &down).expect("a link down");
        assert_eq!(link.up_cost, None);
        let g = FloorGraph::new(&[0.0, 3.0], &[link], 0.25);
        assert_eq!(g.route(1, 0), Some(vec![0]), "down it");
        assert_eq!(g.route(0, 1), None, "never up it");
        // Refused both ways: no link.
        let refused = RobotProfile { may_descend: false, ..robot };
        let down = judge_descent(&refused, &portal, &config);
        assert!(FloorLink::of(0, &portal, &up, &down).is_none());
    }
}
