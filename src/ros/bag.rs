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

use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use nalgebra::Isometry3;
use stairway_plugin::{DepthImage, PinholeCamera};

use super::msgs::{self, types, CameraInfo, Image, Odometry, TfMessage};
use super::tf::TfBuffer;
use crate::pipeline::{FrameSkip, InputFrame};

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

/// A recording that cannot be opened, or that breaks while reading.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagError {
    /// The file or folder cannot be read.
    #[error("{path}: {message}")]
    Open {
        /// The path.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The MCAP data breaks off or is corrupt.
    #[error("{path}: unreadable after byte {offset} ({message}); {frames} depth frames were read before it, the rest of the file is lost")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Bytes read before the error.
        offset: u64,
        /// The reader's message.
        message: String,
        /// Depth frames read before it.
        frames: usize,
    },
    /// Parts of the MCAP data are corrupt; reading went on at the next chunk after each.
    #[error("{path}: {what}; {frames} depth frames were read")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Each damage, where reading went on, and the messages lost.
        what: String,
        /// Depth frames read in all.
        frames: usize,
    },
    /// The topics cannot be told apart.
    #[error("{path}: {message}")]
    Topics {
        /// The file.
        path: PathBuf,
        /// What is ambiguous or missing, with the topics found.
        message: String,
    },
}

/// The `.mcap` files of a path: the file itself, or a rosbag2 folder's, in name order.
pub fn mcap_files(path: &Path) -> Result<Vec<PathBuf>, BagError> {
    let open = |message: String| BagError::Open { path: path.to_owned(), message };
    if path.is_file() {
        return Ok(vec![path.to_owned()]);
    }
    let entries = std::fs::read_dir(path).map_err(|e| open(e.to_string()))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(open("no .mcap file in the folder".into()));
    }
    Ok(files)
}

/// A channel of an MCAP file.
#[derive(Clone, Debug)]
pub struct ChannelInfo {
    /// Its topic (`/camera/depth/image_raw`).
    pub topic: String,
    /// Its schema's name (`sensor_msgs/msg/Image`).
    pub type_name: String,
    /// Whether its messages are CDR.
    pub cdr: bool,
}

/// One message of a recording, raw.
#[derive(Clone, Debug)]
pub struct RawMessage {
    /// Its channel.
    pub channel: ChannelInfo,
    /// When it was recorded \[ns\].
    pub log_time_ns: u64,
    /// Its payload (CDR with the encapsulation header, for ROS 2 bags).
    pub data: Vec<u8>,
}

/// Streams the messages of one or more MCAP files, record by record
/// (mcap's sans-io reader over plain file reads). After a corrupt record,
/// reading goes on at the next chunk that the file's summary lists; where
/// there is none (a cut file) it stops. Either is kept in
/// [`McapMessages::error`].
pub struct McapMessages {
    files: VecDeque<PathBuf>,
    current: Option<(PathBuf, File, LinearReader, u64)>,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, ChannelInfo>,
    /// The current file's summary section, when it has a readable one.
    summary: Option<FileSummary>,
    /// Where the current file's last record ended, and whether bytes were read since.
    last_record_end: u64,
    read_since_record: bool,
    /// Where reading last went on after damage in the current file.
    resumed_at: Option<u64>,
    /// The current file's damages, and its messages read.
    damages: Vec<String>,
    file_messages: u64,
    /// The first fatal error (a corrupt or cut file), or the damages read past.
    pub error: Option<BagError>,
    /// Messages read.
    pub messages: usize,
}

/// What an MCAP file's summary section says: where its chunks start, how many
/// messages it holds. Its schemas and channels go straight to the reader's maps,
/// so that messages after a corrupt chunk that held their channel still count.
#[derive(Debug, Default)]
struct FileSummary {
    chunk_starts: Vec<u64>,
    messages: Option<u64>,
}

/// An MCAP reader bounded to [`MAX_RECORD_BYTES`] a record (a corrupt length must not make it
/// ask for exabytes); `mid_file` when it starts at a chunk, after the file's opening magic.
fn new_reader(mid_file: bool) -> LinearReader {
    let options = mcap::sans_io::linear_reader::LinearReaderOptions::default()
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_skip_start_magic(mid_file);
    LinearReader::new_with_options(options)
}

/// The footer's length with the closing magic: opcode, length, two offsets, CRC, magic.
const FOOTER_BYTES: u64 = 1 + 8 + 8 + 8 + 4 + 8;
/// The longest summary section read \[bytes\].
const MAX_SUMMARY_BYTES: u64 = 64 << 20;

/// Reads `file`'s summary section (from the footer), or `None` when it has no readable one
/// (a cut file). Leaves the file's position anywhere.
fn read_summary(
    file: &mut File,
    schemas: &mut HashMap<u16, String>,
    channels: &mut HashMap<u16, ChannelInfo>,
) -> Option<FileSummary> {
    use std::io::{Seek, SeekFrom};
    let len = file.metadata().ok()?.len();
    let footer_at = len.checked_sub(FOOTER_BYTES)?;
    let mut tail = [0u8; FOOTER_BYTES as usize];
    file.seek(SeekFrom::Start(footer_at)).ok()?;
    file.read_exact(&mut tail).ok()?;
    if tail[0] != 0x02 || &tail[29..] != mcap::MAGIC {
        return None;
    }
    let start = u64::from_le_bytes(tail[9..17].try_into().ok()?);
    if start == 0 || start >= footer_at || footer_at - start > MAX_SUMMARY_BYTES {
        return None;
    }
    let mut section = vec![0u8; (footer_at - start) as usize];
    file.seek(SeekFrom::Start(start)).ok()?;
    file.read_exact(&mut section).ok()?;
    let mut summary = FileSummary::default();
    let mut at = 0usize;
    while at + 9 <= section.len() {
        let opcode = section[at];
        let n = u64::from_le_bytes(section[at + 1..at + 9].try_into().ok()?);
        let body = usize::try_from(n).ok().and_then(|n| section.get(at + 9..(at + 9).checked_add(n)?))?;
        match mcap::parse_record(opcode, body) {
            Ok(Record::Schema { header, .. }) => {
                schemas.entry(header.id).or_insert(header.name);
            }
            Ok(Record::Channel(c)) => {
                let type_name = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                channels.entry(c.id).or_insert(ChannelInfo {
                    topic: c.topic,
                    type_name,
                    cdr: c.message_encoding == "cdr",
                });
            }
            Ok(Record::ChunkIndex(c)) => summary.chunk_starts.push(c.chunk_start_offset),
            Ok(Record::Statistics(st)) => summary.messages = Some(st.message_count),
            Ok(_) => {}
            Err(_) => return None,
        }
        at += 9 + body.len();
    }
    summary.chunk_starts.sort_unstable();
    Some(summary)
}

impl McapMessages {
    /// Opens an MCAP file or a rosbag2 folder.
    pub fn open(path: &Path) -> Result<Self, BagError> {
        Ok(Self {
            files: mcap_files(path)?.into(),
            current: None,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            summary: None,
            last_record_end: 0,
            read_since_record: false,
            resumed_at: None,
            damages: Vec::new(),
            file_messages: 0,
            error: None,
            messages: 0,
        })
    }

    /// Every channel seen so far.
    pub fn channels(&self) -> impl Iterator<Item = &ChannelInfo> {
        self.channels.values()
    }

    /// The file being read, if any.
    pub fn current_file(&self) -> Option<&Path> {
        self.current.as_ref().map(|c| c.0.as_path())
    }

    /// Stops reading (the rest is not read).
    pub fn stop(&mut self) {
        self.files.clear();
        self.current = None;
    }

    /// The next message; `None` at the end of all files or at the first error.
    pub fn next_message(&mut self) -> Option<RawMessage> {
        loop {
            if self.current.is_none() {
                let path = self.files.pop_front()?;
                match File::open(&path) {
                    Ok(mut f) => {
                        self.summary = read_summary(&mut f, &mut self.schemas, &mut self.channels);
                        if let Err(e) = std::io::Seek::rewind(&mut f) {
                            self.error = Some(BagError::Open { path, message: e.to_string() });
                            return None;
                        }
                        (self.last_record_end, self.read_since_record, self.resumed_at) = (0, false, None);
                        self.damages.clear();
                        self.file_messages = 0;
                        self.current = Some((path, f, new_reader(false), 0));
                    }
                    Err(e) => {
                        self.error = Some(BagError::Open { path, message: e.to_string() });
                        return None;
                    }
                }
            }
            let (path, file, reader, offset) = self.current.as_mut()?;
            // The mcap crate's reader can panic on malformed data (an uncompressed chunk whose
            // record runs past the chunk underflows a counter: found by the fuzzer). A panic
            // there is corruption like any other; the reader is replaced, never used again.
            let guarded = &mut *reader;
            let event = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
                let guarded = guarded;
                guarded.next_event()
            }));
            let event = match event {
                Ok(event) => event,
                Err(_) => {
                    let (path, offset) = (path.clone(), *offset);
                    if self.fail(path, offset, "malformed records (the MCAP reader gave up)".into()) {
                        continue;
                    }
                    return None;
                }
            };
            let Some(event) = event else {
                let path = path.clone();
                self.current = None;
                if self.end_of_file(path) {
                    return None;
                }
                continue;
            };
            let record = match event {
                Ok(LinearReadEvent::ReadRequest(n))
                    if n > MAX_RECORD_BYTES
                        || n as u64
                            > file.metadata().map_or(u64::MAX, |m| m.len().saturating_sub(*offset)) + (64 << 10) =>
                {
                    // More than the limit, or more than the file still holds: a
                    // corrupt length (reading on would allocate it for nothing).
                    let (path, offset) = (path.clone(), *offset);
                    let message =
                        format!("a record asks for {n} bytes, more than the file holds or {MAX_RECORD_BYTES}");
                    if self.fail(path, offset, message) {
                        continue;
                    }
                    return None;
                }
                Ok(LinearReadEvent::ReadRequest(n)) => {
                    match file.read(reader.insert(n)) {
                        Ok(k) => {
                            reader.notify_read(k);
                            *offset += k as u64;
                            self.read_since_record = true;
                        }
                        Err(e) => {
                            let (path, offset) = (path.clone(), *offset);
                            if self.fail(path, offset, e.to_string()) {
                                continue;
                            }
                            return None;
                        }
                    }
                    continue;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    (self.last_record_end, self.read_since_record) = (*offset, false);
                    mcap::parse_record(opcode, data).map(|r| r.into_owned())
                }
                Err(e) => Err(e),
            };
            match record {
                Ok(Record::Schema { header, .. }) => {
                    self.schemas.insert(header.id, header.name);
                }
                Ok(Record::Channel(c)) => {
                    let type_name = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    self.channels
                        .insert(c.id, ChannelInfo { topic: c.topic, type_name, cdr: c.message_encoding == "cdr" });
                }
                Ok(Record::Message { header, data }) => {
                    let Some(channel) = self.channels.get(&header.channel_id) else {
                        continue;
                    };
                    self.messages += 1;
                    self.file_messages += 1;
                    return Some(RawMessage {
                        channel: channel.clone(),
                        log_time_ns: header.log_time,
                        data: data.into_owned(),
                    });
                }
                Ok(_) => {}
                Err(e) => {
                    let (path, offset) = (path.clone(), *offset);
                    if self.fail(path, offset, e.to_string()) {
                        continue;
                    }
                    return None;
                }
            }
        }
    }

    /// Damage at byte `offset` of `path`: goes on at the next chunk the file's summary lists
    /// (true), or stops reading (false, the error kept).
    fn fail(&mut self, path: PathBuf, offset: u64, message: String) -> bool {
        // The failing record starts where the last one ended, unless the failure is inside the
        // chunk last read (no bytes read since its records came out): then it ends at `offset`.
        let from = if self.read_since_record { self.last_record_end } else { offset };
        let next = self.summary.as_ref().and_then(|s| {
            s.chunk_starts.iter().copied().find(|&c| {
                (c > from || (c == from && !self.read_since_record)) && self.resumed_at.is_none_or(|r| c > r)
            })
        });
        let resumed = next.and_then(|at| {
            use std::io::{Seek, SeekFrom};
            let (_, file, reader, offset) = self.current.as_mut()?;
            file.seek(SeekFrom::Start(at)).ok()?;
            *reader = new_reader(true);
            *offset = at;
            Some(at)
        });
        match resumed {
            Some(at) => {
                tracing::warn!("{}: corrupt after byte {offset} ({message}); reading on at byte {at}", path.display());
                self.damages
                    .push(format!("corrupt after byte {offset} ({message}), read on from the chunk at byte {at}"));
                (self.resumed_at, self.last_record_end, self.read_since_record) = (Some(at), at, false);
                true
            }
            None if self.damages.is_empty() => {
                self.stop();
                self.error = Some(BagError::Corrupt { path, offset, message, frames: 0 });
                false
            }
            None => {
                self.damages.push(format!("corrupt after byte {offset} ({message}), no chunk after it"));
                self.end_of_file(path);
                self.stop();
                false
            }
        }
    }

    /// The end of `path` (its reader done): turns its damages into the error. True when
    /// reading must stop.
    fn end_of_file(&mut self, path: PathBuf) -> bool {
        if self.damages.is_empty() || self.error.is_some() {
            return false;
        }
        let lost = match self.summary.as_ref().and_then(|s| s.messages) {
            Some(all) => format!("{} of its {all} messages lost", all.saturating_sub(self.file_messages)),
            None => "an unknown number of messages lost".into(),
        };
        let what = format!("{}; {lost}", self.damages.join("; "));
        self.error = Some(BagError::Damaged { path, what, frames: 0 });
        false
    }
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

/// The longest MCAP record read \[bytes\]: a chunk or message longer than
/// this is taken as corruption (a depth image is about 0.6 MB, a chunk a few MB).
pub const MAX_RECORD_BYTES: usize = 1 << 30;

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
