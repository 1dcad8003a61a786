//! The serde model of a building file. Every length is in metres and every
//! angle in degrees (the unit is in each key); positions are in the building's
//! `map` frame, z up, the ground floor at z = 0. Each field's default is
//! stated in its doc comment; unknown keys are an error.

use serde::{Deserialize, Serialize};

/// One building: floors, walls, doors, obstacles, furniture, stair flights,
/// ramps, named places, and what a simulated robot looks at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Building {
    /// Short name of the building.
    pub name: String,
    /// What the scene is for, in one sentence. Default empty.
    #[serde(default)]
    pub description: String,
    /// The floors, lowest first.
    pub floors: Vec<Floor>,
    /// Walls as segments on a floor.
    #[serde(default)]
    pub walls: Vec<Wall>,
    /// Doors: closed ones are solid panels, open ones are only a named opening.
    #[serde(default)]
    pub doors: Vec<Door>,
    /// Boxes of any kind (pillars, crates, stacked boxes).
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// Furniture made of several boxes.
    #[serde(default)]
    pub furniture: Vec<FurnitureItem>,
    /// Straight stair flights.
    #[serde(default)]
    pub stairs: Vec<Stair>,
    /// Ramps.
    #[serde(default)]
    pub ramps: Vec<Ramp>,
    /// Named places (`start`, `goal`) for planning.
    #[serde(default)]
    pub places: Vec<Place>,
    /// Points a simulated teleoperator sweeps the camera over, besides the stairs.
    #[serde(default)]
    pub views: Vec<View>,
    /// Corridor routes a simulated robot can drive.
    #[serde(default)]
    pub paths: Vec<Path>,
}

/// One floor of the building.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Floor {
    /// Name of the floor, unique in the building.
    pub name: String,
    /// Height of the walking surface above the ground floor \[m\].
    pub elevation_m: f64,
    /// Floor-to-ceiling height \[m\]. Default `2.8`.
    #[serde(default = "default_floor_height_m")]
    pub height_m: f64,
    /// Rectangles `[x_min, y_min, x_max, y_max]` of walkable slab \[m\]. The
    /// lowest floor may leave this empty: it stands on the infinite ground.
    #[serde(default)]
    pub slabs: Vec<[f64; 4]>,
    /// Thickness of the slab under this floor \[m\]. Default `0.25`.
    #[serde(default = "default_slab_thickness_m")]
    pub slab_thickness_m: f64,
    /// Whether to put a ceiling over this floor's slabs (the top floor's
    /// ceiling; lower floors get the underside of the next slab). Default `true`.
    #[serde(default = "default_true")]
    pub ceiling: bool,
}

/// A straight wall on one floor, from floor level up.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    /// Name of the floor it stands on.
    pub floor: String,
    /// One end of the wall's centre line `[x, y]` \[m\].
    pub from_m: [f64; 2],
    /// The other end `[x, y]` \[m\].
    pub to_m: [f64; 2],
    /// Thickness \[m\]. Default `0.15`.
    #[serde(default = "default_wall_thickness_m")]
    pub thickness_m: f64,
    /// Height above the floor \[m\]. Default: the floor's height.
    #[serde(default)]
    pub height_m: Option<f64>,
}

/// A door in a wall opening.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Door {
    /// Name of the door. Default empty.
    #[serde(default)]
    pub name: String,
    /// Name of the floor.
    pub floor: String,
    /// Centre of the opening at floor level `[x, y]` \[m\].
    pub position_m: [f64; 2],
    /// Direction of the door's plane (along the wall) \[deg\]. Default `0`.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Width of the panel \[m\]. Default `0.9`.
    #[serde(default = "default_door_width_m")]
    pub width_m: f64,
    /// Height of the panel \[m\]. Default `2.0`.
    #[serde(default = "default_door_height_m")]
    pub height_m: f64,
    /// A closed door is a solid panel; an open one is not drawn. Default `true`.
    #[serde(default = "default_true")]
    pub closed: bool,
}

/// A box on a floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// What it is (free text, for pictures and reports; `"ceiling"` marks a
    /// ceiling panel, which pictures and free space ignore). Default `"box"`.
    #[serde(default = "default_box_kind")]
    pub kind: String,
    /// Name of the floor.
    pub floor: String,
    /// Centre of the box's bottom face `[x, y, z]`, z above the floor \[m\].
    pub position_m: [f64; 3],
    /// Size `[length along yaw, width, height]` \[m\].
    pub size_m: [f64; 3],
    /// Heading of the box's length \[deg\]. Default `0`.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Tilt of the box's length upward about its width axis \[deg\]. Default `0`.
    #[serde(default)]
    pub pitch_deg: f64,
}

/// The kinds of furniture the simulator can build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FurnitureKind {
    /// A table: top and four legs.
    Table,
    /// A chair: seat, back and four legs.
    Chair,
    /// An open bookshelf: sides, back and evenly spaced shelves.
    Bookshelf,
    /// A bench: a seat board on two supports.
    Bench,
    /// A radiator: a row of vertical fins.
    Radiator,
    /// A railing: posts and a top rail, free-standing.
    Railing,
    /// A closed cabinet or desk block.
    Cabinet,
}

/// A piece of furniture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FurnitureItem {
    /// What it is.
    pub kind: FurnitureKind,
    /// Name of the floor.
    pub floor: String,
    /// Centre of its footprint `[x, y]` \[m\].
    pub position_m: [f64; 2],
    /// Heading of its length \[deg\]. Default `0`.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Size `[length, depth, height]` \[m\]. Default: the kind's usual size.
    #[serde(default)]
    pub size_m: Option<[f64; 3]>,
    /// Shelf, fin or post count where the kind has them. Default: the kind's usual.
    #[serde(default)]
    pub count: Option<u32>,
}

/// A straight stair flight from one floor up to another.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stair {
    /// Name of the stairway, unique in the building.
    pub name: String,
    /// Floor at its foot.
    pub floor: String,
    /// Floor at its top; must lie `steps * rise_m` above the foot's floor.
    pub to_floor: String,
    /// Centre of the first riser's foot `[x, y]` \[m\].
    pub foot_m: [f64; 2],
    /// Direction of ascent in the map's XY plane \[deg\].
    pub yaw_deg: f64,
    /// Number of risers from the foot floor to the top.
    pub steps: u32,
    /// Riser height \[m\].
    pub rise_m: f64,
    /// Tread depth, riser to riser \[m\].
    pub run_m: f64,
    /// Clear width \[m\].
    pub width_m: f64,
    /// How far each tread's nosing overhangs the riser below \[m\]. Default `0.0`.
    #[serde(default)]
    pub nosing_m: f64,
    /// Open risers: treads are slabs with gaps between them. Default `false`.
    #[serde(default)]
    pub open_risers: bool,
    /// Thickness of an open-riser tread slab \[m\]. Default `0.04`.
    #[serde(default = "default_tread_thickness_m")]
    pub tread_thickness_m: f64,
    /// Walls along the sides of the flight, up to the top floor's ceiling:
    /// `true` (both), `false`, `"left"` or `"right"` (seen from the foot). Default `false`.
    #[serde(default)]
    pub side_walls: Sides,
    /// Railings (posts and an inclined top rail) along the sides: `true`,
    /// `false`, `"left"` or `"right"`. Default `false`.
    #[serde(default)]
    pub railings: Sides,
    /// Balusters under the railings, this far apart along the flight \[m\]
    /// (a balustrade); `0` for posts at every other step only. Default `0`.
    #[serde(default)]
    pub baluster_spacing_m: f64,
    /// Depth of the landing slab beyond the last riser \[m\]. Default `1.0`.
    #[serde(default = "default_landing_m")]
    pub top_landing_m: f64,
    /// A landing part-way up the flight. Default: none.
    #[serde(default)]
    pub mid_landing: Option<MidLanding>,
}

/// Which sides of a flight something runs along, seen from its foot. In a
/// building file, `true`, `false`, `"both"`, `"none"`, `"left"` or `"right"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Sides {
    /// Neither side.
    #[default]
    None,
    /// The left side only (positive across the ascent).
    Left,
    /// The right side only.
    Right,
    /// Both sides.
    Both,
}

impl Sides {
    /// The sides it covers, as signs across the ascent (`1.0` left, `-1.0` right).
    pub fn signs(self) -> &'static [f64] {
        match self {
            Self::None => &[],
            Self::Left => &[1.0],
            Self::Right => &[-1.0],
            Self::Both => &[-1.0, 1.0],
        }
    }

    /// Whether it covers any side.
    pub fn any(self) -> bool {
        self != Self::None
    }
}

impl From<bool> for Sides {
    fn from(both: bool) -> Self {
        if both {
            Self::Both
        } else {
            Self::None
        }
    }
}

impl Serialize for Sides {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::None => serializer.serialize_bool(false),
            Self::Both => serializer.serialize_bool(true),
            Self::Left => serializer.serialize_str("left"),
            Self::Right => serializer.serialize_str("right"),
        }
    }
}

impl<'de> Deserialize<'de> for Sides {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Flag(bool),
            Name(String),
        }
        match Raw::deserialize(deserializer)? {
            Raw::Flag(b) => Ok(b.into()),
            Raw::Name(name) => match name.as_str() {
                "both" => Ok(Self::Both),
                "none" => Ok(Self::None),
                "left" => Ok(Self::Left),
                "right" => Ok(Self::Right),
                other => Err(serde::de::Error::custom(format!(
                    "sides {other:?}: expected true, false, \"both\", \"none\", \"left\" or \"right\""
                ))),
            },
        }
    }
}

/// A flat landing inside a straight flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MidLanding {
    /// The landing is the tread of this riser (1-based), lengthened.
    pub after_step: u32,
    /// Depth of the landing along the ascent \[m\].
    pub depth_m: f64,
}

/// A straight ramp rising along its heading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ramp {
    /// Name of the ramp. Default empty.
    #[serde(default)]
    pub name: String,
    /// Floor at its foot.
    pub floor: String,
    /// Centre of its lower edge `[x, y]` \[m\].
    pub foot_m: [f64; 2],
    /// Direction of ascent \[deg\].
    pub yaw_deg: f64,
    /// Horizontal length \[m\].
    pub length_m: f64,
    /// Total rise \[m\].
    pub rise_m: f64,
    /// Width \[m\].
    pub width_m: f64,
}

/// A named position for planning (`start`, `goal`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Place {
    /// Name of the place.
    pub name: String,
    /// Name of the floor.
    pub floor: String,
    /// Position `[x, y]` \[m\].
    pub position_m: [f64; 2],
}

/// Something a simulated teleoperator points the camera at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct View {
    /// Name of the view.
    pub name: String,
    /// Name of the floor.
    pub floor: String,
    /// The point looked at `[x, y]` \[m\].
    pub target_m: [f64; 2],
    /// Direction from which it is seen, from the target towards the robot
    /// \[deg\]. Default `180` (looked at from -x).
    #[serde(default = "default_view_from_deg")]
    pub from_deg: f64,
}

/// A route of waypoints on one floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Path {
    /// Name of the route.
    pub name: String,
    /// Name of the floor.
    pub floor: String,
    /// Waypoints `[x, y]` \[m\], driven in order.
    pub waypoints_m: Vec<[f64; 2]>,
}

fn default_floor_height_m() -> f64 {
    2.8
}
fn default_slab_thickness_m() -> f64 {
    0.25
}
fn default_wall_thickness_m() -> f64 {
    0.15
}
fn default_door_width_m() -> f64 {
    0.9
}
fn default_door_height_m() -> f64 {
    2.0
}
fn default_box_kind() -> String {
    "box".to_owned()
}
fn default_tread_thickness_m() -> f64 {
    0.04
}
fn default_landing_m() -> f64 {
    1.0
}
fn default_view_from_deg() -> f64 {
    180.0
}
fn default_true() -> bool {
    true
}
