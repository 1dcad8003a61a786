//! Stairway's simulated world: building descriptions ([`building`]) and the
//! simulated depth camera, which renders a building into a Kinect-like depth
//! sequence along a robot trajectory, with drifting wheel odometry and the
//! ground truth of every stairway.
//!
//! It is a crate of its own so that ground truth stays out of the
//! pipeline's reach: the plugin and the costmap never see it, and nothing
//! here depends on the application that runs the pipeline.

pub mod building;
pub mod free_space;
pub mod noise;
pub mod odometry;
pub mod render;
pub mod robot;
pub mod trajectory;
pub mod visibility;

use std::path::Path;

use nalgebra::Isometry3;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use stairway_plugin::{DepthImage, PinholeCamera};

use crate::building::{Building, Solid, StairTruth};
use free_space::FreeSpace;
use noise::NoiseConfig;
use odometry::OdometryConfig;
use render::{IdealFrame, Renderer};
use trajectory::{BasePose, MountConfig, SweepTarget, TrajectoryConfig};

/// Everything about a simulated recording except the building. Every field
/// has a default; unknown keys are an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Seed of every random choice. Default `1`.
    pub seed: u64,
    /// Depth camera intrinsics. Default: Kinect v1, 640 x 480, 580 px.
    pub camera: PinholeCamera,
    /// Camera placement on the robot.
    pub mount: MountConfig,
    /// How the robot moves.
    pub trajectory: TrajectoryConfig,
    /// Sensor noise.
    pub noise: NoiseConfig,
    /// Odometry drift.
    pub odometry: OdometryConfig,
    /// Drive this named route of the building instead of sweeping its
    /// stairways and views. Default: sweep, or the first route of a
    /// building with nothing to sweep.
    pub route: Option<String>,
    /// Floor to sweep. Default: the floor of the first stairway, else of the
    /// first view, else the lowest.
    pub floor: Option<String>,
    /// Keep at most this many frames. Default: all.
    pub max_frames: Option<usize>,
    /// Time stamp of the first frame \[s\]. Default `1700000000`.
    pub start_time_s: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            camera: PinholeCamera::kinect_v1(),
            mount: MountConfig::default(),
            trajectory: TrajectoryConfig::default(),
            noise: NoiseConfig::default(),
            odometry: OdometryConfig::default(),
            route: None,
            floor: None,
            max_frames: None,
            start_time_s: 1.7e9,
        }
    }
}

/// Why a simulation could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// The config file could not be read or parsed.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: std::path::PathBuf,
        /// What was wrong.
        message: String,
    },
    /// The intrinsics are unusable.
    #[error("camera: {0}")]
    Camera(#[from] stairway_plugin::CameraError),
    /// A floor or route named in the config does not exist.
    #[error("building {building}: no {what} named {name:?}")]
    Unknown {
        /// The building's name.
        building: String,
        /// `floor` or `route`.
        what: &'static str,
        /// The name asked for.
        name: String,
    },
    /// The trajectory has no frame: nothing to look at or nowhere to stand.
    #[error("building {building}: the robot finds no free place to drive on floor {floor:?}")]
    NoTrajectory {
        /// The building's name.
        building: String,
        /// The floor.
        floor: String,
    },
}

impl SimConfig {
    /// Reads a TOML config file.
    pub fn load(path: &Path) -> Result<Self, SimError> {
        let fail = |message: String| SimError::Config { path: path.to_owned(), message };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        let config: Self = toml::from_str(&text).map_err(|e| fail(e.to_string()))?;
        config.camera.validate()?;
        Ok(config)
    }
}

/// One simulated frame.
#[derive(Clone, Debug)]
pub struct SimFrame {
    /// Position in the sequence.
    pub index: usize,
    /// Time stamp \[s\].
    pub stamp_s: f64,
    /// The sensor's depth image \[m\].
    pub depth: DepthImage,
    /// The true camera pose (`map_from_camera`, optical frame).
    pub map_from_camera: Isometry3<f64>,
    /// The camera pose the robot believes (`odom_from_camera`), from odometry.
    pub odom_from_camera: Isometry3<f64>,
}

/// Buffers reused from frame to frame.
#[derive(Debug, Default)]
pub struct SimScratch {
    ideal: IdealFrame,
}

impl SimScratch {
    /// The noise-free render of the last frame made with this scratch.
    pub fn ideal(&self) -> &IdealFrame {
        &self.ideal
    }
}

/// A building, a trajectory through it and a sensor: a depth sequence.
#[derive(Debug)]
pub struct Simulation {
    config: SimConfig,
    solids: Vec<Solid>,
    renderer: Renderer,
    truth: Vec<StairTruth>,
    true_base: Vec<BasePose>,
    odom_base: Vec<BasePose>,
    base_from_camera: Isometry3<f64>,
    floor_z: f64,
}

impl Simulation {
    /// Recordings made one after the other by one robot (carried between
    /// floors): each starts a second after the one before it ends, so
    /// their stamps keep increasing.
    pub fn sequence(building: &Building, configs: Vec<SimConfig>) -> Result<Vec<Self>, SimError> {
        let mut out: Vec<Self> = Vec::with_capacity(configs.len());
        for mut config in configs {
            if let Some(last) = out.last() {
                config.start_time_s = last.stamp_s(last.len()) + 1.0;
            }
            out.push(Self::new(building, config)?);
        }
        Ok(out)
    }

    /// Plans the trajectory and odometry of a simulated recording.
    pub fn new(building: &Building, config: SimConfig) -> Result<Self, SimError> {
        config.camera.validate()?;
        let solids = building::building_solids(building);
        let floor = pick_floor(building, &config)?;
        let floor_z = building.floors[floor].elevation_m;
        let near: Vec<Solid> = solids.iter().filter(|s| s.floor == floor || s.floor + 1 == floor).cloned().collect();
        let mut free = FreeSpace::new(
            &near,
            floor_z,
            grown(building::plan_extent_of(building), config.trajectory.far_m + 1.0),
            config.trajectory.robot_radius_m,
            1.0,
        );
        // The lowest floor stands on the unbounded ground; those above end where their slabs do.
        if floor > 0 {
            free.block_where_no_floor(&near, floor_z);
        }
        let targets = sweep_targets(building, floor, &config.trajectory);
        let route = config
            .route
            .clone()
            .or_else(|| targets.is_empty().then(|| building.paths.first().map(|p| p.name.clone())).flatten());
        let keys = match &route {
            Some(name) => {
                let route = building.paths.iter().find(|p| &p.name == name).ok_or_else(|| SimError::Unknown {
                    building: building.name.clone(),
                    what: "route",
                    name: name.clone(),
                })?;
                trajectory::route_keyframes(&route.waypoints_m)
            }
            None => trajectory::sweep_keyframes(&targets, &free, &config.trajectory),
        };
        let mut true_base = trajectory::sample(&keys, floor_z, &config.trajectory);
        if keys.len() < 2 {
            true_base.clear();
        }
        if let Some(max) = config.max_frames {
            true_base.truncate(max);
        }
        if true_base.is_empty() {
            return Err(SimError::NoTrajectory {
                building: building.name.clone(),
                floor: building.floors[floor].name.clone(),
            });
        }
        let mut rng = Pcg64Mcg::seed_from_u64(config.seed ^ 0x0D0_0E72);
        let odom_base = config.odometry.integrate(&true_base, &mut rng);
        let truth = building
            .stairs
            .iter()
            .filter_map(|s| {
                let z = building.floors.iter().find(|f| f.name == s.floor)?.elevation_m;
                Some(StairTruth::of(s, z))
            })
            .collect();
        let renderer = Renderer::new(&solids);
        let base_from_camera = config.mount.base_from_camera();
        Ok(Self { config, solids, renderer, truth, true_base, odom_base, base_from_camera, floor_z })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.true_base.len()
    }

    /// Whether the sequence has no frame.
    pub fn is_empty(&self) -> bool {
        self.true_base.is_empty()
    }

    /// The configuration it was made with.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The ground truth of every stairway of the building, in the map frame.
    pub fn truth(&self) -> &[StairTruth] {
        &self.truth
    }

    /// The building's boxes.
    pub fn solids(&self) -> &[Solid] {
        &self.solids
    }

    /// The renderer, for benchmarks and checks.
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// True and odometry base poses per frame.
    pub fn base_poses(&self) -> (&[BasePose], &[BasePose]) {
        (&self.true_base, &self.odom_base)
    }

    /// `base_from_camera` of the mount.
    pub fn base_from_camera(&self) -> Isometry3<f64> {
        self.base_from_camera
    }

    /// Height of the floor the robot drives on \[m\].
    pub fn floor_z(&self) -> f64 {
        self.floor_z
    }

    /// Time stamp of frame `index` \[s\].
    pub fn stamp_s(&self, index: usize) -> f64 {
        self.config.start_time_s + index as f64 / self.config.trajectory.frame_rate_hz
    }

    /// Renders frame `index` (which must be below [`Simulation::len`]).
    /// Each frame has its own random stream, so frames can be rendered in any
    /// order with the same result.
    pub fn frame(&self, index: usize, scratch: &mut SimScratch) -> Option<SimFrame> {
        let sway = self.config.mount.body_sway(index as f64 / self.config.trajectory.frame_rate_hz);
        let map_from_camera = self.true_base.get(index)?.isometry() * sway * self.base_from_camera;
        let odom_from_camera = self.odom_base.get(index)?.isometry() * self.base_from_camera;
        let camera = &self.config.camera;
        self.renderer.render(camera, &map_from_camera, &mut scratch.ideal);
        let mut depth = DepthImage::empty(camera.width, camera.height);
        let mut rng = Pcg64Mcg::seed_from_u64(self.config.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index as u64);
        self.config.noise.apply(&scratch.ideal, camera, &mut rng, &mut depth);
        Some(SimFrame { index, stamp_s: self.stamp_s(index), depth, map_from_camera, odom_from_camera })
    }
}

fn grown(e: [f64; 4], by: f64) -> [f64; 4] {
    [e[0] - by, e[1] - by, e[2] + by, e[3] + by]
}

fn pick_floor(building: &Building, config: &SimConfig) -> Result<usize, SimError> {
    let index = |name: &str| building.floors.iter().position(|f| f.name == name);
    if let Some(name) = &config.floor {
        return index(name).ok_or_else(|| SimError::Unknown {
            building: building.name.clone(),
            what: "floor",
            name: name.clone(),
        });
    }
    if let Some(route) = config.route.as_ref().and_then(|r| building.paths.iter().find(|p| &p.name == r)) {
        return Ok(index(&route.floor).unwrap_or(0));
    }
    if building.stairs.is_empty() && building.views.is_empty() {
        if let Some(path) = building.paths.first() {
            return Ok(index(&path.floor).unwrap_or(0));
        }
    }
    let first = building.stairs.first().map(|s| &s.floor).or(building.views.first().map(|v| &v.floor));
    Ok(first.and_then(|name| index(name)).unwrap_or(0))
}

/// The stairways and views on `floor`, as sweep targets: each flight that
/// rises from it from its foot, each flight that arrives on it from its
/// head (looking down the flight), and each view.
fn sweep_targets(building: &Building, floor: usize, config: &TrajectoryConfig) -> Vec<SweepTarget> {
    let name = &building.floors[floor].name;
    let mut out = Vec::new();
    for s in building.stairs.iter().filter(|s| &s.floor == name) {
        let yaw = s.yaw_deg.to_radians();
        let run = f64::from(s.steps.saturating_sub(1)) * s.run_m;
        let ahead = (run / 2.0).min(1.5);
        out.push(SweepTarget {
            anchor: s.foot_m,
            look_at: [s.foot_m[0] + yaw.cos() * ahead, s.foot_m[1] + yaw.sin() * ahead],
            from_rad: yaw + std::f64::consts::PI,
            near_m: config.near_m,
        });
    }
    for s in building.stairs.iter().filter(|s| &s.to_floor == name) {
        let Some(below) = building.floors.iter().find(|f| f.name == s.floor) else { continue };
        let truth = StairTruth::of(s, below.elevation_m);
        let (head, yaw) = ([truth.top_m[0], truth.top_m[1]], truth.yaw_rad);
        // The camera turns towards a point a metre down the flight.
        let down = truth.size_m.depth.min(1.0);
        out.push(SweepTarget {
            anchor: head,
            look_at: [head[0] - yaw.cos() * down, head[1] - yaw.sin() * down],
            from_rad: yaw,
            near_m: config.head_near_m,
        });
    }
    for v in building.views.iter().filter(|v| &v.floor == name) {
        out.push(SweepTarget {
            anchor: v.target_m,
            look_at: v.target_m,
            from_rad: v.from_deg.to_radians(),
            near_m: config.near_m,
        });
    }
    out
}
