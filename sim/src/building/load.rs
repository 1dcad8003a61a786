//! Reading and validating building files.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::description::Building;

/// The largest coordinate \[m\] or angle \[deg\] a building file may hold.
pub const MAX_COORDINATE: f64 = 500.0;

/// Why a building file was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BuildingError {
    /// The file or folder could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML for a building (syntax, a missing key, an
    /// unknown key or a value of the wrong type).
    #[error("{path}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// The parser's account, which names the key and the line.
        message: String,
    },
    /// A value that parses but cannot describe a building.
    #[error("{path}: key `{key}` = {value}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Dotted path of the key, e.g. `stairs[1].rise_m`.
        key: String,
        /// The offending value, as written.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A folder without any building file.
    #[error("{path}: no building files (*.toml) in this folder")]
    Empty {
        /// The folder.
        path: PathBuf,
    },
}

/// Reads and validates one building file.
pub fn load(path: &Path) -> Result<Building, BuildingError> {
    let text = std::fs::read_to_string(path).map_err(|source| BuildingError::Io { path: path.to_owned(), source })?;
    parse(&text, path)
}

/// Reads every `*.toml` building in a folder, sorted by file name.
pub fn load_dir(dir: &Path) -> Result<Vec<(PathBuf, Building)>, BuildingError> {
    let io = |source| BuildingError::Io { path: dir.to_owned(), source };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(BuildingError::Empty { path: dir.to_owned() });
    }
    files.into_iter().map(|p| load(&p).map(|b| (p, b))).collect()
}

/// Parses and validates building TOML; `path` names the source in errors.
pub fn parse(text: &str, path: &Path) -> Result<Building, BuildingError> {
    let building: Building =
        toml::from_str(text).map_err(|e| BuildingError::Syntax { path: path.to_owned(), message: e.to_string() })?;
    Validator { path, building: &building }.run()?;
    Ok(building)
}

struct Validator<'a> {
    path: &'a Path,
    building: &'a Building,
}

impl Validator<'_> {
    fn fail(&self, key: String, value: impl std::fmt::Display, reason: &str) -> BuildingError {
        BuildingError::Invalid { path: self.path.to_owned(), key, value: value.to_string(), reason: reason.to_owned() }
    }

    /// A length that must be finite and within `(min, max]` metres.
    fn length(&self, key: String, value: f64, min: f64, max: f64) -> Result<(), BuildingError> {
        if value.is_finite() && value > min && value <= max {
            Ok(())
        } else {
            Err(self.fail(key, value, &format!("must be a finite length in ({min}, {max}] m")))
        }
    }

    /// Coordinates \[m\] and angles \[deg\]: finite and within ±[`MAX_COORDINATE`]. A building
    /// lies within 500 m of its origin: its floor grids are sized from its extent (the fuzzer
    /// found a slab corner at 1e87 m making the surveyed map allocate until the process died).
    fn finite(&self, key: String, values: &[f64]) -> Result<(), BuildingError> {
        match values.iter().find(|v| !v.is_finite() || v.abs() > MAX_COORDINATE) {
            Some(v) => Err(self.fail(key, v, &format!("must be a finite number within ±{MAX_COORDINATE}"))),
            None => Ok(()),
        }
    }

    fn floor(&self, key: String, name: &str) -> Result<f64, BuildingError> {
        self.building
            .floors
            .iter()
            .find(|f| f.name == name)
            .map(|f| f.elevation_m)
            .ok_or_else(|| self.fail(key, format!("{name:?}"), "names no floor of this building"))
    }

    fn run(&self) -> Result<(), BuildingError> {
        self.floors()?;
        self.boxes()?;
        self.stairs()?;
        self.ramps()?;
        self.places()
    }

    fn floors(&self) -> Result<(), BuildingError> {
        let b = self.building;
        if b.floors.is_empty() {
            return Err(self.fail("floors".into(), "[]", "a building needs at least one floor"));
        }
        let mut names = HashSet::new();
        for (i, f) in b.floors.iter().enumerate() {
            if !names.insert(f.name.as_str()) {
                return Err(self.fail(format!("floors[{i}].name"), format!("{:?}", f.name), "is used twice"));
            }
            self.finite(format!("floors[{i}].elevation_m"), &[f.elevation_m])?;
            if i > 0 && f.elevation_m <= b.floors[i - 1].elevation_m {
                return Err(self.fail(
                    format!("floors[{i}].elevation_m"),
                    f.elevation_m,
                    "floors must be listed lowest first",
                ));
            }
            self.length(format!("floors[{i}].height_m"), f.height_m, 1.0, 20.0)?;
            self.length(format!("floors[{i}].slab_thickness_m"), f.slab_thickness_m, 0.0, 2.0)?;
            for (j, s) in f.slabs.iter().enumerate() {
                self.finite(format!("floors[{i}].slabs[{j}]"), s)?;
                if s[0] >= s[2] || s[1] >= s[3] {
                    return Err(self.fail(
                        format!("floors[{i}].slabs[{j}]"),
                        format!("{s:?}"),
                        "must be [x_min, y_min, x_max, y_max] with min < max",
                    ));
                }
            }
        }
        Ok(())
    }

    fn boxes(&self) -> Result<(), BuildingError> {
        let b = self.building;
        for (i, w) in b.walls.iter().enumerate() {
            self.floor(format!("walls[{i}].floor"), &w.floor)?;
            self.finite(format!("walls[{i}].from_m"), &w.from_m)?;
            self.finite(format!("walls[{i}].to_m"), &w.to_m)?;
            let length = (w.to_m[0] - w.from_m[0]).hypot(w.to_m[1] - w.from_m[1]);
            self.length(format!("walls[{i}].to_m"), length, 0.0, 1000.0)?;
            self.length(format!("walls[{i}].thickness_m"), w.thickness_m, 0.0, 5.0)?;
            if let Some(h) = w.height_m {
                self.length(format!("walls[{i}].height_m"), h, 0.0, 50.0)?;
            }
        }
        for (i, d) in b.doors.iter().enumerate() {
            self.floor(format!("doors[{i}].floor"), &d.floor)?;
            self.finite(format!("doors[{i}].position_m"), &d.position_m)?;
            self.finite(format!("doors[{i}].yaw_deg"), &[d.yaw_deg])?;
            self.length(format!("doors[{i}].width_m"), d.width_m, 0.0, 10.0)?;
            self.length(format!("doors[{i}].height_m"), d.height_m, 0.0, 10.0)?;
        }
        for (i, o) in b.obstacles.iter().enumerate() {
            self.floor(format!("obstacles[{i}].floor"), &o.floor)?;
            self.finite(format!("obstacles[{i}].position_m"), &o.position_m)?;
            self.finite(format!("obstacles[{i}].yaw_deg"), &[o.yaw_deg, o.pitch_deg])?;
            for (k, s) in o.size_m.iter().enumerate() {
                self.length(format!("obstacles[{i}].size_m[{k}]"), *s, 0.0, 1000.0)?;
            }
        }
        for (i, f) in b.furniture.iter().enumerate() {
            self.floor(format!("furniture[{i}].floor"), &f.floor)?;
            self.finite(format!("furniture[{i}].position_m"), &f.position_m)?;
            self.finite(format!("furniture[{i}].yaw_deg"), &[f.yaw_deg])?;
            for (k, s) in f.size_m.iter().flatten().enumerate() {
                self.length(format!("furniture[{i}].size_m[{k}]"), *s, 0.0, 20.0)?;
            }
            if let Some(c) = f.count {
                if !(1..=100).contains(&c) {
                    return Err(self.fail(format!("furniture[{i}].count"), c, "must be 1..=100"));
                }
            }
        }
        Ok(())
    }

    fn stairs(&self) -> Result<(), BuildingError> {
        let mut names = HashSet::new();
        for (i, s) in self.building.stairs.iter().enumerate() {
            let key = |k: &str| format!("stairs[{i}].{k}");
            if !names.insert(s.name.as_str()) {
                return Err(self.fail(key("name"), format!("{:?}", s.name), "is used twice"));
            }
            let bottom = self.floor(key("floor"), &s.floor)?;
            let top = self.floor(key("to_floor"), &s.to_floor)?;
            self.finite(key("foot_m"), &s.foot_m)?;
            self.finite(key("yaw_deg"), &[s.yaw_deg])?;
            if !(1..=100).contains(&s.steps) {
                return Err(self.fail(key("steps"), s.steps, "must be 1..=100"));
            }
            self.length(key("rise_m"), s.rise_m, 0.0, 0.6)?;
            self.length(key("run_m"), s.run_m, 0.0, 2.0)?;
            self.length(key("width_m"), s.width_m, 0.0, 20.0)?;
            if !(s.nosing_m >= 0.0 && s.nosing_m < s.run_m) {
                return Err(self.fail(key("nosing_m"), s.nosing_m, "must be at least 0 and less than run_m"));
            }
            self.length(key("tread_thickness_m"), s.tread_thickness_m, 0.0, s.rise_m)?;
            // 5 cm: balusters are 3 cm thick; closer would make a wall of them (and, on a
            // long flight, a box count without bound).
            let spacing = s.baluster_spacing_m;
            if !(spacing == 0.0 || (spacing.is_finite() && (0.05..=5.0).contains(&spacing))) {
                return Err(self.fail(key("baluster_spacing_m"), spacing, "must be 0 or 0.05..=5 m"));
            }
            if !(s.top_landing_m.is_finite() && (0.0..=50.0).contains(&s.top_landing_m)) {
                return Err(self.fail(key("top_landing_m"), s.top_landing_m, "must be 0..=50 m"));
            }
            let reached = bottom + f64::from(s.steps) * s.rise_m;
            if (reached - top).abs() > 0.01 {
                return Err(self.fail(
                    key("to_floor"),
                    format!("{:?}", s.to_floor),
                    &format!(
                        "is at {top} m, but {} steps of {} m from {bottom} m reach {reached:.3} m",
                        s.steps, s.rise_m
                    ),
                ));
            }
            if let Some(m) = &s.mid_landing {
                if !(1..s.steps).contains(&m.after_step) {
                    return Err(self.fail(
                        key("mid_landing.after_step"),
                        m.after_step,
                        "must lie strictly inside the flight",
                    ));
                }
                self.length(key("mid_landing.depth_m"), m.depth_m, 0.0, 20.0)?;
            }
        }
        Ok(())
    }

    fn ramps(&self) -> Result<(), BuildingError> {
        for (i, r) in self.building.ramps.iter().enumerate() {
            self.floor(format!("ramps[{i}].floor"), &r.floor)?;
            self.finite(format!("ramps[{i}].foot_m"), &r.foot_m)?;
            self.finite(format!("ramps[{i}].yaw_deg"), &[r.yaw_deg])?;
            self.length(format!("ramps[{i}].length_m"), r.length_m, 0.0, 100.0)?;
            self.length(format!("ramps[{i}].rise_m"), r.rise_m, 0.0, r.length_m)?;
            self.length(format!("ramps[{i}].width_m"), r.width_m, 0.0, 20.0)?;
        }
        Ok(())
    }

    fn places(&self) -> Result<(), BuildingError> {
        let b = self.building;
        let mut names = HashSet::new();
        for (i, p) in b.places.iter().enumerate() {
            if !names.insert(p.name.as_str()) {
                return Err(self.fail(format!("places[{i}].name"), format!("{:?}", p.name), "is used twice"));
            }
            self.floor(format!("places[{i}].floor"), &p.floor)?;
            self.finite(format!("places[{i}].position_m"), &p.position_m)?;
        }
        for (i, v) in b.views.iter().enumerate() {
            self.floor(format!("views[{i}].floor"), &v.floor)?;
            self.finite(format!("views[{i}].target_m"), &v.target_m)?;
            self.finite(format!("views[{i}].from_deg"), &[v.from_deg])?;
        }
        for (i, p) in b.paths.iter().enumerate() {
            self.floor(format!("paths[{i}].floor"), &p.floor)?;
            if p.waypoints_m.len() < 2 {
                return Err(self.fail(
                    format!("paths[{i}].waypoints_m"),
                    p.waypoints_m.len(),
                    "a path needs at least two waypoints",
                ));
            }
            for (j, w) in p.waypoints_m.iter().enumerate() {
                self.finite(format!("paths[{i}].waypoints_m[{j}]"), w)?;
            }
        }
        Ok(())
    }
}
