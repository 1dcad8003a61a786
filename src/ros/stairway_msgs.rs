//! The messages of the ROS 2 interface package `stairway_msgs`
//! (`ros2/stairway_msgs/`), in CDR: each stairway with its steps' edges and
//! their covariances, and each robot's verdicts. Their definitions are the
//! package's `.msg` files themselves, so the type hashes computed from them
//! ([`super::type_hash`]) are the ones a colcon build of the package gives.

use serde::{Deserialize, Serialize};
use stairway_plugin::StairwayModel;

use super::msgs::{with_deps, Header, Time, Vector3, HEADER, POINT, TIME};
use crate::pipeline::Findings;

/// The package's messages, by ROS type name.
pub mod types {
    /// One stairway.
    pub const STAIRWAY: &str = "stairway_msgs/msg/Stairway";
    /// One step edge.
    pub const STEP_EDGE: &str = "stairway_msgs/msg/StepEdge";
    /// Every stairway a robot knows of.
    pub const STAIRWAY_ARRAY: &str = "stairway_msgs/msg/StairwayArray";
    /// One verdict.
    pub const VERDICT: &str = "stairway_msgs/msg/Verdict";
    /// A robot's verdicts.
    pub const VERDICT_ARRAY: &str = "stairway_msgs/msg/VerdictArray";
}

const STEP_EDGE_MSG: &str = include_str!("../../ros2/stairway_msgs/msg/StepEdge.msg");
const STAIRWAY_MSG: &str = include_str!("../../ros2/stairway_msgs/msg/Stairway.msg");
const STAIRWAY_ARRAY_MSG: &str = include_str!("../../ros2/stairway_msgs/msg/StairwayArray.msg");
const VERDICT_MSG: &str = include_str!("../../ros2/stairway_msgs/msg/Verdict.msg");
const VERDICT_ARRAY_MSG: &str = include_str!("../../ros2/stairway_msgs/msg/VerdictArray.msg");

/// The full `ros2msg` definition of one of the package's messages, with
/// every type it uses.
pub fn definition(type_name: &str) -> Option<String> {
    let header = [("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME)];
    let edge = ("stairway_msgs/StepEdge", STEP_EDGE_MSG);
    let stairway = ("stairway_msgs/Stairway", STAIRWAY_MSG);
    let verdict = ("stairway_msgs/Verdict", VERDICT_MSG);
    Some(match type_name {
        types::STEP_EDGE => with_deps(STEP_EDGE_MSG, &[POINT]),
        types::STAIRWAY => with_deps(STAIRWAY_MSG, &[POINT, edge]),
        types::STAIRWAY_ARRAY => with_deps(STAIRWAY_ARRAY_MSG, &[header[0], header[1], stairway, POINT, edge]),
        types::VERDICT => VERDICT_MSG.to_owned(),
        types::VERDICT_ARRAY => with_deps(VERDICT_ARRAY_MSG, &[header[0], header[1], verdict]),
        _ => return None,
    })
}

/// `stairway_msgs/msg/StepEdge`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepEdge {
    /// One end \[m\].
    pub start: Vector3,
    /// The other \[m\].
    pub end: Vector3,
    /// The start's covariance, row-major \[m^2\].
    pub start_covariance: [f64; 9],
    /// The end's.
    pub end_covariance: [f64; 9],
}

/// `stairway_msgs/msg/Stairway`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Stairway {
    pub id: u32,
    pub observations: u32,
    pub centroid: Vector3,
    pub height_m: f64,
    pub width_m: f64,
    pub depth_m: f64,
    pub yaw_rad: f64,
    pub pitch_rad: f64,
    pub step_height_m: f64,
    pub step_depth_m: f64,
    pub step_count: u32,
    pub bottom: Vector3,
    pub top: Vector3,
    pub step_height_std_error_m: f64,
    pub step_depth_std_error_m: f64,
    pub width_std_error_m: f64,
    pub pitch_std_error_rad: f64,
    pub converged: bool,
    pub seen_foot: bool,
    pub seen_head: bool,
    pub seen_sides: u8,
    /// `below`, `above` or `both`.
    pub seen_from: String,
    /// -1: no floor mapped there yet.
    pub bottom_floor: i32,
    /// -1: no floor mapped there yet.
    pub top_floor: i32,
    pub edges: Vec<StepEdge>,
    pub contributing_robots: Vec<String>,
}

/// `stairway_msgs/msg/StairwayArray`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StairwayArray {
    /// The map frame and the stamp of the frame that last changed a model.
    pub header: Header,
    /// Who publishes it.
    pub robot_id: String,
    /// The stairways.
    pub stairways: Vec<Stairway>,
}

/// `stairway_msgs/msg/Verdict`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Verdict {
    pub robot: String,
    pub stairway: u32,
    pub ok: bool,
    pub probability: f64,
    /// NaN where refused.
    pub cost: f64,
    pub reasons: Vec<String>,
}

/// `stairway_msgs/msg/VerdictArray`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VerdictArray {
    /// The map frame and the stamp.
    pub header: Header,
    /// Every robot's verdict on every anchored stairway.
    pub verdicts: Vec<Verdict>,
}

/// The covariance of an edge end: standard errors `along` the ascent,
/// `across` the flight and `up`, on the axes of a flight heading `yaw`.
fn covariance(yaw: f64, [along, across, up]: [f64; 3]) -> [f64; 9] {
    let axes = [[yaw.cos(), yaw.sin(), 0.0], [-yaw.sin(), yaw.cos(), 0.0], [0.0, 0.0, 1.0]];
    let mut c = [0.0; 9];
    for (axis, sigma) in axes.iter().zip([along, across, up]) {
        for i in 0..3 {
            for j in 0..3 {
                c[3 * i + j] += sigma * sigma * axis[i] * axis[j];
            }
        }
    }
    c
}

/// A model as the message, with the robots that saw it.
pub fn stairway(m: &StairwayModel, floors: (Option<usize>, Option<usize>), robots: Vec<String>) -> Stairway {
    let e = &m.std_error;
    // Each end's error across the flight is half the width's.
    let sigma = [e.step_depth_m, e.width_m / 2.0, e.step_height_m];
    let cov = covariance(m.yaw_rad, sigma);
    let floor = |f: Option<usize>| f.map_or(-1, |f| i32::try_from(f).unwrap_or(i32::MAX));
    Stairway {
        id: u32::try_from(m.id).unwrap_or(u32::MAX),
        observations: u32::try_from(m.observations).unwrap_or(u32::MAX),
        centroid: Vector3::from(m.centroid_m),
        height_m: m.size_m.height,
        width_m: m.size_m.width,
        depth_m: m.size_m.depth,
        yaw_rad: m.yaw_rad,
        pitch_rad: m.pitch_deg.to_radians(),
        step_height_m: m.step_height_m,
        step_depth_m: m.step_depth_m,
        step_count: m.step_count,
        bottom: Vector3::from(m.bottom_m),
        top: Vector3::from(m.top_m),
        step_height_std_error_m: e.step_height_m,
        step_depth_std_error_m: e.step_depth_m,
        width_std_error_m: e.width_m,
        pitch_std_error_rad: e.pitch_deg.to_radians(),
        converged: m.converged,
        seen_foot: m.seen.foot,
        seen_head: m.seen.head,
        seen_sides: m.seen.sides,
        seen_from: m.seen_from.name().to_owned(),
        bottom_floor: floor(floors.0),
        top_floor: floor(floors.1),
        edges: m
            .edges_m
            .iter()
            .map(|[a, b]| StepEdge {
                start: Vector3::from(*a),
                end: Vector3::from(*b),
                start_covariance: cov,
                end_covariance: cov,
            })
            .collect(),
        contributing_robots: robots,
    }
}

/// Every stairway `robot_id` reports, as the message.
pub fn stairway_array(findings: &Findings, robot_id: &str, stamp: Time) -> StairwayArray {
    let stairways = findings
        .mapper
        .stairways()
        .into_iter()
        .map(|m| {
            let p = findings.portal_of(m.id).map(|(_, p)| p);
            stairway(m, (p.and_then(|p| p.bottom_floor), p.and_then(|p| p.top_floor)), vec![robot_id.to_owned()])
        })
        .collect();
    StairwayArray {
        header: Header { stamp, frame_id: findings.frame_id.to_owned() },
        robot_id: robot_id.to_owned(),
        stairways,
    }
}

/// Every robot's verdict on every anchored stairway, as the message.
pub fn verdict_array(findings: &Findings, stamp: Time) -> VerdictArray {
    let verdicts = findings
        .verdicts
        .iter()
        .flat_map(|(robot, verdicts)| {
            verdicts.iter().zip(findings.portals).map(|(v, p)| Verdict {
                robot: robot.name.clone(),
                stairway: u32::try_from(p.stairway).unwrap_or(u32::MAX),
                ok: v.ok,
                probability: v.probability,
                cost: v.cost.unwrap_or(f64::NAN),
                reasons: v.reasons.clone(),
            })
        })
        .collect();
    VerdictArray { header: Header { stamp, frame_id: findings.frame_id.to_owned() }, verdicts }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::type_hash::type_hash;

    #[test]
    fn every_message_of_the_package_hashes() {
        for name in [types::STEP_EDGE, types::STAIRWAY, types::STAIRWAY_ARRAY, types::VERDICT, types::VERDICT_ARRAY] {
            let hash = type_hash(name, &definition(name).expect("a definition")).expect(name);
            assert!(hash.starts_with("RIHS01_") && hash.len() == 7 + 64, "{name}: {hash}");
        }
    }

    #[test]
    fn where_a_flight_was_seen_from_is_named_as_the_report_spells_it() {
        use stairway_plugin::SeenFrom;
        for from in [SeenFrom::Below, SeenFrom::Above, SeenFrom::Both] {
            assert_eq!(serde_json::to_value(from).expect("JSON"), from.name(), "{from:?}");
        }
    }

    #[test]
    fn a_covariance_holds_each_axis_variance_on_its_axis() {
        let c = covariance(std::f64::consts::FRAC_PI_2, [0.01, 0.02, 0.03]);
        // Ascending along +y: y carries the depth's variance, x the width's.
        let want = [4e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 9e-4];
        for (got, want) in c.iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{c:?}");
        }
    }
}
