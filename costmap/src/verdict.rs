//! Traversability verdicts: may this robot use this stairway, and how dearly?
//!
//! Every limit of the profile is checked against the portal's parameter.
//! With the model's standard error `s`, a parameter within `k * s` of its
//! limit (`k` = [`VerdictConfig::uncertain_sigmas`]) makes that check
//! uncertain, with the probability `Phi((limit - value) / s)` that the true
//! value is within the limit (for minimums the sign turns). The verdict's
//! probability is the product over the uncertain checks, taken as
//! independent. What an uncertain verdict means for planning is the
//! [`UncertainPolicy`]; refusing is the default.

use serde::{Deserialize, Serialize};
use stairway_plugin::Portal;

use crate::robot::RobotProfile;

/// What to do with a verdict that is neither clearly yes nor clearly no.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UncertainPolicy {
    /// Treat it as not traversable (the default: a wrong "yes" can cost the robot).
    #[default]
    Refuse,
    /// Treat it as traversable.
    Accept,
    /// Traversable when the probability of being within every limit is at least this.
    AcceptAbove(f64),
}

/// How verdicts are made.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VerdictConfig {
    /// A parameter within this many standard errors of a limit is uncertain. Default `2.0`.
    pub uncertain_sigmas: f64,
    /// What an uncertain verdict means for planning. Default `refuse`.
    pub policy: UncertainPolicy,
}

impl Default for VerdictConfig {
    fn default() -> Self {
        Self { uncertain_sigmas: 2.0, policy: UncertainPolicy::Refuse }
    }
}

/// The outcome of one check or of a whole verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Traversability {
    /// Within every limit, beyond doubt.
    Traversable,
    /// Within its uncertainty of some limit.
    Uncertain,
    /// Beyond a limit, beyond doubt.
    NotTraversable,
}

/// One limit checked against one parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// The profile key (`max_step_height_m`).
    pub key: String,
    /// The parameter's value.
    pub value: f64,
    /// Its standard error.
    pub std_error: f64,
    /// The limit after the safety margin.
    pub limit: f64,
    /// How far inside the limit the value is; negative when beyond it.
    pub margin: f64,
    /// Probability that the true value is within the limit.
    pub probability: f64,
    /// The outcome.
    pub outcome: Traversability,
}

/// Whether one robot may use one portal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// Whether the planner may use it, after the uncertainty policy.
    pub ok: bool,
    /// Every failed or uncertain check in words, with its margin.
    pub reasons: Vec<String>,
    /// The outcome before the policy.
    pub outcome: Traversability,
    /// Probability of being within every limit.
    pub probability: f64,
    /// Every check made.
    pub checks: Vec<Check>,
    /// Cost of climbing the flight, when `ok` (see [`portal_cost`]).
    pub cost: Option<f64>,
}

enum Bound {
    Max,
    Min,
}

struct Limit {
    key: &'static str,
    words: &'static str,
    unit: &'static str,
    bound: Bound,
    limit: f64,
    value: f64,
    std_error: f64,
    /// What is unseen makes the value a bound, not a measure: a lower
    /// bound of a `Max` limit, or of a `Min` limit's value, in these words.
    partial: Option<&'static str>,
}

/// Which way a flight is taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Climbed, foot to head.
    Up,
    /// Descended, head to foot.
    Down,
}

fn limits(robot: &RobotProfile, portal: &Portal, direction: Direction) -> Vec<Limit> {
    let keep = 1.0 - robot.safety_margin;
    let se = portal.std_error;
    let ((step_key, step_words, step), (pitch_key, pitch_words, pitch)) = match direction {
        Direction::Up => (
            ("max_step_height_m", "step height", robot.max_step_height_m),
            ("max_pitch_deg", "pitch", robot.max_pitch_deg),
        ),
        Direction::Down => (
            ("max_descent_step_height_m", "step height going down", robot.descent_step_height_m()),
            ("max_descent_pitch_deg", "pitch going down", robot.descent_pitch_deg()),
        ),
    };
    let mut out = vec![
        Limit {
            key: step_key,
            words: step_words,
            unit: "m",
            bound: Bound::Max,
            limit: step * keep,
            value: portal.step_height_m,
            std_error: se.step_height_m,
            partial: None,
        },
        Limit {
            key: pitch_key,
            words: pitch_words,
            unit: "deg",
            bound: Bound::Max,
            limit: pitch * keep,
            value: portal.pitch_deg,
            std_error: se.pitch_deg,
            partial: None,
        },
        Limit {
            key: "min_width_m",
            words: "width",
            unit: "m",
            bound: Bound::Min,
            limit: robot.min_width_m / keep,
            value: portal.width_m,
            std_error: se.width_m,
            partial: (portal.seen.sides < 2).then_some("not both sides of the flight were seen: it may be wider"),
        },
        Limit {
            key: "min_step_depth_m",
            words: "step depth",
            unit: "m",
            bound: Bound::Min,
            limit: robot.min_step_depth_m / keep,
            value: portal.step_depth_m,
            std_error: se.step_depth_m,
            partial: None,
        },
    ];
    if robot.max_steps > 0 {
        out.push(Limit {
            key: "max_steps",
            words: "step count",
            unit: "",
            bound: Bound::Max,
            limit: f64::from(robot.max_steps),
            value: f64::from(portal.step_count),
            std_error: 0.0,
            partial: match (portal.seen.foot, portal.seen.head) {
                (true, true) => None,
                (true, false) => Some("the head was not seen: the flight may go on"),
                (false, true) => Some("the foot was not seen: the flight may go on down"),
                (false, false) => Some("neither end was seen: the flight may go on"),
            },
        });
    }
    out
}

/// The standard normal CDF (Abramowitz and Stegun 7.1.26, error under 1.5e-7).
pub fn normal_cdf(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly =
        t * (0.254_829_592 + t * (-0.284_496_736 + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-x * x).exp();
    if z >= 0.0 {
        0.5 * (1.0 + erf)
    } else {
        0.5 * (1.0 - erf)
    }
}

fn check(l: &Limit, sigmas: f64) -> (Check, Option<String>) {
    let margin = match l.bound {
        Bound::Max => l.limit - l.value,
        Bound::Min => l.value - l.limit,
    };
    let se = if l.std_error.is_finite() { l.std_error.max(0.0) } else { f64::INFINITY };
    let margin = if margin.is_nan() { f64::NEG_INFINITY } else { margin };
    // The unseen part that leaves this check open, if any.
    let open = l.partial.filter(|_| bound_may_pass(l, margin));
    let (outcome, probability) = if open.is_some() {
        // A lower bound beyond a `Max` limit fails as a measure would; within
        // it, or short of a `Min` limit, the unseen rest decides, with no
        // measure of how likely either way is.
        (Traversability::Uncertain, 0.5)
    } else if se > 0.0 && margin.abs() <= sigmas * se {
        (Traversability::Uncertain, normal_cdf(margin / se))
    } else if margin >= 0.0 {
        (Traversability::Traversable, 1.0)
    } else {
        (Traversability::NotTraversable, 0.0)
    };
    let (v, lim, unit) = (l.value, l.limit, l.unit);
    let digits = if unit == "m" { 3 } else { 1 };
    let reason = match outcome {
        Traversability::Traversable => None,
        Traversability::NotTraversable => Some(match l.bound {
            Bound::Max => format!("{} {v:.digits$} {unit} exceeds {lim:.digits$} {unit} (by {:.digits$})", l.words, -margin),
            Bound::Min => format!("{} {v:.digits$} {unit} is under {lim:.digits$} {unit} (by {:.digits$})", l.words, -margin),
        }),
        Traversability::Uncertain => Some(match open {
            Some(why) => format!("{} at least {v:.digits$} {unit} against the limit {lim:.digits$} {unit}: {why}", l.words),
            None => format!(
                "{} {v:.digits$} +/- {se:.digits$} {unit} is within {sigmas} standard errors of the limit {lim:.digits$} {unit} (probability {probability:.2} of being within it)",
                l.words
            ),
        }),
    };
    let check = Check { key: l.key.to_owned(), value: v, std_error: se, limit: lim, margin, probability, outcome };
    (check, reason.map(|r| r.replace(" )", ")").replace("  ", " ")))
}

/// Whether a value that is only a lower bound leaves the check open: a
/// `Max` limit it is within (the rest may exceed it), or a `Min` limit it
/// is short of (the rest may reach it).
fn bound_may_pass(l: &Limit, margin: f64) -> bool {
    match l.bound {
        Bound::Max => margin >= 0.0,
        Bound::Min => margin < 0.0,
    }
}

/// The verdict on climbing `portal` for `robot`.
pub fn judge(robot: &RobotProfile, portal: &Portal, config: &VerdictConfig) -> Verdict {
    judge_going(Direction::Up, robot, portal, config)
}

/// The verdict on going down `portal` for `robot`: its descent limits
/// (`max_descent_*`, the ascent's by default), and never for a robot
/// that may not descend.
pub fn judge_descent(robot: &RobotProfile, portal: &Portal, config: &VerdictConfig) -> Verdict {
    let mut verdict = judge_going(Direction::Down, robot, portal, config);
    if !robot.may_descend {
        verdict.reasons.insert(0, "this robot may not descend stairways (may_descend = false)".to_owned());
        verdict.ok = false;
        verdict.outcome = Traversability::NotTraversable;
        verdict.probability = 0.0;
        verdict.cost = None;
    }
    verdict
}

/// The verdict on taking `portal` `direction` for `robot`.
pub fn judge_going(direction: Direction, robot: &RobotProfile, portal: &Portal, config: &VerdictConfig) -> Verdict {
    let mut checks = Vec::new();
    let mut reasons = Vec::new();
    for l in limits(robot, portal, direction) {
        let (c, reason) = check(&l, config.uncertain_sigmas);
        checks.push(c);
        reasons.extend(reason);
    }
    let outcome = if checks.iter().any(|c| c.outcome == Traversability::NotTraversable) {
        Traversability::NotTraversable
    } else if checks.iter().any(|c| c.outcome == Traversability::Uncertain) {
        Traversability::Uncertain
    } else {
        Traversability::Traversable
    };
    let probability = checks.iter().map(|c| c.probability).product::<f64>();
    let ok = match (outcome, config.policy) {
        (Traversability::Traversable, _) => true,
        (Traversability::NotTraversable, _) | (Traversability::Uncertain, UncertainPolicy::Refuse) => false,
        (Traversability::Uncertain, UncertainPolicy::Accept) => true,
        (Traversability::Uncertain, UncertainPolicy::AcceptAbove(p)) => probability >= p,
    };
    let cost = ok.then(|| portal_cost(robot, portal, &checks, direction));
    Verdict { ok, reasons, outcome, probability, checks, cost }
}

/// Cost of climbing a flight the robot may use:
///
/// `cost = L * (stair_cost_factor + pitch_weight * P / P_max + limit_weight * c^2)`
///
/// with `L` the flight's length along its slope \[m\], `P / P_max` the pitch
/// over the robot's limit, and `c` in \[0, 1\] the closeness of the tightest
/// parameter to its limit: `value / limit` for maximums, `limit / value` for
/// minimums. A cost is in metres of free floor, so the planner compares a
/// detour with a climb; it is at least `L`, which keeps A* admissible.
pub fn portal_cost(robot: &RobotProfile, portal: &Portal, checks: &[Check], direction: Direction) -> f64 {
    let closeness = |c: &Check| {
        let r = if c.key.starts_with("min_") { c.limit / c.value } else { c.value / c.limit };
        if r.is_finite() {
            r.clamp(0.0, 1.0)
        } else {
            1.0
        }
    };
    let c = checks.iter().map(closeness).fold(0.0, f64::max);
    let limit = if direction == Direction::Down { robot.descent_pitch_deg() } else { robot.max_pitch_deg };
    let pitch = if limit > 0.0 { (portal.pitch_deg / limit).clamp(0.0, 1.0) } else { 1.0 };
    portal.length_m() * (robot.stair_cost_factor + robot.pitch_weight * pitch + robot.limit_weight * c * c)
}

#[cfg(test)]
mod tests {
    use stairway_plugin::StdErrors;

    use super::*;

    pub(crate) fn portal(h: f64, d: f64, w: f64, se: f64) -> Portal {
        let steps = 10;
        let pitch = (h / d).atan().to_degrees();
        Portal {
            stairway: 0,
            name: Some("test".into()),
            bottom_floor: Some(0),
            top_floor: Some(1),
            bottom_m: [0.0, 0.0, 0.0],
            top_m: [d * f64::from(steps - 1), 0.0, h * f64::from(steps)],
            step_height_m: h,
            step_depth_m: d,
            width_m: w,
            pitch_deg: pitch,
            step_count: steps,
            std_error: StdErrors { step_height_m: se, step_depth_m: se, width_m: se, pitch_deg: se * 100.0 },
            seen: stairway_plugin::Seen::WHOLE,
        }
    }

    #[test]
    fn a_flight_whose_head_or_sides_went_unseen_is_judged_on_bounds() {
        let limited = RobotProfile { max_steps: 12, ..robot(0.2, 40.0) };
        let whole = portal(0.17, 0.28, 1.0, 0.001);
        assert!(judge(&limited, &whole, &VerdictConfig::default()).ok, "10 steps seen whole are within 12");
        // The same 10 steps with no head seen: the flight may go on past 12.
        let open = Portal { seen: stairway_plugin::Seen { head: false, ..whole.seen }, ..whole.clone() };
        let v = judge(&limited, &open, &VerdictConfig::default());
        assert_eq!((v.ok, v.outcome), (false, Traversability::Uncertain));
        assert!(v.reasons.iter().any(|r| r.contains("at least 10") && r.contains("head was not seen")), "{v:?}");
        // At least 14 steps are beyond 12 whatever the rest is.
        let long = Portal { step_count: 14, ..open.clone() };
        assert_eq!(judge(&limited, &long, &VerdictConfig::default()).outcome, Traversability::NotTraversable);
        // A robot with no step limit does not care about the head.
        assert!(judge(&robot(0.2, 40.0), &open, &VerdictConfig::default()).ok);
        // Seen from its head only, as a robot looking down sees it: the foot may lie farther down.
        let from_above = Portal { seen: stairway_plugin::Seen { foot: false, ..whole.seen }, ..whole.clone() };
        let v = judge(&limited, &from_above, &VerdictConfig::default());
        assert_eq!((v.ok, v.outcome), (false, Traversability::Uncertain));
        assert!(v.reasons.iter().any(|r| r.contains("at least 10") && r.contains("foot was not seen")), "{v:?}");
        // A width seen from one side only: 0.5 m may be more than the 0.6 m asked for.
        let narrow = Portal { width_m: 0.5, seen: stairway_plugin::Seen { sides: 1, ..whole.seen }, ..whole.clone() };
        let v = judge(&robot(0.2, 40.0), &narrow, &VerdictConfig::default());
        assert_eq!(v.outcome, Traversability::Uncertain, "{v:?}");
        assert!(v.reasons.iter().any(|r| r.contains("may be wider")), "{v:?}");
        // Seen from both sides, 0.5 m is simply too narrow.
        let measured = Portal { width_m: 0.5, ..whole };
        assert_eq!(
            judge(&robot(0.2, 40.0), &measured, &VerdictConfig::default()).outcome,
            Traversability::NotTraversable
        );
    }

    fn robot(max_h: f64, max_p: f64) -> RobotProfile {
        RobotProfile {
            max_step_height_m: max_h,
            max_pitch_deg: max_p,
            min_width_m: 0.6,
            min_step_depth_m: 0.2,
            ..RobotProfile::default()
        }
    }

    #[test]
    fn going_down_is_judged_on_the_descent_limits_with_its_own_reasons() {
        let flight = portal(0.175, 0.28, 1.2, 0.0);
        let config = VerdictConfig::default();
        // The descent limits default to the ascent's.
        let both = robot(0.20, 35.0);
        assert!(judge(&both, &flight, &config).ok && judge_descent(&both, &flight, &config).ok);
        // Climbs 35 deg, descends only 30: up yes, down no, in the descent's words.
        let careful = RobotProfile { max_descent_pitch_deg: Some(30.0), ..robot(0.20, 35.0) };
        assert!(judge(&careful, &flight, &config).ok);
        let down = judge_descent(&careful, &flight, &config);
        assert!(!down.ok && down.reasons.iter().any(|r| r.starts_with("pitch going down")), "{:?}", down.reasons);
        assert!(down.checks.iter().any(|c| c.key == "max_descent_pitch_deg"));
        let low_steps = RobotProfile { max_descent_step_height_m: Some(0.15), ..robot(0.20, 35.0) };
        let down = judge_descent(&low_steps, &flight, &config);
        assert!(!down.ok && down.reasons.iter().any(|r| r.starts_with("step height going down")), "{:?}", down.reasons);
        // A robot that may not descend is refused going down, and says why.
        let no = RobotProfile { may_descend: false, ..robot(0.20, 35.0) };
        let down = judge_descent(&no, &flight, &config);
        assert!(!down.ok && down.cost.is_none() && down.reasons[0].contains("may_descend = false"));
        assert!(judge(&no, &flight, &config).ok, "climbing is judged on its own");
    }

    #[test]
    fn each_failed_limit_is_a_reason_with_its_margin() {
        let v = judge(&robot(0.010, 5.0), &portal(0.196, 0.254, 0.965, 0.0), &VerdictConfig::default());
        assert!(!v.ok);
        assert_eq!(v.outcome, Traversability::NotTraversable);
        assert_eq!(v.reasons.len(), 2, "{:?}", v.reasons);
        assert_eq!(v.reasons[0], "step height 0.196 m exceeds 0.010 m (by 0.186)");
        assert!(v.cost.is_none());
    }

    #[test]
    fn within_the_error_of_a_limit_is_uncertain_and_refused_by_default() {
        let p = portal(0.195, 0.28, 1.0, 0.004);
        let v = judge(&robot(0.20, 45.0), &p, &VerdictConfig::default());
        assert_eq!(v.outcome, Traversability::Uncertain);
        assert!(!v.ok);
        assert!((v.probability - normal_cdf(0.005 / 0.004)).abs() < 1e-9, "{}", v.probability);
        let accept = VerdictConfig { policy: UncertainPolicy::AcceptAbove(0.8), ..VerdictConfig::default() };
        assert!(judge(&robot(0.20, 45.0), &p, &accept).ok);
        let strict = VerdictConfig { policy: UncertainPolicy::AcceptAbove(0.95), ..VerdictConfig::default() };
        assert!(!judge(&robot(0.20, 45.0), &p, &strict).ok);
    }

    #[test]
    fn cost_grows_with_pitch_and_closeness() {
        let r = robot(0.25, 45.0);
        let gentle = judge(&r, &portal(0.15, 0.30, 1.0, 0.0), &VerdictConfig::default());
        let steep = judge(&r, &portal(0.22, 0.24, 1.0, 0.0), &VerdictConfig::default());
        let (g, s) = (gentle.cost.unwrap(), steep.cost.unwrap());
        let lg = portal(0.15, 0.30, 1.0, 0.0).length_m();
        let ls = portal(0.22, 0.24, 1.0, 0.0).length_m();
        assert!(s / ls > g / lg, "per metre: steep {s} / {ls}, gentle {g} / {lg}");
        assert!(g >= lg);
    }

    #[test]
    fn normal_cdf_matches_known_values() {
        for (z, p) in [(0.0, 0.5), (1.0, 0.841_344_7), (-1.96, 0.024_997_9), (3.0, 0.998_650_1)] {
            assert!((normal_cdf(z) - p).abs() < 2e-7, "{z}: {}", normal_cdf(z));
        }
    }

    #[test]
    fn nan_parameters_are_refused() {
        let mut p = portal(0.15, 0.3, 1.0, 0.0);
        p.step_height_m = f64::NAN;
        assert!(!judge(&robot(0.25, 45.0), &p, &VerdictConfig::default()).ok);
    }
}
