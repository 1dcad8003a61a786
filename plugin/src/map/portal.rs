//! A stairway anchored in the map: a portal edge from a landing on one
//! floor to a landing on another.

use serde::{Deserialize, Serialize};

use crate::model::{Seen, StairwayModel, StdErrors};

/// A stairway as a passage between floors, with the parameters a robot's
/// limits are checked against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Portal {
    /// Id of the stairway it anchors.
    pub stairway: usize,
    /// A human name (a building's stairway name), if any.
    pub name: Option<String>,
    /// Index of the floor at the foot, lowest floor 0, or `None` when
    /// nothing is mapped down there yet (a flight seen from its head): the
    /// portal then leads down to an unexplored floor.
    pub bottom_floor: Option<usize>,
    /// Index of the floor at the top, or `None` when nothing is mapped up
    /// there yet: the portal then leads to an exploration frontier.
    pub top_floor: Option<usize>,
    /// Foot of the flight, centred across it, on the lower floor \[m\].
    pub bottom_m: [f64; 3],
    /// Head of the flight, centred across it, on the upper floor \[m\].
    pub top_m: [f64; 3],
    /// Step height h \[m\].
    pub step_height_m: f64,
    /// Step depth d \[m\].
    pub step_depth_m: f64,
    /// Clear width W \[m\].
    pub width_m: f64,
    /// Pitch P \[deg\].
    pub pitch_deg: f64,
    /// Number of steps.
    pub step_count: u32,
    /// Standard errors of h, d, W and P; zero for surveyed ground truth.
    pub std_error: StdErrors,
    /// What was seen of the flight: without its head, `step_count` is a
    /// lower bound; without both sides, `width_m` is. Absent reads as whole.
    #[serde(default = "Seen::whole")]
    pub seen: Seen,
}

/// Two flights are one past a landing when they ascend within this of the same way \[rad\] (20 deg).
pub const LANDING_YAW_RAD: f64 = 0.35;

/// The deepest landing two flights can be one across \[m\]: building codes ask a landing as deep
/// as the flight is wide, and 2 m holds the widest of common flights (a few cm of overlap of the
/// two models' ends are allowed the other way).
pub const LANDING_M: f64 = 2.0;

impl Portal {
    /// The portal of a modeled stairway between two floors.
    pub fn from_model(model: &StairwayModel, bottom_floor: Option<usize>, top_floor: Option<usize>) -> Self {
        Self {
            stairway: model.id,
            name: None,
            bottom_floor,
            top_floor,
            bottom_m: model.bottom_m,
            top_m: model.top_m,
            step_height_m: model.step_height_m,
            step_depth_m: model.step_depth_m,
            width_m: model.width_m(),
            pitch_deg: model.pitch_deg,
            step_count: model.step_count,
            std_error: model.std_error,
            seen: model.seen,
        }
    }

    /// Whether `upper` carries this flight on past a landing: its foot on
    /// the floor this one's head reaches, the two ascending the same way
    /// (within `LANDING_YAW_RAD`), and the landing between them at most
    /// `LANDING_M` deep and no wider off the axis than half the narrower width.
    pub fn continues_into(&self, upper: &Portal) -> bool {
        if self.top_floor.is_none() || self.top_floor != upper.bottom_floor {
            return false;
        }
        let [along, across] = self.offset_from(self.top_m, [upper.bottom_m[0], upper.bottom_m[1]]);
        crate::angle::gap(upper.yaw_rad(), self.yaw_rad()) < LANDING_YAW_RAD
            && (-0.3..=LANDING_M).contains(&along)
            && across.abs() <= self.width_m.min(upper.width_m) / 2.0
    }

    /// One flight of this one and `upper`, which [`continues_into`](Self::continues_into) it
    /// past a landing: from this foot to that head, the steps of both, and of
    /// each parameter the value that asks most of a robot (the higher step,
    /// the shallower tread, the narrower width, the steeper pitch).
    pub fn joined(&self, upper: &Portal) -> Portal {
        let (lo, up) = (self, upper);
        // Of a parameter and its standard error, the half's whose value asks more.
        let pick = |value: fn(&Portal) -> f64, error: fn(&StdErrors) -> f64, lower_asks_more: fn(f64, f64) -> bool| {
            let from = if lower_asks_more(value(lo), value(up)) { lo } else { up };
            (value(from), error(&from.std_error))
        };
        let (h, sh) = pick(|p| p.step_height_m, |e| e.step_height_m, |a, b| a >= b);
        let (d, sd) = pick(|p| p.step_depth_m, |e| e.step_depth_m, |a, b| a <= b);
        let (w, sw) = pick(|p| p.width_m, |e| e.width_m, |a, b| a <= b);
        let (p, sp) = pick(|p| p.pitch_deg, |e| e.pitch_deg, |a, b| a >= b);
        Portal {
            stairway: lo.stairway,
            name: lo.name.clone().or_else(|| up.name.clone()),
            bottom_floor: lo.bottom_floor,
            top_floor: up.top_floor,
            bottom_m: lo.bottom_m,
            top_m: up.top_m,
            step_height_m: h,
            step_depth_m: d,
            width_m: w,
            pitch_deg: p,
            step_count: lo.step_count + up.step_count,
            std_error: StdErrors { step_height_m: sh, step_depth_m: sd, width_m: sw, pitch_deg: sp },
            seen: Seen { foot: lo.seen.foot, head: up.seen.head, sides: lo.seen.sides.min(up.seen.sides) },
        }
    }

    /// Direction of ascent in the map's XY plane \[rad\].
    pub fn yaw_rad(&self) -> f64 {
        (self.top_m[1] - self.bottom_m[1]).atan2(self.top_m[0] - self.bottom_m[0])
    }

    /// Whether the map-frame point `xy_m` lies over the flight: between its
    /// foot and its head along the ascent, within half its width across.
    pub fn covers(&self, xy_m: [f64; 2]) -> bool {
        let [along, across] = self.offset_from(self.bottom_m, xy_m);
        (0.0..=self.run_m()).contains(&along) && across.abs() <= self.width_m / 2.0
    }

    /// Where `xy_m` lies from the foot in the flight's own plan axes \[m\]:
    /// along the direction of ascent, and across it (to the left positive).
    pub fn offset_from_foot(&self, xy_m: [f64; 2]) -> [f64; 2] {
        self.offset_from(self.bottom_m, xy_m)
    }

    /// The foot-to-head distance in plan \[m\].
    pub fn run_m(&self) -> f64 {
        (self.top_m[0] - self.bottom_m[0]).hypot(self.top_m[1] - self.bottom_m[1])
    }

    /// `xy_m` from `origin_m` in the flight's plan axes (along its ascent, across it) \[m\].
    fn offset_from(&self, origin_m: [f64; 3], xy_m: [f64; 2]) -> [f64; 2] {
        let (c, s) = (self.yaw_rad().cos(), self.yaw_rad().sin());
        let (dx, dy) = (xy_m[0] - origin_m[0], xy_m[1] - origin_m[1]);
        [dx * c + dy * s, -dx * s + dy * c]
    }

    /// Length of the flight along its slope, foot to head \[m\].
    pub fn length_m(&self) -> f64 {
        let d: Vec<f64> = (0..3).map(|i| self.top_m[i] - self.bottom_m[i]).collect();
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    }

    /// A label for messages: the name, or `stairway N`.
    pub fn label(&self) -> String {
        self.name.clone().unwrap_or_else(|| format!("stairway {}", self.stairway))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flight ascending along +x from `x0` at `z0`, 10 steps of 18 x 28 cm, `width` wide.
    fn flight(id: usize, x0: f64, z0: f64, floors: (usize, usize), width: f64) -> Portal {
        let std = StdErrors { step_height_m: 0.001, step_depth_m: 0.002, width_m: 0.01, pitch_deg: 0.1 };
        Portal {
            stairway: id,
            name: None,
            bottom_floor: Some(floors.0),
            top_floor: Some(floors.1),
            bottom_m: [x0, 3.0, z0],
            top_m: [x0 + 2.8, 3.0, z0 + 1.8],
            step_height_m: 0.18,
            step_depth_m: 0.28,
            width_m: width,
            pitch_deg: 32.7,
            step_count: 10,
            std_error: std,
            seen: Seen { foot: true, head: true, sides: 2 },
        }
    }

    #[test]
    fn a_flight_past_a_landing_is_one_and_asks_what_the_harder_half_asks() {
        // The lab's lobby: 10 steps, a 1.2 m landing, 10 more.
        let lower = flight(3, 6.0, 0.5, (0, 1), 2.4);
        let mut upper = flight(7, 10.0, 2.3, (1, 2), 2.3);
        upper.step_height_m = 0.185;
        upper.seen = Seen { foot: false, head: true, sides: 0 };
        assert!(lower.continues_into(&upper));
        assert!(!upper.continues_into(&lower), "the lower one does not continue the upper");
        let one = lower.joined(&upper);
        assert_eq!((one.bottom_floor, one.top_floor, one.stairway, one.step_count), (Some(0), Some(2), 3, 20));
        assert_eq!((one.bottom_m, one.top_m), (lower.bottom_m, upper.top_m));
        assert_eq!((one.step_height_m, one.width_m), (0.185, 2.3));
        assert_eq!(one.seen, Seen { foot: true, head: true, sides: 0 });
        assert!(one.covers([9.0, 3.0]), "the landing lies on the joined flight");
    }

    #[test]
    fn flights_that_turn_sit_apart_or_end_on_other_floors_stay_two() {
        let lower = flight(0, 6.0, 0.5, (0, 1), 2.4);
        // A landing deeper than any between two halves of one flight.
        assert!(!lower.continues_into(&flight(1, 11.5, 2.3, (1, 2), 2.4)));
        // Beside it, off its axis by more than half a width.
        let mut beside = flight(1, 10.0, 2.3, (1, 2), 1.0);
        beside.bottom_m[1] += 1.5;
        beside.top_m[1] += 1.5;
        assert!(!lower.continues_into(&beside));
        // A switchback: the next flight comes back the other way.
        let mut back = flight(1, 10.0, 2.3, (1, 2), 2.4);
        back.top_m[0] = back.bottom_m[0] - 2.8;
        assert!(!lower.continues_into(&back));
        // Its foot on another floor than the head.
        assert!(!lower.continues_into(&flight(1, 10.0, 2.3, (2, 3), 2.4)));
    }
}
