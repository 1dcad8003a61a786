//! Exploration frontiers: known free cells next to unknown ones, clustered
//! per floor, and unexplored floors above usable stairways; and the choice
//! of the next goal by cost.

use serde::{Deserialize, Serialize};
use stairway_plugin::{GridGeometry, Occupancy, OccupancyGrid};

use crate::graph::{FloorPlanner, Plan, PlanError, PortalUse, Waypoint};

/// A connected run of frontier cells on one floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// Floor index.
    pub floor: usize,
    /// Number of cells.
    pub cells: usize,
    /// Mean position of its cells \[m\].
    pub centroid_m: [f64; 2],
    /// Row-major indices of its cells.
    #[serde(skip)]
    pub indices: Vec<usize>,
}

impl Frontier {
    /// Its cell nearest its centroid, as a run of its own.
    pub fn middle(&self, g: GridGeometry) -> Frontier {
        let off = |i: usize| {
            let p = g.center_of(g.cell_at(i));
            (p[0] - self.centroid_m[0]).hypot(p[1] - self.centroid_m[1])
        };
        let nearest = self.indices.iter().copied().min_by(|&a, &b| off(a).total_cmp(&off(b)));
        let indices: Vec<usize> = nearest.into_iter().collect();
        let centroid_m = indices.first().map_or(self.centroid_m, |&i| g.center_of(g.cell_at(i)));
        Frontier { floor: self.floor, cells: indices.len(), centroid_m, indices }
    }

    /// This run cut across its length into pieces of at most `span_m`, each
    /// with its own centroid: its cells (in `g`) split by where they lie
    /// along the run's main axis.
    pub fn pieces(&self, g: GridGeometry, span_m: f64) -> Vec<Frontier> {
        if self.indices.is_empty() {
            return Vec::new();
        }
        let at: Vec<[f64; 2]> = self.indices.iter().map(|&i| g.center_of(g.cell_at(i))).collect();
        let mean = centroid_m(g, &self.indices);
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in &at {
            let (dx, dy) = (p[0] - mean[0], p[1] - mean[1]);
            (sxx, sxy, syy) = (sxx + dx * dx, sxy + dx * dy, syy + dy * dy);
        }
        let axis = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let along: Vec<f64> =
            at.iter().map(|p| (p[0] - mean[0]) * axis.cos() + (p[1] - mean[1]) * axis.sin()).collect();
        let (lo, hi) = along.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| (a.min(t), b.max(t)));
        let count = (((hi - lo) / span_m.max(g.resolution_m)).ceil() as usize).max(1);
        let mut pieces: Vec<Vec<usize>> = vec![Vec::new(); count];
        for (k, &t) in along.iter().enumerate() {
            let piece = (((t - lo) / (hi - lo).max(1e-9) * count as f64) as usize).min(count - 1);
            pieces[piece].push(k);
        }
        pieces
            .into_iter()
            .filter(|ks| !ks.is_empty())
            .map(|ks| {
                let indices: Vec<usize> = ks.iter().map(|&k| self.indices[k]).collect();
                Frontier { floor: self.floor, cells: indices.len(), centroid_m: centroid_m(g, &indices), indices }
            })
            .collect()
    }
}

/// What the robot should explore next.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrontierTarget {
    /// A frontier on a mapped floor.
    Cells(Frontier),
    /// The unmapped floor at the top of a usable stairway.
    UnexploredFloor {
        /// Index of the portal.
        portal: usize,
        /// Its label.
        label: String,
    },
}

/// The cheapest frontier from where the robot stands.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrontierGoal {
    /// Where to go.
    pub target: FrontierTarget,
    /// Cost to get there (for an unexplored floor, including the climb).
    pub cost: f64,
    /// The path on the mapped floors (to the frontier, or to the foot of the stairway).
    pub plan: Plan,
    /// The stairway that leads to it, when it is a floor change away.
    pub stairway: Option<PortalUse>,
}

/// The frontiers of one floor with at least `min_cells` cells.
pub fn frontiers(grid: &OccupancyGrid, floor: usize, min_cells: usize) -> Vec<Frontier> {
    edges(grid, floor, min_cells, |j| grid.cells[j] == Occupancy::Unknown)
}

/// A drop is worth a look down from its edge when it is at least this deep \[cm\]: a riser is
/// 10-20 cm, a drop shallower than that is the floor's own unevenness.
pub const OVERLOOK_MIN_DROP_CM: u16 = 10;

/// How wide a strip of unknown cells may part a drop from the free floor
/// and still leave the free cells its edge \[m\]: the floor at a drop's lip is
/// seen at a grazing angle, or not at all, so the cells just short of it
/// often stay unknown.
pub const OVERLOOK_LIP_M: f64 = 0.15;

/// The edges of one floor's drops, as frontiers (free cells beside a drop of
/// at least [`OVERLOOK_MIN_DROP_CM`], or beside unknown cells within
/// [`OVERLOOK_LIP_M`] of one), with at least `min_cells` cells: where a
/// robot goes to look down for a flight seen only from its head.
pub fn drop_edges(grid: &OccupancyGrid, floor: usize, min_cells: usize) -> Vec<Frontier> {
    let g = grid.geometry;
    let mut beyond: Vec<bool> =
        grid.cells.iter().map(|&c| matches!(c, Occupancy::Drop(cm) if cm >= OVERLOOK_MIN_DROP_CM)).collect();
    // Grow the drops through unknown cells, one cell a pass, out to the lip's width.
    for _ in 0..(OVERLOOK_LIP_M / g.resolution_m).round() as usize {
        let grown: Vec<usize> = (0..g.len())
            .filter(|&i| {
                !beyond[i]
                    && grid.cells[i] == Occupancy::Unknown
                    && crate::graph::neighbours(g, i).any(|(j, _)| beyond[j])
            })
            .collect();
        grown.iter().for_each(|&i| beyond[i] = true);
    }
    edges(grid, floor, min_cells, |j| beyond[j])
}

/// The connected runs of free cells beside a cell that is `beyond`.
fn edges(grid: &OccupancyGrid, floor: usize, min_cells: usize, beyond: impl Fn(usize) -> bool) -> Vec<Frontier> {
    let g = grid.geometry;
    let neighbours = |i: usize| crate::graph::neighbours(g, i).map(|(j, _)| j);
    let is_frontier: Vec<bool> =
        (0..g.len()).map(|i| grid.cells[i] == Occupancy::Free && neighbours(i).any(&beyond)).collect();
    let mut seen = vec![false; g.len()];
    let mut out = Vec::new();
    for start in 0..g.len() {
        if !is_frontier[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        let mut stack = vec![start];
        let mut indices = Vec::new();
        while let Some(i) = stack.pop() {
            indices.push(i);
            for j in neighbours(i) {
                if is_frontier[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if indices.len() >= min_cells {
            indices.sort_unstable();
            out.push(Frontier { floor, cells: indices.len(), centroid_m: centroid_m(g, &indices), indices });
        }
    }
    out
}

/// The mean position of the cells at `indices` (at least one) \[m\].
fn centroid_m(g: GridGeometry, indices: &[usize]) -> [f64; 2] {
    let sum = indices.iter().map(|&i| g.center_of(g.cell_at(i))).fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
    let n = indices.len() as f64;
    [sum[0] / n, sum[1] / n]
}

impl FloorPlanner {
    /// The cell of frontier `f` cheapest by `costs` (over the whole graph),
    /// with its cost and its graph node.
    pub(crate) fn cheapest_cell(&self, f: &Frontier, costs: &[f64]) -> Option<(f64, usize)> {
        let offset = self.floor_offset(f.floor);
        f.indices.iter().map(|&i| (costs[offset + i], offset + i)).min_by(|a, b| a.0.total_cmp(&b.0))
    }

    /// The cell from which the robot looks over the drop edge `f`, with its
    /// cost by `costs` and its graph node: the nearest to the edge that it
    /// can reach, the cheapest of those. The edge's own cells lie beside the
    /// drop, which is a cliff to a robot that cannot step down it and so,
    /// inflated, impassable within the robot's inscribed radius: the cell is
    /// sought out to that radius and two cells more.
    pub(crate) fn cell_over(&self, f: &Frontier, costs: &[f64]) -> Option<(f64, usize)> {
        let g = self.grid(f.floor)?.geometry;
        let reach_m = self.robot().inscribed_radius_m() + 2.0 * g.resolution_m;
        let offset = self.floor_offset(f.floor);
        let candidates = f.indices.iter().flat_map(|&i| g.cells_within(g.center_of(g.cell_at(i)), reach_m));
        // (cells from the edge, cost, node): the nearest ring first, then the cheapest in it.
        let best = candidates
            .map(|(c, d)| ((d / g.resolution_m).round() as usize, costs[offset + g.index(c)], offset + g.index(c)))
            .filter(|(_, cost, _)| cost.is_finite())
            .min_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        best.map(|(_, cost, node)| (cost, node))
    }

    /// Frontier `f` less its cells outside `area` (`[x_min, y_min, x_max,
    /// y_max]`, none: everywhere); `None` when fewer than `min_cells` remain.
    pub(crate) fn within_area(&self, mut f: Frontier, area: Option<[f64; 4]>, min_cells: usize) -> Option<Frontier> {
        let Some([x0, y0, x1, y1]) = area else { return Some(f) };
        let g = self.grid(f.floor)?.geometry;
        f.indices.retain(|&i| {
            let [x, y] = g.center_of(g.cell_at(i));
            (x0..=x1).contains(&x) && (y0..=y1).contains(&y)
        });
        if f.indices.len() < min_cells.max(1) {
            return None;
        }
        (f.cells, f.centroid_m) = (f.indices.len(), centroid_m(g, &f.indices));
        Some(f)
    }

    /// Every floor's frontiers with at least `min_cells` cells.
    pub fn frontiers(&self, min_cells: usize) -> Vec<Frontier> {
        (0..self.floor_count()).filter_map(|f| self.grid(f).map(|g| frontiers(g, f, min_cells))).flatten().collect()
    }

    /// Every floor's drop edges ([`drop_edges`]) with at least `min_cells` cells.
    pub fn drop_edges(&self, min_cells: usize) -> Vec<Frontier> {
        (0..self.floor_count()).filter_map(|f| self.grid(f).map(|g| drop_edges(g, f, min_cells))).flatten().collect()
    }

    /// The frontier (or unexplored floor above a usable stairway) that is
    /// cheapest to reach from `from`, with the path there; `None` when
    /// nothing is left to explore within reach.
    pub fn next_goal(&mut self, from: Waypoint, min_cells: usize) -> Result<Option<FrontierGoal>, PlanError> {
        let s = self.node_of("start", from)?;
        let costs = self.costs_from(s);
        let mut best: Option<(f64, usize, FrontierTarget, Option<PortalUse>)> = None;
        let mut consider = |cost: f64, node: usize, target: FrontierTarget, stairway: Option<PortalUse>| {
            if cost.is_finite() && best.as_ref().is_none_or(|b| cost < b.0) {
                best = Some((cost, node, target, stairway));
            }
        };
        for f in self.frontiers(min_cells) {
            if let Some((cost, node)) = self.cheapest_cell(&f, &costs) {
                consider(cost, node, FrontierTarget::Cells(f), None);
            }
        }
        for (i, slot) in self.portals().iter().enumerate() {
            if slot.portal.top_floor.is_some() || !slot.verdict.ok {
                continue;
            }
            let (Some(foot), Some(climb)) = (slot.foot_node(), slot.verdict.cost) else {
                continue;
            };
            let label = slot.portal.label();
            let used = PortalUse { portal: i, label: label.clone(), up: true };
            consider(costs[foot] + climb, foot, FrontierTarget::UnexploredFloor { portal: i, label }, Some(used));
        }
        Ok(best.map(|(cost, node, target, stairway)| {
            let plan = self.plan_from_costs(s, node);
            FrontierGoal { target, cost, plan, stairway }
        }))
    }
}
