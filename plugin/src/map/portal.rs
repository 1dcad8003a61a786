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

    /// Direction of ascent in the map's XY plane \[rad\].
    pub fn yaw_rad(&self) -> f64 {
        (self.top_m[1] - self.bottom_m[1]).atan2(self.top_m[0] - self.bottom_m[0])
    }

    /// Whether the map-frame point `xy_m` lies over the flight: between its
    /// foot and its head along the ascent, within half its width across.
    pub fn covers(&self, xy_m: [f64; 2]) -> bool {
        let (c, s) = (self.yaw_rad().cos(), self.yaw_rad().sin());
        let run = (self.top_m[0] - self.bottom_m[0]).hypot(self.top_m[1] - self.bottom_m[1]);
        let (dx, dy) = (xy_m[0] - self.bottom_m[0], xy_m[1] - self.bottom_m[1]);
        (0.0..=run).contains(&(dx * c + dy * s)) && (-dx * s + dy * c).abs() <= self.width_m / 2.0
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
