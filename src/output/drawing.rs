//! How a stairway is drawn for one robot, in the Foxglove scene and the
//! RViz markers: coloured by that robot's verdict, with a label.

use nalgebra::{UnitQuaternion, Vector3};
use stairway_plugin::StairwayModel;

use crate::pipeline::Findings;

impl Findings<'_> {
    /// How a stairway is drawn for `robot` (the Foxglove scene and the RViz
    /// markers): whether it may climb it, the box's and the plane's
    /// orientations, and the label.
    pub fn drawing(&self, m: &StairwayModel, robot: &str) -> Drawing {
        let verdict = self.verdict(robot, m.id);
        let (yaw, slope) = orientation(m);
        let why = verdict.map_or_else(
            || "rests on no mapped floor".to_owned(),
            |v| if v.ok { "ok".into() } else { v.reasons.join("; ") },
        );
        Drawing {
            ok: verdict.is_some_and(|v| v.ok),
            yaw,
            slope,
            label: format!(
                "stairway {}: h {:.3} m, d {:.3} m, W {:.2} m, P {:.1} deg\n{robot}: {why}",
                m.id, m.step_height_m, m.step_depth_m, m.size_m.width, m.pitch_deg
            ),
        }
    }
}

/// A model's heading (its box) and its slope (its plane, rising along the heading).
pub fn orientation(m: &StairwayModel) -> (UnitQuaternion<f64>, UnitQuaternion<f64>) {
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), m.yaw_rad);
    (yaw, yaw * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -m.pitch_deg.to_radians()))
}

/// A stairway as drawn for one robot ([`Findings::drawing`]).
pub struct Drawing {
    /// Whether the robot may climb it (green), or not (red).
    pub ok: bool,
    /// The box's orientation: the direction of ascent.
    pub yaw: UnitQuaternion<f64>,
    /// The plane's: the direction of ascent, pitched up the slope.
    pub slope: UnitQuaternion<f64>,
    /// Its parameters and the robot's verdict in words.
    pub label: String,
}

impl Drawing {
    /// Its colour, RGB 0-1: green where the robot may climb, red where not.
    pub fn rgb(&self) -> [f32; 3] {
        if self.ok {
            [0.15, 0.7, 0.25]
        } else {
            [0.85, 0.15, 0.15]
        }
    }
}
