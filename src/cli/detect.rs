//! `stairway detect`: the detector alone over a recording.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use nalgebra::Vector3;
use serde_json::json;
use stairway::input::tum::TumRecording;
use stairway::output::draw;
use stairway_plugin::{simd, EdgeObservation, SimdPath, StairEdgeDetector};

#[derive(clap::Args)]
pub struct DetectArgs {
    /// A TUM RGB-D folder.
    recording: PathBuf,
    /// Folder for pictures of the detector's stages (like the paper's Fig. 2).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Frames to picture with `--out`, e.g. `--frames 10,250` (default: every 30th).
    #[arg(long, value_delimiter = ',')]
    frames: Option<Vec<usize>>,
    /// Time the detector alone: median and 90th percentile per frame, one thread, after a warm-up.
    #[arg(long)]
    bench: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Detector config (TOML; see `DetectorConfig`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Force the detector's vector path: avx512, avx2 or baseline (default: the widest the
    /// CPU has, or `STAIRWAY_SIMD`'s).
    #[arg(long, value_name = "PATH")]
    simd: Option<SimdPath>,
}

/// `stairway detect`.
pub fn run(args: &DetectArgs) -> Result<()> {
    if let Some(path) = args.simd {
        simd::force(path)?;
    }
    let rec = TumRecording::open(&args.recording)?;
    let mut detector = StairEdgeDetector::new(super::flags::config_file(args.config.as_deref(), "detector")?)?;
    detector.keep_stages(args.out.is_some());
    let camera = rec.intrinsics.camera;
    // Gravity from the odometry when the recording has it, else from the
    // ground truth, each pose interpolated at the frame's stamp.
    let odometry = !rec.odometry.is_empty();
    let (mut per_frame, mut times_ms, mut detections) = (Vec::new(), Vec::new(), 0usize);
    for (k, frame) in rec.frames.iter().enumerate() {
        let depth = rec.load_depth(frame)?;
        // Gravity from the pose when the recording has one; else a level camera.
        let up = rec.pose_at(frame.stamp_s, odometry).map(|p| p.rotation.inverse() * Vector3::z());
        if args.bench && k == 0 {
            for _ in 0..5 {
                detector.detect(&depth, &camera, up)?;
            }
        }
        let started = Instant::now();
        let found = detector.detect(&depth, &camera, up)?;
        times_ms.push(started.elapsed().as_secs_f64() * 1e3);
        let edges = found.as_ref().map_or(0, |o| o.lines.len());
        detections += usize::from(found.is_some());
        let why = detector.rejection().map(|r| format!("{r:?}"));
        if !args.json {
            let seen = match (&found, &why) {
                (Some(o), _) => format!("stairway, {edges} edges, pitch {:.1} deg", o.pitch_rad.to_degrees()),
                (None, Some(why)) => format!("- ({why})"),
                (None, None) => "-".into(),
            };
            println!("frame {k:5} {:.6}: {seen}", frame.stamp_s);
        }
        per_frame.push(json!({
            "frame": k, "stamp_s": frame.stamp_s, "detected": found.is_some(), "edges": edges, "rejected": why,
            "lines": lines_json(found.as_ref()),
        }));
        let chosen = args.frames.as_ref().map_or(k % 30 == 0, |list| list.contains(&k));
        if let Some(dir) = args.out.as_ref().filter(|_| chosen) {
            std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
            let path = dir.join(format!("{k:05}_stages.png"));
            draw::detector_stages(&depth, detector.stages(), found.as_ref().map(|o| o.bbox_px))
                .save(&path)
                .with_context(|| format!("{}", path.display()))?;
        }
    }
    let mut sorted = times_ms.clone();
    sorted.sort_by(f64::total_cmp);
    let pct = |p: f64| sorted.get(((sorted.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(0.0);
    if args.json {
        let mut out = json!({
            "frames": rec.frames.len(), "detections": detections, "simd": SimdPath::active().name(), "per_frame": per_frame,
        });
        if args.bench {
            out["median_ms"] = json!(pct(0.5));
            out["p90_ms"] = json!(pct(0.9));
        }
        println!("{out}");
    } else {
        println!("{} frames, {} with a stairway", rec.frames.len(), detections);
        if args.bench {
            println!(
                "detector alone, one thread, simd {}: median {:.3} ms, p90 {:.3} ms per frame",
                SimdPath::active(),
                pct(0.5),
                pct(0.9)
            );
        }
    }
    Ok(())
}

/// Each edge of a detection: its ends, its length and what each end met
/// (see `stairway_plugin::detect::extent`).
fn lines_json(found: Option<&EdgeObservation>) -> Vec<serde_json::Value> {
    found
        .iter()
        .flat_map(|o| &o.lines)
        .map(|l| {
            let [a, b] = l.ends_in_camera;
            let ends = l.ends_seen.map(|e| if e.point().is_some() { "observed" } else { "cut" });
            json!({
                "ends_in_camera_m": [[a.x, a.y, a.z], [b.x, b.y, b.z]],
                "length_m": (b - a).norm(), "ends": ends, "whole_m": l.whole().map(|[p, q]| (q - p).norm()),
            })
        })
        .collect()
}
