//! Scene families: seeded random flights of the kinds buildings have, each
//! family reported on its own (walled, one side open, balustrade, oblique,
//! tall). The ranges are those of stairs in use, not of one scene:
//! risers 10-22 cm, treads 22-35 cm, widths 0.8-2.0 m, nosings 0-3 cm,
//! cameras 0.3-1.0 m high and tilted from 10 deg up to 30 deg down, on a
//! body that rocks by a few tenths of a degree the odometry never reports.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use stairway_sim::building::{self, Building, Sides};
use stairway_sim::SimConfig;

/// A family of scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// Walls on both sides.
    Walled,
    /// A wall on one side; the other open, with a handrail on posts or none.
    OneSideOpen,
    /// Free-standing, balusters 10-15 cm apart and a handrail on both sides.
    Balustrade,
    /// Any of the above, approached 20-45 deg off the flight's axis.
    Oblique,
    /// 12-20 risers, the head beyond the sensor's range from the foot; half with a landing half-way.
    Tall,
}

impl Family {
    /// Every family, in report order.
    pub const ALL: [Family; 5] =
        [Family::Walled, Family::OneSideOpen, Family::Balustrade, Family::Oblique, Family::Tall];

    /// Its key in `stairway eval --json`.
    pub fn key(self) -> &'static str {
        match self {
            Family::Walled => "walled",
            Family::OneSideOpen => "one_side_open",
            Family::Balustrade => "balustrade",
            Family::Oblique => "oblique",
            Family::Tall => "tall",
        }
    }
}

/// Flights per family.
pub const FLIGHTS_PER_FAMILY: u64 = 20;

/// What the sides of a flight are.
#[derive(Clone, Copy, Debug)]
struct SideKind {
    walls: Sides,
    railings: Sides,
    baluster_spacing_m: f64,
}

fn side_kind(family: Family, rng: &mut Pcg64Mcg) -> SideKind {
    match family {
        Family::Walled => SideKind { walls: Sides::Both, railings: Sides::None, baluster_spacing_m: 0.0 },
        Family::OneSideOpen => {
            let (wall, open) =
                if rng.random_bool(0.5) { (Sides::Left, Sides::Right) } else { (Sides::Right, Sides::Left) };
            let railings = if rng.random_bool(0.5) { open } else { Sides::None };
            SideKind { walls: wall, railings, baluster_spacing_m: 0.0 }
        }
        Family::Balustrade => {
            SideKind { walls: Sides::None, railings: Sides::Both, baluster_spacing_m: rng.random_range(0.10..0.15) }
        }
        Family::Oblique | Family::Tall => {
            let base = [Family::Walled, Family::OneSideOpen, Family::Balustrade][rng.random_range(0..3)];
            side_kind(base, rng)
        }
    }
}

/// Flight `seed` of `family`: its building file and its simulation config.
pub fn flight(family: Family, seed: u64) -> (String, SimConfig) {
    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ (family as u64 + 1).wrapping_mul(0x5851_F42D_4C95_7F2D));
    let rise: f64 = rng.random_range(0.10..0.22);
    let run: f64 = rng.random_range(0.22..0.35);
    let width: f64 = rng.random_range(0.8..2.0);
    let nosing: f64 = rng.random_range(0.0..0.03);
    let steps: u32 = if family == Family::Tall { rng.random_range(12..=20) } else { rng.random_range(3..=14) };
    let sides = side_kind(family, &mut rng);
    let landing = (family == Family::Tall && seed % 2 == 1).then(|| (steps / 2, rng.random_range(0.9..1.3)));
    let mut config = SimConfig { seed, ..SimConfig::default() };
    config.mount.height_m = rng.random_range(0.3..1.0);
    // The issue's tilt is -30 (down) to +10 (up); the mount's is positive down.
    config.mount.tilt_deg = rng.random_range(-10.0..30.0);
    config.mount.body_sway_deg = rng.random_range(0.2..0.4);
    if family == Family::Oblique {
        let a: f64 = rng.random_range(20.0..45.0);
        let b: f64 = rng.random_range(20.0..45.0);
        config.trajectory.sweep_headings_deg = vec![a, -b];
    }
    let name = format!("{}-{seed}", family.key());
    let text = scene_text(&name, (rise, run, width, nosing, steps), sides, landing);
    (text, config)
}

/// The building: a hall 8 m across with the flight rising along +x from
/// x = 0. A walled flight stands in an opening of the hall's end wall, as
/// the random set's do; any other stands free in a longer hall, so that
/// whatever is open beside it shows the floor and the walls beyond.
fn scene_text(
    name: &str,
    (rise, run, width, nosing, steps): (f64, f64, f64, f64, u32),
    sides: SideKind,
    landing: Option<(u32, f64)>,
) -> String {
    scene_with_upper(name, (rise, run, width, nosing, steps), sides, landing, Upper::Landing)
}

/// What the flight arrives on.
#[derive(Clone, Copy, Debug)]
enum Upper {
    /// A landing as wide as the flight, 2.5 m deep.
    Landing,
    /// A storey over the whole hall, open over the flight and `well_before_m` before its foot.
    Storey { well_before_m: f64 },
}

fn scene_with_upper(
    name: &str,
    (rise, run, width, nosing, steps): (f64, f64, f64, f64, u32),
    sides: SideKind,
    landing: Option<(u32, f64)>,
    upper: Upper,
) -> String {
    let extra = landing.map_or(0.0, |(_, depth)| depth - run);
    let last = f64::from(steps - 1) * run + extra;
    let top = f64::from(steps) * rise;
    let far = last + 2.5;
    let half = width / 2.0;
    let storey = matches!(upper, Upper::Storey { .. });
    let (end_x, walls) = hall_walls(sides.walls == Sides::Both && !storey, half, far);
    let (hall_height, slabs, top_landing) = match upper {
        Upper::Landing => {
            ((top + 2.2).max(3.0), format!("[[{last}, {}, {far}, {}]]", -(half + 0.12), half + 0.12), 2.5)
        }
        // The storey's slab is the hall's ceiling; the flight's side walls end at its head.
        Upper::Storey { well_before_m } => {
            let gap = half + 0.12;
            let slabs = format!(
                "[[{last}, -4.0, {end_x}, 4.0], [-7.0, -4.0, {last}, {ngap}], [-7.0, {gap}, {last}, 4.0], [-7.0, {ngap}, {before}, {gap}]]",
                ngap = -gap,
                before = -well_before_m,
            );
            // A floor is at least 1 m high; the hall's walls then stand where the storey's do.
            (top.max(1.05), slabs, 0.05)
        }
    };
    let mut text = format!(
        r#"name = "{name}"
description = "{name}: {steps} steps of {rise:.3} x {run:.3} m, {width:.2} m wide"

[[floors]]
name = "hall"
elevation_m = 0.0
height_m = {hall_height}

[[floors]]
name = "landing"
elevation_m = {top}
slabs = {slabs}

[[stairs]]
name = "{name}"
floor = "hall"
to_floor = "landing"
foot_m = [0.0, 0.0]
yaw_deg = 0.0
steps = {steps}
rise_m = {rise}
run_m = {run}
width_m = {width}
nosing_m = {nosing}
side_walls = {walls}
railings = {railings}
baluster_spacing_m = {spacing}
top_landing_m = {top_landing}
"#,
        walls = sides_text(sides.walls),
        railings = sides_text(sides.railings),
        spacing = sides.baluster_spacing_m,
    );
    if let Some((after, depth)) = landing {
        text.push_str(&format!("mid_landing = {{ after_step = {after}, depth_m = {depth} }}\n"));
    }
    let floors: &[&str] = if storey { &["hall", "landing"] } else { &["hall"] };
    for floor in floors {
        for (from, to) in &walls {
            text.push_str(&format!(
                "\n[[walls]]\nfloor = \"{floor}\"\nfrom_m = [{}, {}]\nto_m = [{}, {}]\n",
                from[0], from[1], to[0], to[1]
            ));
        }
    }
    text
}

/// A wall's two ends in the plan \[m\].
type Wall = ([f64; 2], [f64; 2]);

/// The hall's walls, 8 m wide from x = -7 m, and where they end along x: a
/// hall walled up to the flight's foot (`walled_foot`, the flight in a
/// well between its side walls) ends at x = 0 with a gap for the flight;
/// any other runs on to 1.5 m past `far`.
fn hall_walls(walled_foot: bool, half_width: f64, far: f64) -> (f64, Vec<Wall>) {
    let end_x = if walled_foot { 0.0 } else { far + 1.5 };
    let mut walls = vec![([-7.0, -4.0], [end_x, -4.0]), ([-7.0, 4.0], [end_x, 4.0]), ([-7.0, -4.0], [-7.0, 4.0])];
    if walled_foot {
        let gap = half_width + 0.12;
        walls.push(([0.0, -4.0], [0.0, -gap]));
        walls.push(([0.0, gap], [0.0, 4.0]));
    } else {
        walls.push(([end_x, -4.0], [end_x, 4.0]));
    }
    (end_x, walls)
}

fn sides_text(sides: Sides) -> &'static str {
    match sides {
        Sides::None => "false",
        Sides::Both => "true",
        Sides::Left => "\"left\"",
        Sides::Right => "\"right\"",
    }
}

/// The seeded flights of `family`, as evaluation jobs.
pub fn jobs(family: Family) -> anyhow::Result<Vec<(String, Building, SimConfig)>> {
    (1..=FLIGHTS_PER_FAMILY)
        .map(|seed| {
            let (text, config) = flight(family, seed);
            let name = format!("{}-{seed}", family.key());
            let b = building::parse(&text, Path::new(&name))?;
            Ok((name, b, config))
        })
        .collect()
}

/// A descending view: flight `seed`'s geometry seen from its head, the
/// robot on the storey above it, driving to within 0.3-1.0 m of the head
/// with the camera pitched 25-45 deg down.
fn head_view(config: &mut SimConfig, rng: &mut Pcg64Mcg) {
    config.floor = Some("landing".into());
    config.mount.tilt_deg = rng.random_range(25.0..45.0);
    config.trajectory.head_near_m = rng.random_range(0.3..1.0);
}

/// The flights of the descending sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DescendingSet {
    /// The five paper trials' geometries and the random set's ranges, walled.
    Walled,
    /// The one-side-open and balustrade families' flights.
    Open,
}

impl DescendingSet {
    /// Its key in `stairway eval --json`.
    pub fn key(self) -> &'static str {
        match self {
            DescendingSet::Walled => "descending",
            DescendingSet::Open => "descending_open",
        }
    }
}

/// A flight seen from its head, as an evaluation job.
fn head_job(
    name: String,
    geometry: (f64, f64, f64, f64, u32),
    sides: SideKind,
    mut config: SimConfig,
    rng: &mut Pcg64Mcg,
) -> anyhow::Result<(String, Building, SimConfig)> {
    head_view(&mut config, rng);
    let upper = Upper::Storey { well_before_m: rng.random_range(0.5..2.5) };
    let text = scene_with_upper(&name, geometry, sides, None, upper);
    let b = building::parse(&text, Path::new(&name))?;
    Ok((name, b, config))
}

/// The seeded flights of a descending set. `trials` holds the paper's trials
/// (their first flight's geometry is taken, in a storey of its own).
pub fn descending_jobs(set: DescendingSet, trials: &Path) -> anyhow::Result<Vec<(String, Building, SimConfig)>> {
    let mut jobs = Vec::new();
    match set {
        DescendingSet::Walled => {
            for (k, name) in super::TRIALS.iter().enumerate() {
                let b = building::load(&trials.join(format!("{name}.toml")))?;
                let s = b.stairs.first().ok_or_else(|| anyhow::anyhow!("{name}: no stairway"))?;
                let sides =
                    SideKind { walls: s.side_walls, railings: s.railings, baluster_spacing_m: s.baluster_spacing_m };
                let geometry = (s.rise_m, s.run_m, s.width_m, s.nosing_m, s.steps);
                let mut rng = Pcg64Mcg::seed_from_u64(0xD0_5CE0 + k as u64);
                jobs.push(head_job(format!("{name}-down"), geometry, sides, SimConfig::default(), &mut rng)?);
            }
            for seed in 1..=FLIGHTS_PER_FAMILY {
                let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0xDE5C_E4D5);
                let geometry = (
                    rng.random_range(0.10..0.22),
                    rng.random_range(0.22..0.35),
                    rng.random_range(0.8..2.0),
                    0.0,
                    rng.random_range(3..=14),
                );
                let mut config = SimConfig { seed, ..SimConfig::default() };
                config.mount.height_m = rng.random_range(0.3..0.6);
                let sides = side_kind(Family::Walled, &mut rng);
                jobs.push(head_job(format!("descending-{seed}"), geometry, sides, config, &mut rng)?);
            }
        }
        DescendingSet::Open => {
            for family in [Family::OneSideOpen, Family::Balustrade] {
                for seed in 1..=FLIGHTS_PER_FAMILY / 2 {
                    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x0BE4_D0A4 ^ (family as u64) << 32);
                    let geometry = (
                        rng.random_range(0.10..0.22),
                        rng.random_range(0.22..0.35),
                        rng.random_range(0.8..2.0),
                        rng.random_range(0.0..0.03),
                        rng.random_range(3..=14),
                    );
                    let sides = side_kind(family, &mut rng);
                    let mut config = SimConfig { seed, ..SimConfig::default() };
                    config.mount.height_m = rng.random_range(0.3..1.0);
                    config.mount.body_sway_deg = rng.random_range(0.2..0.4);
                    let name = format!("{}-down-{seed}", family.key());
                    jobs.push(head_job(name, geometry, sides, config, &mut rng)?);
                }
            }
        }
    }
    Ok(jobs)
}
