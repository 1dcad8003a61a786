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

#[cfg(test)]
mod tests {
    use super::*;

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
