//! Stair flights: their boxes and their ground truth.
//!
//! Along the direction of ascent, riser `i` (1-based) stands at `s_i`, with
//! `s_1 = 0` at the foot and `s_{i+1} = s_i + run_m` (or the mid-flight
//! landing's depth after its step). The nosing edge of step `i` is the front
//! top edge of the tread (or, for `i = steps`, of the top landing) that riser
//! `i` carries: at `s_i - nosing_m` along the ascent and `i * rise_m` up.

use nalgebra::{Point3, Vector2};
use serde::{Deserialize, Serialize};

use super::description::Stair;
use super::solids::Solid;

/// The measured facts of one stair flight, in the map frame: what the
/// modeler's estimates are checked against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StairTruth {
    /// Name from the building file.
    pub name: String,
    /// Floor at the foot.
    pub floor: String,
    /// Floor at the top.
    pub to_floor: String,
    /// Riser height \[m\].
    pub step_height_m: f64,
    /// Tread depth \[m\].
    pub step_depth_m: f64,
    /// Clear width \[m\].
    pub width_m: f64,
    /// Pitch of the nosing line from horizontal \[deg\].
    pub pitch_deg: f64,
    /// Number of risers.
    pub step_count: u32,
    /// Direction of ascent in the map's XY plane \[rad\].
    pub yaw_rad: f64,
    /// Foot of the first riser, centre of the flight, on the lower floor \[m\].
    pub bottom_m: [f64; 3],
    /// Top of the last riser, centre of the flight, on the upper floor \[m\].
    pub top_m: [f64; 3],
    /// Centre of the box holding the nosing edges \[m\].
    pub centroid_m: [f64; 3],
    /// Rise of the flight (floor to floor), width, and horizontal run from
    /// the first riser to the last \[m\].
    pub size_m: StairSize,
    /// The nosing edges, lowest first: each `[[x, y, z], [x, y, z]]` from the
    /// left end to the right end seen from the foot \[m\].
    pub edges_m: Vec<[[f64; 3]; 2]>,
}

/// Dimensions of a flight \[m\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StairSize {
    /// Vertical rise, floor to floor \[m\].
    pub height: f64,
    /// Width across the flight \[m\].
    pub width: f64,
    /// Horizontal run, first riser to last \[m\].
    pub depth: f64,
}

/// Positions `s_1..=s_steps` of the risers along the ascent \[m\].
fn riser_positions(stair: &Stair) -> Vec<f64> {
    let mut s = Vec::with_capacity(stair.steps as usize);
    let mut along = 0.0;
    for i in 1..=stair.steps {
        s.push(along);
        let landing = stair.mid_landing.as_ref().filter(|m| m.after_step == i);
        along += landing.map_or(stair.run_m, |m| m.depth_m);
    }
    s
}

struct Frame {
    foot: Point3<f64>,
    yaw: f64,
}

impl Frame {
    fn point(&self, along: f64, across: f64, up: f64) -> [f64; 3] {
        let (c, s) = (self.yaw.cos(), self.yaw.sin());
        [self.foot.x + c * along - s * across, self.foot.y + s * along + c * across, self.foot.z + up]
    }
    fn solid(&self, min: [f64; 3], max: [f64; 3]) -> Solid {
        Solid::from_local_range(self.foot, self.yaw, min, max)
    }
}

fn frame(stair: &Stair, floor_z: f64) -> Frame {
    Frame { foot: Point3::new(stair.foot_m[0], stair.foot_m[1], floor_z), yaw: stair.yaw_deg.to_radians() }
}

/// The boxes of a flight, each flagged `true` when it is part of the steps
/// (treads, risers, landing) and `false` for side walls and railings.
/// `top_floor_height_m` is the upper floor's ceiling height, for side walls.
pub(crate) fn solids(stair: &Stair, floor_z: f64, top_floor_height_m: f64) -> Vec<(Solid, bool)> {
    let f = frame(stair, floor_z);
    let s = riser_positions(stair);
    let n = s.len();
    let (hw, rise, nose) = (stair.width_m / 2.0, stair.rise_m, stair.nosing_m);
    let end = s[n - 1] + stair.top_landing_m.max(0.05);
    let mut out = Vec::new();
    for i in 0..n {
        let top = (i + 1) as f64 * rise;
        let back = if i + 1 < n { s[i + 1] } else { end };
        let front = s[i] - nose;
        if stair.open_risers {
            out.push((f.solid([front, -hw, top - stair.tread_thickness_m], [back, hw, top]), true));
        } else if nose > 0.0 {
            let slab = 0.03f64.min(rise / 2.0);
            out.push((f.solid([front, -hw, top - slab], [back, hw, top]), true));
            out.push((f.solid([s[i], -hw, 0.0], [back, hw, top - slab]), true));
        } else {
            out.push((f.solid([s[i], -hw, 0.0], [back, hw, top]), true));
        }
    }
    let pitch = (rise / stair.run_m).atan();
    if stair.open_risers {
        // Stringers carry the open treads along both sides.
        for side in [-1.0, 1.0] {
            out.push((stringer(&f, side * (hw + 0.03), s[n - 1], n as f64 * rise, pitch), false));
        }
    }
    let height = n as f64 * rise + top_floor_height_m;
    for side in stair.side_walls.signs() {
        let y = side * (hw + 0.06);
        out.push((f.solid([-0.1, y - 0.06, 0.0], [end, y + 0.06, height]), false));
    }
    for side in stair.railings.signs() {
        let rail = railing(&f, &s, side * (hw + 0.03), rise, pitch, stair.baluster_spacing_m);
        out.extend(rail.into_iter().map(|r| (r, false)));
    }
    out
}

fn stringer(f: &Frame, across: f64, run: f64, rise: f64, pitch: f64) -> Solid {
    let length = run.hypot(rise);
    let mid = f.point(run / 2.0, across, rise / 2.0 - 0.1);
    let mut solid = Solid::from_bottom(Point3::from(mid), [length, 0.04, 0.2], f.yaw, pitch);
    solid.center.z -= 0.1;
    solid
}

/// Posts at every other step and an inclined top rail, `HEIGHT` above the
/// nosings; with `baluster_spacing_m > 0`, balusters that far apart as well
/// (each standing on the tread it rises from).
fn railing(f: &Frame, s: &[f64], across: f64, rise: f64, pitch: f64, baluster_spacing_m: f64) -> Vec<Solid> {
    const HEIGHT: f64 = 0.9;
    /// A baluster's square section \[m\] (turned wooden ones are 3-5 cm).
    const BALUSTER_M: f64 = 0.03;
    let mut out = Vec::new();
    for (i, along) in s.iter().enumerate().step_by(2) {
        let top = (i + 1) as f64 * rise;
        out.push(f.solid([along + 0.1, across - 0.02, top], [along + 0.14, across + 0.02, top + HEIGHT]));
    }
    if baluster_spacing_m > 0.0 {
        let last = s[s.len() - 1];
        let mut along = s[0] + baluster_spacing_m / 2.0;
        while along < last + baluster_spacing_m / 2.0 {
            // The tread under this point: the last riser at or before it.
            let step = s.iter().rposition(|&r| r <= along).unwrap_or(0);
            let top = (step + 1) as f64 * rise;
            let half = BALUSTER_M / 2.0;
            out.push(f.solid([along - half, across - half, top], [along + half, across + half, top + HEIGHT]));
            along += baluster_spacing_m;
        }
    }
    let (first, last) = (s[0] + 0.12, s[s.len() - 1] + 0.12);
    let (z0, z1) = (rise + HEIGHT, s.len() as f64 * rise + HEIGHT);
    let mid = f.point((first + last) / 2.0, across, (z0 + z1) / 2.0);
    let length = (last - first).hypot(z1 - z0);
    out.push(Solid::from_bottom(Point3::from(mid), [length, 0.05, 0.05], f.yaw, pitch));
    out
}

impl StairTruth {
    /// The ground truth of a flight whose foot stands at `floor_z`.
    pub fn of(stair: &Stair, floor_z: f64) -> Self {
        let f = frame(stair, floor_z);
        let s = riser_positions(stair);
        let n = s.len();
        let hw = stair.width_m / 2.0;
        let edges_m: Vec<[[f64; 3]; 2]> = (0..n)
            .map(|i| {
                let (along, up) = (s[i] - stair.nosing_m, (i + 1) as f64 * stair.rise_m);
                [f.point(along, hw, up), f.point(along, -hw, up)]
            })
            .collect();
        let run = s[n - 1];
        let height = n as f64 * stair.rise_m;
        let first_edge = Vector2::new(s[0] - stair.nosing_m, stair.rise_m);
        let last_edge = Vector2::new(s[n - 1] - stair.nosing_m, height);
        let mid = (first_edge + last_edge) / 2.0;
        Self {
            name: stair.name.clone(),
            floor: stair.floor.clone(),
            to_floor: stair.to_floor.clone(),
            step_height_m: stair.rise_m,
            step_depth_m: stair.run_m,
            width_m: stair.width_m,
            pitch_deg: (stair.rise_m / stair.run_m).atan().to_degrees(),
            step_count: stair.steps,
            yaw_rad: f.yaw,
            bottom_m: f.point(0.0, 0.0, 0.0),
            top_m: f.point(run, 0.0, height),
            centroid_m: f.point(mid.x, 0.0, mid.y),
            size_m: StairSize { height, width: stair.width_m, depth: run },
            edges_m,
        }
    }
}
