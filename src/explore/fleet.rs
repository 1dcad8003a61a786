//! A fleet exploring one building together: each robot its own mapper and
//! its own Zenoh session, the fleet merger on another, all on loopback or on
//! the endpoints given.
//!
//! What a robot shares, and with what:
//! - its stairways, on `stairway/<id>/stairways`, which the fleet merger
//!   fuses into `stairway/fleet/stairways` as it does for nodes;
//! - its floor grids, as `nav_msgs/msg/OccupancyGrid` on
//!   `<id>/stairway/floorN/map` (the node's topics under the robot's
//!   namespace);
//! - the goal it is going for, on `stairway/<id>/goal`.
//!
//! Before each plan a robot fills the unknown cells of its grids from the
//! others' (and takes the floors only they know), adds the fleet's
//! stairways that it has not mapped itself, and leaves the goals the others
//! claim to them while anything else is left.
//!
//! The robots run in threads of their own, in one simulated time: a robot
//! waits at each control step until no other is more than
//! [`LEAD_S`] behind it, so that what it hears is what the others knew then.

use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex};

use anyhow::{anyhow, Result};
use serde::{Deserialize, Serialize};
use stairway_costmap::{RobotProfile, Waypoint};
use stairway_plugin::{OccupancyGrid, Portal, StairwayMapper};
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::live::fleet::{parse_fleet, FleetConfig};
use crate::live::keys::{robot_key, robot_of, topic_key, FLEET, ROOT};
use crate::live::ros_out::{grid_of, map_msg};
use crate::live::schema::FleetStairway;
use crate::live::session::zenoh_error;
use crate::pipeline::{judge_all, Findings};
use crate::ros::msgs::{self, types, OccupancyGridMsg, Time};

/// How far ahead of the slowest robot another may run \[s of simulated time\].
pub const LEAD_S: f64 = 0.5;

/// Floors of two robots' maps within this of each other are one \[m\]: a
/// floor's level is known to a few centimetres, and storeys differ by metres.
const SAME_FLOOR_M: f64 = 0.3;

/// A fleet stairway whose foot and head both lie within this of one of the
/// robot's own is that one \[m\].
const SAME_STAIRWAY_M: f64 = 0.6;

/// The fleet's stairways take ids from here up on a robot's planner, apart
/// from the ids of its own mapper.
const FLEET_IDS: usize = 100_000;

/// A claim older than this is no longer held \[s of simulated time\]: a
/// robot replans every few seconds and claims again.
pub const CLAIM_TTL_S: f64 = 30.0;

/// Floor grids go out at most this often \[s of simulated time\].
pub const GRIDS_EVERY_S: f64 = 5.0;

/// The robots' one simulated time.
#[derive(Debug)]
pub struct SimClock {
    times: Mutex<Vec<f64>>,
    moved: Condvar,
}

impl SimClock {
    /// A clock for `robots` robots, all at time 0.
    pub fn new(robots: usize) -> Self {
        Self { times: Mutex::new(vec![0.0; robots]), moved: Condvar::new() }
    }

    /// Robot `i` has reached `time_s`: returns when no other robot still
    /// running is more than [`LEAD_S`] behind it.
    pub fn reached(&self, i: usize, time_s: f64) {
        let mut times = self.times.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(t) = times.get_mut(i) {
            *t = time_s;
        }
        self.moved.notify_all();
        while times.iter().copied().fold(f64::INFINITY, f64::min) + LEAD_S < time_s {
            times = self.moved.wait(times).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Robot `i` has stopped: the others no longer wait for it.
    pub fn stopped(&self, i: usize) {
        let mut times = self.times.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(t) = times.get_mut(i) {
            *t = f64::INFINITY;
        }
        self.moved.notify_all();
    }
}

/// A goal one robot goes for, as it tells the others.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    /// Where it will stand \[m\], in the shared map frame.
    pub goal_m: [f64; 3],
    /// The simulated time of the claim \[s\].
    pub time_s: f64,
}

/// What a robot has heard from the others.
#[derive(Debug, Default)]
struct Heard {
    /// Per robot, its floor grids by the index in its key.
    grids: BTreeMap<String, BTreeMap<usize, OccupancyGrid>>,
    claims: BTreeMap<String, Claim>,
    stairways: Vec<FleetStairway>,
    /// Messages refused, with the last reason.
    refused: u64,
    last_refusal: Option<String>,
}

impl Heard {
    fn refuse(&mut self, why: String) {
        self.refused += 1;
        if self.refused <= 5 {
            tracing::warn!("{why}");
        }
        self.last_refusal = Some(why);
    }
}

/// One robot's link to the fleet.
pub struct FleetLink {
    id: String,
    index: usize,
    clock: Arc<SimClock>,
    session: Session,
    heard: Arc<Mutex<Heard>>,
    _subscribers: Vec<Subscriber<()>>,
    grids_sent_s: Option<f64>,
}

impl FleetLink {
    /// Robot `index` of the fleet, as `id`, on `session`.
    pub fn open(id: &str, index: usize, clock: Arc<SimClock>, session: Session) -> Result<Self> {
        let heard = Arc::new(Mutex::new(Heard::default()));
        let mut subscribers = Vec::new();
        let on = |key: String, take: fn(&str, &Sample, &mut Heard, &str)| -> Result<Subscriber<()>> {
            let (heard, own) = (heard.clone(), id.to_owned());
            session
                .declare_subscriber(key)
                .callback(move |sample: Sample| {
                    let mut h = heard.lock().unwrap_or_else(|e| e.into_inner());
                    take(sample.key_expr().as_str(), &sample, &mut h, &own);
                })
                .wait()
                .map_err(zenoh_error)
        };
        subscribers.push(on(format!("*/{ROOT}/*/map"), take_grid)?);
        subscribers.push(on(format!("{ROOT}/*/goal"), take_claim)?);
        subscribers.push(on(robot_key(FLEET, "stairways"), take_fleet)?);
        Ok(Self { id: id.to_owned(), index, clock, session, heard, _subscribers: subscribers, grids_sent_s: None })
    }

    /// This robot's id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// This robot has reached `time_s`: waits for the fleet's time.
    pub fn reached(&self, time_s: f64) {
        self.clock.reached(self.index, time_s);
    }

    /// Tells the others what this robot's mapper holds: its stairways every
    /// time, its floor grids at most every [`GRIDS_EVERY_S`].
    pub fn share(&mut self, mapper: &StairwayMapper, grids: &[OccupancyGrid], robot: &RobotProfile, time_s: f64) {
        let portals = mapper.portals();
        let verdicts = judge_all(std::slice::from_ref(robot), &portals);
        let findings = Findings { frame_id: "map", mapper, portals: &portals, verdicts: &verdicts };
        let list: Vec<_> = mapper.stairways().into_iter().map(|m| findings.stairway_report(m)).collect();
        match serde_json::to_vec(&list) {
            Ok(bytes) => self.put(robot_key(&self.id, "stairways"), bytes),
            Err(e) => tracing::warn!("{}: stairways: {e}", self.id),
        }
        if self.grids_sent_s.is_some_and(|t| time_s - t < GRIDS_EVERY_S) {
            return;
        }
        self.grids_sent_s = Some(time_s);
        let stamp = Time { sec: time_s as i32, nanosec: (time_s.fract() * 1e9) as u32 };
        for (i, grid) in grids.iter().enumerate() {
            let key = topic_key(Some(&self.id), &format!("/{ROOT}/floor{i}/map"));
            match msgs::encode(types::OCCUPANCY_GRID, &map_msg(grid, "map", stamp)) {
                Ok(bytes) => self.put(key, bytes),
                Err(e) => tracing::warn!("{key}: {e}"),
            }
        }
    }

    /// Tells the others where this robot goes now (`None`: nowhere).
    pub fn claim(&self, goal_m: Option<[f64; 3]>, time_s: f64) {
        let key = robot_key(&self.id, "goal");
        match goal_m {
            Some(goal_m) => match serde_json::to_vec(&Claim { goal_m, time_s }) {
                Ok(bytes) => self.put(key, bytes),
                Err(e) => tracing::warn!("{key}: {e}"),
            },
            None => self.put(key, b"null".to_vec()),
        }
    }

    fn put(&self, key: String, bytes: Vec<u8>) {
        if let Err(e) = self.session.put(&key, bytes).wait() {
            tracing::warn!("{key}: {e}");
        }
    }

    /// `own` with what the others know: each of its floors filled from theirs
    /// on the same level, then the floors only they know, lowest first.
    pub fn shared_grids(&self, own: Vec<OccupancyGrid>) -> Vec<OccupancyGrid> {
        let heard = self.heard.lock().unwrap_or_else(|e| e.into_inner());
        let theirs: Vec<&OccupancyGrid> = heard.grids.values().flat_map(|g| g.values()).collect();
        merge_floors(own, &theirs)
    }

    /// The fleet's stairways that none of `own` is, as portals between the
    /// floors of `grids` (an end on no floor of them is an unexplored floor).
    pub fn fleet_portals(&self, own: &[Portal], grids: &[OccupancyGrid]) -> Vec<Portal> {
        let heard = self.heard.lock().unwrap_or_else(|e| e.into_inner());
        let floor_of = |z: f64| grids.iter().position(|g| (g.elevation_m - z).abs() < SAME_FLOOR_M);
        let near = |a: [f64; 3], b: [f64; 3]| (a[0] - b[0]).hypot(a[1] - b[1]) < SAME_STAIRWAY_M;
        heard
            .stairways
            .iter()
            .filter(|s| !own.iter().any(|p| near(p.bottom_m, s.model.bottom_m) && near(p.top_m, s.model.top_m)))
            .map(|s| {
                let mut p = s.model.portal(floor_of(s.model.bottom_m[2]), floor_of(s.model.top_m[2]));
                p.stairway += FLEET_IDS;
                p
            })
            .collect()
    }

    /// The goals the other robots hold now, on the floors of `grids`.
    pub fn claims(&self, grids: &[OccupancyGrid], time_s: f64) -> Vec<Waypoint> {
        let heard = self.heard.lock().unwrap_or_else(|e| e.into_inner());
        heard
            .claims
            .values()
            .filter(|c| time_s - c.time_s < CLAIM_TTL_S)
            .filter_map(|c| {
                let floor = grids.iter().position(|g| (g.elevation_m - c.goal_m[2]).abs() < SAME_FLOOR_M)?;
                Some(Waypoint { floor, xy_m: [c.goal_m[0], c.goal_m[1]] })
            })
            .collect()
    }

    /// Messages refused so far, and the last reason.
    pub fn refused(&self) -> (u64, Option<String>) {
        let heard = self.heard.lock().unwrap_or_else(|e| e.into_inner());
        (heard.refused, heard.last_refusal.clone())
    }

    /// This robot has stopped: it claims nothing, and the others no longer wait for it.
    pub fn stop(&self, time_s: f64) {
        self.claim(None, time_s);
        self.clock.stopped(self.index);
    }
}

impl Drop for FleetLink {
    fn drop(&mut self) {
        // A robot whose run failed must not hold the others up.
        self.clock.stopped(self.index);
    }
}

/// `own`'s floors each filled from `theirs` on the same level, then the
/// levels only `theirs` have, each filled from the rest on it.
pub fn merge_floors(own: Vec<OccupancyGrid>, theirs: &[&OccupancyGrid]) -> Vec<OccupancyGrid> {
    let same = |a: &OccupancyGrid, b: &OccupancyGrid| (a.elevation_m - b.elevation_m).abs() < SAME_FLOOR_M;
    let mut floors: Vec<OccupancyGrid> = own
        .into_iter()
        .map(|grid| {
            let level = grid.elevation_m;
            theirs.iter().filter(|t| (t.elevation_m - level).abs() < SAME_FLOOR_M).fold(grid, |g, t| g.filled_from(t))
        })
        .collect();
    let known = floors.len();
    for t in theirs {
        if floors[..known].iter().any(|f| same(f, t)) {
            continue;
        }
        match floors[known..].iter().position(|f| same(f, t)) {
            Some(i) => floors[known + i] = floors[known + i].filled_from(t),
            None => floors.push((*t).clone()),
        }
    }
    floors
}

/// A floor grid from `<robot>/stairway/floorN/map`, unless it is this robot's own.
fn take_grid(key: &str, sample: &Sample, heard: &mut Heard, own: &str) {
    let mut parts = key.split('/');
    let (Some(robot), Some(ROOT), Some(floor), Some("map"), None) =
        (parts.next(), parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return;
    };
    let Some(index) = floor.strip_prefix("floor").and_then(|n| n.parse::<usize>().ok()) else {
        return;
    };
    if robot == own {
        return;
    }
    let bytes = sample.payload().to_bytes();
    let grid = msgs::decode::<OccupancyGridMsg>(types::OCCUPANCY_GRID, &bytes)
        .map_err(|e| e.to_string())
        .and_then(|m| grid_of(&m));
    match grid {
        Ok(grid) => {
            heard.grids.entry(robot.to_owned()).or_default().insert(index, grid);
        }
        Err(e) => heard.refuse(format!("{key}: not an occupancy grid: {e}")),
    }
}

/// A robot's goal from `stairway/<robot>/goal` (`null`: none), unless it is this robot's own.
fn take_claim(key: &str, sample: &Sample, heard: &mut Heard, own: &str) {
    let Some(robot) = robot_of(key).filter(|r| *r != own && *r != FLEET) else {
        return;
    };
    match serde_json::from_slice::<Option<Claim>>(&sample.payload().to_bytes()) {
        Ok(Some(c)) if c.goal_m.iter().chain([&c.time_s]).all(|v| v.is_finite()) => {
            heard.claims.insert(robot.to_owned(), c);
        }
        Ok(Some(_)) => heard.refuse(format!("{key}: a goal that is not a finite point")),
        Ok(None) => {
            heard.claims.remove(robot);
        }
        Err(e) => heard.refuse(format!("{key}: not a goal: {e}")),
    }
}

/// The fleet map from `stairway/fleet/stairways`.
fn take_fleet(key: &str, sample: &Sample, heard: &mut Heard, _own: &str) {
    match parse_fleet(&sample.payload().to_bytes(), &FleetConfig::default()) {
        Ok(list) => heard.stairways = list,
        Err(e) => heard.refuse(format!("{key}: {e}")),
    }
}

/// A free TCP port on loopback, for a fleet's own router.
pub fn free_loopback_port() -> Result<u16> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").map_err(|e| anyhow!("no free port on loopback: {e}"))?;
    Ok(listener.local_addr()?.port())
}

/// Where a fleet's sessions meet.
#[derive(Clone, Debug, Default)]
pub struct FleetNet {
    /// Endpoints of a router to connect to (`tcp/127.0.0.1:7447`); empty:
    /// the run starts its own router.
    pub connect: Vec<String>,
    /// Endpoints the run's own router listens on; empty: a free port on loopback.
    pub listen: Vec<String>,
}

/// What a fleet's run leaves: each robot's run, and the fleet's report.
pub struct FleetRun {
    /// The fleet's report: every robot, the floors as their maps together
    /// hold them, and every stairway any of them mapped.
    pub report: super::ExploreReport,
    /// Each robot's own run, in the order of the setups.
    pub runs: Vec<super::ExploreRun>,
    /// The fleet merger's map at the end.
    pub fleet: crate::live::schema::FleetState,
}

/// Explores `building` with one robot per setup, each in a thread of its
/// own with its own mapper and Zenoh session (a client of the run's router,
/// or of the one `net` connects to), the fleet merger on another session.
/// The robots' ids are their profiles' names and their place in the fleet
/// (`spot-1`, `wheelchair-2`).
pub fn explore_fleet(building: &super::Building, setups: &[super::ExploreSetup], net: &FleetNet) -> Result<FleetRun> {
    use crate::live::session::ZenohArgs;
    if setups.is_empty() {
        anyhow::bail!("a fleet of zero robots: give at least one robot file");
    }
    let wall = std::time::Instant::now();
    let worlds = setups
        .iter()
        .enumerate()
        .map(|(i, s)| super::World::new(building, &s.robot, s.start).map_err(|e| anyhow!("robot {}: {e}", i + 1)))
        .collect::<Result<Vec<_>>>()?;
    let (router, endpoints) = if net.connect.is_empty() {
        let listen = match net.listen.is_empty() {
            true => vec![format!("tcp/127.0.0.1:{}", free_loopback_port()?)],
            false => net.listen.clone(),
        };
        (Some(ZenohArgs::loopback(&listen, &[]).with_mode("router").open()?), listen)
    } else {
        (None, net.connect.clone())
    };
    let client = || ZenohArgs::loopback(&[], &endpoints).with_mode("client").open();
    let merger = crate::live::fleet::FleetService::start(client()?, FleetConfig::default())?;
    let clock = Arc::new(SimClock::new(setups.len()));
    let links = setups
        .iter()
        .enumerate()
        .map(|(i, s)| FleetLink::open(&format!("{}-{}", s.robot.name, i + 1), i, clock.clone(), client()?))
        .collect::<Result<Vec<_>>>()?;
    let results: Vec<Result<super::ExploreRun>> = std::thread::scope(|scope| {
        let handles: Vec<_> = setups
            .iter()
            .zip(&worlds)
            .zip(links)
            .map(|((setup, world), link)| {
                scope.spawn(move || super::run_one(building, world, setup, Some(link), &mut |_, _| {}))
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(anyhow!("a robot's thread panicked")))).collect()
    });
    let fleet = merger.shutdown()?;
    if let Some(r) = router {
        r.close().wait().map_err(zenoh_error)?;
    }
    let runs = results
        .into_iter()
        .enumerate()
        .map(|(i, r)| r.map_err(|e| anyhow!("robot {}: {e:#}", i + 1)))
        .collect::<Result<Vec<_>>>()?;
    let report = super::report::fleet_report(&runs, &worlds, wall.elapsed().as_secs_f64());
    Ok(FleetRun { report, runs, fleet })
}

#[cfg(test)]
mod tests {
    use super::*;
    use stairway_plugin::{GridGeometry, Occupancy};

    fn grid(x0: f64, elevation_m: f64, value: Occupancy) -> OccupancyGrid {
        let mut g = OccupancyGrid::unknown(GridGeometry::covering([x0, 0.0, x0 + 1.0, 1.0], 0.1), elevation_m);
        g.cells.fill(value);
        g
    }

    #[test]
    fn floors_merge_by_level_and_the_floors_only_others_know_are_added_once() {
        let own = vec![grid(0.0, 0.0, Occupancy::Free), grid(0.0, 3.0, Occupancy::Free)];
        let (a, b, c) = (
            grid(1.0, 0.05, Occupancy::Occupied),
            grid(0.0, 6.0, Occupancy::Free),
            grid(1.0, 6.1, Occupancy::Occupied),
        );
        let merged = merge_floors(own, &[&a, &b, &c]);
        assert_eq!(merged.len(), 3);
        // The ground floor grows by theirs, keeping its own level; the first floor is its own.
        assert_eq!(merged[0].elevation_m, 0.0);
        assert_eq!((merged[0].at([0.5, 0.5]), merged[0].at([1.5, 0.5])), (Occupancy::Free, Occupancy::Occupied));
        assert_eq!(merged[1].geometry.cols, 10);
        // The second floor, known only to others, from both of theirs.
        assert_eq!((merged[2].at([0.5, 0.5]), merged[2].at([1.5, 0.5])), (Occupancy::Free, Occupancy::Occupied));
    }

    #[test]
    fn the_clock_holds_a_robot_until_the_others_catch_up() {
        let clock = Arc::new(SimClock::new(2));
        let ahead = {
            let clock = clock.clone();
            std::thread::spawn(move || {
                clock.reached(0, 10.0);
                std::time::Instant::now()
            })
        };
        std::thread::sleep(std::time::Duration::from_millis(100));
        let released_after = std::time::Instant::now();
        clock.reached(1, 9.6);
        let released = ahead.join().expect("the robot ahead");
        assert!(released >= released_after, "robot 0 ran 10 s while robot 1 was at 0");
        // A stopped robot holds no one.
        clock.stopped(1);
        clock.reached(0, 1000.0);
    }
}
