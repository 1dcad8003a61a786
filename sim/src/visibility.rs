//! Which step edges a simulated frame shows: the ground truth against which
//! the detector's detection rate is measured ("frames that see three
//! or more step edges between 0.8 and 4.5 m, with the camera up to 60 deg off
//! the stairway's axis").
//!
//! An edge counts as seen when at least [`EdgeVisibility::min_visible_m`] of
//! its nosing line is in the image, within range and not hidden behind
//! anything, by the frame's noise-free render: a sample point of the edge is
//! visible when some pixel next to its projection shows a surface at the
//! point's own depth (within a tolerance), the nosing's riser or tread. At an
//! occluding nosing the pixels on one side show what lies behind it, farther
//! away, and those on the other its own step; behind a wall or a higher step
//! every neighbour is nearer. A nosing hidden behind a flight's head, seen
//! from above along the flight's own slope, projects onto the head's
//! silhouette, where every neighbour shows either the floor in front (nearer)
//! or what lies beyond (farther): it is not seen, though it lies within a
//! pixel of the silhouette. The sensor must also
//! have seen it: at least half of the 5 x 5 pixels around the projection
//! hold a reading in the sensor's depth image (a tread seen at grazing
//! incidence from far away returns almost nothing, and neither the paper's
//! detector nor any other can find an edge that borders no data).

use nalgebra::{Isometry3, Point3, Vector3};
use stairway_plugin::{DepthImage, PinholeCamera};

use super::render::IdealFrame;
use crate::building::StairTruth;

/// What "a seen step edge" means.
#[derive(Clone, Copy, Debug)]
pub struct EdgeVisibility {
    /// Nearest range counted \[m\] (camera z).
    pub min_range_m: f64,
    /// Farthest range counted \[m\].
    pub max_range_m: f64,
    /// Visible length an edge needs \[m\]. Default 0.3 m: 40 px at 4.3 m, the detector's default shortest line.
    pub min_visible_m: f64,
    /// How far from the edge's depth a pixel's surface may be and still show
    /// it \[m\]: 3 cm, over the few millimetres a pixel's footprint spans on a
    /// riser or tread next to the nosing at these ranges, and under a step's
    /// rise or run.
    pub tolerance_m: f64,
}

impl Default for EdgeVisibility {
    fn default() -> Self {
        Self { min_range_m: 0.8, max_range_m: 4.5, min_visible_m: 0.3, tolerance_m: 0.03 }
    }
}

/// What one frame shows of one stairway.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StairInView {
    /// Index into the truth list.
    pub stair: usize,
    /// Step edges seen.
    pub edges: usize,
    /// Range (camera z) of the nearest and the farthest seen edge's midpoint \[m\]; 0 when none is seen.
    pub range_m: [f64; 2],
    /// Angle between the camera's viewing direction and the flight's
    /// direction of travel from where the camera is, both in the ground
    /// plane \[deg\]: ascent before the head, descent past it; 0 =
    /// looking straight up (or down) the flight.
    pub off_axis_deg: f64,
}

/// Fewest seen step edges for a frame to qualify: the detector's own
/// `min_lines`, and the paper's "three or more step edges".
pub const QUALIFYING_EDGES: usize = 3;
/// Farthest off the flight's axis a qualifying frame looks \[deg\]: the paper's 60.
pub const QUALIFYING_OFF_AXIS_DEG: f64 = 60.0;

impl StairInView {
    /// Whether a frame showing this should give a detection: it sees
    /// [`QUALIFYING_EDGES`] step edges in range, at most
    /// [`QUALIFYING_OFF_AXIS_DEG`] off the flight's axis.
    pub fn qualifies(&self) -> bool {
        self.edges >= QUALIFYING_EDGES && self.off_axis_deg <= QUALIFYING_OFF_AXIS_DEG
    }
}

impl EdgeVisibility {
    /// The stairways of `truth` that `ideal` (rendered from `map_from_camera`) shows.
    pub fn in_view(
        &self,
        truth: &[StairTruth],
        camera: &PinholeCamera,
        map_from_camera: &Isometry3<f64>,
        ideal: &IdealFrame,
        sensor: &DepthImage,
    ) -> Vec<StairInView> {
        let camera_from_map = map_from_camera.inverse();
        let view = map_from_camera.rotation * Vector3::z();
        let view_yaw = view.y.atan2(view.x);
        truth
            .iter()
            .enumerate()
            .map(|(stair, t)| {
                let (mut edges, mut range_m) = (0, [f64::INFINITY, 0.0f64]);
                for [a, b] in &t.edges_m {
                    let (a, b) = (Point3::from(*a), Point3::from(*b));
                    if self.visible_length(&a, &b, camera, &camera_from_map, (ideal, sensor)) >= self.min_visible_m {
                        edges += 1;
                        let z = (camera_from_map * nalgebra::center(&a, &b)).z;
                        range_m = [range_m[0].min(z), range_m[1].max(z)];
                    }
                }
                if edges == 0 {
                    range_m = [0.0; 2];
                }
                // At the head: past the top nosing along the direction of ascent.
                let (c, along) =
                    (map_from_camera.translation.vector, Vector3::new(t.yaw_rad.cos(), t.yaw_rad.sin(), 0.0));
                let above = (c - Vector3::from(t.top_m)).dot(&along) > 0.0;
                let travel = if above { t.yaw_rad + std::f64::consts::PI } else { t.yaw_rad };
                let off = (view_yaw - travel).to_degrees().rem_euclid(360.0);
                StairInView { stair, edges, range_m, off_axis_deg: off.min(360.0 - off) }
            })
            .collect()
    }

    fn visible_length(
        &self,
        a: &Point3<f64>,
        b: &Point3<f64>,
        camera: &PinholeCamera,
        camera_from_map: &Isometry3<f64>,
        images: (&IdealFrame, &DepthImage),
    ) -> f64 {
        const STEP_M: f64 = 0.02;
        let length = (b - a).norm();
        let samples = (length / STEP_M).ceil().max(1.0) as usize;
        let seen = (0..samples)
            .filter(|&k| {
                let p = a + (b - a) * ((k as f64 + 0.5) / samples as f64);
                self.sample_visible(&(camera_from_map * p), camera, images)
            })
            .count();
        seen as f64 * length / samples as f64
    }

    fn sample_visible(
        &self,
        p: &Point3<f64>,
        camera: &PinholeCamera,
        (ideal, sensor): (&IdealFrame, &DepthImage),
    ) -> bool {
        if p.z < self.min_range_m || p.z > self.max_range_m {
            return false;
        }
        let Some((u, v)) = camera.project(p) else { return false };
        let (u, v) = (u.round() as i64, v.round() as i64);
        let (w, h) = (i64::from(ideal.width), i64::from(ideal.height));
        if u < 2
            || v < 2
            || u >= w - 2
            || v >= h - 2
            || (sensor.width(), sensor.height()) != (ideal.width, ideal.height)
        {
            return false;
        }
        let unhidden = (-1..=1).any(|dv| {
            (-1..=1).any(|du| {
                let z = f64::from(ideal.depth_m[((v + dv) * w + u + du) as usize]);
                z > 0.0 && (z - p.z).abs() <= self.tolerance_m
            })
        });
        let readings = (-2..=2)
            .flat_map(|dv| (-2..=2).map(move |du| (u + du, v + dv)))
            .filter(|&(x, y)| sensor.get(x as u32, y as u32).is_some())
            .count();
        unhidden && readings >= 13
    }
}
