//! Reads depth frames with their camera poses out of an MCAP file or a
//! rosbag2 folder, streaming it chunk by chunk (mcap's sans-io reader over
//! plain file reads: memory stays flat whatever the file's size).
//!
//! Topics are found by type when that is unambiguous (the one `Image`
//! topic, or the one with "depth" in its name; the `CameraInfo` beside it;
//! `/tf` and `/tf_static`; the one `Odometry` topic) and can be named.
//! Each depth image waits in a short queue until the TF tree has news up
//! to its stamp, then gets the camera pose at its stamp from `map` if the
//! chain reaches it, else from `odom`.

use std::collections::VecDeque;
use std::path::Path;

use nalgebra::Isometry3;
use stairway_plugin::{DepthImage, PinholeCamera};

pub use super::mcap_reader::{mcap_files, BagError, ChannelInfo, McapMessages, RawMessage, MAX_RECORD_BYTES};
use super::tf::TfBuffer;
use super::{FrameSkip, InputFrame};
use crate::ros::msgs::{self, types, CameraInfo, Image, Odometry, TfMessage};

/// Which topics and frames to use; `None` finds them.
#[derive(Clone, Debug, Default)]
pub struct BagOptions {
    /// Depth image topic.
    pub depth_topic: Option<String>,
    /// Camera info topic.
    pub info_topic: Option<String>,
    /// Odometry topic.
    pub odom_topic: Option<String>,
    /// The camera's frame (default: the images' `frame_id`).
    pub frame: Option<String>,
    /// A fixed mount `base_from_camera` for odometry input, with the base's frame name.
    pub mount: Option<(String, Isometry3<f64>)>,
}

struct Pending {
    stamp_s: f64,
    frame: String,
    image: Result<Image, FrameSkip>,
}

/// Streams input frames out of one or more MCAP files.
pub struct BagFrames {
    messages: McapMessages,
    options: BagOptions,
    depth_topic: Option<String>,
    info: Option<CameraInfo>,
    tf: TfBuffer,
    pending: VecDeque<Pending>,
    ready: VecDeque<Result<InputFrame, FrameSkip>>,
    /// The first fatal error (a cut file, or damage with no chunk after it), or the damage
    /// read past (`BagError::Damaged`, reported at the end).
    pub error: Option<BagError>,
    /// Depth frames read.
    pub frames_read: usize,
    /// The root frame chosen (`map` or `odom`), once known.
    pub root: Option<String>,
    undecodable: usize,
}

/// Frames kept waiting for TF before they are resolved anyway.
const MAX_PENDING: usize = 30;

impl BagFrames {
    /// Opens an MCAP file or a rosbag2 folder.
    pub fn open(path: &Path, options: BagOptions) -> Result<Self, BagError> {
        let tf = TfBuffer::default();
        Ok(Self {
            messages: McapMessages::open(path)?,
            depth_topic: options.depth_topic.clone(),
            options,
            info: None,
            tf,
            pending: VecDeque::new(),
            ready: VecDeque::new(),
            error: None,
            frames_read: 0,
            root: None,
            undecodable: 0,
        })
    }

    /// Messages that were not valid CDR of their type (other than depth frames, which are skipped and counted).
    pub fn undecodable(&self) -> usize {
        self.undecodable
    }

    /// Reads until one message is handled; false at the end of all files.
    fn pump(&mut self) -> bool {
        match self.messages.next_message() {
            Some(m) => {
                self.handle(&m.channel, &m.data);
                true
            }
            None => {
                if let Some(mut e) = self.messages.error.take() {
                    if let BagError::Corrupt { frames, .. } | BagError::Damaged { frames, .. } = &mut e {
                        *frames = self.frames_read;
                    }
                    self.error.get_or_insert(e);
                }
                false
            }
        }
    }

    fn choose_depth_topic(&mut self) -> Option<String> {
        if self.depth_topic.is_some() {
            return self.depth_topic.clone();
        }
        let images: Vec<&str> =
            self.messages.channels().filter(|c| c.type_name == types::IMAGE).map(|c| c.topic.as_str()).collect();
        let depth: Vec<&str> = images.iter().copied().filter(|t| t.contains("depth")).collect();
        let pick = match (images.as_slice(), depth.as_slice()) {
            ([one], _) | (_, [one]) => Some((*one).to_owned()),
            _ => None,
        };
        if pick.is_none() && self.error.is_none() {
            let mut all: Vec<&str> = images.clone();
            all.sort_unstable();
            let path = self.messages.current_file().map(Path::to_owned).unwrap_or_default();
            self.error = Some(BagError::Topics {
                path,
                message: format!("several image topics ({}): name the depth one with --depth-topic", all.join(", ")),
            });
            self.messages.stop();
        }
        self.depth_topic = pick;
        self.depth_topic.clone()
    }

    fn handle(&mut self, c: &ChannelInfo, data: &[u8]) {
        if !c.cdr {
            return;
        }
        match c.type_name.as_str() {
            types::IMAGE => {
                let Some(depth_topic) = self.choose_depth_topic() else {
                    return;
                };
                if c.topic == depth_topic {
                    self.frames_read += 1;
                    self.on_image(data);
                }
            }
            types::CAMERA_INFO => {
                let wanted = self.options.info_topic.as_deref().is_none_or(|t| t == c.topic);
                match msgs::decode::<CameraInfo>(types::CAMERA_INFO, data) {
                    Ok(info) if wanted => self.info = Some(info),
                    Ok(_) => {}
                    Err(_) => self.undecodable += 1,
                }
            }
            types::TF => match msgs::decode::<TfMessage>(types::TF, data) {
                Ok(m) => {
                    self.tf.add(&m.transforms, c.topic.trim_start_matches('/') == "tf_static");
                    self.resolve(false);
                }
                Err(_) => self.undecodable += 1,
            },
            types::ODOMETRY => {
                let wanted = self.options.odom_topic.as_deref().is_none_or(|t| t == c.topic);
                match msgs::decode::<Odometry>(types::ODOMETRY, data) {
                    Ok(o) if wanted => {
                        self.tf.add_odometry(&o);
                        self.resolve(false);
                    }
                    Ok(_) => {}
                    Err(_) => self.undecodable += 1,
                }
            }
            _ => {}
        }
    }

    fn on_image(&mut self, data: &[u8]) {
        let pending = match msgs::decode::<Image>(types::IMAGE, data) {
            Ok(image) => Pending {
                stamp_s: image.header.stamp.seconds(),
                frame: self
                    .options
                    .frame
                    .clone()
                    .unwrap_or_else(|| image.header.frame_id.trim_start_matches('/').to_owned()),
                image: Ok(image),
            },
            Err(e) => Pending {
                stamp_s: f64::NAN,
                frame: String::new(),
                image: Err(FrameSkip { reason: "bad_image", detail: e.to_string() }),
            },
        };
        self.pending.push_back(pending);
        self.resolve(false);
    }

    /// Moves pending frames whose pose can be looked up (or that waited long enough) to `ready`.
    fn resolve(&mut self, at_end: bool) {
        while let Some(front) = self.pending.front() {
            // A frame waits (a bounded while) for TF news up to its stamp and for a CameraInfo.
            let unsure = front.stamp_s > self.tf.latest_s() || self.info.is_none();
            if front.image.is_ok() && unsure && !at_end && self.pending.len() < MAX_PENDING {
                return;
            }
            let Some(p) = self.pending.pop_front() else {
                return;
            };
            let stamp_s = p.stamp_s;
            let item = p.image.and_then(|image| {
                let info = self.info.as_ref().ok_or_else(|| FrameSkip {
                    reason: "no_camera_info",
                    detail: format!("frame at {stamp_s:.3} s: no CameraInfo yet"),
                })?;
                let camera = camera_of(info)?;
                let depth = depth_of(&image, &camera)?;
                let pose = self.pose(&p.frame, stamp_s);
                Ok(InputFrame { stamp_s, depth, camera, pose })
            });
            self.ready.push_back(item);
        }
    }

    fn pose(&mut self, frame: &str, stamp_s: f64) -> Option<Isometry3<f64>> {
        // A mount given on the command line joins the camera's frame to the base.
        if let Some((base, mount)) = &self.options.mount {
            if !self.tf.reaches(base, frame) {
                self.tf.add_fixed(base, frame, *mount);
            }
        }
        if self.root.is_none() {
            self.root = self.tf.root_of(frame).map(str::to_owned);
        }
        let root = self.root.clone()?;
        self.tf.lookup(&root, frame, stamp_s)
    }
}

impl Iterator for BagFrames {
    type Item = Result<InputFrame, FrameSkip>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(item) = self.ready.pop_front() {
                return Some(item);
            }
            if !self.pump() {
                self.resolve(true);
                return self.ready.pop_front();
            }
        }
    }
}

/// The pinhole camera of a `CameraInfo`; models other than `plumb_bob`,
/// `equidistant` (or none) are refused by name.
pub fn camera_of(info: &CameraInfo) -> Result<PinholeCamera, FrameSkip> {
    let model = info.distortion_model.as_str();
    if !matches!(model, "plumb_bob" | "equidistant" | "") {
        let detail = format!("CameraInfo distortion model {model:?} is not plumb_bob or equidistant");
        return Err(FrameSkip { reason: "unsupported_camera_model", detail });
    }
    let k = info.k;
    PinholeCamera::new(info.width, info.height, k[0], k[4], k[2], k[5])
        .map_err(|e| FrameSkip { reason: "bad_camera_info", detail: format!("CameraInfo: {e}") })
}

/// The depth image of an `Image` in `16UC1` (mm) or `32FC1` (m), either
/// endianness, rows possibly padded.
pub fn depth_of(image: &Image, camera: &PinholeCamera) -> Result<DepthImage, FrameSkip> {
    let bad = |detail: String| FrameSkip { reason: "bad_image", detail };
    let (w, h) = (image.width as usize, image.height as usize);
    if (image.width, image.height) != (camera.width, camera.height) {
        return Err(bad(format!("image {w} x {h} against camera info {} x {}", camera.width, camera.height)));
    }
    let bytes = match image.encoding.as_str() {
        "16UC1" | "mono16" => 2,
        "32FC1" => 4,
        other => return Err(bad(format!("depth encoding {other:?} is not 16UC1 or 32FC1"))),
    };
    let step = image.step as usize;
    if step < w * bytes || image.data.len() < step * h.saturating_sub(1) + w * bytes {
        return Err(bad(format!(
            "step {step} and {} bytes do not hold {w} x {h} pixels of {bytes} bytes",
            image.data.len()
        )));
    }
    let big = image.is_bigendian != 0;
    let mut data = vec![0.0f32; w * h];
    // One loop per layout, with nothing to decide per pixel, so that each vectorises.
    let rows = data.chunks_exact_mut(w.max(1)).zip(image.data.chunks(step.max(1)));
    match (bytes, big) {
        (2, false) => rows.for_each(|(out, line)| millimetres(out, line, u16::from_le_bytes)),
        (2, true) => rows.for_each(|(out, line)| millimetres(out, line, u16::from_be_bytes)),
        (_, false) => rows.for_each(|(out, line)| metres(out, line, f32::from_le_bytes)),
        (_, true) => rows.for_each(|(out, line)| metres(out, line, f32::from_be_bytes)),
    }
    DepthImage::new(image.width, image.height, data).map_err(|e| bad(e.to_string()))
}

/// A row of `16UC1` millimetres into metres (0, no reading, stays 0).
#[inline(always)]
fn millimetres(out: &mut [f32], line: &[u8], read: impl Fn([u8; 2]) -> u16) {
    for (o, c) in out.iter_mut().zip(line.chunks_exact(2)) {
        *o = f32::from(read([c[0], c[1]])) / 1000.0;
    }
}

/// A row of `32FC1` metres; anything not finite and positive becomes 0 (no reading).
#[inline(always)]
fn metres(out: &mut [f32], line: &[u8], read: impl Fn([u8; 4]) -> f32) {
    for (o, c) in out.iter_mut().zip(line.chunks_exact(4)) {
        let v = read([c[0], c[1], c[2], c[3]]);
        *o = if v.is_finite() && v > 0.0 { v } else { 0.0 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::{Header, Time};

    fn camera() -> PinholeCamera {
        PinholeCamera::new(4, 2, 5.0, 5.0, 2.0, 1.0).expect("camera")
    }

    fn image(encoding: &str, big: bool, step: u32, data: Vec<u8>) -> Image {
        let header = Header { stamp: Time::default(), frame_id: "cam".into() };
        Image { header, height: 2, width: 4, encoding: encoding.into(), is_bigendian: u8::from(big), step, data }
    }

    #[test]
    fn depth_reads_in_both_encodings_either_endianness_and_padded_rows() {
        let mm: Vec<u16> = vec![1000, 0, 2500, 65535, 1, 2, 3, 4];
        let le: Vec<u8> = mm.iter().flat_map(|v| v.to_le_bytes()).collect();
        let be: Vec<u8> = mm.iter().flat_map(|v| v.to_be_bytes()).collect();
        for (data, big) in [(le, false), (be, true)] {
            let d = depth_of(&image("16UC1", big, 8, data), &camera()).expect("16UC1");
            assert_eq!(&d.data()[..4], &[1.0, 0.0, 2.5, 65.535]);
        }
        // 32FC1 rows padded to 20 bytes; NaN, negative and infinite readings become no reading.
        let m = [1.5f32, f32::NAN, -1.0, f32::INFINITY, 0.5, 0.25, 2.0, 3.0];
        let mut data = Vec::new();
        for row in m.chunks(4) {
            data.extend(row.iter().flat_map(|v| v.to_le_bytes()));
            data.extend([0xAA; 4]);
        }
        let d = depth_of(&image("32FC1", false, 20, data), &camera()).expect("32FC1");
        assert_eq!(d.data(), &[1.5, 0.0, 0.0, 0.0, 0.5, 0.25, 2.0, 3.0]);
    }

    #[test]
    fn bad_images_and_camera_infos_are_skipped_by_reason() {
        let reason = |r: Result<DepthImage, FrameSkip>| r.map(|_| ()).map_err(|s| s.reason);
        assert_eq!(reason(depth_of(&image("rgb8", false, 12, vec![0; 24]), &camera())), Err("bad_image"));
        assert_eq!(reason(depth_of(&image("16UC1", false, 8, vec![0; 15]), &camera())), Err("bad_image"), "short");
        assert_eq!(reason(depth_of(&image("16UC1", false, 6, vec![0; 16]), &camera())), Err("bad_image"), "step");
        let other = PinholeCamera::new(8, 2, 5.0, 5.0, 4.0, 1.0).expect("camera");
        assert_eq!(reason(depth_of(&image("16UC1", false, 8, vec![0; 16]), &other)), Err("bad_image"), "size");
        let header = Header { stamp: Time::default(), frame_id: "cam".into() };
        let mut info = CameraInfo::pinhole(header, &camera());
        assert_eq!(camera_of(&info).map_err(|s| s.reason), Ok(camera()));
        info.distortion_model = "rational_polynomial".into();
        assert_eq!(camera_of(&info).map_err(|s| s.reason), Err("unsupported_camera_model"));
        info.distortion_model = "plumb_bob".into();
        info.k[0] = f64::NAN;
        assert_eq!(camera_of(&info).map_err(|s| s.reason), Err("bad_camera_info"));
    }

    #[test]
    fn a_folder_without_mcap_files_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("stairway-bag-{}-empty", std::process::id()));
        std::fs::create_dir_all(&dir).expect("folder");
        let e = mcap_files(&dir).expect_err("no files").to_string();
        assert!(e.contains("no .mcap file") && e.contains(&dir.display().to_string()), "{e}");
        let _ = std::fs::remove_dir_all(dir);
        assert!(mcap_files(Path::new("/nonexistent/stairway")).is_err());
    }
}
