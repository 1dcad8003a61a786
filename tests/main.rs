//! Integration tests: one binary, one module per topic.

// A test fails by panicking; helpers unwrap as tests do.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

/// `name` inside this test run's scratch folder (`stairway-tests-PID` in
/// the system's temporary folder). A run cannot remove its folder when it
/// ends (the harness has no end hook, and a killed run has none at all), so
/// the first call of each run removes the folders of runs whose process is
/// gone.
pub fn scratch(name: &str) -> PathBuf {
    static ROOT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    let root = ROOT.get_or_init(|| {
        let tmp = std::env::temp_dir();
        for entry in std::fs::read_dir(&tmp).into_iter().flatten().flatten() {
            let file = entry.file_name();
            let pid = file.to_str().and_then(|n| n.strip_prefix("stairway-tests-")).and_then(|p| p.parse::<u32>().ok());
            if pid.is_some_and(|pid| !std::path::Path::new(&format!("/proc/{pid}")).exists()) {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
        let root = tmp.join(format!("stairway-tests-{}", std::process::id()));
        std::fs::create_dir_all(&root).expect("scratch folder");
        root
    });
    root.join(name)
}

mod buildings;
mod detect;
mod fuzz;
mod model;
mod octomap;
mod pipeline;
mod plan;
mod real_data;
mod rosbag;
mod run;
mod sim;
mod sim_recording;
mod zenoh;
