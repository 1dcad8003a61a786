//! Fuzz targets: every decoder and parser that takes outside bytes, each
//! a function that must return (with an error or not) and never panic,
//! with valid seed inputs and a mutator. Two drivers run them: `fuzz/`
//! (cargo fuzz, coverage-guided libFuzzer, on the stable toolchain with no
//! sanitizer; `.ci/fuzz` runs every target for a bounded time) and
//! `examples/fuzz.rs` (coverage-blind mutation of the seeds under
//! `catch_unwind`, which needs nothing installed). `tests/fuzz.rs` replays
//! every input kept in `tests/fixtures/fuzz-crashes/` and runs each target
//! on random and mutated bytes.

use std::io::Write;
use std::path::Path;

use nalgebra::Isometry3;
use rand::{Rng, RngCore};
use stairway_plugin::{DepthImage, MapperConfig, PinholeCamera, StairwayMapper};

use crate::input::bag::{camera_of, depth_of, BagFrames, BagOptions};
use crate::input::tf::TfBuffer;
use crate::live::fleet::{parse_stairways, FleetConfig, FleetMap};
use crate::ros::bag_writer::{transform, BagWriter};
use crate::ros::msgs::{self, types, CameraInfo, Header, Image, Odometry, TfMessage, Time};

/// The targets, by name.
pub const TARGETS: [&str; 9] = [
    "cdr_image",
    "cdr_camera_info",
    "cdr_tf",
    "cdr_odometry",
    "mcap",
    "robot_profile",
    "building",
    "fleet_json",
    "snapshot",
];

fn camera() -> PinholeCamera {
    PinholeCamera::kinect_v1()
}

/// Runs `target` on `bytes`. Unknown targets do nothing.
pub fn run(target: &str, bytes: &[u8]) {
    match target {
        "cdr_image" => {
            if let Ok(image) = msgs::decode::<Image>(types::IMAGE, bytes) {
                let c = PinholeCamera::new(image.width, image.height, 500.0, 500.0, 100.0, 100.0).unwrap_or(camera());
                if let Ok(depth) = depth_of(&image, &c) {
                    let _ = depth.valid_count();
                }
            }
        }
        "cdr_camera_info" => {
            if let Ok(info) = msgs::decode::<CameraInfo>(types::CAMERA_INFO, bytes) {
                let _ = camera_of(&info);
            }
        }
        "cdr_tf" => {
            if let Ok(m) = msgs::decode::<TfMessage>(types::TF, bytes) {
                let mut tf = TfBuffer::default();
                tf.add(&m.transforms, false);
                for t in &m.transforms {
                    let _ = tf.lookup("map", &t.child_frame_id, t.header.stamp.seconds());
                }
                tf.forget_before(tf.latest_s() - 1.0);
            }
        }
        "cdr_odometry" => {
            if let Ok(o) = msgs::decode::<Odometry>(types::ODOMETRY, bytes) {
                let mut tf = TfBuffer::default();
                tf.add_odometry(&o);
                let _ = tf.lookup(&o.header.frame_id, &o.child_frame_id, o.header.stamp.seconds());
            }
        }
        "mcap" => mcap(bytes),
        "robot_profile" => {
            if let Ok(text) = std::str::from_utf8(bytes) {
                let _ = stairway_costmap::RobotProfile::parse(text, Path::new("fuzz.toml"));
            }
        }
        "building" => {
            if let Ok(text) = std::str::from_utf8(bytes) {
                if let Ok(b) = stairway_sim::building::parse(text, Path::new("fuzz.toml")) {
                    let _ = stairway_sim::building::SurveyedMap::of(&b, 0.25);
                }
            }
        }
        "fleet_json" => {
            let config = FleetConfig::default();
            if let Ok(list) = parse_stairways("fuzz", bytes, &config) {
                let mut map = FleetMap::new(config);
                map.update("a", list.clone(), 1.0);
                map.update("b", list, 2.0);
                let _ = map.stairways();
            }
            let _ = crate::live::fleet::parse_fleet(bytes, &config);
            let _ = serde_json::from_slice::<crate::live::schema::NodeState>(bytes);
        }
        "snapshot" => {
            // As given (the checksum rejects almost every mutant), and with its checksum
            // made right, so that mutations reach the lengths, the CBOR and the restore.
            let mut fixed = bytes.to_vec();
            if let Some(n) = fixed.len().checked_sub(8) {
                let sum = crate::live::snapshot::fnv1a(&fixed[..n]);
                fixed[n..].copy_from_slice(&sum.to_le_bytes());
            }
            for input in [bytes, &fixed[..]] {
                if let Ok(stored) = crate::live::snapshot::parse(input) {
                    let _ = StairwayMapper::restore(MapperConfig::default(), stored.mapper);
                }
            }
        }
        _ => {}
    }
}

fn mcap(bytes: &[u8]) {
    let path = std::env::temp_dir().join(format!(
        "stairway-fuzz-{}-{:?}.mcap",
        std::process::id(),
        std::thread::current().id()
    ));
    let written = std::fs::File::create(&path).and_then(|mut f| f.write_all(bytes));
    if written.is_ok() {
        if let Ok(frames) = BagFrames::open(&path, BagOptions::default()) {
            for frame in frames.take(1000) {
                let _ = frame.map(|f| f.depth.valid_count());
            }
        }
    }
    let _ = std::fs::remove_file(&path);
}

/// A temporary folder of its own for each call (tests call [`seeds`] from several threads at once).
fn scratch_dir(what: &str) -> std::path::PathBuf {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    std::env::temp_dir().join(format!("stairway-fuzz-{what}-{}-{n}", std::process::id()))
}

/// Valid inputs of `target`, to mutate.
pub fn seeds(target: &str) -> Vec<Vec<u8>> {
    let c = PinholeCamera::new(16, 12, 15.0, 15.0, 8.0, 6.0).unwrap_or(camera());
    let stamp = Time::from_seconds(1.5);
    let small = DepthImage::from_fn(c.width, c.height, |u, v| 1.0 + 0.1 * (u + v) as f32);
    let image = Image::depth_16uc1(Header { stamp, frame_id: "cam".into() }, &small);
    let tf = TfMessage { transforms: vec![transform("map", "cam", stamp, &Isometry3::identity())] };
    let enc = |r: Result<Vec<u8>, msgs::CdrError>| r.unwrap_or_default();
    match target {
        "cdr_image" => {
            let mut float = image.clone();
            float.encoding = "32FC1".into();
            float.step = c.width * 4;
            float.data = (0..c.width * c.height).flat_map(|i| (i as f32 * 0.01).to_le_bytes()).collect();
            vec![enc(msgs::encode(types::IMAGE, &image)), enc(msgs::encode(types::IMAGE, &float))]
        }
        "cdr_camera_info" => {
            let info = CameraInfo::pinhole(Header { stamp, frame_id: "cam".into() }, &c);
            vec![enc(msgs::encode(types::CAMERA_INFO, &info))]
        }
        "cdr_tf" => vec![enc(msgs::encode(types::TF, &tf))],
        "cdr_odometry" => {
            let o = Odometry {
                header: Header { stamp, frame_id: "odom".into() },
                child_frame_id: "base_link".into(),
                ..Odometry::default()
            };
            vec![enc(msgs::encode(types::ODOMETRY, &o))]
        }
        "mcap" => {
            let dir = scratch_dir("seed");
            let bag = BagWriter::create(&dir).and_then(|mut w| {
                w.write_static(1.0, &Isometry3::identity())?;
                for k in 0..3 {
                    w.write_frame(1.0 + 0.1 * f64::from(k), &small, &c, &Isometry3::identity(), &Isometry3::identity())?;
                }
                w.finish()
            });
            let bytes = bag.ok().and_then(|p| std::fs::read(p).ok()).unwrap_or_default();
            let _ = std::fs::remove_dir_all(&dir);
            vec![bytes]
        }
        "robot_profile" => ["humanoid", "spot", "wheelchair"]
            .iter()
            .filter_map(|r| std::fs::read(format!("maps/robots/{r}.toml")).ok())
            .collect(),
        "building" => ["maps/two-floor-office/building.toml", "maps/negatives/ramp.toml"]
            .iter()
            .filter_map(|p| std::fs::read(p).ok())
            .collect(),
        "fleet_json" => vec![br#"[{"id":0,"observations":50,"centroid_m":[5.0,1.0,1.0],"size_m":{"height":2.0,"width":1.2,"depth":3.0},"yaw_rad":0.0,"pitch_deg":32.0,"step_height_m":0.175,"step_depth_m":0.28,"step_count":10,"bottom_m":[3.5,1.0,0.0],"top_m":[6.5,1.0,2.0],"std_error":{"step_height_m":0.001,"step_depth_m":null,"width_m":0.02,"pitch_deg":0.3},"converged":true,"robots":[{"robot_id":"a","stairway":0,"observations":50,"last_seen_s":1.0}]}]"#.to_vec()],
        "snapshot" => {
            let mapper = StairwayMapper::new(MapperConfig::default()).and_then(|m| m.snapshot());
            let dir = scratch_dir("snap");
            let _ = std::fs::create_dir_all(&dir);
            let path = dir.join("s");
            let bytes = mapper.ok().and_then(|mapper| {
                let stored =
                    crate::live::snapshot::Stored { robot_id: "a".into(), saved_s: 1.0, stairways: Vec::new(), mapper };
                crate::live::snapshot::write(&path, &stored).ok()?;
                std::fs::read(&path).ok()
            });
            let _ = std::fs::remove_dir_all(&dir);
            bytes.into_iter().collect()
        }
        _ => Vec::new(),
    }
}

/// One to four random edits of `input`: bit flips, interesting bytes
/// (0, 0xff, 0x7f, 0x80) and little-endian lengths written over it,
/// truncation, duplication or deletion of a run, random insertions.
pub fn mutate(rng: &mut impl RngCore, input: &[u8]) -> Vec<u8> {
    let mut out = input.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = out.len();
        match rng.random_range(0..7) {
            0 if len > 0 => {
                let i = rng.random_range(0..len);
                out[i] ^= 1 << rng.random_range(0..8);
            }
            1 if len > 0 => {
                let i = rng.random_range(0..len);
                out[i] = [0u8, 0xff, 0x7f, 0x80][rng.random_range(0..4)];
            }
            2 if len >= 4 => {
                let i = rng.random_range(0..len - 3);
                let v: u32 = [0, 1, 0x7fff_ffff, 0xffff_ffff, 1 << 20, rng.random()][rng.random_range(0..6)];
                out[i..i + 4].copy_from_slice(&v.to_le_bytes());
            }
            3 if len > 0 => out.truncate(rng.random_range(0..len)),
            4 if len > 1 => {
                let a = rng.random_range(0..len);
                let b = rng.random_range(a..len.min(a + 64));
                let run = out[a..=b].to_vec();
                let at = rng.random_range(0..=out.len());
                out.splice(at..at, run);
            }
            5 if len > 1 => {
                let a = rng.random_range(0..len);
                let b = rng.random_range(a..len.min(a + 64));
                out.drain(a..=b);
            }
            _ => {
                let at = rng.random_range(0..=out.len());
                let n = rng.random_range(1..16);
                let junk: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                out.splice(at..at, junk);
            }
        }
    }
    out
}
