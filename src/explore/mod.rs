//! Closed-loop exploration in simulation: a robot that knows nothing of a
//! building maps it as it drives, on the pipeline's own maps.
//!
//! Each frame the simulator renders the depth image at the robot's true
//! pose, and the frame goes into a [`StairwayMapper`] with the pose its
//! odometry believes (as `stairway run` feeds a recording). Every
//! `replan_s` of simulated time, or when it reaches its goal, the robot
//! takes the mapper's floor grids and portals into a [`FloorPlanner`] for
//! its profile, asks the [`Explorer`] for a goal and plans to it. It drives
//! the plan at its profile's speed; on a stairway it rides the true flight,
//! camera running, odometry drifting. It stops when no reachable goal is
//! left or its time is up.

mod drive;
#[cfg(feature = "zenoh")]
pub mod fleet;
#[cfg(not(feature = "zenoh"))]
#[path = "no_fleet.rs"]
pub mod fleet;
mod footprint;
mod report;
pub mod share;
mod world;

use std::time::Instant;

use anyhow::{bail, Context, Result};
use nalgebra::Isometry3;
use stairway_costmap::{
    ExploreConfig, ExploreGoal, ExploreTarget, Explorer, FloorPlanner, RobotProfile, VerdictConfig, Waypoint,
};
use stairway_plugin::{
    AlignConfig, MapperConfig, OccupancyGrid, PinholeCamera, Portal, StairwayMapper, WallField, WallScan,
};
use stairway_sim::building::Building;
use stairway_sim::noise::NoiseConfig;
use stairway_sim::odometry::OdometryConfig;
use stairway_sim::robot::LiveRobot;
use stairway_sim::trajectory::{wrap, BasePose, MountConfig};

pub use report::{ExploreReport, FloorCoverage, ModelSummary, RobotSummary, StairwayUse, TrueFlight};
pub(crate) use world::World;

/// How far from the robot a plan may start, where its own cell is not one to stand on \[m\]:
/// a flight's foot, ridden to, lies in the flight's cells.
const STANDING_SEARCH_M: f64 = 1.0;

/// The oracle's tour stops see the floor this far around them \[m\]: the
/// Kinect's floor, from where the lowest image row meets it (1.1 m for a
/// camera 0.45 m up) to where its readings grow coarse.
const ORACLE_VIEW_M: f64 = 2.5;

/// Looking down over a drop, the robot pitches its body this far nose down \[deg\]: a
/// camera must look down steeper than a flight (20-45 deg) to see its treads from the head.
const LOOK_DOWN_DEG: f64 = 30.0;

/// A goal given up after the robot moved less than this \[m\] leaves it pinned.
const PINNED_M: f64 = 0.05;

/// A pinned robot backs away this far before it looks around \[m\]: a stride
/// or so, off the solid its believed pose drove it against.
const RECOVERY_BACK_M: f64 = 0.3;

/// Looking down, it sweeps this far either side of the drop \[deg\]: a level Kinect sees
/// 29 deg either side, so the sweep covers about 130 deg of the edge.
const LOOK_DOWN_SWEEP_DEG: f64 = 35.0;

/// How the robot chooses where to go.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    /// Frontiers on every floor, stairways its profile accepts, and unexplored floors beyond them.
    Explore,
    /// A 2D frontier explorer: stairs are obstacles, it stays on its start floor.
    Flat,
    /// The same robot given the building's true maps: it drives a tour of
    /// standing points that see every floor it can reach, a bound on the time.
    Oracle,
}

/// One exploration run.
#[derive(Clone, Debug)]
pub struct ExploreSetup {
    /// The robot.
    pub robot: RobotProfile,
    /// Where it starts (a floor of the building, a position on it).
    pub start: Waypoint,
    /// Its heading at the start \[rad\].
    pub start_yaw_rad: f64,
    /// Simulated time it may take \[s\].
    pub max_time_s: f64,
    /// Seed of the odometry's and the sensor's errors.
    pub seed: u64,
    /// How it chooses goals.
    pub policy: Policy,
    /// The explorer's weights.
    pub explore: ExploreConfig,
    /// Frames fed to the pipeline per simulated second. Default `10` (a 30 Hz camera's every third).
    pub frame_rate_hz: f64,
    /// Simulated time between plans \[s\]. Default `3`.
    pub replan_s: f64,
    /// The odometry's errors. Default: the recordings' drift.
    pub odometry: OdometryConfig,
    /// How frames are aligned to the floor's walls to correct the odometry's
    /// drift; `None` feeds the odometry's poses as they are. Default: on.
    pub align: Option<AlignConfig>,
    /// Every n-th frame fed is aligned. Default `5` (2 Hz).
    pub align_every: usize,
    /// The robot's mapper: detector, modeler, maps. Default: the mapper's defaults.
    pub mapper: MapperConfig,
}

impl ExploreSetup {
    /// A run of `robot` from `start` with the defaults.
    pub fn new(robot: RobotProfile, start: Waypoint) -> Self {
        Self {
            robot,
            start,
            start_yaw_rad: 0.0,
            max_time_s: 900.0,
            seed: 1,
            policy: Policy::Explore,
            explore: ExploreConfig::default(),
            frame_rate_hz: 10.0,
            replan_s: 3.0,
            odometry: OdometryConfig::default(),
            align: Some(AlignConfig::default()),
            align_every: 5,
            mapper: MapperConfig::default(),
        }
    }
}

/// The robot at one plan: where it was, where it believed it was, where it
/// was going, what its maps had explored, and the stairways as modeled then.
#[derive(Clone, Debug)]
pub struct Moment {
    /// Simulated time \[s\].
    pub time_s: f64,
    /// Its true base pose (x forward, z up) in the map.
    pub truth: Isometry3<f64>,
    /// The base pose it believed: odometry, corrected.
    pub believed: Isometry3<f64>,
    /// The goal it chose then, if any \[m\].
    pub goal_m: Option<[f64; 3]>,
    /// Per building floor, the reachable area its maps knew as free \[m^2\].
    pub explored_m2: Vec<f64>,
    /// The models then.
    pub models: Vec<stairway_plugin::StairwayModel>,
}

/// What a run leaves.
pub struct ExploreRun {
    /// The report.
    pub report: ExploreReport,
    /// The mapper at the end.
    pub mapper: StairwayMapper,
    /// The true path, per control step: floor index and position.
    pub path: Vec<Waypoint>,
    /// The robot at each plan.
    pub moments: Vec<Moment>,
}

/// The live state of one run.
struct Driver<'a> {
    world: &'a World,
    setup: &'a ExploreSetup,
    /// Its id in the report (and on the fleet's keys).
    robot_id: String,
    /// Its link to the rest of a fleet.
    fleet: Option<fleet::FleetLink>,
    robot: LiveRobot,
    mapper: StairwayMapper,
    camera: PinholeCamera,
    noise: NoiseConfig,
    path: Vec<Waypoint>,
    rides: Vec<(String, bool)>,
    first_visit_s: Vec<Option<f64>>,
    last_visit_s: Vec<Option<f64>>,
    stuck: bool,
    /// Where its body has stood on a floor, cleared on its maps.
    swept: footprint::Swept,
    /// The running correction of the odometry (`map_from_odom`), from the alignments.
    correction: Isometry3<f64>,
    /// The walls of the floor the robot was on at the last plan, and that floor's level.
    walls: Option<(f64, WallField)>,
    frames: usize,
    /// Alignments applied.
    aligned: usize,
    moments: Vec<Moment>,
}

/// Explores `building` as `setup` says; `progress` gets the simulated
/// time and the explored fraction after each plan.
pub fn explore(building: &Building, setup: &ExploreSetup, progress: &mut dyn FnMut(f64, f64)) -> Result<ExploreRun> {
    let world = World::new(building, &setup.robot, setup.start)?;
    Ok(run_one(building, &world, setup, None, progress)?.0)
}

/// One robot's run in `world`, alone or (with `fleet`) as one of a fleet,
/// and its link to the fleet at the end.
fn run_one(
    building: &Building,
    world: &World,
    setup: &ExploreSetup,
    fleet: Option<fleet::FleetLink>,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<(ExploreRun, Option<fleet::FleetLink>)> {
    let wall = Instant::now();
    if !(setup.frame_rate_hz > 0.0 && setup.replan_s > 0.0 && setup.max_time_s >= 0.0) {
        bail!("frame rate, replanning period and time limit must be positive");
    }
    // The oracle, given the true maps, knows where it is on them: no drift, nothing to align.
    let knowing;
    let setup = if setup.policy == Policy::Oracle {
        let odometry = OdometryConfig { initial_error_m: 0.0, initial_error_deg: 0.0, ..OdometryConfig::perfect() };
        knowing = ExploreSetup { odometry, align: None, ..setup.clone() };
        &knowing
    } else {
        setup
    };
    let z = world.floor_z(setup.start.floor);
    let start = BasePose { x: setup.start.xy_m[0], y: setup.start.xy_m[1], z, yaw: setup.start_yaw_rad };
    let mut driver = Driver {
        world,
        setup,
        robot_id: fleet.as_ref().map_or_else(|| setup.robot.name.clone(), |f| f.id().to_owned()),
        fleet,
        robot: LiveRobot::new(start, mount_of(&setup.robot), setup.odometry.clone(), setup.seed),
        mapper: StairwayMapper::new(setup.mapper.clone()).context("the mapper config")?,
        camera: PinholeCamera::kinect_v1(),
        noise: NoiseConfig::default(),
        path: Vec::new(),
        rides: Vec::new(),
        first_visit_s: vec![None; building.floors.len()],
        last_visit_s: vec![None; building.floors.len()],
        stuck: false,
        swept: footprint::Swept::new(setup.robot.inscribed_radius_m()),
        correction: Isometry3::identity(),
        walls: None,
        frames: 0,
        aligned: 0,
        moments: Vec::new(),
    };
    if let Some(a) = &setup.align {
        a.validate().map_err(|e| anyhow::anyhow!("align: {e}"))?;
    }
    driver.visit();
    // A look around before the first plan: the camera sees nothing behind it.
    driver.turn_by(std::f64::consts::TAU);
    match setup.policy {
        Policy::Oracle => driver.tour(progress)?,
        Policy::Explore | Policy::Flat => driver.explore(progress)?,
    }
    driver.mapper.finish();
    if let Some(f) = driver.fleet.as_mut() {
        // The models as the last refit left them, which no plan has shared yet.
        let grids = driver.mapper.floor_grids();
        f.share(&driver.mapper, &grids, &setup.robot, driver.robot.time_s());
        f.stop(driver.robot.time_s());
    }
    let report = driver.report(wall.elapsed().as_secs_f64());
    let Driver { mapper, path, moments, fleet, .. } = driver;
    Ok((ExploreRun { report, mapper, path, moments }, fleet))
}

/// The camera on a robot of `profile`: its height, level.
fn mount_of(profile: &RobotProfile) -> MountConfig {
    MountConfig { height_m: profile.camera_height_m, ..MountConfig::default() }
}

impl Driver<'_> {
    /// Records the floor the robot is on as visited.
    fn visit(&mut self) {
        let t = self.robot.truth();
        if let Some(f) = self.world.floor_at(t.z) {
            self.first_visit_s[f].get_or_insert(self.robot.time_s());
            self.last_visit_s[f] = Some(self.robot.time_s());
            self.path.push(Waypoint { floor: f, xy_m: [t.x, t.y] });
        }
    }

    /// Where the robot believes it is: its odometry, corrected.
    fn pose(&self) -> BasePose {
        let o = self.robot.odom();
        let p = self.correction * nalgebra::Point3::new(o.x, o.y, o.z);
        let turn = self.correction.rotation.euler_angles().2;
        BasePose { x: p.x, y: p.y, z: o.z, yaw: wrap(o.yaw + turn) }
    }

    /// One control step: moves, then feeds the frame the camera sees,
    /// aligned to the floor's walls every `align_every` frames on a floor.
    fn step(&mut self, forward_m: f64, turn_rad: f64, rise_m: f64, pitch_rad: f64) {
        let dt = 1.0 / self.setup.frame_rate_hz;
        self.robot.step(forward_m, turn_rad, rise_m, pitch_rad, dt);
        if rise_m == 0.0 {
            let o = self.pose();
            self.swept.stand([o.x, o.y, o.z]);
        }
        if let Some(f) = &mut self.fleet {
            f.reached(self.robot.time_s());
        }
        let depth = self.robot.render(self.world.renderer(), &self.camera, &self.noise);
        self.frames += 1;
        let on_floor = rise_m == 0.0 && pitch_rad == 0.0;
        if let (Some(config), Some((level, walls))) = (&self.setup.align, &self.walls) {
            let due = self.frames % self.setup.align_every.max(1) == 0;
            if due && on_floor && (self.robot.odom().z - level).abs() < 0.15 {
                let scan = WallScan::of_frame(&depth, &self.camera, &self.camera_pose(), *level, config);
                if let Some(fix) = walls.align(&scan, config) {
                    self.correction = fix.isometry() * self.correction;
                    self.aligned += 1;
                }
            }
        }
        // A frame the mapper refuses (all dropouts, say) is skipped, as `stairway run` skips it.
        let _ = self.mapper.feed(&depth, &self.camera, &self.camera_pose());
        self.visit();
    }

    /// The camera pose the robot believes: odometry, corrected.
    fn camera_pose(&self) -> Isometry3<f64> {
        self.correction * self.robot.camera_odom()
    }

    /// Turns on the spot by `angle` at the profile's turn rate, frames running.
    fn turn_by(&mut self, angle: f64) {
        self.turn_pitched(angle, 0.0);
    }

    /// Turns on the spot by `angle` at the profile's turn rate, its body
    /// pitched `pitch_rad` (up positive), frames running.
    fn turn_pitched(&mut self, angle: f64, pitch_rad: f64) {
        let rate = self.setup.robot.turn_rate_deg_s.to_radians() / self.setup.frame_rate_hz;
        let steps = (angle.abs() / rate).ceil() as usize;
        for _ in 0..steps {
            self.step(0.0, angle / steps as f64, 0.0, pitch_rad);
        }
    }

    /// Turns to face `xy` (in the map frame the robot believes).
    fn look_at(&mut self, xy: [f64; 2]) {
        let o = self.pose();
        let want = (xy[1] - o.y).atan2(xy[0] - o.x);
        self.turn_by(wrap(want - o.yaw));
    }

    /// Looks down over the lip at `lip` towards `xy`: faces it, backs off
    /// until it stands [`Driver::look_down_standoff_m`] from the lip (the
    /// lip in view), pitches its body [`LOOK_DOWN_DEG`] nose down,
    /// sweeps [`LOOK_DOWN_SWEEP_DEG`] either way, and stands level again,
    /// frames running.
    fn look_down(&mut self, xy: [f64; 2], lip: [f64; 2]) {
        self.look_at(xy);
        let o = self.pose();
        self.back_off(self.look_down_standoff_m() - (lip[0] - o.x).hypot(lip[1] - o.y));
        let sweep = LOOK_DOWN_SWEEP_DEG.to_radians();
        for turn in [sweep, -2.0 * sweep, sweep] {
            self.turn_pitched(turn, -LOOK_DOWN_DEG.to_radians());
        }
        self.step(0.0, 0.0, 0.0, 0.0);
    }

    /// How far from a lip a robot looking down stands \[m\]: its camera, a
    /// margin behind where the lowest image row meets the floor, so that the
    /// lip is in view, plus the camera's offset ahead of the body. (Nearer
    /// than its height over tan(pitch) of a flight's head, the camera sees
    /// past the head: 0.64 m for a camera 0.45 m up and a 35 deg flight; the
    /// camera's standoff is 0.45 m.)
    fn look_down_standoff_m(&self) -> f64 {
        const MARGIN_M: f64 = 0.1;
        let mount = mount_of(&self.setup.robot);
        let half_fov = (self.camera.cy / self.camera.fy).atan();
        let lowest = LOOK_DOWN_DEG.to_radians() + mount.tilt_deg.to_radians() + half_fov;
        mount.height_m / lowest.tan() + MARGIN_M + mount.forward_m
    }

    /// Where the robot at `goal` looks down, not level, and the lip it looks
    /// over: a drop's edge (its middle), or the head of a flight it stands
    /// at, whose treads a level camera does not see.
    fn lip_below(goal: &ExploreGoal, planner: &FloorPlanner) -> Option<[f64; 2]> {
        match goal.target {
            ExploreTarget::Overlook { .. } => Some(goal.look_at_m),
            ExploreTarget::Inspect { stairway } => planner
                .portals()
                .iter()
                .find(|s| s.portal.stairway == stairway && s.portal.top_floor == Some(goal.goal.floor))
                .map(|s| [s.portal.top_m[0], s.portal.top_m[1]]),
            _ => None,
        }
    }

    /// The explorer's weights, bounded to the simulated world's area unless they name one:
    /// past it the camera sees open ground that no robot can drive on.
    fn explore_config(&self) -> ExploreConfig {
        let mut config = self.setup.explore.clone();
        config.area_m = config.area_m.or(Some(self.world.area_m()));
        config
    }

    /// The explorer's run (or the flat one's): a goal on the maps made so
    /// far every `replan_s` or on arrival, until none is left or time is up.
    fn explore(&mut self, progress: &mut dyn FnMut(f64, f64)) -> Result<()> {
        let mut looked_around_at = Some(self.pose());
        let mut explorer = Explorer::new(self.explore_config());
        // The flight it last rode, and which way: the way back from where it leads nowhere.
        let mut came_by: Option<(Portal, bool)> = None;
        while self.robot.time_s() < self.setup.max_time_s {
            if self.fleet_upkeep()? {
                // A process started anew: its explorer's memory is gone, and it looks around first.
                explorer = Explorer::new(self.explore_config());
                came_by = None;
                looked_around_at = None;
            }
            let own = self.mapper.floor_grids();
            let shared = self.fleet_view(&own);
            self.log_coverage(shared.as_deref().unwrap_or(&own), progress);
            let Some((goal, mut planner)) = self.choose(&mut explorer, own, shared)? else {
                // Nothing from here: on a floor just arrived at, or boxed in by what it has not
                // seen yet. One look around where it stands, then it stops if still nothing.
                if looked_around_at.is_some_and(|p: BasePose| (p.x - self.pose().x).hypot(p.y - self.pose().y) < 0.5) {
                    // Off a flight onto a landing its maps hold no floor to stand on (a locked
                    // door at the top, say): back down (or up) the way it came, once.
                    match came_by.take() {
                        Some((portal, up)) if self.ride(&portal, !up) => {
                            explorer.led_nowhere(portal.stairway, up);
                            continue;
                        }
                        _ => break,
                    }
                }
                looked_around_at = Some(self.pose());
                self.turn_by(std::f64::consts::TAU);
                continue;
            };
            tracing::debug!(
                "{} at {:.1} s: {:?} at {:?} on floor {}, utility {:.1}",
                self.robot_id,
                self.robot.time_s(),
                goal.target,
                goal.goal.xy_m.map(|v| (v * 10.0).round() / 10.0),
                goal.goal.floor,
                goal.utility
            );
            let floor_z = planner.grid(goal.goal.floor).map_or(self.pose().z, |g| g.elevation_m);
            self.aim(goal.goal.xy_m, floor_z);
            if let Some(f) = &self.fleet {
                let crossing = matches!(goal.target, ExploreTarget::NewFloor { .. });
                f.claim(Some([goal.goal.xy_m[0], goal.goal.xy_m[1], floor_z]), crossing, self.robot.time_s());
            }
            let before = self.pose();
            let mut reached = self.follow(&goal.plan, &mut planner);
            if matches!(goal.target, ExploreTarget::NewFloor { .. } | ExploreTarget::Inspect { .. })
                && self.stopped_at_flight_end(goal.goal, floor_z)
            {
                (reached, self.stuck) = (true, false);
            }
            if self.stuck && (self.pose().x - before.x).hypot(self.pose().y - before.y) < PINNED_M {
                // Pinned: where it believes it stands, every plan starts into a solid. Back away
                // from it and look around: the walls in view realign the pose it believes.
                self.back_off(RECOVERY_BACK_M);
                self.turn_by(std::f64::consts::TAU);
            }
            if reached {
                if let ExploreTarget::NewFloor { stairway, up } = goal.target {
                    // At the foot (or the head): the floor beyond is the goal.
                    let portal =
                        planner.portals().iter().find(|s| s.portal.stairway == stairway).map(|s| s.portal.clone());
                    self.stuck = !portal.as_ref().is_some_and(|p| self.ride(p, up));
                    came_by = portal.filter(|_| !self.stuck).map(|p| (p, up));
                } else if let Some(lip) = Self::lip_below(&goal, &planner) {
                    self.look_down(goal.look_at_m, lip);
                } else {
                    self.look_at(goal.look_at_m);
                }
            }
            if reached || self.stuck {
                tracing::debug!(
                    "{} at {:.1} s: reached {reached}, stuck {}",
                    self.robot_id,
                    self.robot.time_s(),
                    self.stuck
                );
                explorer.tried(&goal);
            }
        }
        Ok(())
    }

    /// The oracle's run: the tour of the true maps, each leg planned on
    /// them from where the robot believes it is, a look around at each stop.
    fn tour(&mut self, progress: &mut dyn FnMut(f64, f64)) -> Result<()> {
        let (truth, robot) = (self.world.truth_maps(), self.setup.robot.clone());
        let mut planner =
            FloorPlanner::new(truth.floors.clone(), truth.portals.clone(), robot, VerdictConfig::default())?;
        let stops = planner.view_tour(self.setup.start, ORACLE_VIEW_M)?;
        for stop in stops {
            let mut misses = 0;
            while self.robot.time_s() < self.setup.max_time_s && misses < 2 {
                let o = self.pose();
                let here = Waypoint { floor: self.world.floor_at(o.z).unwrap_or(stop.floor), xy_m: [o.x, o.y] };
                let Some(plan) =
                    planner.nearest_standing(here, STANDING_SEARCH_M).and_then(|h| planner.plan(h, stop).ok())
                else {
                    break;
                };
                self.aim(stop.xy_m, self.world.floor_z(stop.floor));
                if self.follow(&plan, &mut planner) {
                    self.turn_by(std::f64::consts::TAU);
                    break;
                }
                misses += usize::from(self.stuck);
            }
            let grids = self.mapper.floor_grids();
            self.log_coverage(&grids, progress);
            if self.robot.time_s() >= self.setup.max_time_s {
                break;
            }
        }
        Ok(())
    }

    /// The planner on the maps made so far, and the explorer's goal on it.
    /// With `shared` (the fleet's view of `own`, [`Self::fleet_view`]), the
    /// planner takes the fleet's floors, its stairways, and its claims; the
    /// walls the robot aligns to stay its own.
    fn choose(
        &mut self,
        explorer: &mut Explorer,
        own: Vec<OccupancyGrid>,
        shared: Option<Vec<OccupancyGrid>>,
    ) -> Result<Option<(ExploreGoal, FloorPlanner)>> {
        if own.is_empty() {
            bail!("nothing mapped after the first look around: is the start inside a wall?");
        }
        let mut portals = match self.setup.policy {
            Policy::Explore | Policy::Oracle => self.mapper.portals(),
            Policy::Flat => Vec::new(),
        };
        let floors = self.mapper.floors();
        let o = self.pose();
        let floor = nearest(&floors, o.z);
        if let (Some(config), Some(grid)) = (&self.setup.align, own.get(floor)) {
            self.walls = Some((grid.elevation_m, WallField::new(grid, config.sigma_m)));
        }
        // The walls it aligns to are its maps as made; it plans on them with its footprint cleared.
        let mut grids = shared.unwrap_or(own);
        self.swept.clear(&mut grids);
        if let Some(f) = &self.fleet {
            if self.setup.policy != Policy::Flat {
                share::anchor(&mut portals, &grids);
                let theirs = f.fleet_portals(&portals, &grids);
                portals.extend(theirs);
            }
            let (claims, crossings) = f.claims(&grids, self.robot.time_s());
            explorer.set_claims(claims);
            explorer.set_crossings(crossings);
        }
        let mut planner = FloorPlanner::new(grids, portals, self.setup.robot.clone(), VerdictConfig::default())?;
        let from = Waypoint { floor, xy_m: [o.x, o.y] };
        // Its own cell may read as a flight's or an inflated one: start from the nearest to stand on.
        let Some(from) = planner.nearest_standing(from, STANDING_SEARCH_M) else {
            return Ok(None);
        };
        // A start the planner refuses is no goal from here, as none is.
        let next = explorer.next(&mut planner, from);
        Ok(next.ok().flatten().map(|g| (g, planner)))
    }

    /// In a fleet, saves the robot's snapshot, or restarts it from the
    /// snapshot when that fault is due ([`fleet::FleetLink::upkeep`]).
    fn fleet_upkeep(&mut self) -> Result<bool> {
        let time_s = self.robot.time_s();
        match self.fleet.as_mut() {
            Some(f) => f.upkeep(&mut self.mapper, &self.setup.mapper, time_s),
            None => Ok(false),
        }
    }

    /// In a fleet, shares this robot's maps and returns `own` with what the
    /// others know ([`fleet::FleetLink::shared_grids`]); alone, `None`.
    fn fleet_view(&mut self, own: &[OccupancyGrid]) -> Option<Vec<OccupancyGrid>> {
        let time_s = self.robot.time_s();
        let f = self.fleet.as_mut()?;
        f.share(&self.mapper, own, &self.setup.robot, time_s);
        Some(f.shared_grids(own.to_vec()))
    }

    /// Records the robot's moment at a plan, its maps' coverage in `grids`,
    /// and tells `progress` the explored fraction.
    fn log_coverage(&mut self, grids: &[OccupancyGrid], progress: &mut dyn FnMut(f64, f64)) {
        let per_floor = self.world.coverage(grids);
        let (explored, reachable) = per_floor.iter().fold((0.0, 0.0), |(e, r), (x, y)| (e + x, r + y));
        self.moments.push(Moment {
            time_s: self.robot.time_s(),
            truth: self.robot.truth().isometry(),
            believed: self.pose().isometry(),
            goal_m: None,
            explored_m2: per_floor.iter().map(|c| c.0).collect(),
            models: self.mapper.stairways().into_iter().cloned().collect(),
        });
        progress(self.robot.time_s(), if reachable > 0.0 { explored / reachable } else { 0.0 });
    }

    /// Records the goal at `xy` on the planner's floor at `z` as the one the
    /// robot goes for now.
    fn aim(&mut self, xy: [f64; 2], z: f64) {
        if let Some(m) = self.moments.last_mut() {
            m.goal_m = Some([xy[0], xy[1], z]);
        }
    }
}

/// The index of the elevation in `floors` nearest `z` (0 when there is none).
fn nearest(floors: &[f64], z: f64) -> usize {
    floors.iter().enumerate().min_by(|a, b| (a.1 - z).abs().total_cmp(&(b.1 - z).abs())).map_or(0, |(i, _)| i)
}
