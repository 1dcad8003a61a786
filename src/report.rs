//! The report's schema: one entry of `report.json`'s `stairways`, which a
//! node also publishes on `stairway/<robot-id>/stairways` and the fleet
//! merges.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use stairway_costmap::Verdict;
use stairway_plugin::{BoxSize, Portal, Seen, SeenFrom, StairwayModel};

use crate::pipeline::Findings;

impl Findings<'_> {
    /// The report's `stairways` array.
    pub fn stairways_json(&self) -> Vec<Value> {
        self.mapper.stairways().into_iter().map(|m| self.stairway_json(m)).collect()
    }

    /// One entry of the report's `stairways`.
    pub fn stairway_json(&self, m: &StairwayModel) -> Value {
        serde_json::to_value(self.stairway_report(m)).unwrap_or(Value::Null)
    }

    /// One entry of the report's `stairways`, typed.
    pub fn stairway_report(&self, m: &StairwayModel) -> StairwayReport {
        let traversable = self
            .verdicts
            .iter()
            .map(|(robot, _)| {
                let entry = match self.verdict(&robot.name, m.id) {
                    Some(v) => Traversable::of(v),
                    None => Traversable::unanchored(),
                };
                (robot.name.clone(), entry)
            })
            .collect();
        let p = self.portal_of(m.id).map(|(_, p)| p);
        let e = &m.std_error;
        StairwayReport {
            id: m.id,
            observations: m.observations,
            centroid_m: m.centroid_m,
            size_m: m.size_m,
            yaw_rad: m.yaw_rad,
            pitch_deg: m.pitch_deg,
            step_height_m: m.step_height_m,
            step_depth_m: m.step_depth_m,
            step_count: m.step_count,
            bottom_m: m.bottom_m,
            top_m: m.top_m,
            std_error: ReportStdErrors {
                step_height_m: e.step_height_m,
                step_depth_m: e.step_depth_m,
                width_m: e.width_m,
                pitch_deg: e.pitch_deg,
            },
            converged: m.converged,
            seen: m.seen,
            seen_from: m.seen_from,
            bottom_floor: p.and_then(|p| p.bottom_floor),
            top_floor: p.and_then(|p| p.top_floor),
            traversable,
        }
    }
}

/// One entry of the report's `stairways` (DESIGN.md): what `report.json`
/// holds and what a node publishes on `stairway/<robot-id>/stairways`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StairwayReport {
    /// The model's id (stable within one run of one robot).
    pub id: usize,
    /// Detector observations aggregated.
    pub observations: usize,
    /// Bounding-box centroid in the map frame \[m\].
    pub centroid_m: [f64; 3],
    /// Bounding-box size \[m\].
    pub size_m: BoxSize,
    /// Direction of ascent, from the map's x axis \[rad\].
    pub yaw_rad: f64,
    /// Slope \[deg\].
    pub pitch_deg: f64,
    /// Riser height \[m\].
    pub step_height_m: f64,
    /// Tread depth \[m\].
    pub step_depth_m: f64,
    /// Steps seen.
    pub step_count: u32,
    /// Foot of the flight, on the floor \[m\].
    pub bottom_m: [f64; 3],
    /// Head of the flight \[m\].
    pub top_m: [f64; 3],
    /// Standard errors (`null` where unknown).
    pub std_error: ReportStdErrors,
    /// Whether the estimates are stable over the last refits.
    pub converged: bool,
    /// What was seen of the flight (`foot`, `head`, `sides`): without its
    /// head the flight may go on beyond `step_count`; without both sides
    /// `size_m.width` is a lower bound. Absent reads as seen whole.
    #[serde(default = "Seen::whole")]
    pub seen: Seen,
    /// Where the flight was seen from: `below`, `above` or `both`. Absent reads as `below`.
    #[serde(default)]
    pub seen_from: SeenFrom,
    /// The floor at its foot, when mapped.
    #[serde(default)]
    pub bottom_floor: Option<usize>,
    /// The floor at its head, when mapped.
    #[serde(default)]
    pub top_floor: Option<usize>,
    /// Each robot's verdict, by robot name.
    #[serde(default)]
    pub traversable: BTreeMap<String, Traversable>,
}

impl StairwayReport {
    /// Why this entry cannot be a stairway, if it cannot: a value that is
    /// not finite or out of its range.
    pub fn problem(&self) -> Option<String> {
        let finite = [self.yaw_rad, self.pitch_deg, self.step_height_m, self.step_depth_m, self.size_m.height]
            .into_iter()
            .chain([self.size_m.width, self.size_m.depth])
            .chain(self.centroid_m)
            .chain(self.bottom_m)
            .chain(self.top_m)
            .all(f64::is_finite);
        if !finite {
            return Some(format!("stairway {}: a value is not a finite number", self.id));
        }
        let far = self.centroid_m.iter().chain(&self.bottom_m).chain(&self.top_m).any(|v| v.abs() > 1e5);
        if far {
            return Some(format!("stairway {}: a position lies beyond 100 km", self.id));
        }
        if !(0.0..=90.0).contains(&self.pitch_deg)
            || !(0.0..=2.0).contains(&self.step_height_m)
            || !(0.0..=5.0).contains(&self.step_depth_m)
            || [self.size_m.height, self.size_m.width, self.size_m.depth].iter().any(|v| !(0.0..=1000.0).contains(v))
        {
            return Some(format!("stairway {}: pitch, step or size out of range", self.id));
        }
        let e = &self.std_error;
        if [e.step_height_m, e.step_depth_m, e.width_m, e.pitch_deg].iter().any(|v| *v < 0.0) {
            return Some(format!("stairway {}: a negative standard error", self.id));
        }
        None
    }

    /// The standard errors as the plugin holds them.
    pub fn std_errors(&self) -> stairway_plugin::StdErrors {
        let e = &self.std_error;
        stairway_plugin::StdErrors {
            step_height_m: e.step_height_m,
            step_depth_m: e.step_depth_m,
            width_m: e.width_m,
            pitch_deg: e.pitch_deg,
        }
    }

    /// This stairway as a portal from floor `bottom` to `top`.
    pub fn portal(&self, bottom: Option<usize>, top: Option<usize>) -> Portal {
        Portal {
            stairway: self.id,
            name: None,
            bottom_floor: bottom,
            top_floor: top,
            bottom_m: self.bottom_m,
            top_m: self.top_m,
            step_height_m: self.step_height_m,
            step_depth_m: self.step_depth_m,
            width_m: self.size_m.width,
            pitch_deg: self.pitch_deg,
            step_count: self.step_count,
            std_error: self.std_errors(),
            seen: self.seen,
        }
    }
}

/// The report's standard errors; JSON `null` (an unknown error) reads as NaN.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReportStdErrors {
    /// Step height \[m\].
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub step_height_m: f64,
    /// Step depth \[m\].
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub step_depth_m: f64,
    /// Width \[m\].
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub width_m: f64,
    /// Pitch \[deg\].
    #[serde(deserialize_with = "stairway_plugin::nan_if_null")]
    pub pitch_deg: f64,
}

/// One robot's verdict in the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Traversable {
    /// Whether its planner may use the stairway.
    pub ok: bool,
    /// Why not, or what is uncertain.
    pub reasons: Vec<String>,
    /// The outcome before the uncertainty policy (absent when unanchored).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome: Option<stairway_costmap::Traversability>,
    /// Probability of being within every limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probability: Option<f64>,
    /// Cost of the traversal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost: Option<f64>,
}

impl Traversable {
    /// The entry of a verdict.
    pub fn of(v: &Verdict) -> Self {
        Self {
            ok: v.ok,
            reasons: v.reasons.clone(),
            outcome: Some(v.outcome),
            probability: Some(v.probability),
            cost: v.cost,
        }
    }

    /// The entry of a stairway that rests on no mapped floor.
    pub fn unanchored() -> Self {
        Self {
            ok: false,
            reasons: vec!["the stairway rests on no mapped floor".into()],
            outcome: None,
            probability: None,
            cost: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The office's main stairway as a node reports it.
    fn main_stairway() -> StairwayReport {
        serde_json::from_str(
            r#"{"id":0,"observations":150,"centroid_m":[5.775,1.004,0.952],
            "size_m":{"height":1.742,"width":1.175,"depth":2.514},"yaw_rad":3.1407,"pitch_deg":31.95,
            "step_height_m":0.1742,"step_depth_m":0.2794,"step_count":10,"bottom_m":[7.032,1.003,0.00004],
            "top_m":[4.518,1.005,1.743],"std_error":{"step_height_m":0.0002,"step_depth_m":0.0001,
            "width_m":0.0134,"pitch_deg":null},"converged":true}"#,
        )
        .expect("a report entry")
    }

    #[test]
    fn a_plausible_entry_has_no_problem_and_a_null_error_reads_as_unknown() {
        let s = main_stairway();
        assert_eq!(s.problem(), None);
        assert!(s.std_error.pitch_deg.is_nan(), "null is an unknown error, not 0");
        assert!(s.traversable.is_empty() && s.bottom_floor.is_none(), "absent keys take their defaults");
        let p = s.portal(Some(0), Some(1));
        assert_eq!((p.width_m, p.step_count, p.top_floor), (1.175, 10, Some(1)));
    }

    #[test]
    fn every_kind_of_impossible_entry_is_named() {
        type Spoil = fn(&mut StairwayReport);
        let cases: [(&str, Spoil); 6] = [
            ("not a finite number", |s| s.pitch_deg = f64::NAN),
            ("not a finite number", |s| s.size_m.width = f64::INFINITY),
            ("beyond 100 km", |s| s.top_m[0] = 2e5),
            ("out of range", |s| s.pitch_deg = 95.0),
            ("out of range", |s| s.step_height_m = -0.1),
            ("negative standard error", |s| s.std_error.width_m = -0.01),
        ];
        for (want, spoil) in cases {
            let mut s = main_stairway();
            spoil(&mut s);
            let problem = s.problem().unwrap_or_else(|| panic!("no problem found, expected {want:?}"));
            assert!(problem.contains(want) && problem.starts_with("stairway 0"), "{problem}");
        }
    }
}
