//! The exploration policy: which goal a robot that maps as it goes should
//! drive to next, on the maps it has made so far.
//!
//! Candidates are of four kinds, each with a gain and the cost of getting
//! there over the multi-floor graph (stairways included, at their verdicts'
//! costs):
//! - a frontier cluster on a mapped floor (known free cells beside unknown
//!   ones), worth its length;
//! - an unexplored floor at the far end of a stairway this robot may use,
//!   worth [`ExploreConfig::new_floor_gain_m`];
//! - a stairway not yet seen whole (its head, its foot or a side missing),
//!   worth [`ExploreConfig::inspect_gain_m`]: the robot goes to look at it
//!   from its foot, or from its head, before its verdict is trusted;
//! - for a robot that may descend, the edge of a drop that no known
//!   stairway explains, worth [`ExploreConfig::inspect_gain_m`]: a flight
//!   going down shows first as a drop at its head, and its steps only to a
//!   camera at the edge looking down.
//!
//! The utility of a candidate is its gain less `travel_weight` times its
//! cost; the best one is the goal. A place the robot has gone for
//! `give_up_after` times (it got there and the frontier stayed, or it never
//! got there) is given up. Crossing a flight is counted per flight and way
//! (up or down), not per place: a flight's foot is where the robot stands
//! both to look at it and to climb it, so looks there do not use up its
//! tries to cross, and its foot's place moves as its model grows. A
//! crossing that led nowhere (the robot had to come back) is given up.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};
use stairway_plugin::{CellIndex, Portal};

use crate::graph::{FloorPlanner, Plan, PlanError, Waypoint};

/// The longest stretch of a drop's edge that one look down covers \[m\]: a
/// look at its middle sees half of it either side, which is what a Kinect's
/// 57 deg field spans about a metre out, where a look over the lip meets the
/// treads below it. A longer edge gets a look at each piece.
pub const OVERLOOK_SPAN_M: f64 = 1.0;

/// How the explorer weighs its candidates. Every field has a default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExploreConfig {
    /// Smallest frontier cluster worth a visit \[cells\]. Default `8` (0.4 m at 5 cm).
    pub min_frontier_cells: usize,
    /// Utility lost per unit of travel cost (metres of free floor). Default `0.5`.
    pub travel_weight: f64,
    /// Worth of an unexplored floor, in metres of frontier. Default `20`.
    pub new_floor_gain_m: f64,
    /// Worth of looking at a stairway not yet seen whole, in metres of frontier. Default `10`.
    pub inspect_gain_m: f64,
    /// Goals within this distance of each other are one place \[m\]. Default `0.75`.
    pub same_place_m: f64,
    /// Tries at one place before it is given up. Default `2`.
    pub give_up_after: u32,
    /// A goal within this of one another robot of the fleet has claimed is
    /// left to it while any other is left \[m\]. Default `3`: about what a
    /// robot maps around a goal it reaches, the Kinect's 3.5 m of useful
    /// range less the way it turns there.
    pub claim_radius_m: f64,
    /// The area to explore, `[x_min, y_min, x_max, y_max]` in the map frame
    /// \[m\]: frontier and drop-edge cells outside it are no goal, as an
    /// operator bounds a run on open ground. Default none: everywhere.
    pub area_m: Option<[f64; 4]>,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        Self {
            min_frontier_cells: 8,
            travel_weight: 0.5,
            new_floor_gain_m: 20.0,
            inspect_gain_m: 10.0,
            same_place_m: 0.75,
            give_up_after: 2,
            claim_radius_m: 3.0,
            area_m: None,
        }
    }
}

/// What a goal is for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ExploreTarget {
    /// A frontier cluster.
    Frontier {
        /// Its length \[m\].
        length_m: f64,
    },
    /// The unexplored floor at the far end of a stairway.
    NewFloor {
        /// The stairway's id ([`Portal::stairway`]).
        stairway: usize,
        /// Up (true) or down.
        up: bool,
    },
    /// A look at a stairway not yet seen whole.
    Inspect {
        /// The stairway's id.
        stairway: usize,
    },
    /// A look down over the edge of a drop no known stairway explains:
    /// a flight going down shows first as a drop at its head.
    Overlook {
        /// The edge's length \[m\].
        length_m: f64,
    },
}

/// The goal the explorer chose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExploreGoal {
    /// What it is for.
    pub target: ExploreTarget,
    /// Where to stand.
    pub goal: Waypoint,
    /// Where to look on arrival \[m\].
    pub look_at_m: [f64; 2],
    /// Gain less weighted cost.
    pub utility: f64,
    /// The path there (through the stairway, for a new floor).
    pub plan: Plan,
}

/// The policy's memory: places tried, stairways looked at.
#[derive(Clone, Debug, Default)]
pub struct Explorer {
    config: ExploreConfig,
    tries: Vec<(Waypoint, u32)>,
    /// Per flight and way (its id, up): the tries to cross it.
    crossings_tried: HashMap<(usize, bool), u32>,
    inspected: Vec<usize>,
    /// Where drops were looked down at (floor, place).
    overlooked: Vec<Waypoint>,
    claims: Vec<Waypoint>,
    crossings: Vec<Waypoint>,
}

impl Explorer {
    /// An explorer that has tried nothing yet.
    pub fn new(config: ExploreConfig) -> Self {
        Self {
            config,
            tries: Vec::new(),
            crossings_tried: HashMap::new(),
            inspected: Vec::new(),
            overlooked: Vec::new(),
            claims: Vec::new(),
            crossings: Vec::new(),
        }
    }

    /// Its configuration.
    pub fn config(&self) -> &ExploreConfig {
        &self.config
    }

    /// Records that the robot went for `goal` (and got there or not): a
    /// place tried `give_up_after` times is given up; a stairway looked at
    /// is not inspected again, nor a piece of a drop's edge looked over again.
    pub fn tried(&mut self, goal: &ExploreGoal) {
        match goal.target {
            ExploreTarget::Inspect { stairway } => self.inspected.push(stairway),
            // A piece of a drop's edge is looked at once, reached or not; the place stood on
            // is not tried up, as the next piece is looked at from beside it.
            ExploreTarget::Overlook { .. } => {
                self.overlooked.push(Waypoint { floor: goal.goal.floor, xy_m: goal.look_at_m });
                return;
            }
            _ => {}
        }
        if let ExploreTarget::NewFloor { stairway, up } = goal.target {
            *self.crossings_tried.entry((stairway, up)).or_default() += 1;
            return;
        }
        let same = self.config.same_place_m;
        match self.tries.iter_mut().find(|(w, _)| near(w, &goal.goal, same)) {
            Some((_, n)) => *n += 1,
            None => self.tries.push((goal.goal, 1)),
        }
    }

    /// Records that crossing `stairway` (up or down) led nowhere: the robot
    /// found no floor to stand on beyond it and came back. It is given up.
    pub fn led_nowhere(&mut self, stairway: usize, up: bool) {
        let n = self.crossings_tried.entry((stairway, up)).or_default();
        *n = (*n).max(self.config.give_up_after);
    }

    /// The goals other robots of a fleet are going for now, on this robot's
    /// floors: a frontier or a drop's edge within
    /// [`ExploreConfig::claim_radius_m`] of one is taken only when nothing
    /// else is left, a frontier's gain is shared with the robots whose goals
    /// are on its floor (but for those going to cross a flight off it), and
    /// an unexplored floor's with those going for the same crossing.
    pub fn set_claims(&mut self, claims: Vec<Waypoint>) {
        self.claims = claims;
    }

    /// Of the claimed goals, those where another robot goes to cross a
    /// flight to the floor beyond: an unexplored floor's gain is shared with
    /// them (not with a robot that only stands at the flight's foot, as a
    /// wheelchair looking at it does).
    pub fn set_crossings(&mut self, crossings: Vec<Waypoint>) {
        self.crossings = crossings;
    }

    /// How many robots share a gain: this one, and each other robot whose
    /// claimed goal is `on` it (on the frontier's floor; at a flight's
    /// crossing, for the floor beyond). A gain is divided among them, as the
    /// others will map part of it, so that a robot on a floor others already
    /// explore turns sooner to one no one does.
    fn crowding<'a>(claims: impl IntoIterator<Item = &'a Waypoint>, on: impl Fn(&Waypoint) -> bool) -> f64 {
        1.0 + claims.into_iter().filter(|w| on(w)).count() as f64
    }

    /// Whether the place has been given up for mapping or looking.
    pub fn given_up(&self, w: &Waypoint) -> bool {
        let same = self.config.same_place_m;
        self.tries.iter().any(|(t, n)| *n >= self.config.give_up_after && near(t, w, same))
    }

    /// Whether crossing `stairway` (up or down) has been given up.
    pub fn crossing_given_up(&self, stairway: usize, up: bool) -> bool {
        self.crossings_tried.get(&(stairway, up)).is_some_and(|n| *n >= self.config.give_up_after)
    }

    /// The best goal from `from`, `None` when nothing reachable is left.
    pub fn next(&mut self, planner: &mut FloorPlanner, from: Waypoint) -> Result<Option<ExploreGoal>, PlanError> {
        let s = planner.node_of("start", from)?;
        let costs = planner.costs_from(s);
        let c = self.config.clone();
        // (utility, node, target, look at): the best unclaimed, and the best of all.
        let mut best: Option<(f64, usize, ExploreTarget, [f64; 2])> = None;
        let mut best_claimed = None;
        let claimed = |node: usize| {
            let at = planner.waypoint_of(node);
            self.claims.iter().any(|w| near(w, &at, c.claim_radius_m))
        };
        let mut consider = |utility: f64, node: usize, target: ExploreTarget, look: [f64; 2]| {
            // A place to map that another robot goes for is left to it; a crossing or a look at a
            // flight is shared through `crowding` instead (a robot that may not climb a flight may
            // stand at its foot to look at it).
            let mapping = matches!(target, ExploreTarget::Frontier { .. } | ExploreTarget::Overlook { .. });
            let slot = if mapping && claimed(node) { &mut best_claimed } else { &mut best };
            if utility.is_finite()
                && slot.as_ref().is_none_or(|b: &(f64, usize, ExploreTarget, [f64; 2])| utility > b.0)
            {
                *slot = Some((utility, node, target, look));
            }
        };
        let frontiers = planner.frontiers(c.min_frontier_cells);
        for f in frontiers.into_iter().filter_map(|f| planner.within_area(f, c.area_m, c.min_frontier_cells)) {
            let Some((cost, node)) = planner.cheapest_cell(&f, &costs).filter(|r| r.0.is_finite()) else {
                continue;
            };
            if self.given_up(&planner.waypoint_of(node)) {
                continue;
            }
            let length_m = f.cells as f64 * planner.resolution_m(f.floor);
            // A robot going to cross a flight off this floor does not map it.
            let mapping_here = |w: &Waypoint| w.floor == f.floor && !self.crossings.contains(w);
            let gain = length_m / Self::crowding(&self.claims, mapping_here);
            consider(gain - c.travel_weight * cost, node, ExploreTarget::Frontier { length_m }, f.centroid_m);
        }
        if planner.robot().may_descend {
            self.consider_overlooks(planner, &costs, &mut consider);
        }
        for slot in planner.portals() {
            let p = &slot.portal;
            let (foot, head) = (slot.foot_node(), slot.head_node());
            // One end on an unexplored floor: cross the stairway when its verdict allows.
            let crossing = match (p.bottom_floor, p.top_floor) {
                (Some(_), None) if slot.verdict.ok => foot.zip(slot.verdict.cost).map(|(n, c)| (n, true, c)),
                (None, Some(_)) if slot.descent.ok => head.zip(slot.descent.cost).map(|(n, c)| (n, false, c)),
                _ => None,
            };
            if let Some((node, up, cross)) = crossing.filter(|(_, up, _)| !self.crossing_given_up(p.stairway, *up)) {
                let far = if up { p.top_m } else { p.bottom_m };
                let target = ExploreTarget::NewFloor { stairway: p.stairway, up };
                // Another robot going for this crossing will explore the floor beyond.
                let at = planner.waypoint_of(node);
                let gain = c.new_floor_gain_m / Self::crowding(&self.crossings, |w| near(w, &at, c.claim_radius_m));
                consider(gain - c.travel_weight * (costs[node] + cross), node, target, [far[0], far[1]]);
            }
            let end = [foot, head].into_iter().flatten().min_by(|a, b| costs[*a].total_cmp(&costs[*b]));
            self.consider_inspect(planner, p, end, &costs, &mut consider);
        }
        Ok(best.or(best_claimed).map(|(utility, node, target, look_at_m)| {
            let plan = planner.plan_from_costs(s, node);
            let goal = planner.waypoint_of(node);
            ExploreGoal { target, goal, look_at_m, utility, plan }
        }))
    }

    /// Offers a look down at each piece of a drop edge ([`OVERLOOK_SPAN_M`]
    /// long at most) that no known flight explains (none runs within a
    /// metre of it) and that has not been looked down at yet.
    fn consider_overlooks(
        &self,
        planner: &FloorPlanner,
        costs: &[f64],
        consider: &mut impl FnMut(f64, usize, ExploreTarget, [f64; 2]),
    ) {
        let c = &self.config;
        let edges = planner.drop_edges(c.min_frontier_cells);
        for edge in edges.into_iter().filter_map(|f| planner.within_area(f, c.area_m, c.min_frontier_cells)) {
            let Some(g) = planner.grid(edge.floor).map(|g| g.geometry) else {
                continue;
            };
            for piece in edge.pieces(g, OVERLOOK_SPAN_M) {
                let looked_at = Waypoint { floor: piece.floor, xy_m: piece.centroid_m };
                if planner.portals().iter().any(|s| beside_flight(&s.portal, piece.centroid_m))
                    || self.overlooked.iter().any(|w| near(w, &looked_at, OVERLOOK_SPAN_M / 2.0))
                {
                    continue;
                }
                // Where to stand: over the piece's middle, to look straight at it.
                let Some((cost, node)) = planner.cell_over(&piece.middle(g), costs) else {
                    continue;
                };
                if self.given_up(&planner.waypoint_of(node)) {
                    continue;
                }
                consider(
                    c.inspect_gain_m - c.travel_weight * cost,
                    node,
                    ExploreTarget::Overlook { length_m: piece.cells as f64 * g.resolution_m },
                    piece.centroid_m,
                );
            }
        }
    }

    /// Offers a look at `p` from `node` when it has not been seen whole nor looked at yet.
    fn consider_inspect(
        &self,
        planner: &FloorPlanner,
        p: &Portal,
        node: Option<usize>,
        costs: &[f64],
        consider: &mut impl FnMut(f64, usize, ExploreTarget, [f64; 2]),
    ) {
        let whole = p.seen.foot && p.seen.head && p.seen.sides == 2;
        let Some(node) = node.filter(|_| !whole && !self.inspected.contains(&p.stairway)) else {
            return;
        };
        if self.given_up(&planner.waypoint_of(node)) {
            return;
        }
        let middle = [(p.bottom_m[0] + p.top_m[0]) / 2.0, (p.bottom_m[1] + p.top_m[1]) / 2.0];
        let c = &self.config;
        consider(
            c.inspect_gain_m - c.travel_weight * costs[node],
            node,
            ExploreTarget::Inspect { stairway: p.stairway },
            middle,
        );
    }
}

/// Whether `xy` lies within a metre of the flight of `p` (its foot, its
/// head, or the well beside it), so that a drop there is the flight's own.
fn beside_flight(p: &Portal, xy: [f64; 2]) -> bool {
    const BESIDE_M: f64 = 1.0;
    let [along, across] = p.offset_from_foot(xy);
    // The distance to the foot-to-head segment: off its ends along it, and across it.
    (along - along.clamp(0.0, p.run_m())).hypot(across) <= p.width_m / 2.0 + BESIDE_M
}

fn near(a: &Waypoint, b: &Waypoint, within: f64) -> bool {
    a.floor == b.floor && (a.xy_m[0] - b.xy_m[0]).hypot(a.xy_m[1] - b.xy_m[1]) <= within
}

impl FloorPlanner {
    /// The cell nearest `w` on its floor where the robot may stand, within
    /// `within_m` (the robot's own cell may read as a flight's or an
    /// inflated one, where it stands at a flight's foot or by a wall).
    pub fn nearest_standing(&self, w: Waypoint, within_m: f64) -> Option<Waypoint> {
        let cm = self.costmap(w.floor)?;
        let i = crate::graph::nearest_passable(cm, w.xy_m, within_m, |_| true)?;
        Some(Waypoint { floor: w.floor, xy_m: cm.geometry.center_of(cm.geometry.cell_at(i)) })
    }

    /// The tour of a robot given the building's true maps (this planner's
    /// grids): standing points from which every cell it can reach lies
    /// within `view_radius_m` (greedy set cover, to 98 % of the cells),
    /// visited nearest first by travel cost over every floor. Walls are not
    /// in the way of the view: the tour is a bound, not a plan of what a
    /// camera would see.
    pub fn view_tour(&mut self, from: Waypoint, view_radius_m: f64) -> Result<Vec<Waypoint>, PlanError> {
        const COVER: f64 = 0.98;
        let reachable = self.reachable(from)?;
        // Cells counted on a lattice of 2 cells, candidate standing points every half radius; what
        // each candidate sees, as indices into the counted cells.
        let mut targets = 0;
        let mut candidates: Vec<(Waypoint, Vec<usize>)> = Vec::new();
        for (f, reach) in reachable.iter().enumerate() {
            let Some(g) = self.grid(f).map(|g| g.geometry) else {
                continue;
            };
            let counted = |c: CellIndex| c.col % 2 == 0 && c.row % 2 == 0 && reach[g.index(c)];
            let mut index = vec![usize::MAX; g.len()];
            for (i, slot) in index.iter_mut().enumerate() {
                if counted(g.cell_at(i)) {
                    *slot = targets;
                    targets += 1;
                }
            }
            let every = ((view_radius_m / 2.0 / g.resolution_m).round() as usize).max(1);
            let reach_cells = (view_radius_m / g.resolution_m).floor() as isize;
            for i in (0..g.len()).filter(|&i| reach[i]) {
                let c = g.cell_at(i);
                if c.col % every != 0 || c.row % every != 0 {
                    continue;
                }
                let mut seen = Vec::new();
                for dr in -reach_cells..=reach_cells {
                    for dc in -reach_cells..=reach_cells {
                        let (col, row) = (c.col as isize + dc, c.row as isize + dr);
                        let inside = col >= 0 && row >= 0 && (col as usize) < g.cols && (row as usize) < g.rows;
                        if inside && dr * dr + dc * dc <= reach_cells * reach_cells {
                            let t = index[row as usize * g.cols + col as usize];
                            if t != usize::MAX {
                                seen.push(t);
                            }
                        }
                    }
                }
                candidates.push((Waypoint { floor: f, xy_m: g.center_of(c) }, seen));
            }
        }
        let mut covered = vec![false; targets];
        let mut left = targets;
        let mut views: Vec<Waypoint> = Vec::new();
        while (left as f64) > (1.0 - COVER) * targets as f64 {
            let gain = |seen: &[usize]| seen.iter().filter(|&&t| !covered[t]).count();
            let Some((k, n)) = candidates.iter().map(|c| gain(&c.1)).enumerate().max_by_key(|(_, n)| *n) else {
                break;
            };
            if n == 0 {
                break;
            }
            for &t in &candidates[k].1 {
                if !covered[t] {
                    covered[t] = true;
                    left -= 1;
                }
            }
            views.push(candidates[k].0);
        }
        // Nearest first, by the cost of getting there from where the last one left the robot.
        let mut tour = Vec::with_capacity(views.len());
        let mut at = from;
        while !views.is_empty() {
            let s = self.node_of("tour", at)?;
            let costs = self.costs_from(s);
            let cost = |w: &Waypoint| self.node_of("tour", *w).map_or(f64::INFINITY, |n| costs[n]);
            let (k, _) =
                views.iter().map(cost).enumerate().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((0, f64::INFINITY));
            at = views.swap_remove(k);
            tour.push(at);
        }
        Ok(tour)
    }

    /// Per floor, per cell: whether the robot can get there from `from`
    /// (over every floor and usable stairway).
    pub fn reachable(&mut self, from: Waypoint) -> Result<Vec<Vec<bool>>, PlanError> {
        let s = self.node_of("start", from)?;
        let costs = self.costs_from(s);
        Ok((0..self.floor_count())
            .map(|f| {
                let offset = self.floor_offset(f);
                let n = self.grid(f).map_or(0, |g| g.cells.len());
                costs[offset..offset + n].iter().map(|c| c.is_finite()).collect()
            })
            .collect())
    }
}
