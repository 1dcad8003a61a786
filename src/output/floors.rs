//! Pictures of a floor: its costmap for one robot, the stairways with
//! their verdicts, and a plan's path.

use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use stairway_costmap::{Costmap, FloorPlanner, Plan, PortalSlot, Traversability, INSCRIBED, LETHAL, NO_INFORMATION};
use stairway_plugin::{Occupancy, OccupancyGrid};

const OK: Rgb<u8> = Rgb([30, 160, 60]);
const REFUSED: Rgb<u8> = Rgb([210, 40, 40]);
const UNCERTAIN: Rgb<u8> = Rgb([230, 150, 20]);
const PATH: Rgb<u8> = Rgb([40, 90, 230]);

/// Pixels per cell.
const SCALE: u32 = 2;

/// The colour of a verdict.
pub fn verdict_colour(slot: &PortalSlot) -> Rgb<u8> {
    match (slot.verdict.ok, slot.verdict.outcome) {
        (true, _) => OK,
        (false, Traversability::Uncertain) => UNCERTAIN,
        (false, _) => REFUSED,
    }
}

/// Floor `floor`: costs in grey (white free, black lethal), stairs cells
/// tinted, each portal's flight drawn from foot to head in its verdict's
/// colour, and the plan's path on this floor in blue.
pub fn floor_picture(
    grid: &OccupancyGrid,
    costmap: &Costmap,
    floor: usize,
    portals: &[PortalSlot],
    plan: Option<&Plan>,
) -> RgbImage {
    let g = grid.geometry;
    let mut img = RgbImage::new(g.cols as u32 * SCALE, g.rows as u32 * SCALE);
    for (i, (&cell, &cost)) in grid.cells.iter().zip(&costmap.costs).enumerate() {
        let c = g.cell_at(i);
        let colour = match (cell, cost) {
            (Occupancy::Stairs, _) => Rgb([170, 200, 235]),
            (_, NO_INFORMATION) => Rgb([150, 150, 160]),
            (_, LETHAL) => Rgb([20, 20, 20]),
            (_, INSCRIBED) => Rgb([90, 90, 90]),
            (_, v) => {
                let shade = 255 - (f64::from(v) / 252.0 * 120.0) as u8;
                Rgb([shade, shade, shade])
            }
        };
        let (x, y) = (c.col as u32 * SCALE, (g.rows - 1 - c.row) as u32 * SCALE);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            img.put_pixel(x + dx, y + dy, colour);
        }
    }
    let to_px = |xy: [f64; 2]| {
        let x = (xy[0] - g.origin_m[0]) / g.resolution_m * f64::from(SCALE);
        let y = (g.rows as f64 - (xy[1] - g.origin_m[1]) / g.resolution_m) * f64::from(SCALE);
        [x as f32, y as f32]
    };
    for slot in portals {
        let p = &slot.portal;
        if p.bottom_floor != Some(floor) && p.top_floor != Some(floor) {
            continue;
        }
        let (a, b) = (to_px([p.bottom_m[0], p.bottom_m[1]]), to_px([p.top_m[0], p.top_m[1]]));
        let colour = verdict_colour(slot);
        crate::output::draw::draw_thick_segment(&mut img, a, b, colour, 2);
        let end = if p.bottom_floor == Some(floor) { a } else { b };
        crate::output::draw::draw_disc(&mut img, end, 5.0, colour);
    }
    if let Some(plan) = plan {
        for w in plan.path.windows(2) {
            if w[0].floor == floor && w[1].floor == floor {
                crate::output::draw::draw_thick_segment(&mut img, to_px(w[0].xy_m), to_px(w[1].xy_m), PATH, 1);
            }
        }
    }
    img
}

/// Saves [`floor_picture`] of every floor of `planner` (for its robot, with
/// `plan`'s path when given) into `out`, floor `f` as `name(f)`; returns the paths.
pub fn save_floors(
    planner: &FloorPlanner,
    plan: Option<&Plan>,
    out: &Path,
    name: impl Fn(usize) -> String,
) -> Result<Vec<String>> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut written = Vec::new();
    for f in 0..planner.floor_count() {
        let (Some(grid), Some(costmap)) = (planner.grid(f), planner.costmap(f)) else {
            continue;
        };
        let path = out.join(name(f));
        floor_picture(grid, costmap, f, planner.portals(), plan)
            .save(&path)
            .with_context(|| format!("{}: cannot write", path.display()))?;
        written.push(path.display().to_string());
    }
    Ok(written)
}
