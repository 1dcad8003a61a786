//! Robot profiles: one TOML file per robot, with its climbing limits, its
//! footprint and its cost weights.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Limits and costs of one robot platform. Every key but `name` has a
/// default; unknown keys are an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotProfile {
    /// Short name, used as the key of verdicts (`"spot"`). Default `"robot"`.
    pub name: String,
    /// Tallest step (riser) it can climb \[m\]. Default `0.0` (no stairs).
    pub max_step_height_m: f64,
    /// Steepest stairway pitch it can climb \[deg\]. Default `0.0`.
    pub max_pitch_deg: f64,
    /// Narrowest stairway it fits on \[m\]. Default `0.0`.
    pub min_width_m: f64,
    /// Shallowest tread it can stand on \[m\]. Default `0.0`.
    pub min_step_depth_m: f64,
    /// Most steps in one flight; `0` for no limit. Default `0`.
    pub max_steps: u32,
    /// Whether it may go down stairways at all. Default `true`.
    pub may_descend: bool,
    /// Steepest stairway pitch it can descend \[deg\]. Default: `max_pitch_deg`.
    pub max_descent_pitch_deg: Option<f64>,
    /// Tallest step it can descend \[m\]. Default: `max_step_height_m`.
    pub max_descent_step_height_m: Option<f64>,
    /// Body length along its heading \[m\]. Default `0.5`.
    pub length_m: f64,
    /// Body width \[m\]. Default `0.5`.
    pub width_m: f64,
    /// nav2's `inflation_radius`: distance from the nearest obstacle, to
    /// the robot's centre, beyond which a cell costs nothing \[m\]. Default `0.55`.
    pub inflation_radius_m: f64,
    /// nav2's `cost_scaling_factor`: how fast inflated costs decay \[1/m\]. Default `3.0`.
    pub cost_scaling_factor: f64,
    /// Fraction of each climbing limit held back for safety: a limit `L` is
    /// checked as `L * (1 - safety_margin)` (or `/` for minimums). Default `0.0`.
    pub safety_margin: f64,
    /// Cost of one metre of flight relative to one metre of free floor. Default `3.0`.
    pub stair_cost_factor: f64,
    /// Extra cost per metre of flight at the robot's pitch limit (scaled by
    /// `pitch / max_pitch`). Default `2.0`.
    pub pitch_weight: f64,
    /// Extra cost per metre of flight at the tightest of its limits (scaled
    /// by the square of how close the closest parameter comes). Default `4.0`.
    pub limit_weight: f64,
    /// Extra cost per metre of floor at the highest inflated cost (252). Default `2.0`.
    pub inflation_weight: f64,
    /// Driving speed on a floor \[m/s\]; flights are taken at half of it. Default `0.5`.
    pub speed_m_s: f64,
    /// Turning speed on the spot \[deg/s\]. Default `45`.
    pub turn_rate_deg_s: f64,
    /// Height of the depth camera's optical centre above the floor \[m\]. Default `0.45`.
    pub camera_height_m: f64,
}

impl Default for RobotProfile {
    fn default() -> Self {
        Self {
            name: "robot".to_owned(),
            max_step_height_m: 0.0,
            max_pitch_deg: 0.0,
            min_width_m: 0.0,
            min_step_depth_m: 0.0,
            max_steps: 0,
            may_descend: true,
            max_descent_pitch_deg: None,
            max_descent_step_height_m: None,
            length_m: 0.5,
            width_m: 0.5,
            inflation_radius_m: 0.55,
            cost_scaling_factor: 3.0,
            safety_margin: 0.0,
            stair_cost_factor: 3.0,
            pitch_weight: 2.0,
            limit_weight: 4.0,
            inflation_weight: 2.0,
            speed_m_s: 0.5,
            turn_rate_deg_s: 45.0,
            camera_height_m: 0.45,
        }
    }
}

/// A robot profile that could not be read or is out of range.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProfileError {
    /// The file could not be read.
    #[error("{path}: cannot read robot profile")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message, naming the key.
        message: String,
    },
    /// A value outside its range.
    #[error("{path}: {key} = {value} is out of range: {expected}")]
    Range {
        /// The file.
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// The value found.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
}

impl RobotProfile {
    /// Reads and validates a profile file.
    pub fn load(path: &Path) -> Result<Self, ProfileError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ProfileError::Read { path: path.to_owned(), source })?;
        Self::parse(&text, path)
    }

    /// Parses and validates profile text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ProfileError> {
        let profile: Self =
            toml::from_str(text).map_err(|e| ProfileError::Parse { path: path.to_owned(), message: e.to_string() })?;
        profile.validate(path)?;
        Ok(profile)
    }

    /// Every `*.toml` profile in a folder, sorted by file name.
    pub fn load_dir(dir: &Path) -> Result<Vec<Self>, ProfileError> {
        let read_err = |source| ProfileError::Read { path: dir.to_owned(), source };
        let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(read_err)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        paths.sort();
        paths.iter().map(|p| Self::load(p)).collect()
    }

    /// Checks every value's range; the error names the key and the value.
    pub fn validate(&self, path: &Path) -> Result<(), ProfileError> {
        let range = |key, value: f64, ok: bool, expected| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(ProfileError::Range { path: path.to_owned(), key, value, expected })
            }
        };
        let len = |key, v: f64| range(key, v, (0.0..=100.0).contains(&v), "a length from 0 to 100 m");
        len("max_step_height_m", self.max_step_height_m)?;
        len("min_width_m", self.min_width_m)?;
        len("min_step_depth_m", self.min_step_depth_m)?;
        len("inflation_radius_m", self.inflation_radius_m)?;
        let body = |key, v: f64| range(key, v, v > 0.0 && v <= 100.0, "a body size over 0 and up to 100 m");
        body("length_m", self.length_m)?;
        body("width_m", self.width_m)?;
        let angle = |key, p: f64| range(key, p, (0.0..=90.0).contains(&p), "an angle from 0 to 90 deg");
        angle("max_pitch_deg", self.max_pitch_deg)?;
        angle("max_descent_pitch_deg", self.descent_pitch_deg())?;
        len("max_descent_step_height_m", self.descent_step_height_m())?;
        let m = self.safety_margin;
        range("safety_margin", m, (0.0..1.0).contains(&m), "a fraction from 0 up to (not including) 1")?;
        let w = |key, v: f64| range(key, v, (0.0..=1e6).contains(&v), "a weight from 0 to 1e6");
        w("cost_scaling_factor", self.cost_scaling_factor)?;
        w("pitch_weight", self.pitch_weight)?;
        w("limit_weight", self.limit_weight)?;
        w("inflation_weight", self.inflation_weight)?;
        range(
            "speed_m_s",
            self.speed_m_s,
            self.speed_m_s > 0.0 && self.speed_m_s <= 10.0,
            "a speed over 0 and up to 10 m/s",
        )?;
        let turn = self.turn_rate_deg_s;
        range("turn_rate_deg_s", turn, turn > 0.0 && turn <= 720.0, "a turn rate over 0 and up to 720 deg/s")?;
        let h = self.camera_height_m;
        range("camera_height_m", h, h > 0.0 && h <= 3.0, "a height over 0 and up to 3 m")?;
        let f = self.stair_cost_factor;
        range("stair_cost_factor", f, (1.0..=1e6).contains(&f), "a factor from 1 to 1e6")
    }

    /// Steepest pitch it descends \[deg\]: `max_descent_pitch_deg`, else `max_pitch_deg`.
    pub fn descent_pitch_deg(&self) -> f64 {
        self.max_descent_pitch_deg.unwrap_or(self.max_pitch_deg)
    }

    /// Tallest step it descends \[m\]: `max_descent_step_height_m`, else `max_step_height_m`.
    pub fn descent_step_height_m(&self) -> f64 {
        self.max_descent_step_height_m.unwrap_or(self.max_step_height_m)
    }

    /// Radius of the largest circle inside the footprint \[m\].
    pub fn inscribed_radius_m(&self) -> f64 {
        0.5 * self.length_m.min(self.width_m)
    }

    /// Radius of the smallest circle around the footprint \[m\].
    pub fn circumscribed_radius_m(&self) -> f64 {
        0.5 * self.length_m.hypot(self.width_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<RobotProfile, ProfileError> {
        RobotProfile::parse(text, Path::new("robots/x.toml"))
    }

    #[test]
    fn unknown_key_names_file_and_key() {
        let e = parse("name = \"x\"\nmax_step_hieght_m = 0.2\n").unwrap_err().to_string();
        assert!(e.contains("robots/x.toml") && e.contains("max_step_hieght_m"), "{e}");
    }

    #[test]
    fn out_of_range_names_key_and_value() {
        let e = parse("max_step_height_m = -0.1\n").unwrap_err().to_string();
        assert!(e.contains("max_step_height_m = -0.1"), "{e}");
        let e = parse("max_pitch_deg = 95.0\n").unwrap_err().to_string();
        assert!(e.contains("max_pitch_deg = 95"), "{e}");
        let e = parse("width_m = nan\n").unwrap_err().to_string();
        assert!(e.contains("width_m = NaN"), "{e}");
    }

    #[test]
    fn defaults_climb_nothing() {
        let p = parse("name = \"cart\"\n").unwrap();
        assert_eq!(p.max_step_height_m, 0.0);
        assert!((p.inscribed_radius_m() - 0.25).abs() < 1e-12);
    }
}
