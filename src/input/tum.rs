//! Recordings in the TUM RGB-D layout: `depth/*.png` (16-bit, `depth_scale`
//! counts per metre, 5000 by default), `depth.txt` (`stamp path`),
//! `groundtruth.txt` and `odometry.txt` (`stamp tx ty tz qx qy qz qw`, the
//! camera's optical frame in `map` and in `odom`), and `intrinsics.json`
//! (`width`, `height`, `fx`, `fy`, `cx`, `cy`, `depth_scale`).

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use stairway_plugin::{DepthImage, PinholeCamera};

use super::pose::interpolate;
pub use super::pose::StampedPose;
use super::{FrameSkip, InputFrame};

/// TUM RGB-D's depth scale: counts per metre.
pub const TUM_DEPTH_SCALE: f32 = 5000.0;

/// Why a TUM folder could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TumError {
    /// A file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// A line of a text file that does not parse.
    #[error("{path}:{line}: {message}")]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// The intrinsics file is missing a key, has an unknown one, or holds unusable values.
    #[error("{path}: {message}")]
    Intrinsics {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A depth image that is not a 16-bit single-channel PNG of the camera's size.
    #[error("{path}: {message}")]
    Image {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TumError + '_ {
    move |source| TumError::Io { path: path.to_owned(), source }
}

/// The intrinsics file beside a TUM recording.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// The pinhole camera.
    #[serde(flatten)]
    pub camera: PinholeCamera,
    /// Depth counts per metre in the PNGs. Default `5000`.
    #[serde(default = "default_scale")]
    pub depth_scale: f32,
}

fn default_scale() -> f32 {
    TUM_DEPTH_SCALE
}

/// One depth frame of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct TumFrame {
    /// Time stamp \[s\].
    pub stamp_s: f64,
    /// The PNG's path.
    pub path: PathBuf,
}

/// A TUM RGB-D recording on disk.
#[derive(Clone, Debug)]
pub struct TumRecording {
    /// The folder.
    pub dir: PathBuf,
    /// The intrinsics.
    pub intrinsics: Intrinsics,
    /// The depth frames, in file order.
    pub frames: Vec<TumFrame>,
    /// True camera poses in `map` (may be empty for real data).
    pub groundtruth: Vec<StampedPose>,
    /// Odometry camera poses in `odom` (empty when the folder has none).
    pub odometry: Vec<StampedPose>,
}

/// Poses further apart than this around a frame's stamp give it no pose \[s\]:
/// half a second of a robot's motion is as far as interpolation is trusted.
pub const MAX_POSE_GAP_S: f64 = 0.5;

impl TumRecording {
    /// Reads the index files of a recording (not the images).
    pub fn open(dir: &Path) -> Result<Self, TumError> {
        let intrinsics_path = dir.join("intrinsics.json");
        let text = std::fs::read_to_string(&intrinsics_path).map_err(io(&intrinsics_path))?;
        let bad = |message: String| TumError::Intrinsics { path: intrinsics_path.clone(), message };
        let intrinsics: Intrinsics = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        intrinsics.camera.validate().map_err(|e| bad(e.to_string()))?;
        if !(intrinsics.depth_scale.is_finite() && intrinsics.depth_scale > 0.0) {
            return Err(bad(format!("depth_scale {} must be a positive number", intrinsics.depth_scale)));
        }
        let frames =
            read_lines(&dir.join("depth.txt"), 2, |f| Ok(TumFrame { stamp_s: number(f[0])?, path: dir.join(f[1]) }))?;
        let poses = |name: &str| -> Result<Vec<StampedPose>, TumError> {
            let path = dir.join(name);
            if !path.exists() {
                return Ok(Vec::new());
            }
            read_lines(&path, 8, parse_pose)
        };
        Ok(Self {
            dir: dir.to_owned(),
            intrinsics,
            frames,
            groundtruth: poses("groundtruth.txt")?,
            odometry: poses("odometry.txt")?,
        })
    }

    /// Loads one depth frame, checking its format and size.
    pub fn load_depth(&self, frame: &TumFrame) -> Result<DepthImage, TumError> {
        let depth = read_depth_png(&frame.path, self.intrinsics.depth_scale)?;
        let camera = &self.intrinsics.camera;
        if (depth.width(), depth.height()) != (camera.width, camera.height) {
            return Err(TumError::Image {
                path: frame.path.clone(),
                message: format!(
                    "is {} x {}, but the camera is {} x {}",
                    depth.width(),
                    depth.height(),
                    camera.width,
                    camera.height
                ),
            });
        }
        Ok(depth)
    }

    /// The poses of `groundtruth.txt` (frame `map`), or of `odometry.txt`
    /// (frame `odom`) with `odometry`, and that frame's name.
    pub fn poses(&self, odometry: bool) -> (&[StampedPose], &'static str) {
        if odometry {
            (&self.odometry, "odom")
        } else {
            (&self.groundtruth, "map")
        }
    }

    /// The camera pose at `stamp_s`, interpolated between the pose samples
    /// around it (the pose files need not run at the frames' rate).
    pub fn pose_at(&self, stamp_s: f64, odometry: bool) -> Option<Isometry3<f64>> {
        interpolate(self.poses(odometry).0, stamp_s, MAX_POSE_GAP_S)
    }

    /// The frames as pipeline input, each with its pose interpolated at its
    /// stamp, with their count and the poses' frame.
    pub fn input_frames(
        &self,
        odometry: bool,
    ) -> (impl Iterator<Item = Result<InputFrame, FrameSkip>> + '_, usize, &'static str) {
        let frame_id = self.poses(odometry).1;
        let camera = self.intrinsics.camera;
        let frames = self.frames.iter().map(move |f| {
            let depth =
                self.load_depth(f).map_err(|e| FrameSkip { reason: "unreadable_image", detail: e.to_string() })?;
            Ok(InputFrame { stamp_s: f.stamp_s, depth, camera, pose: self.pose_at(f.stamp_s, odometry) })
        });
        (frames, self.frames.len(), frame_id)
    }
}

/// Reads a 16-bit single-channel depth PNG with `units_per_m` (1000 for
/// millimetres, 5000 for TUM's default); 0 is no reading.
pub fn read_depth_png(path: &Path, units_per_m: f32) -> Result<DepthImage, TumError> {
    let bad = |message: String| TumError::Image { path: path.to_path_buf(), message };
    let image = image::ImageReader::open(path).map_err(io(path))?.decode().map_err(|e| bad(e.to_string()))?;
    let image::DynamicImage::ImageLuma16(gray) = image else {
        return Err(bad(format!("is {:?}, not a 16-bit single-channel PNG", image.color())));
    };
    DepthImage::from_u16(gray.width(), gray.height(), gray.as_raw(), units_per_m).map_err(|e| bad(e.to_string()))
}

type Fields<'a> = [&'a str];

fn number(s: &str) -> Result<f64, String> {
    s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("{s:?} is not a finite number"))
}

fn parse_pose(f: &Fields) -> Result<StampedPose, String> {
    let v: Vec<f64> = f.iter().take(8).map(|s| number(s)).collect::<Result<_, _>>()?;
    let q = Quaternion::new(v[7], v[4], v[5], v[6]);
    if (q.norm() - 1.0).abs() > 0.01 {
        return Err(format!("quaternion norm {:.4} is not 1", q.norm()));
    }
    let pose = Isometry3::from_parts(Translation3::new(v[1], v[2], v[3]), UnitQuaternion::from_quaternion(q));
    Ok(StampedPose { stamp_s: v[0], pose })
}

/// Parses each non-comment line with at least `fields` whitespace-separated fields.
fn read_lines<T>(path: &Path, fields: usize, parse: impl Fn(&Fields) -> Result<T, String>) -> Result<Vec<T>, TumError> {
    let file = File::open(path).map_err(io(path))?;
    let mut out = Vec::new();
    for (i, line) in BufReader::new(file).lines().enumerate() {
        let line = line.map_err(io(path))?;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        let fail = |message: String| TumError::Line { path: path.to_owned(), line: i + 1, message };
        if f.len() < fields {
            return Err(fail(format!("has {} fields, needs {fields}", f.len())));
        }
        out.push(parse(&f).map_err(fail)?);
    }
    Ok(out)
}

/// Writes a TUM recording frame by frame.
pub struct TumWriter {
    dir: PathBuf,
    depth_scale: f32,
    depth_txt: BufWriter<File>,
    groundtruth: BufWriter<File>,
    odometry: BufWriter<File>,
}

impl TumWriter {
    /// Creates the folder layout and the index files.
    pub fn create(dir: &Path, camera: &PinholeCamera) -> Result<Self, TumError> {
        std::fs::create_dir_all(dir.join("depth")).map_err(io(dir))?;
        let intrinsics = Intrinsics { camera: *camera, depth_scale: TUM_DEPTH_SCALE };
        let path = dir.join("intrinsics.json");
        let json = serde_json::to_string_pretty(&intrinsics)
            .map_err(|e| TumError::Intrinsics { path: path.clone(), message: e.to_string() })?;
        std::fs::write(&path, json + "\n").map_err(io(&path))?;
        let create = |name: &str, header: &str| -> Result<BufWriter<File>, TumError> {
            let path = dir.join(name);
            let mut w = BufWriter::new(File::create(&path).map_err(io(&path))?);
            writeln!(w, "{header}").map_err(io(&path))?;
            Ok(w)
        };
        Ok(Self {
            dir: dir.to_owned(),
            depth_scale: TUM_DEPTH_SCALE,
            depth_txt: create("depth.txt", "# timestamp filename")?,
            groundtruth: create(
                "groundtruth.txt",
                "# timestamp tx ty tz qx qy qz qw (camera optical frame in map, true)",
            )?,
            odometry: create(
                "odometry.txt",
                "# timestamp tx ty tz qx qy qz qw (camera optical frame in odom, wheel odometry)",
            )?,
        })
    }

    /// Appends one frame.
    pub fn write(
        &mut self,
        stamp_s: f64,
        depth: &DepthImage,
        map_from_camera: &Isometry3<f64>,
        odom_from_camera: &Isometry3<f64>,
    ) -> Result<(), TumError> {
        let name = format!("depth/{stamp_s:.6}.png");
        let path = self.dir.join(&name);
        let raw = depth.to_u16(self.depth_scale);
        let bad = |message: String| TumError::Image { path: path.clone(), message };
        let image = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(depth.width(), depth.height(), raw)
            .ok_or_else(|| bad("depth buffer does not match its size".to_owned()))?;
        image.save(&path).map_err(|e| bad(e.to_string()))?;
        writeln!(self.depth_txt, "{stamp_s:.6} {name}").map_err(io(&self.dir.join("depth.txt")))?;
        writeln!(self.groundtruth, "{}", pose_line(stamp_s, map_from_camera))
            .map_err(io(&self.dir.join("groundtruth.txt")))?;
        writeln!(self.odometry, "{}", pose_line(stamp_s, odom_from_camera))
            .map_err(io(&self.dir.join("odometry.txt")))?;
        Ok(())
    }

    /// Flushes the index files.
    pub fn finish(mut self) -> Result<(), TumError> {
        for (w, name) in [
            (&mut self.depth_txt, "depth.txt"),
            (&mut self.groundtruth, "groundtruth.txt"),
            (&mut self.odometry, "odometry.txt"),
        ] {
            w.flush().map_err(io(&self.dir.join(name)))?;
        }
        Ok(())
    }
}

fn pose_line(stamp_s: f64, pose: &Isometry3<f64>) -> String {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    format!("{stamp_s:.6} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9}", t.x, t.y, t.z, q.i, q.j, q.k, q.w)
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    fn folder(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("stairway-tum-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn camera() -> PinholeCamera {
        PinholeCamera::new(32, 24, 30.0, 30.0, 16.0, 12.0).expect("camera")
    }

    fn at(x: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(x, 0.0, 0.5), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), x))
    }

    /// Three frames 0.1 s apart at 1, 2 and 3 m, the camera 0.1 m further each frame.
    fn written(name: &str) -> PathBuf {
        let dir = folder(name);
        let mut w = TumWriter::create(&dir, &camera()).expect("creates");
        for k in 0..3 {
            let depth = DepthImage::from_fn(32, 24, |_, _| 1.0 + k as f32);
            w.write(0.1 * k as f64, &depth, &at(0.1 * k as f64), &at(0.0)).expect("writes");
        }
        w.finish().expect("finishes");
        dir
    }

    #[test]
    fn a_written_recording_reads_back_and_poses_interpolate_by_stamp() {
        let dir = written("round-trip");
        let rec = TumRecording::open(&dir).expect("reads");
        assert_eq!((rec.frames.len(), rec.groundtruth.len(), rec.odometry.len()), (3, 3, 3));
        assert_eq!(rec.intrinsics.camera, camera());
        let depth = rec.load_depth(&rec.frames[2]).expect("loads");
        assert!(depth.data().iter().all(|&z| (z - 3.0).abs() < 1e-3), "5000 counts per metre");
        // Half-way between the second and third pose, and nothing past the last.
        let mid = rec.pose_at(0.15, false).expect("within the poses");
        assert!((mid.translation.x - 0.15).abs() < 1e-6 && (mid.rotation.angle() - 0.15).abs() < 1e-6);
        assert!(rec.pose_at(0.5, false).is_none(), "no extrapolation");
        let (frames, n, frame_id) = rec.input_frames(true);
        assert_eq!((n, frame_id, frames.count()), (3, "odom", 3));
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn broken_files_are_refused_naming_the_file_and_the_line() {
        let cases: [(&str, &str, &str, &str); 4] = [
            ("depth.txt", "0.0\n", "depth.txt:1", "has 1 fields, needs 2"),
            ("groundtruth.txt", "0.0 0 0 0 0 0 0 2\n", "groundtruth.txt:1", "quaternion norm"),
            ("odometry.txt", "0.0 0 0 zero 0 0 0 1\n", "odometry.txt:1", "zero"),
            ("intrinsics.json", r#"{"width":32,"height":24,"fx":0,"fy":30,"cx":16,"cy":12}"#, "intrinsics.json", "fx"),
        ];
        for (file, text, place, want) in cases {
            let dir = written(&format!("broken-{file}"));
            std::fs::write(dir.join(file), text).expect("spoils");
            let e = TumRecording::open(&dir).expect_err(file).to_string();
            assert!(e.contains(place) && e.contains(want), "{file}: {e}");
            let _ = std::fs::remove_dir_all(dir);
        }
        let dir = written("unknown-key");
        let text = r#"{"width":32,"height":24,"fx":30,"fy":30,"cx":16,"cy":12,"baseline":0.07}"#;
        std::fs::write(dir.join("intrinsics.json"), text).expect("spoils");
        let e = TumRecording::open(&dir).expect_err("unknown key").to_string();
        assert!(e.contains("baseline"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_depth_png_of_the_wrong_size_or_kind_is_refused() {
        let dir = written("bad-png");
        let rec = TumRecording::open(&dir).expect("reads");
        image::RgbImage::new(32, 24).save(&rec.frames[0].path).expect("an 8-bit colour PNG");
        let e = rec.load_depth(&rec.frames[0]).expect_err("colour").to_string();
        assert!(e.contains(&rec.frames[0].path.display().to_string()), "{e}");
        image::ImageBuffer::<image::Luma<u16>, _>::new(16, 24).save(&rec.frames[1].path).expect("a small PNG");
        let e = rec.load_depth(&rec.frames[1]).expect_err("size").to_string();
        assert!(e.contains("is 16 x 24, but the camera is 32 x 24"), "{e}");
        std::fs::write(&rec.frames[2].path, b"not a png").expect("garbage");
        assert!(rec.load_depth(&rec.frames[2]).is_err());
        let _ = std::fs::remove_dir_all(dir);
    }
}
