//! What the integration tests share: scratch folders, launching the
//! binary, the office and the robots, and naming a missing outside tool.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use stairway_costmap::RobotProfile;
use stairway_sim::building::{self, Building};

/// `name` inside this test run's scratch folder (`stairway-tests-PID` in
/// the system's temporary folder), which may already hold what an earlier
/// test of this run left there. A run cannot remove its folder when it ends
/// (the harness has no end hook, and a killed run has none at all), so the
/// first call of each run removes the folders of runs whose process is gone.
pub fn scratch(name: &str) -> PathBuf {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    let root = ROOT.get_or_init(|| {
        let tmp = std::env::temp_dir();
        for entry in std::fs::read_dir(&tmp).into_iter().flatten().flatten() {
            let file = entry.file_name();
            let pid = file.to_str().and_then(|n| n.strip_prefix("stairway-tests-")).and_then(|p| p.parse::<u32>().ok());
            if pid.is_some_and(|pid| !Path::new(&format!("/proc/{pid}")).exists()) {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
        let root = tmp.join(format!("stairway-tests-{}", std::process::id()));
        std::fs::create_dir_all(&root).expect("scratch folder");
        root
    });
    root.join(name)
}

/// [`scratch`]`(name)`, emptied: the folder does not exist on return.
pub fn fresh(name: &str) -> PathBuf {
    let dir = scratch(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// [`scratch`]`(folder)` created, and `name` inside it.
pub fn file_in(folder: &str, name: &str) -> PathBuf {
    let dir = scratch(folder);
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir.join(name)
}

/// The `stairway` binary, ready for arguments.
pub fn stairway_command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stairway"))
}

/// Runs `stairway ARGS` to its end.
pub fn stairway(args: &[&str]) -> Output {
    stairway_command().args(args).output().expect("the stairway binary runs")
}

/// Runs `stairway ARGS` and returns its standard output, failing the test
/// with its standard error if it fails.
pub fn stairway_ok(args: &[&str]) -> String {
    let out = stairway(args);
    assert!(out.status.success(), "stairway {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The bundled two-floor office, read once.
pub fn office() -> &'static Building {
    static B: OnceLock<Building> = OnceLock::new();
    B.get_or_init(|| building::load(Path::new("maps/two-floor-office/building.toml")).expect("office"))
}

/// The robot profile `maps/robots/NAME.toml`.
pub fn robot(name: &str) -> RobotProfile {
    RobotProfile::load(&Path::new("maps/robots").join(format!("{name}.toml"))).expect("robot profile")
}

/// Fails the test, naming what to install, unless the Python module
/// `module` (from the PyPI package `package`) imports.
pub fn require_python(module: &str, package: &str) {
    let ok =
        Command::new("python3").args(["-c", &format!("import {module}")]).output().is_ok_and(|o| o.status.success());
    assert!(ok, "this test needs the Python package {package:?} (`python3 -m pip install {package}`, or run .ci/deps)");
}

/// Fails the test, naming it, unless the program `program` runs.
pub fn require_program(program: &str) {
    let ok = Command::new(program).arg("version").output().is_ok();
    assert!(ok, "this test needs {program:?} on the PATH (run .ci/deps)");
}
