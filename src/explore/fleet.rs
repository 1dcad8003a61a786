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
use stairway_plugin::{MapperConfig, OccupancyGrid, Portal, StairwayMapper};
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use super::share::{floor_at, merge_floors};
use crate::live::fleet::{parse_fleet, FleetConfig};
use crate::live::keys::{robot_key, robot_of, topic_key, FLEET, ROOT};
use crate::live::ros_out::{grid_of, map_msg};
use crate::live::schema::FleetStairway;
use crate::live::session::{zenoh_error, ZenohArgs};
use crate::pipeline::{judge_all, Findings};
use crate::ros::msgs::{self, types, OccupancyGridMsg, Time};

/// How far ahead of the slowest robot another may run \[s of simulated time\].
pub const LEAD_S: f64 = 0.5;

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
/// The longest the merger listens on after the robots stop \[s\], until it
/// has heard each robot's last share (by the fleet state's last-heard time
/// per robot): loopback delivers in milliseconds and a merge takes a few,
/// so only a share lost (a link cut or a router restarting as it went)
/// keeps it waiting this long.
pub const FINAL_SHARE_S: f64 = 2.0;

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
        while slowest_of(&times) + LEAD_S < time_s {
            times = self.moved.wait(times).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// The slowest running robot's time; infinite when all have stopped.
    pub fn slowest(&self) -> f64 {
        slowest_of(&self.times.lock().unwrap_or_else(|e| e.into_inner()))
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

/// The least of the robots' times; infinite when none is running.
fn slowest_of(times: &[f64]) -> f64 {
    times.iter().copied().fold(f64::INFINITY, f64::min)
}

/// A goal one robot goes for, as it tells the others.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    /// Where it will stand \[m\], in the shared map frame.
    pub goal_m: [f64; 3],
    /// The simulated time of the claim \[s\].
    pub time_s: f64,
    /// Whether the robot goes there to cross a flight to the floor beyond.
    #[serde(default)]
    pub crossing: bool,
}

/// What a robot has heard from the others.
#[derive(Debug, Default)]
struct Heard {
    /// Per robot, its floor grids by the index in its key.
    grids: BTreeMap<String, BTreeMap<usize, OccupancyGrid>>,
    claims: BTreeMap<String, Claim>,
    stairways: Vec<FleetStairway>,
    /// Messages refused; the first few are logged.
    refused: u64,
}

impl Heard {
    fn refuse(&mut self, why: String) {
        self.refused += 1;
        if self.refused <= 5 {
            tracing::warn!("{why}");
        }
    }
}

/// One robot's link to the fleet.
pub struct FleetLink {
    id: String,
    index: usize,
    clock: Arc<SimClock>,
    zenoh: ZenohArgs,
    /// The session and its subscribers; `None` while the link is cut.
    session: Option<(Session, Vec<Subscriber<()>>)>,
    heard: Arc<Mutex<Heard>>,
    grids_sent_s: Option<f64>,
    /// A cut to make: the session closed from the first simulated time to the second.
    cut: Option<(f64, f64)>,
    /// Where the robot's mapper is saved at every plan, as a node saves its
    /// state, and when its process is killed and restarted from it.
    snapshot: Option<(std::path::PathBuf, Option<f64>)>,
    /// The cuts and restarts it went through (a cut not yet over is back at NaN).
    faults: Vec<FaultEvent>,
    /// When it last put its stairways, on the link \[Unix s\].
    last_share_unix_s: Option<f64>,
}

impl FleetLink {
    /// Robot `index` of the fleet, as `id`, on a session `zenoh` opens.
    pub fn open(id: &str, index: usize, clock: Arc<SimClock>, zenoh: ZenohArgs) -> Result<Self> {
        let heard = Arc::new(Mutex::new(Heard::default()));
        let session = Some(connect(&zenoh, id, &heard)?);
        Ok(Self {
            id: id.to_owned(),
            index,
            clock,
            zenoh,
            session,
            heard,
            grids_sent_s: None,
            cut: None,
            snapshot: None,
            faults: Vec::new(),
            last_share_unix_s: None,
        })
    }

    /// Saves the robot's mapper in `path` at every plan, and (with
    /// `restart_at_s`) kills the robot's process then: its mapper is
    /// restored from the file, its session opened anew, and it starts to
    /// choose goals afresh, its body where it was.
    pub fn keep_snapshot(&mut self, path: std::path::PathBuf, restart_at_s: Option<f64>) {
        self.snapshot = Some((path, restart_at_s));
    }

    /// The cuts and restarts this robot went through.
    pub fn faults(&self) -> &[FaultEvent] {
        &self.faults
    }

    /// A fault that struck this robot at `at_s`, back at `back_s`.
    fn fault(&self, fault: &'static str, at_s: f64, back_s: f64, stairways: Option<(usize, usize)>) -> FaultEvent {
        let back_unix_s = if back_s.is_nan() { f64::NAN } else { crate::live::fleet::unix_now_s() };
        FaultEvent { fault, robot_id: Some(self.id.clone()), at_s, back_s, back_unix_s, stairways }
    }

    /// At a plan: saves `mapper`; when its restart is due, replaces it by
    /// the one restored from the file with `config` and reopens the session.
    /// Returns whether it restarted.
    pub fn upkeep(&mut self, mapper: &mut StairwayMapper, config: &MapperConfig, time_s: f64) -> Result<bool> {
        use crate::live::snapshot::{self, Stored};
        let Some((path, restart_at)) = self.snapshot.clone() else { return Ok(false) };
        if restart_at.is_some_and(|t| time_s >= t) {
            let stored = snapshot::read(&path)?;
            let before = mapper.stairways().len();
            *mapper = StairwayMapper::restore(config.clone(), stored.mapper)
                .map_err(|e| anyhow!("{}: {e}", path.display()))?;
            self.disconnect();
            self.reopen()?;
            self.snapshot = Some((path, None));
            self.faults.push(self.fault("restart", time_s, time_s, Some((before, mapper.stairways().len()))));
            return Ok(true);
        }
        let stored = Stored {
            robot_id: self.id.clone(),
            saved_s: crate::live::fleet::unix_now_s(),
            stairways: Vec::new(),
            mapper: mapper.snapshot().map_err(|e| anyhow!("{}: snapshot: {e}", self.id))?,
        };
        snapshot::write(&path, &stored)?;
        Ok(false)
    }

    /// Opens the session anew, with its subscriptions; everything goes out
    /// again at the next plan.
    fn reopen(&mut self) -> Result<()> {
        self.session = Some(connect(&self.zenoh, &self.id, &self.heard)?);
        self.grids_sent_s = None;
        Ok(())
    }

    /// Closes the session, if open.
    fn disconnect(&mut self) {
        if let Some((session, subscribers)) = self.session.take() {
            drop(subscribers);
            if let Err(e) = session.close().wait() {
                tracing::warn!("{}: closing its session: {e}", self.id);
            }
        }
    }

    /// Cuts the link at `from_s` for `for_s` simulated seconds: the session
    /// closes, and opens again with its subscriptions, as after a network
    /// outage; what the robot heard before stays.
    pub fn cut_at(&mut self, from_s: f64, for_s: f64) {
        self.cut = Some((from_s, from_s + for_s));
    }

    /// This robot's id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// This robot has reached `time_s`: waits for the fleet's time, and
    /// cuts or restores the link when a cut says so.
    pub fn reached(&mut self, time_s: f64) {
        self.clock.reached(self.index, time_s);
        let Some((from, to)) = self.cut else { return };
        if time_s >= from && self.session.is_some() {
            self.disconnect();
            self.faults.push(self.fault("cut", time_s, f64::NAN, None));
        }
        if time_s >= to && self.session.is_none() {
            match self.reopen() {
                Ok(()) => {
                    self.cut = None;
                    if let Some(c) = self.faults.iter_mut().rev().find(|f| f.fault == "cut") {
                        (c.back_s, c.back_unix_s) = (time_s, crate::live::fleet::unix_now_s());
                    }
                }
                // Tried again at the next step.
                Err(e) => tracing::warn!("{}: reopening its session: {e:#}", self.id),
            }
        }
    }

    /// Tells the others what this robot's mapper holds: its stairways every
    /// time, its floor grids at most every [`GRIDS_EVERY_S`].
    pub fn share(&mut self, mapper: &StairwayMapper, grids: &[OccupancyGrid], robot: &RobotProfile, time_s: f64) {
        let portals = mapper.portals();
        let verdicts = judge_all(std::slice::from_ref(robot), &portals);
        let findings = Findings { frame_id: "map", mapper, portals: &portals, verdicts: &verdicts };
        let list: Vec<_> = mapper.stairways().into_iter().map(|m| findings.stairway_report(m)).collect();
        match serde_json::to_vec(&list) {
            Ok(bytes) => {
                if self.session.is_some() {
                    // Before the put, so that the merger's time of hearing it is later.
                    self.last_share_unix_s = Some(crate::live::fleet::unix_now_s());
                }
                self.put(robot_key(&self.id, "stairways"), bytes)
            }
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

    /// Tells the others where this robot goes now (`None`: nowhere), and
    /// whether to cross a flight there.
    pub fn claim(&self, goal_m: Option<[f64; 3]>, crossing: bool, time_s: f64) {
        let key = robot_key(&self.id, "goal");
        match goal_m {
            Some(goal_m) => match serde_json::to_vec(&Claim { goal_m, time_s, crossing }) {
                Ok(bytes) => self.put(key, bytes),
                Err(e) => tracing::warn!("{key}: {e}"),
            },
            None => self.put(key, b"null".to_vec()),
        }
    }

    /// Puts `bytes` on `key`; nothing while the link is cut.
    fn put(&self, key: String, bytes: Vec<u8>) {
        let Some((session, _)) = &self.session else { return };
        if let Err(e) = session.put(&key, bytes).wait() {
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
        let near = |a: [f64; 3], b: [f64; 3]| (a[0] - b[0]).hypot(a[1] - b[1]) < SAME_STAIRWAY_M;
        heard
            .stairways
            .iter()
            .filter(|s| !own.iter().any(|p| near(p.bottom_m, s.model.bottom_m) && near(p.top_m, s.model.top_m)))
            .map(|s| {
                let mut p = s.model.portal(floor_at(grids, s.model.bottom_m[2]), floor_at(grids, s.model.top_m[2]));
                p.stairway += FLEET_IDS;
                p
            })
            .collect()
    }

    /// The goals the other robots hold now, on the floors of `grids`, and of
    /// those the ones where they go to cross a flight.
    pub fn claims(&self, grids: &[OccupancyGrid], time_s: f64) -> (Vec<Waypoint>, Vec<Waypoint>) {
        let heard = self.heard.lock().unwrap_or_else(|e| e.into_inner());
        let held: Vec<(Waypoint, bool)> = heard
            .claims
            .values()
            .filter(|c| time_s - c.time_s < CLAIM_TTL_S)
            .filter_map(|c| {
                let floor = floor_at(grids, c.goal_m[2])?;
                Some((Waypoint { floor, xy_m: [c.goal_m[0], c.goal_m[1]] }, c.crossing))
            })
            .collect();
        let crossings = held.iter().filter(|c| c.1).map(|c| c.0).collect();
        (held.into_iter().map(|c| c.0).collect(), crossings)
    }

    /// This robot has stopped: it claims nothing, and the others no longer wait for it.
    pub fn stop(&self, time_s: f64) {
        self.claim(None, false, time_s);
        self.clock.stopped(self.index);
    }
}

impl Drop for FleetLink {
    fn drop(&mut self) {
        // A robot whose run failed must not hold the others up.
        self.clock.stopped(self.index);
    }
}

/// Opens robot `id`'s session and declares what it listens to, into `heard`.
fn connect(zenoh: &ZenohArgs, id: &str, heard: &Arc<Mutex<Heard>>) -> Result<(Session, Vec<Subscriber<()>>)> {
    let session = zenoh.open()?;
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
    let subscribers = vec![
        on(format!("*/{ROOT}/*/map"), take_grid)?,
        on(format!("{ROOT}/*/goal"), take_claim)?,
        on(robot_key(FLEET, "stairways"), take_fleet)?,
    ];
    Ok((session, subscribers))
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
    /// Faults to inject, to show that the fleet recovers from them.
    pub faults: Faults,
}

/// Faults injected into a fleet's run.
#[derive(Clone, Debug, Default)]
pub struct Faults {
    /// The run's own router is closed and opened again on its endpoints
    /// once the slowest robot reaches this simulated time \[s\].
    pub router_restart_at_s: Option<f64>,
    /// Robot `.0`'s session is cut at simulated time `.1` for `.2` seconds.
    pub cut: Option<(usize, f64, f64)>,
    /// Robot `.0`'s process is killed at simulated time `.1` and restarted
    /// from the snapshot it keeps (in the folder `.2`).
    pub restart: Option<(usize, f64, std::path::PathBuf)>,
}

/// A fault a fleet's run went through.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultEvent {
    /// `router_restart`, `cut` or `restart`.
    pub fault: &'static str,
    /// The robot it struck; `None` for the router.
    pub robot_id: Option<String>,
    /// When it struck, and when what it struck was back \[s of simulated time\].
    pub at_s: f64,
    /// When it was back.
    pub back_s: f64,
    /// When it was back, in Unix time \[s\]: the fleet merger's last word
    /// from a robot later than this was sent after the fault.
    pub back_unix_s: f64,
    /// For a restart: the stairways the robot's mapper held when it was
    /// killed, and those the restored one holds (its snapshot is at most a
    /// plan old).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stairways: Option<(usize, usize)>,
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
    /// The faults injected, as they happened.
    pub faults: Vec<FaultEvent>,
}

/// Explores `building` with one robot per setup, each in a thread of its
/// own with its own mapper and Zenoh session (a client of the run's router,
/// or of the one `net` connects to), the fleet merger on another session.
/// The robots' ids are their profiles' names and their place in the fleet
/// (`spot-1`, `wheelchair-2`).
pub fn explore_fleet(building: &super::Building, setups: &[super::ExploreSetup], net: &FleetNet) -> Result<FleetRun> {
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
        (Some(open_router(&listen)?), listen)
    } else if net.faults.router_restart_at_s.is_some() {
        anyhow::bail!("a router restart needs the run's own router, not --connect");
    } else {
        (None, net.connect.clone())
    };
    let client = ZenohArgs::loopback(&[], &endpoints).with_mode("client");
    let merger = crate::live::fleet::FleetService::start(client.open()?, FleetConfig::default())?;
    let clock = Arc::new(SimClock::new(setups.len()));
    let mut links = setups
        .iter()
        .enumerate()
        .map(|(i, s)| FleetLink::open(&format!("{}-{}", s.robot.name, i + 1), i, clock.clone(), client.clone()))
        .collect::<Result<Vec<_>>>()?;
    inject(&mut links, &net.faults)?;
    let router = Mutex::new(router);
    let (results, restarted): (Vec<_>, _) = std::thread::scope(|scope| {
        let watcher = scope.spawn(|| restart_router(&router, &endpoints, &clock, net.faults.router_restart_at_s));
        let handles: Vec<_> = setups
            .iter()
            .zip(&worlds)
            .zip(links)
            .map(|((setup, world), link)| {
                scope.spawn(move || super::run_one(building, world, setup, Some(link), &mut |_, _| {}))
            })
            .collect();
        let results = handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err(anyhow!("a robot's thread panicked"))))
            .collect();
        (results, watcher.join().unwrap_or(None))
    });
    let last: Vec<(String, f64)> = results
        .iter()
        .filter_map(|r: &Result<(super::ExploreRun, Option<FleetLink>)>| r.as_ref().ok()?.1.as_ref())
        .filter_map(|link| Some((link.id.clone(), link.last_share_unix_s?)))
        .collect();
    drain(&merger, &last);
    let fleet = merger.shutdown()?;
    if let Some(r) = router.into_inner().unwrap_or_else(|e| e.into_inner()) {
        r.close().wait().map_err(zenoh_error)?;
    }
    let mut faults: Vec<FaultEvent> = restarted.into_iter().collect();
    let mut runs = Vec::new();
    for (i, result) in results.into_iter().enumerate() {
        let (run, link) = result.map_err(|e| anyhow!("robot {}: {e:#}", i + 1))?;
        if let Some(link) = link {
            faults.extend(link.faults().iter().cloned());
        }
        runs.push(run);
    }
    let report = super::report::fleet_report(&runs, &worlds, wall.elapsed().as_secs_f64());
    Ok(FleetRun { report, runs, fleet, faults })
}

/// Waits until `merger` has heard from each robot of `last` (its id and when
/// it put its last share, Unix s) since that share, at most [`FINAL_SHARE_S`].
fn drain(merger: &crate::live::fleet::FleetService, last: &[(String, f64)]) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(FINAL_SHARE_S);
    loop {
        let heard = merger.state().robots;
        let waiting: Vec<&str> =
            last.iter().filter(|(id, t)| !heard.get(id).is_some_and(|h| h >= t)).map(|(id, _)| id.as_str()).collect();
        if waiting.is_empty() {
            return;
        }
        if std::time::Instant::now() >= deadline {
            tracing::warn!("the fleet merger stops without the last share of {}", waiting.join(", "));
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// The run's own router, listening on `listen`.
fn open_router(listen: &[String]) -> Result<Session> {
    ZenohArgs::loopback(listen, &[]).with_mode("router").open()
}

/// Sets up the faults that strike one robot.
fn inject(links: &mut [FleetLink], faults: &Faults) -> Result<()> {
    let n = links.len();
    let missing = |i: usize| anyhow!("a fault on robot {} of a fleet of {n}", i + 1);
    if let Some((i, from_s, for_s)) = faults.cut {
        links.get_mut(i).ok_or_else(|| missing(i))?.cut_at(from_s, for_s);
    }
    if let Some((i, at_s, folder)) = &faults.restart {
        let link = links.get_mut(*i).ok_or_else(|| missing(*i))?;
        std::fs::create_dir_all(folder).map_err(|e| anyhow!("{}: {e}", folder.display()))?;
        let path = folder.join(format!("{}.snapshot", link.id()));
        link.keep_snapshot(path, Some(*at_s));
    }
    Ok(())
}

/// Once the slowest robot reaches `at_s`, closes the run's router and opens
/// it again on the same endpoints (retried while the port is still held).
fn restart_router(
    router: &Mutex<Option<Session>>,
    endpoints: &[String],
    clock: &SimClock,
    at_s: Option<f64>,
) -> Option<FaultEvent> {
    // How long a closed router's port may stay held, in tries a tenth of a second apart.
    const TRIES: usize = 100;
    let at_s = at_s?;
    let struck = loop {
        let t = clock.slowest();
        if t.is_infinite() {
            return None;
        }
        if t >= at_s {
            break t;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut slot = router.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(old) = slot.take() {
        if let Err(e) = old.close().wait() {
            tracing::warn!("closing the fleet's router: {e}");
        }
    }
    for _ in 0..TRIES {
        match open_router(endpoints) {
            Ok(session) => {
                *slot = Some(session);
                return Some(FaultEvent {
                    fault: "router_restart",
                    robot_id: None,
                    at_s: struck,
                    back_s: clock.slowest(),
                    back_unix_s: crate::live::fleet::unix_now_s(),
                    stairways: None,
                });
            }
            Err(_) => std::thread::sleep(std::time::Duration::from_millis(100)),
        }
    }
    tracing::warn!("the fleet's router did not open again on {}", endpoints.join(", "));
    None
}

#[cfg(test)]
mod tests {
    use super::*;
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
