//! Furniture as boxes: the shapes that fool naive stair detectors
//! (shelves and rails give parallel edges, stacked boxes give steps that lead
//! nowhere).

use nalgebra::Point3;

use super::description::{FurnitureItem, FurnitureKind};
use super::solids::Solid;

/// The usual size `[length, depth, height]` \[m\] and count of each kind.
fn usual(kind: FurnitureKind) -> ([f64; 3], u32) {
    match kind {
        FurnitureKind::Table => ([1.2, 0.7, 0.75], 4),
        FurnitureKind::Chair => ([0.45, 0.45, 0.9], 4),
        FurnitureKind::Bookshelf => ([1.0, 0.3, 1.8], 5),
        FurnitureKind::Bench => ([1.5, 0.4, 0.45], 2),
        FurnitureKind::Radiator => ([1.0, 0.1, 0.6], 12),
        FurnitureKind::Railing => ([2.0, 0.05, 1.0], 5),
        FurnitureKind::Cabinet => ([0.8, 0.5, 0.9], 1),
    }
}

/// The boxes of one piece of furniture standing on a floor at `floor_z`.
pub(crate) fn solids(item: &FurnitureItem, floor_z: f64) -> Vec<Solid> {
    let (size, count) = usual(item.kind);
    let [l, d, h] = item.size_m.unwrap_or(size);
    let n = item.count.unwrap_or(count).max(1);
    let pivot = Point3::new(item.position_m[0], item.position_m[1], floor_z);
    let b = |min: [f64; 3], max: [f64; 3]| Solid::from_local_range(pivot, item.yaw_deg.to_radians(), min, max);
    let (hl, hd) = (l / 2.0, d / 2.0);
    match item.kind {
        FurnitureKind::Table | FurnitureKind::Chair => {
            let seat = if item.kind == FurnitureKind::Table { h } else { h / 2.0 };
            let leg = 0.05;
            let mut out = vec![b([-hl, -hd, seat - 0.03], [hl, hd, seat])];
            for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
                let (x, y) = (sx * (hl - leg), sy * (hd - leg));
                out.push(b([x - leg / 2.0, y - leg / 2.0, 0.0], [x + leg / 2.0, y + leg / 2.0, seat - 0.03]));
            }
            if item.kind == FurnitureKind::Chair {
                out.push(b([-hl, hd - 0.04, seat], [hl, hd, h]));
            }
            out
        }
        FurnitureKind::Bookshelf => {
            let board = 0.02;
            let mut out = vec![
                b([-hl, -hd, 0.0], [-hl + board, hd, h]),
                b([hl - board, -hd, 0.0], [hl, hd, h]),
                b([-hl, hd - board, 0.0], [hl, hd, h]),
            ];
            for k in 0..=n {
                let z = f64::from(k) * (h - board) / f64::from(n);
                out.push(b([-hl, -hd, z], [hl, hd, z + board]));
            }
            out
        }
        FurnitureKind::Bench => {
            let mut out = vec![b([-hl, -hd, h - 0.05], [hl, hd, h])];
            for x in [-hl + 0.1, hl - 0.15] {
                out.push(b([x, -hd + 0.03, 0.0], [x + 0.05, hd - 0.03, h - 0.05]));
            }
            out
        }
        FurnitureKind::Radiator => (0..n)
            .map(|k| {
                let x = -hl + (f64::from(k) + 0.5) * l / f64::from(n);
                b([x - 0.015, -hd, 0.1], [x + 0.015, hd, 0.1 + h])
            })
            .collect(),
        FurnitureKind::Railing => {
            let mut out =
                vec![b([-hl, -hd, h - 0.05], [hl, hd, h]), b([-hl, -hd, h / 2.0 - 0.02], [hl, hd, h / 2.0 + 0.02])];
            for k in 0..n {
                let x = if n == 1 { 0.0 } else { -hl + f64::from(k) * l / f64::from(n - 1) };
                out.push(b([x - 0.02, -hd, 0.0], [x + 0.02, hd, h]));
            }
            out
        }
        FurnitureKind::Cabinet => vec![b([-hl, -hd, 0.0], [hl, hd, h])],
    }
}
