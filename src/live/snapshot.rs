//! A node's state on disk: its mapper's stairways with their aggregates,
//! floors and octree, replaced atomically (written to a temporary file
//! beside it, fsynced, renamed over it, the folder fsynced), so a crash at
//! any moment leaves the last whole snapshot.
//!
//! Layout: `STAIRWAY-SNAPSHOT 1\n`, then a little-endian u64 length and
//! that many bytes of CBOR ([`Stored`]; CBOR rather than JSON, which has
//! no NaN, and a model's unknown standard error is one), a u64 length and
//! the octree's `.bt` bytes, and a u64 FNV-1a checksum of everything before it.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use stairway_plugin::MapperSnapshot;

use super::schema::StairwayReport;

const MAGIC: &[u8] = b"STAIRWAY-SNAPSHOT 1\n";

/// The CBOR part.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Stored {
    /// The robot id that wrote it.
    pub robot_id: String,
    /// When, Unix time \[s\].
    pub saved_s: f64,
    /// The stairways as published when it was written.
    pub stairways: Vec<StairwayReport>,
    /// The mapper's state (its octree stored after the JSON).
    pub mapper: MapperSnapshot,
}

/// A snapshot that cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The file system said no.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not a whole snapshot.
    #[error("{path}: not a Stairway snapshot ({message})")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// The 64-bit FNV-1a hash of `bytes` (the snapshot's checksum).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}

/// Writes `stored` to `path`, replacing it atomically.
pub fn write(path: &Path, stored: &Stored) -> Result<(), SnapshotError> {
    let io = |source| SnapshotError::Io { path: path.to_owned(), source };
    let mut json = Vec::new();
    ciborium::into_writer(stored, &mut json)
        .map_err(|e| SnapshotError::Corrupt { path: path.to_owned(), message: e.to_string() })?;
    let bt = &stored.mapper.octree_bt;
    let mut bytes = Vec::with_capacity(MAGIC.len() + json.len() + bt.len() + 24);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&(json.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&json);
    bytes.extend_from_slice(&(bt.len() as u64).to_le_bytes());
    bytes.extend_from_slice(bt);
    let sum = fnv1a(&bytes);
    bytes.extend_from_slice(&sum.to_le_bytes());
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map_or_else(|| "snapshot".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(&bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)?;
        File::open(dir)?.sync_all()
    })();
    if result.is_err() {
        let _removed = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// Reads a snapshot, checking its layout and checksum.
pub fn read(path: &Path) -> Result<Stored, SnapshotError> {
    let bytes = std::fs::read(path).map_err(|source| SnapshotError::Io { path: path.to_owned(), source })?;
    parse(&bytes).map_err(|message| SnapshotError::Corrupt { path: path.to_owned(), message })
}

/// Parses snapshot bytes.
pub fn parse(bytes: &[u8]) -> Result<Stored, String> {
    let body = bytes.strip_prefix(MAGIC).ok_or("it does not start with STAIRWAY-SNAPSHOT 1")?;
    if bytes.len() < MAGIC.len() + 24 {
        return Err(format!("{} bytes: cut short", bytes.len()));
    }
    let (content, sum) = bytes.split_at(bytes.len() - 8);
    let sum = u64::from_le_bytes(sum.try_into().map_err(|_| "no checksum")?);
    if fnv1a(content) != sum {
        return Err("the checksum does not match: the file is damaged".into());
    }
    let take = |at: usize| -> Result<(usize, usize), String> {
        let len = body.get(at..at + 8).ok_or("cut short")?;
        let len = u64::from_le_bytes(len.try_into().map_err(|_| "cut short")?) as usize;
        let end = at.checked_add(8).and_then(|a| a.checked_add(len)).filter(|&e| e <= body.len() - 8);
        end.map(|e| (at + 8, e)).ok_or_else(|| format!("a length of {len} bytes runs past the end"))
    };
    let (j0, j1) = take(0)?;
    let (b0, b1) = take(j1)?;
    if b1 != body.len() - 8 {
        return Err("bytes after the octree".into());
    }
    let mut stored: Stored = ciborium::from_reader(&body[j0..j1]).map_err(|e| format!("its CBOR: {e}"))?;
    stored.mapper.octree_bt = body[b0..b1].to_vec();
    Ok(stored)
}
