//! The multi-floor graph and its A* planner.
//!
//! The graph is a petgraph `StableGraph` with one node per grid cell of
//! every floor, 8-connected within a floor, and one directed edge per
//! usable portal direction between floors. Grid cells rather than a sparse
//! roadmap: a roadmap would have to be rebuilt whenever the costmap
//! changes (a new robot, new obstacles), while the cell graph only changes
//! its portal edges; and a query over cells is fast enough (the benchmark
//! `cargo bench --bench plan` measures it on 400,000 nodes). Edge costs
//! are not stored: a grid edge costs its length times
//! `1 + inflation_weight * mean cost / 252` of its two cells in the
//! current robot's costmap (impassable at [`INSCRIBED`](crate::INSCRIBED)
//! and above), and a portal edge costs what its verdict says. Changing the
//! robot or refitting a stairway therefore touches only the costmaps and
//! the portal edges, never the grid.
//!
//! The heuristic stays admissible across floors. Each usable portal
//! entry keeps a cost field: the least cost from every cell of its floor
//! to the entry over that floor's grid alone (a Dijkstra when the portal
//! is anchored or the robot changes; a re-cost leaves it as it is). A path
//! to the goal either stays on its floor to the goal (at least the octile
//! distance, when it is the goal's floor) or leaves through some entry on
//! its floor (at least that entry's field plus a lower bound of the rest,
//! found per query by Bellman-Ford over the few portals). The heuristic is
//! the least of these, so it never overestimates, and it is consistent.

use std::cmp::Ordering;

use petgraph::stable_graph::{EdgeIndex, NodeIndex, StableGraph};
use petgraph::Directed;
use serde::{Deserialize, Serialize};
use stairway_plugin::{CellIndex, GridGeometry, Occupancy, OccupancyGrid, Portal};

use crate::costmap::Costmap;
use crate::robot::RobotProfile;
use crate::verdict::{judge, judge_descent, Verdict, VerdictConfig};

/// What an edge of the graph is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    /// To a 4-neighbour cell on the same floor.
    Straight,
    /// To a diagonal neighbour cell on the same floor.
    Diagonal,
    /// Up the portal with this index.
    Up(u32),
    /// Down the portal with this index.
    Down(u32),
}

/// A place in the building: a floor and a map-frame position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    /// Floor index, lowest 0.
    pub floor: usize,
    /// Position \[m\].
    pub xy_m: [f64; 2],
}

/// One stairway used by a plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PortalUse {
    /// Index of the portal in the planner.
    pub portal: usize,
    /// Its label (the stairway's name, or `stairway N`).
    pub label: String,
    /// Climbed (true) or descended (false).
    pub up: bool,
}

/// The answer of a query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Whether a path exists.
    pub reachable: bool,
    /// Length along the path, flights along their slope \[m\].
    pub length_m: f64,
    /// Cost of the path (metres of free floor).
    pub cost: f64,
    /// The path's cell centres, with their floors.
    pub path: Vec<Waypoint>,
    /// The stairways used, in order.
    pub stairways: Vec<PortalUse>,
    /// Why stairways were refused for this robot (and, with no path, why
    /// none was found).
    pub reasons: Vec<String>,
    /// Nodes expanded by the search.
    pub expanded: usize,
}

impl Plan {
    /// Number of floor changes along the path.
    pub fn floor_changes(&self) -> usize {
        self.stairways.len()
    }
}

/// A query the planner cannot answer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The floor does not exist.
    #[error("{what}: floor {floor} does not exist (the planner has {floors})")]
    NoFloor {
        /// Start or goal.
        what: &'static str,
        /// The floor asked for.
        floor: usize,
        /// How many there are.
        floors: usize,
    },
    /// The point is outside its floor's grid.
    #[error("{what}: ({x:.2}, {y:.2}) is outside floor {floor}'s map")]
    Outside {
        /// Start or goal.
        what: &'static str,
        /// The floor.
        floor: usize,
        /// x \[m\].
        x: f64,
        /// y \[m\].
        y: f64,
    },
    /// The robot cannot stand there.
    #[error("{what}: ({x:.2}, {y:.2}) on floor {floor} is not free for this robot (cost {cost})")]
    Blocked {
        /// Start or goal.
        what: &'static str,
        /// The floor.
        floor: usize,
        /// x \[m\].
        x: f64,
        /// y \[m\].
        y: f64,
        /// The costmap value there.
        cost: u8,
    },
    /// The floor grids are unusable.
    #[error("floor {floor}: {problem}")]
    BadFloor {
        /// The floor.
        floor: usize,
        /// What is wrong.
        problem: String,
    },
}

struct Floor {
    grid: OccupancyGrid,
    costmap: Costmap,
    offset: usize,
}

/// A portal in the planner, with its verdict for the current robot.
#[derive(Clone, Debug)]
pub struct PortalSlot {
    /// The portal.
    pub portal: Portal,
    /// The current robot's verdict on climbing it.
    pub verdict: Verdict,
    /// The current robot's verdict on going down it.
    pub descent: Verdict,
    /// Foot node for the current robot, when the landing has room for it.
    foot: Option<NodeIndex>,
    /// Head node for the current robot, when the top landing is mapped and has room.
    head: Option<NodeIndex>,
    /// Why the portal is in the graph with no edge although its verdict is ok.
    pub anchor_problem: Option<String>,
    edges: Vec<EdgeIndex>,
    /// Least cost from every cell of the bottom floor to the foot, on that floor alone.
    foot_field: Option<Vec<f64>>,
    /// Least cost from every cell of the top floor to the head, on that floor alone.
    head_field: Option<Vec<f64>>,
}

impl PortalSlot {
    /// The graph node at the foot, for the current robot.
    pub(crate) fn foot_node(&self) -> Option<usize> {
        self.foot.map(|n| n.index())
    }

    /// The graph node at the head, for the current robot.
    pub(crate) fn head_node(&self) -> Option<usize> {
        self.head.map(|n| n.index())
    }
}

#[derive(Default)]
struct Scratch {
    g: Vec<f64>,
    parent: Vec<u32>,
    stamp: Vec<u32>,
    closed: Vec<u32>,
    generation: u32,
}

/// Plans across floors for one robot at a time.
pub struct FloorPlanner {
    floors: Vec<Floor>,
    graph: StableGraph<(), Link, Directed, u32>,
    portals: Vec<PortalSlot>,
    robot: RobotProfile,
    verdicts: VerdictConfig,
    scratch: Scratch,
}

#[derive(Clone, Copy, PartialEq)]
struct Open {
    f: f64,
    g: f64,
    node: u32,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // BinaryHeap is a max-heap: least f first, then the deepest g.
        other.f.total_cmp(&self.f).then(self.g.total_cmp(&other.g))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// A cell the robot may drive over, if its costmap lets it stand there (a
/// drop only when shallow enough for it).
fn walkable(c: Occupancy) -> bool {
    matches!(c, Occupancy::Free | Occupancy::Unknown | Occupancy::Drop(_))
}

impl FloorPlanner {
    /// A planner over `floors` (one occupancy grid each, lowest first) and
    /// `portals`, for `robot`.
    pub fn new(
        floors: Vec<OccupancyGrid>,
        portals: Vec<Portal>,
        robot: RobotProfile,
        verdicts: VerdictConfig,
    ) -> Result<Self, PlanError> {
        let mut graph = StableGraph::default();
        let mut out = Vec::with_capacity(floors.len());
        let mut offset = 0;
        for (i, grid) in floors.into_iter().enumerate() {
            let g = grid.geometry;
            if g.len() != grid.cells.len() || g.is_empty() || !(g.resolution_m > 0.0 && g.resolution_m.is_finite()) {
                return Err(PlanError::BadFloor { floor: i, problem: "cells and geometry disagree".into() });
            }
            for _ in 0..g.len() {
                graph.add_node(());
            }
            add_grid_edges(&mut graph, &grid, offset);
            let costmap = Costmap::inflate(&grid, &robot);
            offset += g.len();
            out.push(Floor { grid, costmap, offset: offset - g.len() });
        }
        let mut planner =
            Self { floors: out, graph, portals: Vec::new(), robot, verdicts, scratch: Scratch::default() };
        for p in portals {
            planner.add_portal(p);
        }
        Ok(planner)
    }

    /// The current robot.
    pub fn robot(&self) -> &RobotProfile {
        &self.robot
    }

    /// The portals with their verdicts for the current robot.
    pub fn portals(&self) -> &[PortalSlot] {
        &self.portals
    }

    /// The current robot's costmap of a floor.
    pub fn costmap(&self, floor: usize) -> Option<&Costmap> {
        self.floors.get(floor).map(|f| &f.costmap)
    }

    /// The occupancy grid of a floor.
    pub fn grid(&self, floor: usize) -> Option<&OccupancyGrid> {
        self.floors.get(floor).map(|f| &f.grid)
    }

    /// Number of floors.
    pub fn floor_count(&self) -> usize {
        self.floors.len()
    }

    /// Number of graph nodes and edges.
    pub fn size(&self) -> (usize, usize) {
        (self.graph.node_count(), self.graph.edge_count())
    }

    /// Adds a portal; returns its index.
    pub fn add_portal(&mut self, portal: Portal) -> usize {
        let verdict = judge(&self.robot, &portal, &self.verdicts);
        let descent = judge_descent(&self.robot, &portal, &self.verdicts);
        self.portals.push(PortalSlot {
            portal,
            verdict,
            descent,
            foot: None,
            head: None,
            anchor_problem: None,
            edges: Vec::new(),
            foot_field: None,
            head_field: None,
        });
        let i = self.portals.len() - 1;
        self.anchor(i, false);
        i
    }

    /// Replaces portal `index` (a refit stairway), re-judging and
    /// re-anchoring it in place. Returns false when there is no such portal.
    pub fn update_portal(&mut self, index: usize, portal: Portal) -> bool {
        let Some(slot) = self.portals.get_mut(index) else {
            return false;
        };
        slot.verdict = judge(&self.robot, &portal, &self.verdicts);
        slot.descent = judge_descent(&self.robot, &portal, &self.verdicts);
        slot.portal = portal;
        self.anchor(index, false);
        true
    }

    /// Switches to another robot: new costmaps, verdicts and portal edges;
    /// the grid graph stays.
    pub fn set_robot(&mut self, robot: RobotProfile) {
        self.robot = robot;
        for f in &mut self.floors {
            f.costmap = Costmap::inflate(&f.grid, &self.robot);
        }
        for i in 0..self.portals.len() {
            let portal = &self.portals[i].portal;
            let (up, down) =
                (judge(&self.robot, portal, &self.verdicts), judge_descent(&self.robot, portal, &self.verdicts));
            (self.portals[i].verdict, self.portals[i].descent) = (up, down);
            self.anchor(i, true);
        }
    }

    /// Places portal `index` in the graph for the current robot; its cost
    /// fields are recomputed when its ends moved or `costs_changed`.
    fn anchor(&mut self, index: usize, costs_changed: bool) {
        for e in std::mem::take(&mut self.portals[index].edges) {
            self.graph.remove_edge(e);
        }
        let slot = &self.portals[index];
        let p = &slot.portal;
        let yaw = p.yaw_rad();
        let reach = 1.0f64.max(2.0 * self.robot.circumscribed_radius_m());
        let foot = p.bottom_floor.and_then(|f| self.landing(f, p.bottom_m, yaw + std::f64::consts::PI, reach));
        let head = p.top_floor.and_then(|f| self.landing(f, p.top_m, yaw, reach));
        let problem = match (foot, head, p.bottom_floor, p.top_floor) {
            (_, _, None, _) => Some("its bottom floor is not mapped yet".to_owned()),
            (_, _, _, None) => Some("its top floor is not mapped yet".to_owned()),
            (None, _, _, _) => Some("no free cell for this robot at its foot".to_owned()),
            (_, None, _, _) => Some("no free cell for this robot at its head".to_owned()),
            _ => None,
        };
        let (up, down) = (slot.verdict.ok, slot.descent.ok);
        let mut edges = Vec::new();
        if let Some((a, b)) = foot.zip(head) {
            if up {
                edges.push(self.graph.add_edge(a, b, Link::Up(index as u32)));
            }
            if down {
                edges.push(self.graph.add_edge(b, a, Link::Down(index as u32)));
            }
        }
        let usable = !edges.is_empty();
        let slot = &self.portals[index];
        let refresh = |old: Option<NodeIndex>, new: Option<NodeIndex>, field: &Option<Vec<f64>>| {
            usable && (costs_changed || old != new || field.is_none())
        };
        let foot_field =
            if refresh(slot.foot, foot, &slot.foot_field) { foot.map(|n| self.field(n.index())) } else { None };
        let head_field =
            if refresh(slot.head, head, &slot.head_field) { head.map(|n| self.field(n.index())) } else { None };
        let slot = &mut self.portals[index];
        if foot_field.is_some() || slot.foot != foot || costs_changed {
            slot.foot_field = foot_field;
        }
        if head_field.is_some() || slot.head != head || costs_changed {
            slot.head_field = head_field;
        }
        slot.foot = foot;
        slot.head = head;
        slot.anchor_problem = problem;
        slot.edges = edges;
    }

    /// Least cost from every cell of `node`'s floor to `node`, over that
    /// floor's grid alone (Dijkstra; grid costs are symmetric).
    fn field(&self, node: usize) -> Vec<f64> {
        let (floor, start) = self.local(node);
        let f = &self.floors[floor];
        let g = f.grid.geometry;
        let mut dist = vec![f64::INFINITY; g.len()];
        let mut open = std::collections::BinaryHeap::new();
        dist[start] = 0.0;
        open.push(Open { f: 0.0, g: 0.0, node: start as u32 });
        while let Some(Open { g: d, node, .. }) = open.pop() {
            let u = node as usize;
            if d > dist[u] {
                continue;
            }
            for (v, link) in neighbours(g, u) {
                let Some(cost) = self.step_cost(f, u, v, link) else {
                    continue;
                };
                if d + cost < dist[v] {
                    dist[v] = d + cost;
                    open.push(Open { f: d + cost, g: d + cost, node: v as u32 });
                }
            }
        }
        dist
    }

    /// Cost of a grid step between two cells of one floor; `None` when the
    /// graph has no such edge or the robot may not stand on either cell.
    fn step_cost(&self, f: &Floor, a: usize, b: usize, link: Link) -> Option<f64> {
        let cm = &f.costmap;
        if !(walkable(f.grid.cells[a]) && walkable(f.grid.cells[b]) && cm.passable(a) && cm.passable(b)) {
            return None;
        }
        let res = f.grid.geometry.resolution_m;
        let len = if link == Link::Diagonal { res * std::f64::consts::SQRT_2 } else { res };
        let mean = 0.5 * (f64::from(cm.cost(a)) + f64::from(cm.cost(b)));
        Some(len * (1.0 + self.robot.inflation_weight * mean / 252.0))
    }

    /// The first cell the robot may stand on, walking from `from` along
    /// `yaw` on `floor`, up to `reach` metres; else the nearest such cell
    /// within `reach` of `from` on that side of it (a landing narrower than
    /// the robot's inflated footprint straight ahead, but wide to one side).
    fn landing(&self, floor: usize, from: [f64; 3], yaw: f64, reach: f64) -> Option<NodeIndex> {
        let f = self.floors.get(floor)?;
        let g = f.grid.geometry;
        let step = 0.5 * g.resolution_m;
        let n = (reach / step).ceil() as usize;
        let (c, s) = (yaw.cos(), yaw.sin());
        let ahead = (0..=n).find_map(|k| {
            let d = k as f64 * step;
            let cell = g.cell_of([from[0] + d * c, from[1] + d * s])?;
            let i = g.index(cell);
            f.costmap.passable(i).then(|| NodeIndex::new(f.offset + i))
        });
        if ahead.is_some() {
            return ahead;
        }
        let ahead_of = |xy: [f64; 2]| (xy[0] - from[0]) * c + (xy[1] - from[1]) * s >= 0.0;
        nearest_passable(&f.costmap, [from[0], from[1]], reach, ahead_of).map(|i| NodeIndex::new(f.offset + i))
    }

    pub(crate) fn floor_offset(&self, floor: usize) -> usize {
        self.floors[floor].offset
    }

    fn locate(&self, node: usize) -> (usize, CellIndex) {
        let floor = self.floors.iter().rposition(|f| f.offset <= node).unwrap_or(0);
        let f = &self.floors[floor];
        (floor, f.grid.geometry.cell_at(node - f.offset))
    }

    pub(crate) fn node_of(&self, what: &'static str, w: Waypoint) -> Result<usize, PlanError> {
        let floors = self.floors.len();
        let f = self.floors.get(w.floor).ok_or(PlanError::NoFloor { what, floor: w.floor, floors })?;
        let [x, y] = w.xy_m;
        let cell = f.grid.geometry.cell_of(w.xy_m).ok_or(PlanError::Outside { what, floor: w.floor, x, y })?;
        let i = f.grid.geometry.index(cell);
        if !f.costmap.passable(i) {
            return Err(PlanError::Blocked { what, floor: w.floor, x, y, cost: f.costmap.cost(i) });
        }
        Ok(f.offset + i)
    }

    fn edge_cost(&self, from: usize, to: usize, link: Link) -> Option<f64> {
        match link {
            Link::Straight | Link::Diagonal => {
                let (floor, a) = self.local(from);
                let f = &self.floors[floor];
                self.step_cost(f, a, to - f.offset, link)
            }
            Link::Up(p) => self.portals[p as usize].verdict.cost,
            Link::Down(p) => self.portals[p as usize].descent.cost,
        }
    }

    pub(crate) fn local(&self, node: usize) -> (usize, usize) {
        let floor = self.floors.iter().rposition(|f| f.offset <= node).unwrap_or(0);
        (floor, node - self.floors[floor].offset)
    }

    fn position(&self, node: usize) -> (usize, [f64; 2]) {
        let (floor, cell) = self.locate(node);
        (floor, self.floors[floor].grid.geometry.center_of(cell))
    }

    /// The place a graph node stands for.
    pub(crate) fn waypoint_of(&self, node: usize) -> Waypoint {
        let (floor, xy_m) = self.position(node);
        Waypoint { floor, xy_m }
    }

    /// Cell size of a floor's grid \[m\].
    pub(crate) fn resolution_m(&self, floor: usize) -> f64 {
        self.floors[floor].grid.geometry.resolution_m
    }
}

/// The cell of `cm` nearest `from` within `reach` metres where the robot may
/// stand and whose centre `keep` accepts, by row-major index.
pub(crate) fn nearest_passable(
    cm: &Costmap,
    from: [f64; 2],
    reach: f64,
    keep: impl Fn([f64; 2]) -> bool,
) -> Option<usize> {
    let g = cm.geometry;
    let centre = g.cell_of(from)?;
    let n = (reach / g.resolution_m).ceil() as isize;
    let mut best: Option<(f64, usize)> = None;
    for dr in -n..=n {
        for dc in -n..=n {
            let (col, row) = (centre.col as isize + dc, centre.row as isize + dr);
            if col < 0 || row < 0 || col as usize >= g.cols || row as usize >= g.rows {
                continue;
            }
            let i = row as usize * g.cols + col as usize;
            let xy = g.center_of(g.cell_at(i));
            let d = (xy[0] - from[0]).hypot(xy[1] - from[1]);
            if d <= reach && cm.passable(i) && keep(xy) && best.is_none_or(|b| d < b.0) {
                best = Some((d, i));
            }
        }
    }
    best.map(|(_, i)| i)
}

/// The 8 neighbours of row-major cell `i` inside `g`, with the kind of step to each.
pub(crate) fn neighbours(g: GridGeometry, i: usize) -> impl Iterator<Item = (usize, Link)> {
    g.neighbours(i).map(|(j, diagonal)| (j, if diagonal { Link::Diagonal } else { Link::Straight }))
}

fn add_grid_edges(graph: &mut StableGraph<(), Link, Directed, u32>, grid: &OccupancyGrid, offset: usize) {
    let g = grid.geometry;
    for i in (0..g.len()).filter(|&i| walkable(grid.cells[i])) {
        for (j, link) in neighbours(g, i).filter(|&(j, _)| walkable(grid.cells[j])) {
            graph.add_edge(NodeIndex::new(offset + i), NodeIndex::new(offset + j), link);
        }
    }
}

mod search;

#[cfg(test)]
mod tests;
