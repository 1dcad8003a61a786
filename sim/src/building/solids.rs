//! A building as a list of oriented boxes: what the simulator renders.

use nalgebra::{Point3, Rotation3, Vector3};

use super::description::{Building, Obstacle};
use super::{furniture, stairs};

/// What a box belongs to, for pictures and for the ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolidKind {
    /// The ground or a floor slab.
    Floor,
    /// A ceiling.
    Ceiling,
    /// A wall.
    Wall,
    /// A closed door.
    Door,
    /// An obstacle or a piece of furniture.
    Obstacle,
    /// Part of the stair flight with this index in `Building::stairs`.
    Stair(usize),
    /// A railing or a side wall of a flight.
    Railing,
    /// A ramp.
    Ramp,
}

/// An oriented box in the map frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Solid {
    /// Centre \[m\].
    pub center: Point3<f64>,
    /// Half the size along each local axis \[m\].
    pub half_m: Vector3<f64>,
    /// Rotation from the box's local axes to the map frame.
    pub map_from_box: Rotation3<f64>,
    /// Floor index the box stands on.
    pub floor: usize,
    /// What it is.
    pub kind: SolidKind,
}

impl Solid {
    /// A box whose bottom face is centred at `bottom_center`, `size` long
    /// along `yaw_rad`, tilted up by `pitch_rad` about its width axis.
    pub fn from_bottom(bottom_center: Point3<f64>, size: [f64; 3], yaw_rad: f64, pitch_rad: f64) -> Self {
        let map_from_box = Rotation3::from_euler_angles(0.0, -pitch_rad, yaw_rad);
        let half_m = Vector3::new(size[0], size[1], size[2]) / 2.0;
        let center = bottom_center + map_from_box * Vector3::new(0.0, 0.0, half_m.z);
        Self { center, half_m, map_from_box, floor: 0, kind: SolidKind::Obstacle }
    }

    /// An axis-aligned box between two corners, rotated by `yaw_rad` about the
    /// vertical through `pivot`.
    pub fn from_local_range(pivot: Point3<f64>, yaw_rad: f64, min: [f64; 3], max: [f64; 3]) -> Self {
        let map_from_box = Rotation3::from_euler_angles(0.0, 0.0, yaw_rad);
        let mid = Vector3::new(min[0] + max[0], min[1] + max[1], min[2] + max[2]) / 2.0;
        let half_m = Vector3::new(max[0] - min[0], max[1] - min[1], max[2] - min[2]) / 2.0;
        Self { center: pivot + map_from_box * mid, half_m, map_from_box, floor: 0, kind: SolidKind::Obstacle }
    }

    /// The same box, labelled.
    pub fn with(mut self, floor: usize, kind: SolidKind) -> Self {
        self.floor = floor;
        self.kind = kind;
        self
    }

    /// The eight corners.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let mut out = [self.center; 8];
        for (i, corner) in out.iter_mut().enumerate() {
            let sign = |bit: usize| if i & (1 << bit) == 0 { -1.0 } else { 1.0 };
            let local = Vector3::new(sign(0) * self.half_m.x, sign(1) * self.half_m.y, sign(2) * self.half_m.z);
            *corner = self.center + self.map_from_box * local;
        }
        out
    }

    /// Radius of the sphere around the centre that holds the box \[m\].
    pub fn bounding_radius(&self) -> f64 {
        self.half_m.norm()
    }

    /// Whether a map point lies inside the box.
    pub fn contains(&self, point: &Point3<f64>) -> bool {
        let local = self.map_from_box.inverse() * (point - self.center);
        (0..3).all(|k| local[k].abs() <= self.half_m[k])
    }
}

/// Every box of a building: floors, ceilings, walls, doors, obstacles,
/// furniture, stairs and ramps.
pub fn building_solids(building: &Building) -> Vec<Solid> {
    let mut out = Vec::new();
    floors_and_ceilings(building, &mut out);
    let elevation = |name: &str| floor_index(building, name).map(|i| (i, building.floors[i].elevation_m));
    for w in &building.walls {
        let Some((i, z)) = elevation(&w.floor) else {
            continue;
        };
        let (dx, dy) = (w.to_m[0] - w.from_m[0], w.to_m[1] - w.from_m[1]);
        let height = w.height_m.unwrap_or(building.floors[i].height_m);
        let bottom = Point3::new((w.from_m[0] + w.to_m[0]) / 2.0, (w.from_m[1] + w.to_m[1]) / 2.0, z);
        let size = [dx.hypot(dy) + w.thickness_m, w.thickness_m, height];
        out.push(Solid::from_bottom(bottom, size, dy.atan2(dx), 0.0).with(i, SolidKind::Wall));
    }
    for d in building.doors.iter().filter(|d| d.closed) {
        let Some((i, z)) = elevation(&d.floor) else {
            continue;
        };
        let bottom = Point3::new(d.position_m[0], d.position_m[1], z);
        let size = [d.width_m, 0.05, d.height_m];
        out.push(Solid::from_bottom(bottom, size, d.yaw_deg.to_radians(), 0.0).with(i, SolidKind::Door));
    }
    for o in &building.obstacles {
        let Some((i, z)) = elevation(&o.floor) else {
            continue;
        };
        let kind = if o.kind == "ceiling" { SolidKind::Ceiling } else { SolidKind::Obstacle };
        out.push(obstacle_solid(o, z).with(i, kind));
    }
    for f in &building.furniture {
        let Some((i, z)) = elevation(&f.floor) else {
            continue;
        };
        out.extend(furniture::solids(f, z).into_iter().map(|s| s.with(i, SolidKind::Obstacle)));
    }
    for (k, s) in building.stairs.iter().enumerate() {
        let Some((i, z)) = elevation(&s.floor) else {
            continue;
        };
        let top_height = elevation(&s.to_floor).map_or(3.0, |(j, _)| building.floors[j].height_m);
        out.extend(stairs::solids(s, z, top_height).into_iter().map(|(solid, kind)| {
            let kind = if kind { SolidKind::Stair(k) } else { SolidKind::Railing };
            solid.with(i, kind)
        }));
    }
    for r in &building.ramps {
        let Some((i, z)) = elevation(&r.floor) else {
            continue;
        };
        out.extend(ramp_solids(r, z).into_iter().map(|s| s.with(i, SolidKind::Ramp)));
    }
    out
}

/// Index of the floor with this name.
pub(crate) fn floor_index(building: &Building, name: &str) -> Option<usize> {
    building.floors.iter().position(|f| f.name == name)
}

fn obstacle_solid(o: &Obstacle, floor_z: f64) -> Solid {
    let bottom = Point3::new(o.position_m[0], o.position_m[1], floor_z + o.position_m[2]);
    Solid::from_bottom(bottom, o.size_m, o.yaw_deg.to_radians(), o.pitch_deg.to_radians())
}

fn floors_and_ceilings(building: &Building, out: &mut Vec<Solid>) {
    let extent = plan_extent(building);
    for (i, floor) in building.floors.iter().enumerate() {
        let z = floor.elevation_m;
        if i == 0 && floor.slabs.is_empty() {
            // The ground: large enough that no camera in the building sees its end.
            let ground = Solid::from_local_range(Point3::origin(), 0.0, [-200.0, -200.0, z - 1.0], [200.0, 200.0, z]);
            out.push(ground.with(0, SolidKind::Floor));
        }
        for s in &floor.slabs {
            let slab = [s[0], s[1], z - floor.slab_thickness_m];
            out.push(Solid::from_local_range(Point3::origin(), 0.0, slab, [s[2], s[3], z]).with(i, SolidKind::Floor));
        }
        let is_top = i + 1 == building.floors.len();
        if floor.ceiling && is_top {
            let top = z + floor.height_m;
            let areas = if floor.slabs.is_empty() { vec![extent] } else { floor.slabs.clone() };
            for a in areas {
                let ceiling =
                    Solid::from_local_range(Point3::origin(), 0.0, [a[0], a[1], top], [a[2], a[3], top + 0.2]);
                out.push(ceiling.with(i, SolidKind::Ceiling));
            }
        }
    }
}

/// The XY rectangle `[x_min, y_min, x_max, y_max]` holding every wall, slab
/// and stair of the building, or a 20 m square when it has none.
pub fn plan_extent(building: &Building) -> [f64; 4] {
    let mut e = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    let mut grow = |x: f64, y: f64| {
        e = [e[0].min(x), e[1].min(y), e[2].max(x), e[3].max(y)];
    };
    for w in &building.walls {
        grow(w.from_m[0], w.from_m[1]);
        grow(w.to_m[0], w.to_m[1]);
    }
    for s in building.floors.iter().flat_map(|f| &f.slabs) {
        grow(s[0], s[1]);
        grow(s[2], s[3]);
    }
    for s in &building.stairs {
        grow(s.foot_m[0], s.foot_m[1]);
    }
    if e[0].is_finite() {
        e
    } else {
        [-10.0, -10.0, 10.0, 10.0]
    }
}

fn ramp_solids(r: &super::description::Ramp, floor_z: f64) -> Vec<Solid> {
    let pitch = (r.rise_m / r.length_m).atan();
    let thickness = 0.1;
    let yaw = r.yaw_deg.to_radians();
    let slope_length = r.length_m.hypot(r.rise_m);
    let (axis_x, axis_y) = (yaw.cos(), yaw.sin());
    // The ramp's top surface runs from the foot (at floor level) to the top edge.
    let top_mid = Point3::new(
        r.foot_m[0] + axis_x * r.length_m / 2.0,
        r.foot_m[1] + axis_y * r.length_m / 2.0,
        floor_z + r.rise_m / 2.0,
    );
    let map_from_box = Rotation3::from_euler_angles(0.0, -pitch, yaw);
    let center = top_mid - map_from_box * Vector3::new(0.0, 0.0, thickness / 2.0);
    let half_m = Vector3::new(slope_length / 2.0, r.width_m / 2.0, thickness / 2.0);
    let slab = Solid { center, half_m, map_from_box, floor: 0, kind: SolidKind::Ramp };
    // The block under the upper end, so the ramp is not a floating board.
    let top = Point3::new(r.foot_m[0] + axis_x * r.length_m, r.foot_m[1] + axis_y * r.length_m, floor_z);
    let support = Solid::from_local_range(top, yaw, [0.0, -r.width_m / 2.0, 0.0], [0.6, r.width_m / 2.0, r.rise_m]);
    vec![slab, support]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_bottom_puts_the_bottom_face_where_asked() {
        let s = Solid::from_bottom(Point3::new(1.0, 2.0, 0.5), [2.0, 1.0, 3.0], 0.3, 0.0);
        assert!((s.center - Point3::new(1.0, 2.0, 2.0)).norm() < 1e-12);
        let lowest = s.corners().iter().map(|c| c.z).fold(f64::INFINITY, f64::min);
        assert!((lowest - 0.5).abs() < 1e-12);
    }

    #[test]
    fn pitched_box_tilts_upward_along_its_length() {
        let s = Solid::from_bottom(Point3::origin(), [2.0, 1.0, 0.0], 0.0, 30f64.to_radians());
        let front = s.center + s.map_from_box * Vector3::new(1.0, 0.0, 0.0);
        assert!(front.z > 0.49 && front.x > 0.8, "{front:?}");
    }
}
