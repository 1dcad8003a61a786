//! The fleet map: the stairways of several robots, the same physical
//! stairway merged into one.
//!
//! Each robot publishes its whole stairway array on
//! `stairway/<robot-id>/stairways`. The merger keeps every robot's latest
//! estimate of each of its stairways (a contribution) and never forgets
//! one because a robot went quiet or restarted: a new report replaces the
//! contribution it matches (same robot, same id and place, or same robot
//! and place), and a contribution the robot itself merged into another
//! (absent from its report, within reach of one present) is dropped.
//!
//! Contributions of different robots lie in one map frame (see the
//! module [`super`]) and are one stairway when their centroids lie within
//! [`FleetConfig::merge_m`] and their directions of ascent within
//! [`FleetConfig::merge_yaw_deg`]. A fleet stairway **fuses the robots'
//! estimates**, not their observations: step height, depth, width and
//! pitch are weighted by the inverse of each estimate's variance (its
//! standard error squared), which treats the robots' errors as
//! independent; positions and the box are weighted by observation count;
//! the step count is the largest seen.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use stairway_plugin::{BoxSize, Seen, SeenFrom};

use super::schema::{Contributor, FleetStairway, FleetState, StairwayReport};
use crate::report::ReportStdErrors;

/// How stairways are matched.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FleetConfig {
    /// Centroids closer than this are one stairway \[m\]. Default 1.5.
    pub merge_m: f64,
    /// Directions of ascent closer than this are one stairway \[deg\]. Default 30.
    pub merge_yaw_deg: f64,
    /// A stairway list larger than this is refused unread \[bytes\]. Default 1 MiB.
    pub max_payload_bytes: usize,
    /// A list with more stairways than this is refused. Default 256.
    pub max_stairways: usize,
}

impl Default for FleetConfig {
    fn default() -> Self {
        Self { merge_m: 1.5, merge_yaw_deg: 30.0, max_payload_bytes: 1 << 20, max_stairways: 256 }
    }
}

#[derive(Clone, Debug)]
struct Contribution {
    robot: String,
    report: StairwayReport,
    last_seen_s: f64,
    /// The fleet id it was last published under.
    fleet_id: Option<usize>,
}

/// Why an update was refused.
#[derive(Debug, thiserror::Error)]
pub enum Refusal {
    /// Larger than [`FleetConfig::max_payload_bytes`].
    #[error("{robot}: {bytes} bytes, over the limit of {limit}")]
    TooLarge {
        /// Sender.
        robot: String,
        /// Size.
        bytes: usize,
        /// Limit.
        limit: usize,
    },
    /// Not a stairway array.
    #[error("{robot}: not a stairway array ({message})")]
    Malformed {
        /// Sender.
        robot: String,
        /// Why.
        message: String,
    },
}

impl Refusal {
    /// The reason's key in [`FleetState::refused`].
    pub fn key(&self) -> &'static str {
        match self {
            Refusal::TooLarge { .. } => "too_large",
            Refusal::Malformed { .. } => "malformed",
        }
    }
}

/// Parses a robot's stairway array, refusing it unread when too large,
/// and refusing it whole when any entry is not a stairway.
pub fn parse_stairways(robot: &str, payload: &[u8], config: &FleetConfig) -> Result<Vec<StairwayReport>, Refusal> {
    if payload.len() > config.max_payload_bytes {
        return Err(Refusal::TooLarge {
            robot: robot.to_owned(),
            bytes: payload.len(),
            limit: config.max_payload_bytes,
        });
    }
    let bad = |message: String| Refusal::Malformed { robot: robot.to_owned(), message };
    let list: Vec<StairwayReport> = serde_json::from_slice(payload).map_err(|e| bad(e.to_string()))?;
    if list.len() > config.max_stairways {
        return Err(bad(format!("{} stairways, over the limit of {}", list.len(), config.max_stairways)));
    }
    if let Some(problem) = list.iter().find_map(StairwayReport::problem) {
        return Err(bad(problem));
    }
    Ok(list)
}

/// The merged map.
#[derive(Clone, Debug, Default)]
pub struct FleetMap {
    config: FleetConfig,
    contributions: Vec<Contribution>,
    robots: BTreeMap<String, f64>,
    next_id: usize,
    updates: u64,
    refused: BTreeMap<String, u64>,
}

/// Whether `b`'s centroid lies over `a`'s flight: between its foot and its
/// head along the ascent, within half its width and a margin across, and
/// within half a metre of its slope in height.
fn over(a: &StairwayReport, b: &StairwayReport) -> bool {
    const MARGIN_M: f64 = 0.3;
    let (c, s) = (a.yaw_rad.cos(), a.yaw_rad.sin());
    let run = (a.top_m[0] - a.bottom_m[0]) * c + (a.top_m[1] - a.bottom_m[1]) * s;
    let (dx, dy) = (b.centroid_m[0] - a.bottom_m[0], b.centroid_m[1] - a.bottom_m[1]);
    let (along, across) = (dx * c + dy * s, -dx * s + dy * c);
    let z = a.bottom_m[2] + (a.top_m[2] - a.bottom_m[2]) * (along / run.max(1e-9)).clamp(0.0, 1.0);
    run > 0.0
        && (-MARGIN_M..=run + MARGIN_M).contains(&along)
        && across.abs() <= a.size_m.width / 2.0 + MARGIN_M
        && (b.centroid_m[2] - z).abs() <= 0.5
}

fn yaw_gap_deg(a: f64, b: f64) -> f64 {
    stairway_plugin::angle::gap(a, b).to_degrees()
}

/// The distance between two points \[m\].
pub fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl FleetMap {
    /// An empty map.
    pub fn new(config: FleetConfig) -> Self {
        Self { config, ..Self::default() }
    }

    /// The configuration.
    pub fn config(&self) -> &FleetConfig {
        &self.config
    }

    /// Whether two reports are one flight: the same direction of ascent,
    /// and centroids within `merge_m`, or one's centroid over the other's
    /// flight (seen from its foot and from its head, each report holds
    /// the part it saw).
    fn same_place(&self, a: &StairwayReport, b: &StairwayReport) -> bool {
        yaw_gap_deg(a.yaw_rad, b.yaw_rad) < self.config.merge_yaw_deg
            && (distance(a.centroid_m, b.centroid_m) < self.config.merge_m || over(a, b) || over(b, a))
    }

    /// Counts a refused update.
    pub fn refuse(&mut self, why: &Refusal) {
        *self.refused.entry(why.key().to_owned()).or_default() += 1;
    }

    /// Takes robot `robot`'s stairway list, heard at `now_s` (Unix s).
    pub fn update(&mut self, robot: &str, list: Vec<StairwayReport>, now_s: f64) {
        self.updates += 1;
        self.robots.insert(robot.to_owned(), now_s);
        let mut matched: Vec<usize> = Vec::new();
        for report in list {
            let found = {
                let mine = |i: usize, c: &Contribution| c.robot == robot && !matched.contains(&i);
                let near = |c: &Contribution| self.same_place(&c.report, &report);
                let all = || self.contributions.iter().enumerate();
                all()
                    .find(|(i, c)| mine(*i, c) && c.report.id == report.id && near(c))
                    .or_else(|| all().find(|(i, c)| mine(*i, c) && near(c)))
                    .map(|(i, _)| i)
            };
            match found {
                Some(i) => {
                    let c = &mut self.contributions[i];
                    c.report = report;
                    c.last_seen_s = now_s;
                    matched.push(i);
                }
                None => {
                    self.contributions.push(Contribution {
                        robot: robot.to_owned(),
                        report,
                        last_seen_s: now_s,
                        fleet_id: None,
                    });
                    matched.push(self.contributions.len() - 1);
                }
            }
        }
        // A stairway the robot merged into another of its own is no longer its own.
        let merged_away: Vec<bool> = (0..self.contributions.len())
            .map(|i| {
                let c = &self.contributions[i];
                c.robot == robot
                    && !matched.contains(&i)
                    && matched.iter().any(|&m| self.same_place(&self.contributions[m].report, &c.report))
            })
            .collect();
        let mut gone = merged_away.into_iter();
        self.contributions.retain(|_| !gone.next().unwrap_or(false));
    }

    /// The fleet's stairways, fused, with stable ids.
    pub fn stairways(&mut self) -> Vec<FleetStairway> {
        let groups = self.groups();
        let mut out = Vec::with_capacity(groups.len());
        for group in groups {
            let id = group.iter().filter_map(|&i| self.contributions[i].fleet_id).min().unwrap_or_else(|| {
                self.next_id += 1;
                self.next_id - 1
            });
            for &i in &group {
                self.contributions[i].fleet_id = Some(id);
            }
            out.push(self.fuse(id, &group));
        }
        out.sort_by_key(|s| s.model.id);
        out
    }

    /// The whole state (for the queryable).
    pub fn state(&mut self) -> FleetState {
        FleetState {
            stairways: self.stairways(),
            robots: self.robots.clone(),
            updates: self.updates,
            refused: self.refused.clone(),
        }
    }

    /// Contributions grouped by place (single linkage).
    fn groups(&self) -> Vec<Vec<usize>> {
        let n = self.contributions.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for i in 0..n {
            for j in i + 1..n {
                if self.same_place(&self.contributions[i].report, &self.contributions[j].report) {
                    let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
        let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for i in 0..n {
            let r = root(&mut parent, i);
            groups.entry(r).or_default().push(i);
        }
        groups.into_values().collect()
    }

    fn fuse(&self, id: usize, group: &[usize]) -> FleetStairway {
        let members: Vec<&Contribution> = group.iter().map(|&i| &self.contributions[i]).collect();
        let reports: Vec<&StairwayReport> = members.iter().map(|c| &c.report).collect();
        let point_over = |from: &[&StairwayReport], f: &dyn Fn(&StairwayReport) -> [f64; 3]| {
            [0, 1, 2].map(|k| mean_by_observations(from, &|r| f(r)[k]))
        };
        let by_obs = |f: &dyn Fn(&StairwayReport) -> f64| mean_by_observations(&reports, f);
        let fused = |value: &dyn Fn(&StairwayReport) -> f64, se: &dyn Fn(&StairwayReport) -> f64, floor: f64| {
            inverse_variance_mean(&reports, value, se, floor)
        };
        // A width seen from both sides is a measure; any other is a lower bound, left out when a measure exists.
        let measured: Vec<&StairwayReport> = reports.iter().copied().filter(|r| r.seen.sides == 2).collect();
        let widths = if measured.is_empty() { &reports } else { &measured };
        let seen = Seen {
            foot: reports.iter().any(|r| r.seen.foot),
            head: reports.iter().any(|r| r.seen.head),
            sides: reports.iter().map(|r| r.seen.sides).max().unwrap_or(0),
        };
        let (h, h_se) = fused(&|r| r.step_height_m, &|r| r.std_error.step_height_m, 1e-3);
        let (d, d_se) = fused(&|r| r.step_depth_m, &|r| r.std_error.step_depth_m, 1e-3);
        let (w, w_se) = inverse_variance_mean(widths, &|r| r.size_m.width, &|r| r.std_error.width_m, 5e-3);
        let (p, p_se) = fused(&|r| r.pitch_deg, &|r| r.std_error.pitch_deg, 0.05);
        let point = |f: &dyn Fn(&StairwayReport) -> [f64; 3]| point_over(&reports, f);
        // The mean direction of ascent, weighted by observations.
        let (s, c) = reports.iter().fold((0.0, 0.0), |(s, c), r| {
            let wt = r.observations.max(1) as f64;
            (s + wt * r.yaw_rad.sin(), c + wt * r.yaw_rad.cos())
        });
        // The foot from the reports that saw it, the head from those that
        // saw it; the step count from the two when they came from different reports.
        let ends = |seen_end: &dyn Fn(&StairwayReport) -> bool, f: &dyn Fn(&StairwayReport) -> [f64; 3]| {
            let saw: Vec<&StairwayReport> = reports.iter().copied().filter(|r| seen_end(r)).collect();
            point_over(if saw.is_empty() { &reports } else { &saw }, f)
        };
        let bottom = ends(&|r| r.seen.foot, &|r| r.bottom_m);
        let top = ends(&|r| r.seen.head, &|r| r.top_m);
        let most = reports.iter().map(|r| r.step_count).max().unwrap_or(0);
        let step_count = if seen.foot && seen.head && !reports.iter().any(|r| r.seen.foot && r.seen.head) && h > 0.0 {
            ((top[2] - bottom[2]) / h).round().max(f64::from(most)) as u32
        } else {
            most
        };
        let model = StairwayReport {
            id,
            observations: reports.iter().map(|r| r.observations).sum(),
            centroid_m: point(&|r| r.centroid_m),
            size_m: BoxSize { height: by_obs(&|r| r.size_m.height), width: w, depth: by_obs(&|r| r.size_m.depth) },
            yaw_rad: s.atan2(c),
            pitch_deg: p,
            step_height_m: h,
            step_depth_m: d,
            step_count,
            bottom_m: bottom,
            top_m: top,
            std_error: ReportStdErrors { step_height_m: h_se, step_depth_m: d_se, width_m: w_se, pitch_deg: p_se },
            converged: reports.iter().any(|r| r.converged),
            seen,
            seen_from: reports.iter().map(|r| r.seen_from).reduce(SeenFrom::and).unwrap_or_default(),
            bottom_floor: None,
            top_floor: None,
            traversable: BTreeMap::new(),
        };
        let robots = members
            .iter()
            .map(|c| Contributor {
                robot_id: c.robot.clone(),
                stairway: c.report.id,
                observations: c.report.observations,
                last_seen_s: c.last_seen_s,
            })
            .collect();
        FleetStairway { model, robots }
    }
}

/// The mean of `f` over `from`, each report weighted by its observations.
fn mean_by_observations(from: &[&StairwayReport], f: &dyn Fn(&StairwayReport) -> f64) -> f64 {
    let w: f64 = from.iter().map(|r| r.observations.max(1) as f64).sum();
    from.iter().map(|r| r.observations.max(1) as f64 * f(r)).sum::<f64>() / w
}

/// The inverse-variance weighted mean of `value` over `reports` and its
/// standard error. A zero error counts as `floor` (no estimate is exact); an
/// unknown one as ten times the value, so it weighs little but still counts
/// when it is all there is.
fn inverse_variance_mean(
    reports: &[&StairwayReport],
    value: &dyn Fn(&StairwayReport) -> f64,
    se: &dyn Fn(&StairwayReport) -> f64,
    floor: f64,
) -> (f64, f64) {
    let (mut sw, mut swx) = (0.0, 0.0);
    for r in reports {
        let s = se(r);
        let s = if s.is_finite() && s > 0.0 {
            s
        } else if s == 0.0 {
            floor
        } else {
            10.0 * floor.max(value(r).abs())
        };
        let w = 1.0 / (s * s);
        sw += w;
        swx += w * value(r);
    }
    (swx / sw, (1.0 / sw).sqrt())
}

/// The fleet's stairway array, checked as the fleet checks robots' arrays.
pub fn parse_fleet(bytes: &[u8], config: &FleetConfig) -> Result<Vec<FleetStairway>, String> {
    if bytes.len() > config.max_payload_bytes {
        return Err(format!("fleet stairways: {} bytes, over the limit of {}", bytes.len(), config.max_payload_bytes));
    }
    let list: Vec<FleetStairway> = serde_json::from_slice(bytes).map_err(|e| format!("fleet stairways: {e}"))?;
    if let Some(p) = list.iter().find_map(|f| f.model.problem()) {
        return Err(format!("fleet stairways: {p}"));
    }
    Ok(list)
}

/// Unix time now \[s\].
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(feature = "zenoh")]
mod service;
#[cfg(feature = "zenoh")]
pub use service::FleetService;

#[cfg(test)]
mod tests {
    use super::*;

    fn report(id: usize, x: f64, h: f64, se: f64, obs: usize) -> StairwayReport {
        StairwayReport {
            id,
            observations: obs,
            centroid_m: [x, 1.0, 1.0],
            size_m: BoxSize { height: 2.0, width: 1.2, depth: 3.0 },
            yaw_rad: 0.0,
            pitch_deg: 32.0,
            step_height_m: h,
            step_depth_m: 0.28,
            step_count: 10,
            bottom_m: [x - 1.5, 1.0, 0.0],
            top_m: [x + 1.5, 1.0, 2.0],
            std_error: ReportStdErrors { step_height_m: se, step_depth_m: 0.01, width_m: 0.05, pitch_deg: 1.0 },
            converged: true,
            seen: Seen::WHOLE,
            seen_from: SeenFrom::Below,
            bottom_floor: Some(0),
            top_floor: None,
            traversable: BTreeMap::new(),
        }
    }

    #[test]
    fn a_flight_seen_from_its_foot_and_from_its_head_is_one_with_both_ends() {
        // Ten risers of 0.2 m from x 0 (z 0) to x 2.52 (z 2). From below: the lower
        // six edges, the head unseen; from above: the upper seven, the foot unseen.
        let part = |id: usize, (z0, z1): (f64, f64), (foot, head): (bool, bool), from: SeenFrom| {
            let (x0, x1) = (z0 / 0.2 * 0.28, z1 / 0.2 * 0.28);
            let mut r = report(id, (x0 + x1) / 2.0, 0.2, 0.002, 40);
            r.centroid_m[2] = (z0 + z1) / 2.0;
            (r.bottom_m, r.top_m) = ([x0, 1.0, z0], [x1, 1.0, z1]);
            r.step_count = ((z1 - z0) / 0.2).round() as u32;
            r.seen = Seen { foot, head, sides: 2 };
            r.seen_from = from;
            r
        };
        let mut fleet = FleetMap::new(FleetConfig::default());
        fleet.update("below", vec![part(0, (0.0, 1.2), (true, false), SeenFrom::Below)], 1.0);
        fleet.update("above", vec![part(0, (0.6, 2.0), (false, true), SeenFrom::Above)], 1.0);
        let map = fleet.stairways();
        assert_eq!(map.len(), 1, "one flight: {map:?}");
        let m = &map[0].model;
        assert_eq!(m.seen_from, SeenFrom::Both);
        assert!(m.seen.foot && m.seen.head);
        assert!(m.bottom_m[2].abs() < 1e-9 && (m.top_m[2] - 2.0).abs() < 1e-9, "each end from the report that saw it");
        assert_eq!(m.step_count, 10, "counted between the two ends");
    }

    #[test]
    fn one_stairway_seen_by_two_robots_is_one_fused_by_inverse_variance() {
        let mut map = FleetMap::new(FleetConfig::default());
        map.update("a", vec![report(0, 5.0, 0.170, 0.001, 50)], 1.0);
        map.update("b", vec![report(3, 5.3, 0.180, 0.002, 20), report(4, 20.0, 0.2, 0.01, 10)], 2.0);
        let s = map.stairways();
        assert_eq!(s.len(), 2);
        let first = &s[0];
        // Weights 1/0.001^2 and 1/0.002^2: 4 to 1.
        assert!((first.model.step_height_m - (4.0 * 0.170 + 0.180) / 5.0).abs() < 1e-9);
        assert!((first.model.std_error.step_height_m - (1.0f64 / (1e6 + 2.5e5)).sqrt()).abs() < 1e-9);
        assert_eq!(first.robots.len(), 2);
        assert_eq!(first.model.observations, 70);
        // Ids stay put as robots update.
        let ids: Vec<usize> = s.iter().map(|x| x.model.id).collect();
        map.update("a", vec![report(0, 5.1, 0.171, 0.001, 60)], 3.0);
        assert_eq!(map.stairways().iter().map(|x| x.model.id).collect::<Vec<_>>(), ids);
    }

    #[test]
    fn a_robot_that_restarts_loses_nothing_and_one_that_merges_loses_the_duplicate() {
        let mut map = FleetMap::new(FleetConfig::default());
        map.update("a", vec![report(0, 5.0, 0.17, 0.001, 50), report(1, 20.0, 0.2, 0.01, 10)], 1.0);
        // Restarted: it reports only a new stairway under an old id.
        map.update("a", vec![report(0, 40.0, 0.18, 0.01, 5)], 2.0);
        assert_eq!(map.stairways().len(), 3);
        // It merged two models of one stairway into one: the one absent goes.
        map.update("a", vec![report(0, 40.0, 0.18, 0.01, 5), report(5, 40.5, 0.18, 0.01, 9)], 3.0);
        map.update("a", vec![report(5, 40.2, 0.18, 0.01, 14)], 4.0);
        let s = map.stairways();
        assert_eq!(s.len(), 3, "{s:?}");
        assert_eq!(s.iter().map(|x| x.robots.len()).sum::<usize>(), 3);
    }

    #[test]
    fn oversized_and_malformed_lists_are_refused_unread() {
        let config = FleetConfig { max_payload_bytes: 100, ..FleetConfig::default() };
        assert!(matches!(parse_stairways("a", &[b' '; 101], &config), Err(Refusal::TooLarge { .. })));
        assert!(matches!(parse_stairways("a", b"[{\"id\": 1}]", &config), Err(Refusal::Malformed { .. })));
        let mut bad = report(0, 1.0, 0.17, 0.01, 5);
        bad.centroid_m[0] = 1e9;
        let bytes = serde_json::to_vec(&vec![bad]).unwrap();
        let config = FleetConfig::default();
        assert!(matches!(parse_stairways("a", &bytes, &config), Err(Refusal::Malformed { .. })));
        let good = serde_json::to_vec(&vec![report(0, 1.0, 0.17, f64::NAN, 5)]).unwrap();
        let parsed = parse_stairways("a", &good, &config).unwrap();
        assert!(parsed[0].std_error.step_height_m.is_nan());
    }
}
