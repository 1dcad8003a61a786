//! `stairway octomap`: look into OctoMap files.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Subcommand;
use serde_json::json;
use stairway_plugin::map::octree::{slice, volumes_m3};
use stairway_plugin::OccupancyTree;

/// What to do with an OctoMap file.
#[derive(Subcommand)]
pub enum OctomapCommand {
    /// Resolution, leaves, occupied and free volume, metric extent.
    Info {
        /// A `.bt` or `.ot` file.
        file: PathBuf,
        /// Print one JSON object (`resolution_m`, `leaves`, `occupied_m3`, `free_m3`, `min_m`, `max_m`).
        #[arg(long)]
        json: bool,
    },
    /// Writes the occupancy at one height as a ROS `map_server` image (PGM) and its YAML.
    Slice {
        /// A `.bt` or `.ot` file.
        file: PathBuf,
        /// Height of the slice \[m\].
        #[arg(long)]
        z: f64,
        /// The PGM to write; the YAML goes beside it with the extension `.yaml`.
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(command: &OctomapCommand) -> Result<()> {
    match command {
        OctomapCommand::Info { file, json } => info(file, *json),
        OctomapCommand::Slice { file, z, out } => write_slice(file, *z, out),
    }
}

fn info(file: &Path, as_json: bool) -> Result<()> {
    let tree = OccupancyTree::read(file)?;
    let (occupied, free) = volumes_m3(&tree);
    let extent = tree.extent_m();
    if as_json {
        let out = json!({
            "file": file.display().to_string(),
            "resolution_m": tree.resolution_m(),
            "leaves": tree.leaf_count(),
            "occupied_m3": occupied,
            "free_m3": free,
            "min_m": extent.map(|e| e.0),
            "max_m": extent.map(|e| e.1),
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!("{}: OctoMap OcTree", file.display());
    println!("  resolution {} m, {} leaves", tree.resolution_m(), tree.leaf_count());
    println!("  occupied {occupied:.2} m^3, free {free:.2} m^3");
    match extent {
        Some((lo, hi)) => println!(
            "  extent x {:.2}..{:.2}, y {:.2}..{:.2}, z {:.2}..{:.2} m",
            lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
        ),
        None => println!("  empty"),
    }
    Ok(())
}

fn write_slice(file: &Path, z: f64, out: &Path) -> Result<()> {
    anyhow::ensure!(z.is_finite(), "--z {z}: not a height");
    let tree = OccupancyTree::read(file)?;
    let grid = slice(&tree, z).with_context(|| format!("{}: the tree is empty", file.display()))?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    std::fs::write(out, grid.to_pgm()).with_context(|| format!("{}: cannot write", out.display()))?;
    let yaml = out.with_extension("yaml");
    let image = out.file_name().map_or_else(|| out.display().to_string(), |n| n.to_string_lossy().into_owned());
    std::fs::write(&yaml, grid.map_yaml(&image)).with_context(|| format!("{}: cannot write", yaml.display()))?;
    let g = grid.geometry;
    println!(
        "{}: slice at z = {z} m, {} x {} cells of {} m: {} occupied, {} free, {} unknown -> {}, {}",
        file.display(),
        g.cols,
        g.rows,
        g.resolution_m,
        grid.count(stairway_plugin::Occupancy::Occupied),
        grid.count(stairway_plugin::Occupancy::Free),
        grid.count(stairway_plugin::Occupancy::Unknown),
        out.display(),
        yaml.display()
    );
    Ok(())
}
