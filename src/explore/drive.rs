//! Driving a plan: pure pursuit on the floor, in the frame the robot
//! believes, and the ride up or down a stairway's true flight.

use stairway_costmap::{FloorPlanner, Plan, Waypoint};
use stairway_plugin::angle::{gap, wrap};
use stairway_plugin::Portal;
use stairway_sim::building::StairTruth;

use super::share::SAME_FLOOR_M;
use super::Driver;

/// The robot steers for the first point of its path at least this far ahead \[m\].
const LOOKAHEAD_M: f64 = 0.3;

/// It has reached the end of its path within this distance \[m\].
const ARRIVED_M: f64 = 0.15;

/// It drives forward only while its heading is within this of the point it steers for \[rad\]
/// (about 35 deg); beyond, it turns on the spot.
const DRIVE_WHILE_OFF_RAD: f64 = 0.6;

/// On a flight it moves at this fraction of its floor speed.
const STAIR_SPEED_FRACTION: f64 = 0.5;

/// Off a flight, the robot walks on at most this far to clear the step it left \[m\].
const STEP_OFF_M: f64 = 0.6;

/// A true flight lies under a portal when its entry is this close to the robot \[m\].
const FLIGHT_NEAR_M: f64 = 2.0;

impl Driver<'_> {
    /// Drives `plan` for up to `replan_s`; true when it got to the end.
    /// Sets `stuck` when the true world stops it (a wall the map missed, no
    /// true flight where the map has one).
    pub(super) fn follow(&mut self, plan: &Plan, planner: &mut FloorPlanner) -> bool {
        self.stuck = false;
        let deadline = self.robot.time_s() + self.setup.replan_s;
        let path = &plan.path;
        let mut crossings = plan.stairways.iter();
        let Some(first) = path.first() else {
            return true;
        };
        let floor = first.floor;
        let mut i = 0;
        while self.robot.time_s() < deadline {
            let o = self.pose();
            let dist = |k: usize| (path[k].xy_m[0] - o.x).hypot(path[k].xy_m[1] - o.y);
            while i + 1 < path.len() && path[i + 1].floor == floor && dist(i) < LOOKAHEAD_M {
                i += 1;
            }
            if i + 1 < path.len() && path[i + 1].floor != floor {
                if dist(i) > ARRIVED_M {
                    self.drive_towards(path[i].xy_m);
                    if self.stuck {
                        return false;
                    }
                    continue;
                }
                let Some(used) = crossings.next() else {
                    return false;
                };
                let portal = planner.portals()[used.portal].portal.clone();
                // The next plan starts on the floor the flight arrives at.
                self.stuck = !self.ride(&portal, used.up);
                return false;
            }
            if i + 1 == path.len() && dist(i) < ARRIVED_M {
                return true;
            }
            self.drive_towards(path[i].xy_m);
            if self.stuck {
                return false;
            }
        }
        false
    }

    /// Whether the robot, stopped by the true world, stands at the end of a
    /// flight that is its goal (`goal`, on the floor at `floor_z`): the
    /// planner puts a flight's end at its first riser or at its head's edge,
    /// and the true body, kept clear of every solid, stops against that
    /// step. Within half its length of the end, its front is there.
    pub(super) fn stopped_at_flight_end(&self, goal: Waypoint, floor_z: f64) -> bool {
        let o = self.pose();
        let reach = (0.5 * self.setup.robot.length_m).max(ARRIVED_M);
        self.stuck && (o.z - floor_z).abs() < SAME_FLOOR_M && (goal.xy_m[0] - o.x).hypot(goal.xy_m[1] - o.y) <= reach
    }

    /// One control step towards `xy`: turn, and drive while roughly facing it.
    fn drive_towards(&mut self, xy: [f64; 2]) {
        let dt = 1.0 / self.setup.frame_rate_hz;
        let o = self.pose();
        let error = wrap((xy[1] - o.y).atan2(xy[0] - o.x) - o.yaw);
        let max_turn = self.setup.robot.turn_rate_deg_s.to_radians() * dt;
        let turn = error.clamp(-max_turn, max_turn);
        let distance = (xy[0] - o.x).hypot(xy[1] - o.y);
        let forward =
            if error.abs() < DRIVE_WHILE_OFF_RAD { (self.setup.robot.speed_m_s * dt).min(distance) } else { 0.0 };
        if forward > 0.0 && !self.free_after(forward, turn) {
            self.stuck = true;
            return;
        }
        self.step(forward, turn, 0.0, 0.0);
    }

    /// Whether the true body, turned by `turn_rad` and moved `forward_m`
    /// along its heading (back when negative), stands in the true world's
    /// free space on its floor.
    fn free_after(&self, forward_m: f64, turn_rad: f64) -> bool {
        let t = self.robot.truth();
        let yaw = t.yaw + turn_rad;
        let next = [t.x + forward_m * yaw.cos(), t.y + forward_m * yaw.sin()];
        self.world.floor_at(t.z).is_some_and(|f| self.world.free(f, next))
    }

    /// Drives straight back `distance_m` (nothing when it is not positive),
    /// as far as the true world's free space lets it, frames running.
    pub(super) fn back_off(&mut self, distance_m: f64) {
        let stride = self.setup.robot.speed_m_s / self.setup.frame_rate_hz;
        let mut left = distance_m;
        while left > 1e-3 {
            let back = stride.min(left);
            if !self.free_after(-back, 0.0) {
                return;
            }
            self.step(-back, 0.0, 0.0, 0.0);
            left -= back;
        }
    }

    /// Walks on, off the last step, until its body clears the flight's
    /// riser (the true world's free space keeps its radius off every solid),
    /// at most [`STEP_OFF_M`]: a robot at a flight's very foot or head stands
    /// against the step it left.
    fn step_off(&mut self) {
        let dt = 1.0 / self.setup.frame_rate_hz;
        let stride = self.setup.robot.speed_m_s * dt;
        let mut walked = 0.0;
        while walked < STEP_OFF_M {
            let t = self.robot.truth();
            if self.world.floor_at(t.z).is_none_or(|f| self.world.free(f, [t.x, t.y])) {
                break;
            }
            self.step(stride, 0.0, 0.0, 0.0);
            walked += stride;
        }
    }

    /// Rides the true flight under `portal`, up or down, from wherever the
    /// robot stands near its entry; false when no true flight is there.
    pub(super) fn ride(&mut self, portal: &Portal, up: bool) -> bool {
        let t = self.robot.truth();
        let entry = |f: &StairTruth| if up { f.bottom_m } else { f.top_m };
        let near = |f: &StairTruth| (entry(f)[0] - t.x).hypot(entry(f)[1] - t.y);
        let heading_ok = |f: &StairTruth| gap(f.yaw_rad, portal.yaw_rad()) < 0.5;
        let Some(flight) = self
            .world
            .flights()
            .iter()
            .filter(|f| heading_ok(f) && (entry(f)[2] - t.z).abs() < 0.3 && near(f) < FLIGHT_NEAR_M)
            .min_by(|a, b| near(a).total_cmp(&near(b)))
            .cloned()
        else {
            let up_down = if up { "up" } else { "down" };
            tracing::debug!(
                "no true flight {up_down} under stairway {} from ({:.2}, {:.2})",
                portal.stairway,
                t.x,
                t.y
            );
            return false;
        };
        let (from, to) = if up { (flight.bottom_m, flight.top_m) } else { (flight.top_m, flight.bottom_m) };
        let dt = 1.0 / self.setup.frame_rate_hz;
        // To the entry, on the floor: turn to it, drive straight.
        let d = (from[0] - t.x).hypot(from[1] - t.y);
        if d > 1e-6 {
            let towards = (from[1] - t.y).atan2(from[0] - t.x);
            self.turn_by(wrap(towards - t.yaw));
            let steps = (d / (self.setup.robot.speed_m_s * dt)).ceil() as usize;
            for _ in 0..steps {
                self.step(d / steps as f64, 0.0, 0.0, 0.0);
            }
        }
        let facing = if up { flight.yaw_rad } else { wrap(flight.yaw_rad + std::f64::consts::PI) };
        let t = self.robot.truth();
        self.turn_by(wrap(facing - t.yaw));
        let run = (to[0] - from[0]).hypot(to[1] - from[1]);
        let rise = to[2] - from[2];
        let slope = run.hypot(rise);
        let speed = STAIR_SPEED_FRACTION * self.setup.robot.speed_m_s;
        let steps = (slope / (speed * dt)).ceil().max(1.0) as usize;
        let pitch = if up { flight.pitch_deg.to_radians() } else { -flight.pitch_deg.to_radians() };
        for _ in 0..steps {
            self.step(run / steps as f64, 0.0, rise / steps as f64, pitch);
        }
        self.step(0.0, 0.0, 0.0, 0.0);
        self.step_off();
        self.rides.push((flight.name.clone(), up));
        true
    }
}
