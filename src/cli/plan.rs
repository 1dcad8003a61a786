//! `stairway plan`: a path across floors for one robot, on a building's
//! surveyed maps.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use serde_json::json;
use stairway::output::floors::save_floors;
use stairway_costmap::{FloorPlanner, Plan, RobotProfile, VerdictConfig, Waypoint};
use stairway_sim::building::SurveyedMap;

/// Arguments of `stairway plan`.
#[derive(clap::Args)]
pub struct PlanArgs {
    /// A building file, or a folder holding exactly one.
    #[arg(long)]
    building: PathBuf,
    /// A robot profile (TOML).
    #[arg(long)]
    robot: PathBuf,
    /// Start: `FLOOR,X,Y` (floor by name or index, metres) or a place the building names.
    #[arg(long)]
    from: String,
    /// Goal: `FLOOR,X,Y` or a place name.
    #[arg(long)]
    to: String,
    /// Grid resolution \[m/cell\].
    #[arg(long, default_value_t = 0.05)]
    resolution: f64,
    /// Folder for the pictures of each floor with the path.
    #[arg(long, default_value = "out/plan")]
    out: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Parses `FLOOR,X,Y` or a place name.
pub fn parse_place(map: &SurveyedMap, text: &str) -> Result<Waypoint> {
    place_or(map, text, false)
}

/// A place name, or three comma-separated values: `FLOOR,X,Y`, or
/// `X,Y,FLOOR` when `floor_last`.
pub fn place_or(map: &SurveyedMap, text: &str, floor_last: bool) -> Result<Waypoint> {
    if let Some(w) = map.place(text) {
        return Ok(w);
    }
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let form = if floor_last { "X,Y,FLOOR" } else { "FLOOR,X,Y" };
    let (floor, x, y) = match parts.as_slice() {
        [x, y, floor] if floor_last => (floor, x, y),
        [floor, x, y] => (floor, x, y),
        _ => {
            let names: Vec<&str> = map.places.iter().map(|(n, _)| n.as_str()).collect();
            bail!("{text:?}: neither {form} nor a place of this building ({})", names.join(", "));
        }
    };
    waypoint(map, text, floor, x, y)
}

/// The point `X`, `Y` on `FLOOR` (by name, or by index among the map's
/// floors) that `text` spelled out.
fn waypoint(map: &SurveyedMap, text: &str, floor: &str, x: &str, y: &str) -> Result<Waypoint> {
    let floor = match map.floor_index(floor) {
        Some(i) => i,
        None => floor
            .parse::<usize>()
            .ok()
            .filter(|&i| i < map.floor_names.len())
            .with_context(|| format!("{text:?}: no floor {floor:?} (floors: {})", map.floor_names.join(", ")))?,
    };
    let coord = |v: &str| v.parse::<f64>().ok().filter(|v| v.is_finite());
    let (Some(x), Some(y)) = (coord(x), coord(y)) else {
        bail!("{text:?}: X and Y must be numbers in metres");
    };
    Ok(Waypoint { floor, xy_m: [x, y] })
}

pub fn run(args: &PlanArgs) -> Result<()> {
    let building = super::flags::load_building(&args.building)?;
    if !(args.resolution > 0.005 && args.resolution <= 1.0) {
        bail!("--resolution {}: must be over 0.005 and at most 1 m", args.resolution);
    }
    let robot = RobotProfile::load(&args.robot)?;
    let map = SurveyedMap::of(&building, args.resolution);
    let (from, to) = (parse_place(&map, &args.from)?, parse_place(&map, &args.to)?);
    let name = robot.name.clone();
    let mut planner = FloorPlanner::new(map.floors.clone(), map.portals.clone(), robot, VerdictConfig::default())?;
    let plan = planner.plan(from, to)?;
    let pictures = save_floors(&planner, Some(&plan), &args.out, |f| format!("{name}-{}.png", map.floor_names[f]))?;
    let stairways: Vec<&str> = plan.stairways.iter().map(|s| s.label.as_str()).collect();
    if args.json {
        let out = json!({
            "robot": name,
            "building": building.name,
            "reachable": plan.reachable,
            "length_m": plan.reachable.then_some(plan.length_m),
            "cost": plan.reachable.then_some(plan.cost),
            "floor_changes": plan.floor_changes(),
            "stairways": stairways,
            "reasons": plan.reasons,
            "pictures": pictures,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    let at = |w: Waypoint| format!("{} ({:.2}, {:.2})", map.floor_names[w.floor], w.xy_m[0], w.xy_m[1]);
    println!("plan for {name} in {}: {} -> {}", building.name, at(from), at(to));
    print_plan(&plan, "  ");
    println!("  pictures: {}", pictures.join(", "));
    Ok(())
}

/// Prints a plan's summary and reasons, each line after `indent`.
pub fn print_plan(plan: &Plan, indent: &str) {
    if plan.reachable {
        let used: Vec<String> =
            plan.stairways.iter().map(|s| format!("{} ({})", s.label, if s.up { "up" } else { "down" })).collect();
        println!(
            "{indent}path: {:.1} m, cost {:.1}, {} floor change(s){}",
            plan.length_m,
            plan.cost,
            plan.floor_changes(),
            if used.is_empty() { String::new() } else { format!(" by {}", used.join(", ")) }
        );
    } else {
        println!("{indent}no path");
    }
    for r in &plan.reasons {
        println!("{indent}  {r}");
    }
}
