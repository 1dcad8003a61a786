//! What ROS tools already show and Nav2 already consumes, made from the
//! findings: `nav_msgs/msg/OccupancyGrid` per floor (occupancy, and the
//! robot's costmap in nav2's published values) and a
//! `visualization_msgs/msg/MarkerArray` of the stairways.

use nalgebra::UnitQuaternion;
use stairway_costmap::{Costmap, INSCRIBED, LETHAL, NO_INFORMATION};
use stairway_plugin::{Occupancy, OccupancyGrid};

use crate::pipeline::Findings;
use crate::ros::msgs::{
    ColorRgba, Duration, Header, MapMetaData, Marker, MarkerArray, OccupancyGridMsg, Pose, Quaternion, Time,
    Vector3 as V3,
};

fn info(grid: &OccupancyGrid, stamp: Time) -> MapMetaData {
    let g = grid.geometry;
    MapMetaData {
        map_load_time: stamp,
        resolution: g.resolution_m as f32,
        width: g.cols as u32,
        height: g.rows as u32,
        origin: Pose {
            position: V3 { x: g.origin_m[0], y: g.origin_m[1], z: grid.elevation_m },
            orientation: Quaternion { w: 1.0, ..Quaternion::default() },
        },
    }
}

/// A floor's occupancy: 100 occupied, 0 free, -1 unknown; stairs are 100
/// (a driving robot must not enter a flight; the planner crosses it as a
/// portal), and so are drops (the map is not a robot's: its costmap says
/// which drops it may step down).
pub fn map_msg(grid: &OccupancyGrid, frame_id: &str, stamp: Time) -> OccupancyGridMsg {
    let data = grid
        .cells
        .iter()
        .map(|c| match c {
            Occupancy::Free => 0,
            Occupancy::Occupied | Occupancy::Stairs | Occupancy::Drop(_) => 100,
            Occupancy::Unknown => -1,
        })
        .collect();
    OccupancyGridMsg { header: Header { stamp, frame_id: frame_id.into() }, info: info(grid, stamp), data }
}

/// The floor grid in a [`map_msg`]: -1 unknown, 0 to 49 free, 50 to 100
/// occupied (stairs and drops come back as occupied, as they went out). An
/// error names what is wrong: a size that does not match its cells, a cell
/// size that is not positive, a value off the scale.
pub fn grid_of(msg: &OccupancyGridMsg) -> Result<OccupancyGrid, String> {
    let info = &msg.info;
    let (cols, rows) = (info.width as usize, info.height as usize);
    if cols.checked_mul(rows) != Some(msg.data.len()) {
        return Err(format!("{cols} x {rows} cells, but {} values", msg.data.len()));
    }
    // The f32 of the message, back to the grid's decimal resolution (0.05, not 0.0500000007).
    let resolution_m = (f64::from(info.resolution) * 1e6).round() / 1e6;
    if !(resolution_m > 0.0 && resolution_m.is_finite()) {
        return Err(format!("cell size {}: must be positive", info.resolution));
    }
    let cells = msg
        .data
        .iter()
        .map(|&v| match v {
            -1 => Ok(Occupancy::Unknown),
            0..=49 => Ok(Occupancy::Free),
            50..=100 => Ok(Occupancy::Occupied),
            other => Err(format!("cell value {other}: not -1 or 0-100")),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let origin = &info.origin.position;
    let geometry = stairway_plugin::GridGeometry { origin_m: [origin.x, origin.y], resolution_m, cols, rows };
    Ok(OccupancyGrid { geometry, elevation_m: origin.z, cells })
}

/// A nav2 cost (0-255) as nav2's costmap publisher writes it into an
/// `OccupancyGrid`: 0 free, 1-98 inflated, 99 inscribed, 100 lethal, -1 unknown.
pub fn nav2_occupancy_value(cost: u8) -> i8 {
    match cost {
        NO_INFORMATION => -1,
        LETHAL => 100,
        INSCRIBED => 99,
        0 => 0,
        c => (1 + (97 * (u32::from(c) - 1)) / 251) as i8,
    }
}

/// A floor's costmap for one robot, in nav2's published values.
pub fn costmap_msg(grid: &OccupancyGrid, costmap: &Costmap, frame_id: &str, stamp: Time) -> OccupancyGridMsg {
    let data = costmap.costs.iter().map(|&c| nav2_occupancy_value(c)).collect();
    OccupancyGridMsg { header: Header { stamp, frame_id: frame_id.into() }, info: info(grid, stamp), data }
}

fn pose(p: [f64; 3], q: UnitQuaternion<f64>) -> Pose {
    Pose { position: V3::from(p), orientation: q.into() }
}

/// Per stairway, in namespace `stairway`: its box, its plane (a thin box
/// along the slope), its step edges and a label, coloured by `robot`'s
/// verdict; first a delete-all, so stairways merged away disappear.
pub fn markers(findings: &Findings, robot: &str, stamp: Time) -> MarkerArray {
    let header = Header { stamp, frame_id: findings.frame_id.into() };
    let base = Marker { header: header.clone(), ns: "stairway".into(), ..Marker::default() };
    let mut markers = vec![Marker { action: Marker::DELETE_ALL, ..base.clone() }];
    for m in findings.mapper.stairways() {
        let drawing = findings.drawing(m, robot);
        let (yaw, slope) = (drawing.yaw, drawing.slope);
        let colour = |a: f32| {
            let [r, g, b] = drawing.rgb();
            ColorRgba { r, g, b, a }
        };
        let (h, w, d) = (m.size_m.height, m.size_m.width, m.size_m.depth);
        let id = (m.id as i32).saturating_mul(4);
        let cube = |id: i32, p: Pose, scale: V3, color: ColorRgba| Marker {
            id,
            kind: Marker::CUBE,
            pose: p,
            scale,
            color,
            ..base.clone()
        };
        markers.push(cube(id, pose(m.centroid_m, yaw), V3 { x: d, y: w, z: h }, colour(0.15)));
        markers.push(cube(id + 1, pose(m.centroid_m, slope), V3 { x: h.hypot(d), y: w, z: 0.01 }, colour(0.45)));
        markers.push(Marker {
            id: id + 2,
            kind: Marker::LINE_LIST,
            pose: pose([0.0; 3], UnitQuaternion::identity()),
            scale: V3 { x: 0.03, ..V3::default() },
            color: colour(1.0),
            points: m.edges_m.iter().flat_map(|e| e.map(V3::from)).collect(),
            ..base.clone()
        });
        markers.push(Marker {
            id: id + 3,
            kind: Marker::TEXT_VIEW_FACING,
            pose: pose([m.top_m[0], m.top_m[1], m.top_m[2] + 0.5], UnitQuaternion::identity()),
            scale: V3 { z: 0.2, ..V3::default() },
            color: colour(1.0),
            text: drawing.label.clone(),
            lifetime: Duration::default(),
            ..base.clone()
        });
    }
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nav2_values_map_as_nav2_publishes_them() {
        assert_eq!(nav2_occupancy_value(0), 0);
        assert_eq!(nav2_occupancy_value(1), 1);
        assert_eq!(nav2_occupancy_value(252), 98);
        assert_eq!(nav2_occupancy_value(INSCRIBED), 99);
        assert_eq!(nav2_occupancy_value(LETHAL), 100);
        assert_eq!(nav2_occupancy_value(NO_INFORMATION), -1);
    }
}
