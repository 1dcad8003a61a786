//! `stairway eval`: the paper's Table I and Fig. 5 on simulated stairways.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use serde_json::json;
use stairway::eval::families::{DescendingSet, Family};
use stairway::eval::{self, Case, EvalFrame, Figures};
use stairway::input::tum::TumRecording;
use stairway::output::sim_recording::TruthFile;
use stairway_plugin::{DetectorConfig, ModelConfig};

/// Arguments of `stairway eval`.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// `paper-trials` (the five trials of `maps/paper-trials/` and 20 random
    /// flights), or a simulated recording (a TUM folder with `truth.json`).
    pub what: String,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Folder for the convergence plot (Fig. 5). Default `out/eval`.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
    /// Folder of the paper trials.
    #[arg(long, default_value = "maps/paper-trials")]
    pub trials: PathBuf,
    /// With `paper-trials`, only these sets (comma-separated): `trials`,
    /// `random`, `walled`, `one_side_open`, `balustrade`, `oblique`, `tall`,
    /// `descending`, `descending_open` (flights seen from their heads).
    /// Default: all.
    #[arg(long, value_delimiter = ',')]
    pub sets: Vec<String>,
}

const LABELS: [&str; 4] = ["step height [cm]", "step depth [cm]", "width [cm]", "pitch [deg]"];
/// Report units: centimetres for lengths, degrees for pitch.
const SCALE: [f64; 4] = [100.0, 100.0, 100.0, 1.0];

pub fn run(args: &EvalArgs) -> Result<()> {
    let models = ModelConfig::default();
    let sets: Vec<(&str, Vec<Case>)> = if args.what == "paper-trials" {
        paper_sets(args, &models)?
    } else {
        vec![("recording", recording(Path::new(&args.what), &models)?)]
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}", args.out.display()))?;
    let plot = args.out.join("convergence.png");
    convergence_plot(&sets[0].1).save(&plot).with_context(|| format!("{}", plot.display()))?;
    if args.json {
        let mut out = json!({});
        for (name, cases) in &sets {
            out[name] = json!(cases);
            if let Some(figures) = eval::set_summary(cases) {
                out["mean_abs_error"][name] = figures;
            }
        }
        println!("{out}");
        return Ok(());
    }
    for (name, cases) in &sets {
        print_table(name, cases);
    }
    println!("convergence (Fig. 5): {}", plot.display());
    Ok(())
}

/// The sets `--sets` names (all by default), in report order.
fn paper_sets<'a>(args: &EvalArgs, models: &ModelConfig) -> Result<Vec<(&'a str, Vec<Case>)>> {
    let descending = [DescendingSet::Walled, DescendingSet::Open];
    let all =
        ["trials", "random"].into_iter().chain(Family::ALL.map(Family::key)).chain(descending.map(DescendingSet::key));
    if let Some(unknown) = args.sets.iter().find(|s| !all.clone().any(|k| k == s.as_str())) {
        anyhow::bail!("--sets: no set {unknown:?}; the sets are {}", all.collect::<Vec<_>>().join(", "));
    }
    let wanted = |name: &str| args.sets.is_empty() || args.sets.iter().any(|s| s == name);
    let mut sets = Vec::new();
    if wanted("trials") {
        sets.push(("trials", eval::paper_trials(&args.trials, models)?));
    }
    if wanted("random") {
        sets.push(("random", eval::random_set(models)?));
    }
    for family in Family::ALL.into_iter().filter(|f| wanted(f.key())) {
        sets.push((family.key(), eval::family_set(family, models)?));
    }
    for set in descending.into_iter().filter(|s| wanted(s.key())) {
        sets.push((set.key(), eval::descending_set(set, &args.trials, models)?));
    }
    Ok(sets)
}

/// The stairways of a recording's `truth.json` against the models from
/// its frames: a TUM folder, or an MCAP file or rosbag2 folder (the truth
/// beside the `.mcap`; poses from its TF tree).
fn recording(dir: &Path, models: &ModelConfig) -> Result<Vec<Case>> {
    let is_tum = dir.join("depth.txt").exists();
    if !is_tum && stairway::input::bag::mcap_files(dir).is_ok() {
        return bag_recording(dir, models);
    }
    let rec = TumRecording::open(dir)?;
    let path = dir.join("truth.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}", path.display()))?;
    let truth: TruthFile =
        serde_json::from_str(&text).with_context(|| format!("{}: not a truth file", path.display()))?;
    let odometry = !rec.odometry.is_empty();
    let first = rec.frames.first().and_then(|f| rec.pose_at(f.stamp_s, odometry));
    let floor_z = floor_under(&truth, first.map(|p| p.translation.z));
    // Each frame's pose interpolated at its stamp; a frame outside the
    // poses' span has none and is left out.
    let frames = rec
        .frames
        .iter()
        .filter_map(|f| Some((f, rec.pose_at(f.stamp_s, odometry)?)))
        .map(|(f, pose)| Ok(EvalFrame::recorded(rec.load_depth(f)?, pose)));
    let result =
        eval::run_frames(frames, &rec.intrinsics.camera, floor_z, &DetectorConfig::default(), models, usize::MAX)?;
    Ok(truth.stairways.iter().map(|t| eval::evaluate(&t.name, &result, t)).collect())
}

/// The floor the robot drives on: the highest of the flights' feet and
/// heads lying at least 0.2 m under the camera at `camera_z` (cameras ride
/// 0.3-1.0 m above their floor), else the lowest foot; 0 with no flight.
fn floor_under(truth: &TruthFile, camera_z: Option<f64>) -> f64 {
    let ends = || truth.stairways.iter().flat_map(|s| [s.bottom_m[2], s.top_m[2]]);
    let lowest = truth.stairways.iter().map(|s| s.bottom_m[2]).fold(f64::INFINITY, f64::min);
    let under = camera_z.and_then(|z| ends().filter(|e| *e <= z - 0.2).max_by(f64::total_cmp));
    under.or(lowest.is_finite().then_some(lowest)).unwrap_or(0.0)
}

fn truth_of(path: &Path) -> Result<TruthFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a truth file", path.display()))
}

fn bag_recording(input: &Path, models: &ModelConfig) -> Result<Vec<Case>> {
    let folder = if input.is_file() { input.parent().unwrap_or(Path::new(".")) } else { input };
    let truth = truth_of(&folder.join("truth.json"))?;
    let mut bag = stairway::input::bag::BagFrames::open(input, Default::default())?;
    let mut frames = bag.by_ref().filter_map(|f| f.ok()).filter(|f| f.pose.is_some()).peekable();
    let camera =
        frames.peek().map(|f| f.camera).with_context(|| format!("{}: no frame with a pose", input.display()))?;
    let floor_z = floor_under(&truth, frames.peek().and_then(|f| f.pose).map(|p| p.translation.z));
    let frames = frames
        .filter(|f| f.camera == camera)
        .map(|f| Ok(EvalFrame::recorded(f.depth, f.pose.unwrap_or_else(nalgebra::Isometry3::identity))));
    let result = eval::run_frames(frames, &camera, floor_z, &DetectorConfig::default(), models, usize::MAX)?;
    if let Some(e) = bag.error.take() {
        return Err(e.into());
    }
    Ok(truth.stairways.iter().map(|t| eval::evaluate(&t.name, &result, t)).collect())
}

fn print_table(set: &str, cases: &[Case]) {
    println!("{set}: estimate (truth) per stairway; mean absolute error and its standard deviation");
    print!("{:<22}{:>5}", "stairway", "obs");
    for l in LABELS {
        print!("{l:>22}");
    }
    println!("{:>12}{:>16}", "steps", "seen f/h/sides");
    for c in cases {
        print!("{:<22}{:>5}", c.name, c.observations);
        let estimate = c.estimate.map(Figures::columns);
        for (k, (truth, scale)) in c.truth.columns().into_iter().zip(SCALE).enumerate() {
            let cell = match estimate {
                Some(e) => format!("{:.1} ({:.1})", e[k] * scale, truth * scale),
                None => format!("- ({:.1})", truth * scale),
            };
            print!("{cell:>22}");
        }
        let steps = c.step_count.map_or("-".to_string(), |n| n.to_string());
        let seen = c.seen.map_or("-".to_string(), |s| {
            format!("{}/{}/{}", if s.foot { "y" } else { "n" }, if s.head { "y" } else { "n" }, s.sides)
        });
        println!("{:>12}{seen:>16}", format!("{steps} ({})", c.truth_step_count));
    }
    if let Some((mean, std)) = eval::summary(cases) {
        let (mean, std) = (mean.columns(), std.columns());
        print!("{:<27}", "mean abs error (std)");
        for k in 0..4 {
            print!("{:>22}", format!("{:.2} ({:.2})", mean[k] * SCALE[k], std[k] * SCALE[k]));
        }
        println!();
    }
    let missing = cases.iter().filter(|c| c.estimate.is_none()).count();
    if missing > 0 {
        println!("{missing} of {} stairways gave no model", cases.len());
    }
    let qualifying = eval::Qualifying::of(cases);
    if let Some(rate) = qualifying.rate() {
        let (detected, frames) = (qualifying.detected, qualifying.frames);
        println!(
            "detections on qualifying frames (three edges in view): {detected} of {frames} ({:.1} %)",
            100.0 * rate
        );
    }
    println!();
}

/// Each parameter over its ground truth against the observation count, one panel per parameter.
fn convergence_plot(cases: &[Case]) -> RgbImage {
    let (w, h) = (400u32, 220u32);
    let mut image = RgbImage::from_pixel(2 * w, 2 * h, Rgb([255, 255, 255]));
    let colours = [[200, 40, 40], [40, 140, 40], [40, 80, 200], [200, 140, 0], [140, 40, 180]];
    for k in 0..4 {
        let (ox, oy) = ((k as u32 % 2) * w, (k as u32 / 2) * h);
        // Axes: x observations 0..100, y ratio 0.5..1.5; the line at 1.
        for x in 20..w - 10 {
            image.put_pixel(ox + x, oy + h / 2, Rgb([180, 180, 180]));
            image.put_pixel(ox + x, oy + h - 20, Rgb([0, 0, 0]));
        }
        for y in 10..h - 20 {
            image.put_pixel(ox + 20, oy + y, Rgb([0, 0, 0]));
        }
        for (c, case) in cases.iter().enumerate() {
            let truth = case.truth.columns()[k];
            let points: Vec<(f64, f64)> =
                case.convergence.iter().map(|(n, v)| (*n as f64, v.columns()[k] / truth)).collect();
            for pair in points.windows(2) {
                let to_px = |(n, r): (f64, f64)| {
                    let x = 20.0 + n / 100.0 * f64::from(w - 30);
                    let y = f64::from(h) / 2.0 - (r - 1.0) * f64::from(h - 30);
                    (x, y)
                };
                let (a, b) = (to_px(pair[0]), to_px(pair[1]));
                let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil().max(1.0) as usize;
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
                    if x >= 0.0 && y >= 10.0 && x < f64::from(w) && y < f64::from(h - 20) {
                        image.put_pixel(ox + x as u32, oy + y as u32, Rgb(colours[c % 5]));
                    }
                }
            }
        }
    }
    image
}
