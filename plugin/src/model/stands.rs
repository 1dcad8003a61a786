//! Where the camera stood for a stairway's observations, kept in bounded
//! memory: which side of the flight's nosings it looked from.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::StairwayModel;

/// Camera positions kept at most: an even spread over all observations,
/// so that a stairway watched for hours holds 12 KiB of them.
const MAX_STANDS: usize = 1024;

/// An even sample of the camera's positions over a stairway's
/// observations: every `stride`-th is kept, and when the sample is full
/// every other one is dropped and the stride doubles.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct CameraStands {
    positions: Vec<[f32; 3]>,
    stride: u32,
    skipped: u32,
}

impl CameraStands {
    /// Adds the camera position of one observation.
    pub(super) fn add(&mut self, p: &Point3<f64>) {
        self.stride = self.stride.max(1);
        if self.skipped + 1 < self.stride {
            self.skipped += 1;
            return;
        }
        self.skipped = 0;
        self.positions.push([p.x as f32, p.y as f32, p.z as f32]);
        let stride = self.stride;
        if self.thin() {
            // The one just added went with every other: the next to keep is a new stride
            // after the last kept, one old stride from now.
            self.skipped = stride;
        }
    }

    /// Takes in another stairway's stands (the two are merged).
    pub(super) fn absorb(&mut self, other: &CameraStands) {
        self.positions.extend_from_slice(&other.positions);
        self.stride = self.stride.max(other.stride).max(1);
        self.thin();
        self.skipped = 0;
    }

    /// Halves a full sample; whether it did.
    fn thin(&mut self) -> bool {
        let full = self.positions.len() >= MAX_STANDS;
        while self.positions.len() >= MAX_STANDS {
            let mut k = 0;
            self.positions.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            self.stride = self.stride.saturating_mul(2);
        }
        full
    }

    /// Whether more than half of the stands lie under `model`'s nosings
    /// (`StairwayModel::height_over_nosings` below zero). None kept (a state
    /// stored before they were) is not under.
    pub(super) fn mostly_under(&self, model: &StairwayModel) -> bool {
        let under = self
            .positions
            .iter()
            .filter(|p| {
                model.height_over_nosings(&Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))) < 0.0
            })
            .count();
        2 * under > self.positions.len()
    }
}

/// Heights less than this apart are one floor \[m\]: two floors a robot
/// stands on lie a riser or more apart, and risers are 0.1 m or more (the
/// building codes' least), while the heights read for one floor agree
/// within a few centimetres.
const FLOOR_APART_M: f64 = 0.1;

/// Floor heights kept apart at most: beyond, a height joins the nearest.
/// A building has a few floors; the heights under a robot riding a flight
/// are many, and bounded memory matters more than keeping each.
const MAX_FLOORS: usize = 64;

/// The floor heights the robot stood at for a stairway's observations
/// from one side (below its edges, or above), each cluster of heights less
/// than [`FLOOR_APART_M`] apart kept as its sum and count.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct FloorTally(Vec<(f64, usize)>);

impl FloorTally {
    /// Adds one observation's floor height `z`, which joins a cluster whose
    /// mean lies less than [`FLOOR_APART_M`] from it (or the nearest, once full).
    pub(super) fn add(&mut self, z: f64) {
        self.add_many(z, 1);
    }

    fn add_many(&mut self, sum: f64, count: usize) {
        if !sum.is_finite() || count == 0 {
            return;
        }
        let z = sum / count as f64;
        let off = |c: &(f64, usize)| (c.0 / c.1 as f64 - z).abs();
        let full = self.0.len() >= MAX_FLOORS;
        match self.0.iter_mut().min_by(|a, b| off(a).total_cmp(&off(b))) {
            Some(c) if full || off(c) < FLOOR_APART_M => {
                c.0 += sum;
                c.1 = c.1.saturating_add(count);
            }
            _ => self.0.push((sum, count)),
        }
    }

    /// Adds every height `other` holds.
    pub(super) fn absorb(&mut self, other: &Self) {
        for &(sum, count) in &other.0 {
            self.add_many(sum, count);
        }
    }

    /// Observations counted.
    pub(super) fn len(&self) -> usize {
        self.0.iter().fold(0, |n, c| n.saturating_add(c.1))
    }

    /// The floor nearest the flight among those the robot stood on for at
    /// least a quarter of these observations: the highest for observations
    /// from below (the foot is on the highest floor under the edges; a
    /// lower one sees the flight from under it, through a well), the lowest
    /// for those from above. A height under a quarter is a stray, such as
    /// the treads under a robot riding the flight. `None` without observations.
    pub(super) fn nearest_floor(&self, highest: bool) -> Option<f64> {
        let total = self.len();
        // Counts come from stored states too: no arithmetic that can overflow, no empty cluster.
        let held = || self.0.iter().filter(|c| c.1 > 0);
        let floors = held().filter(|c| c.1.saturating_mul(4) >= total).map(|c| c.0 / c.1 as f64);
        let nearest = if highest { floors.max_by(f64::total_cmp) } else { floors.min_by(f64::total_cmp) };
        // With the heights spread over five or more floors, none holds a quarter: the most observed.
        nearest.or_else(|| held().max_by_key(|c| c.1).map(|c| c.0 / c.1 as f64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_foot_is_the_highest_floor_of_a_share_of_the_sightings() {
        let mut feet = FloorTally::default();
        assert_eq!(feet.nearest_floor(true), None);
        // A flight over a well, seen from its own floor (4.11 m) and from the one below it
        // (0.51 m) as often, and from the treads of a ride up it: the foot is at 4.11 m.
        for k in 0..100 {
            feet.add(4.11 + 0.001 * f64::from(k % 5));
            feet.add(0.51);
        }
        for k in 0..20 {
            feet.add(4.3 + 0.18 * f64::from(k));
        }
        feet.add(f64::NAN);
        assert!((feet.nearest_floor(true).unwrap() - 4.112).abs() < 1e-9);
        assert!((feet.nearest_floor(false).unwrap() - 0.51).abs() < 1e-9);
        // Absorbed into another flight's, as when two stairways merge.
        let mut other = FloorTally::default();
        other.add(0.5);
        other.absorb(&feet);
        assert_eq!(other.len(), 221);
        // Thousands of heights, all different, in bounded memory.
        let mut ride = FloorTally::default();
        for k in 0..10_000 {
            ride.add(f64::from(k));
        }
        assert!(ride.0.len() <= MAX_FLOORS && ride.len() == 10_000);
        // A stored state's counts at the extremes give an answer, not a panic.
        let stored = FloorTally(vec![(1.0, usize::MAX), (2.0, 0), (3.0, usize::MAX)]);
        assert_eq!(stored.len(), usize::MAX);
        assert!(stored.nearest_floor(true).is_some_and(f64::is_finite));
    }

    #[test]
    fn a_long_watch_keeps_a_bounded_even_sample() {
        let mut stands = CameraStands::default();
        for k in 0..100_000 {
            stands.add(&Point3::new(f64::from(k), 0.0, 0.0));
        }
        assert!(stands.positions.len() < MAX_STANDS && stands.positions.len() > MAX_STANDS / 4);
        // An even spread: the kept positions step by the stride, from the first observation on.
        let xs: Vec<f32> = stands.positions.iter().map(|p| p[0]).collect();
        assert_eq!(xs[0], 0.0);
        assert!(xs.windows(2).all(|w| w[1] - w[0] == xs[1] - xs[0]), "even steps");
        assert!(*xs.last().unwrap() > 90_000.0, "the whole watch is sampled, not its start");
    }
}
