//! Streams the messages of MCAP files record by record, with mcap's sans-io
//! reader over plain file reads, so that memory stays flat whatever the
//! file's size; damage is read past where the file's summary allows.

use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};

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
    /// Its schema's text (for `ros2msg`, the definition with its dependencies).
    pub definition: String,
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
    schemas: HashMap<u16, (String, String)>,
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
    schemas: &mut HashMap<u16, (String, String)>,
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
            Ok(Record::Schema { header, data }) => {
                schemas.entry(header.id).or_insert((header.name, String::from_utf8_lossy(&data).into_owned()));
            }
            Ok(Record::Channel(c)) => {
                let (type_name, definition) = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                channels.entry(c.id).or_insert(ChannelInfo {
                    topic: c.topic,
                    type_name,
                    definition,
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
            if self.current.is_none() && !self.open_next()? {
                return None;
            }
            match self.step() {
                Step::More => {}
                Step::Message(m) => return Some(m),
                Step::FileEnd(path) => {
                    self.current = None;
                    if self.end_of_file(path) {
                        return None;
                    }
                }
                Step::Damage(path, offset, message) => {
                    if !self.fail(path, offset, message) {
                        return None;
                    }
                }
            }
        }
    }

    /// Opens the next file, its summary read first: `None` when there is
    /// none left, `Some(false)` when it cannot be opened (the error kept).
    fn open_next(&mut self) -> Option<bool> {
        let path = self.files.pop_front()?;
        let opened = File::open(&path).and_then(|mut f| {
            self.summary = read_summary(&mut f, &mut self.schemas, &mut self.channels);
            std::io::Seek::rewind(&mut f).map(|()| f)
        });
        match opened {
            Ok(f) => {
                (self.last_record_end, self.read_since_record, self.resumed_at) = (0, false, None);
                self.damages.clear();
                self.file_messages = 0;
                self.current = Some((path, f, new_reader(false), 0));
                Some(true)
            }
            Err(e) => {
                self.error = Some(BagError::Open { path, message: e.to_string() });
                Some(false)
            }
        }
    }

    /// One event of the current file's reader.
    fn step(&mut self) -> Step {
        let Some((path, file, reader, offset)) = self.current.as_mut() else {
            return Step::More;
        };
        // The mcap crate's reader can panic on malformed data (an uncompressed chunk whose
        // record runs past the chunk underflows a counter: found by the fuzzer). A panic
        // there is corruption like any other; the reader is replaced, never used again.
        let guarded = &mut *reader;
        let event = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
            let guarded = guarded;
            guarded.next_event()
        }));
        let Ok(event) = event else {
            return Step::Damage(path.clone(), *offset, "malformed records (the MCAP reader gave up)".into());
        };
        let Some(event) = event else {
            return Step::FileEnd(path.clone());
        };
        let record = match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                return match read_more(file, reader, *offset, n) {
                    Ok(k) => {
                        *offset += k as u64;
                        self.read_since_record = true;
                        Step::More
                    }
                    Err(message) => Step::Damage(path.clone(), *offset, message),
                };
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                (self.last_record_end, self.read_since_record) = (*offset, false);
                mcap::parse_record(opcode, data).map(|r| r.into_owned())
            }
            Err(e) => Err(e),
        };
        match record {
            Ok(Record::Schema { header, data }) => {
                self.schemas.insert(header.id, (header.name, String::from_utf8_lossy(&data).into_owned()));
            }
            Ok(Record::Channel(c)) => {
                let (type_name, definition) = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let cdr = c.message_encoding == "cdr";
                self.channels.insert(c.id, ChannelInfo { topic: c.topic, type_name, definition, cdr });
            }
            Ok(Record::Message { header, data }) => {
                if let Some(channel) = self.channels.get(&header.channel_id) {
                    self.messages += 1;
                    self.file_messages += 1;
                    let (channel, log_time_ns, data) = (channel.clone(), header.log_time, data.into_owned());
                    return Step::Message(RawMessage { channel, log_time_ns, data });
                }
            }
            Ok(_) => {}
            Err(e) => return Step::Damage(path.clone(), *offset, e.to_string()),
        }
        Step::More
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

/// The longest MCAP record read \[bytes\]: a chunk or message longer than
/// this is taken as corruption (a depth image is about 0.6 MB, a chunk a few MB).
pub const MAX_RECORD_BYTES: usize = 1 << 30;

/// What one event of the MCAP reader gave [`McapMessages::next_message`].
enum Step {
    /// Bytes read, or a record that is not a message: read on.
    More,
    /// A message on a known channel.
    Message(RawMessage),
    /// The current file ended.
    FileEnd(PathBuf),
    /// Damage at a byte of a file, with what was wrong.
    Damage(PathBuf, u64, String),
}

/// Reads the `n` bytes the reader asks for at `offset` of `file`, unless
/// that is more than the limit or than the file still holds (a corrupt
/// length: reading on would allocate it for nothing). Returns the count read.
fn read_more(file: &mut File, reader: &mut LinearReader, offset: u64, n: usize) -> Result<usize, String> {
    // Slack past the file's end for a record whose length runs to it.
    const SLACK: u64 = 64 << 10;
    let left = file.metadata().map_or(u64::MAX, |m| m.len().saturating_sub(offset));
    if n > MAX_RECORD_BYTES || n as u64 > left.saturating_add(SLACK) {
        return Err(format!("a record asks for {n} bytes, more than the file holds or {MAX_RECORD_BYTES}"));
    }
    let k = file.read(reader.insert(n)).map_err(|e| e.to_string())?;
    reader.notify_read(k);
    Ok(k)
}
