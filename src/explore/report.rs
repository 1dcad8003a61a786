//! The report of an exploration run (`report.json`, `--json`).

use serde::Serialize;
use stairway_costmap::{judge, judge_descent, VerdictConfig};
use stairway_plugin::angle::gap;
use stairway_plugin::{Portal, Seen, SeenFrom, StairwayModel};
use stairway_sim::building::StairTruth;

use super::{Driver, Policy};

/// An exploration run in numbers.
#[derive(Clone, Debug, Serialize)]
pub struct ExploreReport {
    /// How the robots chose their goals.
    pub policy: Policy,
    /// Each robot.
    pub robots: Vec<RobotSummary>,
    /// Simulated time taken \[s\].
    pub sim_time_s: f64,
    /// Wall-clock time taken \[s\].
    pub wall_time_s: f64,
    /// When the maps first held 95 % of the reachable free area of all
    /// floors together (a fleet's: the first robot whose view of the
    /// fleet's maps did) \[s of simulated time\]; `None` if they never did.
    pub explored_95_s: Option<f64>,
    /// The building's floors, lowest first.
    pub floors: Vec<FloorCoverage>,
    /// The stairways the robots mapped.
    pub stairways: Vec<StairwayUse>,
}

/// One robot of a run.
#[derive(Clone, Debug, Serialize)]
pub struct RobotSummary {
    /// Its id.
    pub robot_id: String,
    /// Its profile's name.
    pub robot: String,
    /// Distance it drove, flights along their slope \[m\].
    pub distance_m: f64,
    /// The building floors its maps hold, in a fleet with the others' maps.
    pub floors_known: Vec<String>,
    /// Of those, the floors it never stood on: for a robot that may not
    /// climb, the floors it knows of (from the fleet) but cannot reach.
    pub floors_not_reached: Vec<String>,
    /// The building's flights it rode, by name, in the order ridden
    /// (`up` or `down` after each), whether its own mapper or the fleet's
    /// held the stairway.
    pub flights_ridden: Vec<String>,
    /// How far its believed position ended from the true one \[m\].
    pub pose_error_m: f64,
    /// Frames whose alignment to the walls corrected its odometry.
    pub alignments: usize,
}

/// One floor of the building.
#[derive(Clone, Debug, Serialize)]
pub struct FloorCoverage {
    /// Its name.
    pub name: String,
    /// Free area the robot could reach by its limits, from the building's truth \[m^2\].
    pub reachable_m2: f64,
    /// Of that, the area its maps know as free \[m^2\].
    pub explored_m2: f64,
    /// `explored_m2 / reachable_m2`; 0 where nothing is reachable.
    pub explored_fraction: f64,
    /// When a robot first stood on it \[s\].
    pub first_visit_s: Option<f64>,
    /// When a robot last stood on it \[s\].
    pub last_visit_s: Option<f64>,
}

/// A mapped stairway and what the robots did with it.
#[derive(Clone, Debug, Serialize)]
pub struct StairwayUse {
    /// The stairway's id.
    pub id: usize,
    /// The building's flight it lies on; `None` for a false one.
    pub truth_name: Option<String>,
    /// Where it was seen from.
    pub seen_from: SeenFrom,
    /// Where its foot is \[m\].
    pub found_at_m: [f64; 3],
    /// Robots that went up or down it.
    pub used_by: Vec<String>,
    /// Robots whose profile refuses it, with the reasons.
    pub refused_by: Vec<Refusal>,
    /// Whether its far end stayed off every mapped floor.
    pub leads_nowhere: bool,
    /// The model at the end of the run.
    pub model: Option<ModelSummary>,
}

/// A stairway's model in brief, beside its flight's truth where it lies on one.
#[derive(Clone, Debug, Serialize)]
pub struct ModelSummary {
    /// Observations aggregated.
    pub observations: usize,
    /// Steps modeled (the true flight's, where known, in `truth`).
    pub step_count: u32,
    /// Riser height \[m\].
    pub step_height_m: f64,
    /// Tread depth \[m\].
    pub step_depth_m: f64,
    /// Width \[m\]: observed where `seen.sides` is 2, a lower bound otherwise.
    pub width_m: f64,
    /// Slope \[deg\].
    pub pitch_deg: f64,
    /// What was seen of it.
    pub seen: Seen,
    /// The true flight, where the stairway lies on one.
    pub truth: Option<TrueFlight>,
}

/// The numbers of a building's flight that a model is read against.
#[derive(Clone, Debug, Serialize)]
pub struct TrueFlight {
    /// Its risers.
    pub step_count: u32,
    /// Its clear width \[m\].
    pub width_m: f64,
}

/// A robot's refusal of a stairway.
#[derive(Clone, Debug, Serialize)]
pub struct Refusal {
    /// The robot.
    pub robot_id: String,
    /// Why, in the verdict's words.
    pub reasons: Vec<String>,
}

impl Driver<'_> {
    /// The report at the end of the run.
    pub(super) fn report(&self, wall_time_s: f64) -> ExploreReport {
        let grids = self.mapper.floor_grids();
        let coverage = self.world.coverage(&grids);
        let robot_id = self.robot_id.clone();
        let floors: Vec<FloorCoverage> = self
            .world
            .names()
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let (explored_m2, reachable_m2) = coverage[i];
                let explored_fraction = if reachable_m2 > 0.0 { explored_m2 / reachable_m2 } else { 0.0 };
                FloorCoverage {
                    name: name.clone(),
                    reachable_m2,
                    explored_m2,
                    explored_fraction,
                    first_visit_s: self.first_visit_s[i],
                    last_visit_s: self.last_visit_s[i],
                }
            })
            .collect();
        let known = self.fleet.as_ref().map_or_else(|| grids.clone(), |f| f.shared_grids(grids.clone()));
        let mut known: Vec<usize> = known.iter().filter_map(|g| self.world.floor_at(g.elevation_m)).collect();
        known.sort_unstable();
        known.dedup();
        let name = |f: &usize| self.world.names()[*f].clone();
        let floors_known = known.iter().map(name).collect();
        let floors_not_reached = known.iter().filter(|f| self.first_visit_s[**f].is_none()).map(name).collect();
        let reachable: f64 = coverage.iter().map(|c| c.1).sum();
        let explored_95_s = self
            .moments
            .iter()
            .find(|m| reachable > 0.0 && m.explored_m2.iter().sum::<f64>() >= 0.95 * reachable)
            .map(|m| m.time_s);
        let models = self.mapper.stairways();
        let stairways = one_per_flight(self.mapper.portals().iter().map(|p| {
            let model = models.iter().find(|m| m.id == p.stairway).copied();
            self.stairway_use(p, model)
        }));
        ExploreReport {
            policy: self.setup.policy,
            robots: vec![RobotSummary {
                robot_id,
                robot: self.setup.robot.name.clone(),
                distance_m: self.robot.distance_m(),
                floors_known,
                floors_not_reached,
                flights_ridden: self
                    .rides
                    .iter()
                    .map(|(name, up)| format!("{name} {}", if *up { "up" } else { "down" }))
                    .collect(),
                pose_error_m: {
                    let (t, b) = (self.robot.truth(), self.pose());
                    (t.x - b.x).hypot(t.y - b.y)
                },
                alignments: self.aligned,
            }],
            sim_time_s: self.robot.time_s(),
            wall_time_s,
            explored_95_s,
            floors,
            stairways,
        }
    }

    fn stairway_use(&self, p: &Portal, model: Option<&StairwayModel>) -> StairwayUse {
        let truth = self.world.flights().iter().find(|f| lies_on(p, f));
        let truth_name = truth.map(|f| f.name.clone());
        let robot_id = self.robot_id.clone();
        let used = truth_name.as_ref().is_some_and(|n| self.rides.iter().any(|(r, _)| r == n));
        let config = VerdictConfig::default();
        let (up, down) = (judge(&self.setup.robot, p, &config), judge_descent(&self.setup.robot, p, &config));
        let refused_by = if up.ok || down.ok {
            Vec::new()
        } else {
            let mut reasons = up.reasons;
            reasons.extend(down.reasons.into_iter().filter(|r| r.contains("going down") || r.contains("descend")));
            vec![Refusal { robot_id: robot_id.clone(), reasons }]
        };
        StairwayUse {
            id: p.stairway,
            truth_name,
            seen_from: model.map_or(SeenFrom::Below, |m| m.seen_from),
            found_at_m: p.bottom_m,
            used_by: if used { vec![robot_id] } else { Vec::new() },
            refused_by,
            leads_nowhere: p.bottom_floor.is_none() || p.top_floor.is_none(),
            model: model.map(|m| ModelSummary {
                observations: m.observations,
                step_count: m.step_count,
                step_height_m: m.step_height_m,
                step_depth_m: m.step_depth_m,
                width_m: m.width_m(),
                pitch_deg: m.pitch_deg,
                seen: m.seen,
                truth: truth.map(|f| TrueFlight { step_count: f.step_count, width_m: f.width_m }),
            }),
        }
    }
}

/// One entry per true flight, in the order first mapped: a flight that a robot's mapper
/// holds as two models (one seen from its foot, one from its head, where a landing part-way
/// keeps them apart) or that several robots mapped is one stairway of the building, which
/// leads somewhere when any of its entries does, was seen from wherever any of them was, and
/// was used or refused by each robot any of them names; it shows the model of the most steps.
/// A stairway on no true flight stays an entry of its own.
fn one_per_flight(entries: impl Iterator<Item = StairwayUse>) -> Vec<StairwayUse> {
    let mut flights: Vec<StairwayUse> = Vec::new();
    for s in entries {
        let Some(t) = flights.iter_mut().find(|t| t.truth_name.is_some() && t.truth_name == s.truth_name) else {
            flights.push(s);
            continue;
        };
        // The entry shows the model of the most steps: the fullest view of the flight.
        let steps = |e: &StairwayUse| e.model.as_ref().map_or(0, |m| m.step_count);
        if steps(&s) > steps(t) {
            (t.id, t.found_at_m, t.model) = (s.id, s.found_at_m, s.model.clone());
        }
        for robot in s.used_by {
            if !t.used_by.contains(&robot) {
                t.used_by.push(robot);
            }
        }
        for refusal in s.refused_by {
            if !t.refused_by.iter().any(|r| r.robot_id == refusal.robot_id) {
                t.refused_by.push(refusal);
            }
        }
        t.leads_nowhere &= s.leads_nowhere;
        if t.seen_from != s.seen_from {
            t.seen_from = SeenFrom::Both;
        }
    }
    flights
}

/// Whether portal `p` lies on true flight `f`: both its ends within the
/// flight's half width (and a margin) of the flight's centre line, rising the same way.
fn lies_on(p: &Portal, f: &StairTruth) -> bool {
    const MARGIN_M: f64 = 0.3;
    let (a, b) = ([f.bottom_m[0], f.bottom_m[1]], [f.top_m[0], f.top_m[1]]);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = (dx * dx + dy * dy).max(1e-12);
    let off = |q: [f64; 3]| {
        let t = (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / len2).clamp(0.0, 1.0);
        (q[0] - a[0] - t * dx).hypot(q[1] - a[1] - t * dy)
    };
    let within = f.width_m / 2.0 + MARGIN_M;
    off(p.bottom_m) <= within && off(p.top_m) <= within && gap(p.yaw_rad(), f.yaw_rad) < 0.5
}

/// A fleet's report from its robots' runs: every robot; each floor as their
/// maps together hold it, scored against the reachable area of the robot
/// that reaches most of it, first visited when any robot first stood on it;
/// every stairway any robot mapped, one entry per true flight, with every
/// robot that used or refused it.
#[cfg(feature = "zenoh")]
pub(super) fn fleet_report(runs: &[super::ExploreRun], worlds: &[super::World], wall_time_s: f64) -> ExploreReport {
    let own: Vec<Vec<stairway_plugin::OccupancyGrid>> = runs.iter().map(|r| r.mapper.floor_grids()).collect();
    let theirs: Vec<&stairway_plugin::OccupancyGrid> = own.iter().skip(1).flatten().collect();
    let merged = super::share::merge_floors(own.first().cloned().unwrap_or_default(), &theirs);
    let coverage: Vec<Vec<(f64, f64)>> = worlds.iter().map(|w| w.coverage(&merged)).collect();
    let names = worlds.first().map(|w| w.names().to_vec()).unwrap_or_default();
    let most = |values: &mut dyn Iterator<Item = f64>| values.fold(0.0, f64::max);
    let floors = names
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let explored_m2 = most(&mut coverage.iter().map(|c| c[i].0));
            let reachable_m2 = most(&mut coverage.iter().map(|c| c[i].1));
            let visits = || runs.iter().map(move |r| &r.report.floors[i]);
            FloorCoverage {
                name: name.clone(),
                reachable_m2,
                explored_m2,
                explored_fraction: if reachable_m2 > 0.0 { explored_m2 / reachable_m2 } else { 0.0 },
                first_visit_s: visits().filter_map(|f| f.first_visit_s).reduce(f64::min),
                last_visit_s: visits().filter_map(|f| f.last_visit_s).reduce(f64::max),
            }
        })
        .collect();
    let mut stairways = one_per_flight(runs.iter().flat_map(|r| r.report.stairways.iter().cloned()));
    // A robot may ride a flight it knows only from the fleet's map, which its own report leaves out.
    for s in &mut stairways {
        for robot in runs.iter().flat_map(|r| &r.report.robots) {
            let rode =
                |f: &String| s.truth_name.as_ref().is_some_and(|n| f.rsplit_once(' ').is_some_and(|(f, _)| f == n));
            if robot.flights_ridden.iter().any(rode) && !s.used_by.contains(&robot.robot_id) {
                s.used_by.push(robot.robot_id.clone());
            }
        }
    }
    ExploreReport {
        policy: runs.first().map_or(Policy::Explore, |r| r.report.policy),
        robots: runs.iter().flat_map(|r| r.report.robots.iter().cloned()).collect(),
        sim_time_s: most(&mut runs.iter().map(|r| r.report.sim_time_s)),
        wall_time_s,
        explored_95_s: runs.iter().filter_map(|r| r.report.explored_95_s).reduce(f64::min),
        floors,
        stairways,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(id: usize, truth: Option<&str>, seen_from: SeenFrom, robot: &str, nowhere: bool) -> StairwayUse {
        StairwayUse {
            id,
            truth_name: truth.map(str::to_string),
            seen_from,
            found_at_m: [0.0; 3],
            used_by: vec![robot.to_string()],
            refused_by: vec![Refusal { robot_id: robot.to_string(), reasons: vec![format!("reason {id}")] }],
            leads_nowhere: nowhere,
            model: None,
        }
    }

    #[test]
    fn two_models_of_one_flight_are_one_stairway_and_false_ones_stay_apart() {
        let flights = one_per_flight(
            [
                entry(0, Some("lobby"), SeenFrom::Below, "spot", false),
                entry(1, None, SeenFrom::Below, "spot", true),
                entry(2, Some("lobby"), SeenFrom::Above, "spot", true),
                entry(3, None, SeenFrom::Above, "spot", true),
                entry(4, Some("lobby"), SeenFrom::Above, "wheelchair", true),
            ]
            .into_iter(),
        );
        let ids: Vec<usize> = flights.iter().map(|s| s.id).collect();
        assert_eq!(ids, [0, 1, 3]);
        let lobby = &flights[0];
        assert_eq!(lobby.seen_from, SeenFrom::Both);
        assert!(!lobby.leads_nowhere, "one of its models reaches both floors");
        assert_eq!(lobby.used_by, ["spot", "wheelchair"]);
        let refusals: Vec<(&str, &str)> =
            lobby.refused_by.iter().map(|r| (r.robot_id.as_str(), r.reasons[0].as_str())).collect();
        assert_eq!(refusals, [("spot", "reason 0"), ("wheelchair", "reason 4")]);
    }
}
