//! `stairway run`'s threaded engine: reading and decoding, detection, and
//! the maps and the modeler on three threads, recording the input into
//! `results.mcap` as it goes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::input::{FrameSkip, InputFrame};
use crate::output::results::{write, ResultsMcap};
use crate::pipeline::RunResult;

/// Frames decoded, and frames detected, ahead of the pipeline, at most:
/// 16 rather than 8 took the office from 305-312 to 311-338 frames/s (the
/// octree's frames and the detector's cluttered ones come in bursts), for
/// 10 MB more.
const READ_AHEAD: usize = 16;

/// A finished run whose outputs are not written yet.
pub struct Recording {
    /// The run (its `frame_id` may still be set before [`finish`](Self::finish)).
    pub result: RunResult,
    mcap: Option<(ResultsMcap, PathBuf)>,
}

impl Recording {
    /// Writes the results into the folder given to [`run_into`], if any.
    pub fn finish(self) -> Result<RunResult> {
        if let Some((mcap, dir)) = self.mcap {
            mcap.finish(&self.result)?;
            write(&self.result, &dir)?;
        }
        Ok(self.result)
    }
}

/// Runs the pipeline, recording the input depth into `out/results.mcap`
/// (every 10th frame) as it goes; [`Recording::finish`] writes the rest.
/// The frames are read and decoded on a second thread and run through the
/// detector on a third, each up to `READ_AHEAD` frames ahead, so that
/// decoding (PNG, CDR, decompression) and detection overlap with the maps
/// and the modeler.
pub fn run_into(
    frames: impl Iterator<Item = Result<InputFrame, FrameSkip>> + Send,
    frame_id: &str,
    config: stairway_plugin::MapperConfig,
    robots: &[stairway_costmap::RobotProfile],
    out: Option<&Path>,
    progress: &mut dyn FnMut(usize),
) -> Result<Recording> {
    let mut mcap = match out {
        Some(dir) => {
            std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
            Some(ResultsMcap::create(&dir.join("results.mcap"), 10)?)
        }
        None => None,
    };
    let mut failed = None;
    let mut record = |f: &InputFrame, mapper: &stairway_plugin::StairwayMapper| {
        if let (Some(m), None) = (mcap.as_mut(), failed.as_ref()) {
            failed = m.frame(f, mapper, frame_id).err();
        }
    };
    // Three threads: one reads and decodes, one runs the detector with the
    // pose each frame came with (it needs nothing from the maps), and this
    // one updates the maps and the modeler. On two cores the scheduler
    // shares them out: with decoding and detecting on one thread, that
    // thread took 54 % of the run's samples and this one 43 %.
    let mut detector = stairway_plugin::StairEdgeDetector::new(config.detector.clone())?;
    let result = std::thread::scope(|scope| {
        let (decoded_tx, decoded_rx) = std::sync::mpsc::sync_channel(READ_AHEAD);
        let (tx, rx) = std::sync::mpsc::sync_channel(READ_AHEAD);
        scope.spawn(move || {
            for f in frames {
                if decoded_tx.send(f).is_err() {
                    break;
                }
            }
        });
        scope.spawn(move || {
            for f in decoded_rx {
                let detection = f.as_ref().ok().and_then(|f: &InputFrame| {
                    let pose = f.pose.as_ref()?;
                    Some(stairway_plugin::detect_frame(&mut detector, &f.depth, &f.camera, pose))
                });
                if tx.send((f, detection)).is_err() {
                    break;
                }
            }
        });
        crate::pipeline::run_detected(rx.into_iter(), frame_id, config, robots, progress, &mut record)
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    Ok(Recording { result, mcap: mcap.zip(out.map(Path::to_path_buf)) })
}
