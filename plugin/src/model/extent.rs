//! What the observations of one stairway saw of it: its sides, foot and
//! head ([`Extent`]), and the lengths of its step edges, from which the
//! width comes ([`EdgeLengths`]).

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use super::{Seen, StairwayModel, MIN_SEEN_OBSERVATIONS};
use crate::detect::EdgeObservation;

/// A floor reading counts as the floor the robot stands on within this
/// height of it \[m\]: the quantisation of a reading 2 m away (1.2 cm) and
/// the odometry's height error over a sweep.
const FOOT_FLOOR_M: f64 = 0.04;

/// What the observations of one stairway saw of it (see [`Seen`]).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct Extent {
    /// Every edge seen whole, both ends observed.
    pub(super) whole: EdgeLengths,
    /// Observations that saw an edge whole.
    #[serde(default)]
    pub(super) whole_frames: u32,
    /// Observations that saw the left and the right end (seen from the foot) of an edge.
    pub(super) sides: [u32; 2],
    /// Observations that saw the floor before the first riser.
    pub(super) foot: u32,
    /// Heights of the floors seen beyond the lowest nosing from above, in centimetre bins.
    #[serde(default)]
    pub(super) foot_cm: std::collections::BTreeMap<i32, u32>,
    /// Heights of the landings seen beyond the top edge, in centimetre bins.
    pub(super) head_cm: std::collections::BTreeMap<i32, u32>,
}

impl Extent {
    pub(super) fn absorb(&mut self, other: &Extent) {
        self.whole.absorb(&other.whole);
        self.whole_frames += other.whole_frames;
        self.sides = [self.sides[0] + other.sides[0], self.sides[1] + other.sides[1]];
        self.foot += other.foot;
        for (bins, theirs) in [(&mut self.head_cm, &other.head_cm), (&mut self.foot_cm, &other.foot_cm)] {
            for (&k, &n) in theirs {
                *bins.entry(k).or_default() += n;
            }
        }
    }

    /// The floor seen beyond the lowest nosing from above by the most
    /// observations, when at least [`MIN_SEEN_OBSERVATIONS`] agree within 2 cm \[m\].
    pub(super) fn foot_below(&self) -> Option<f64> {
        let near = |k: i32| self.foot_cm.range(k - 2..=k + 2).map(|(_, &n)| n).sum::<u32>();
        let (k, n) = self.foot_cm.keys().map(|&k| (k, near(k))).max_by_key(|&(k, n)| (n, -k))?;
        (n >= MIN_SEEN_OBSERVATIONS).then_some(f64::from(k) / 100.0)
    }

    /// One observation's share, with the camera at `map_from_camera` and the
    /// robot's floor at `floor_z`, below the flight or (`from_above`) at its
    /// head; the step edges are those whose height lies in `band`.
    pub(super) fn add(
        &mut self,
        observation: &EdgeObservation,
        map_from_camera: &Isometry3<f64>,
        (floor_z, from_above): (f64, bool),
        band: (f64, f64),
    ) {
        let normal = map_from_camera.rotation * observation.plane.normal;
        let n = if normal.z < 0.0 { -normal } else { normal };
        let Some(ascent) = (-Vector3::new(n.x, n.y, 0.0)).try_normalize(1e-9) else { return };
        let left = Vector3::z().cross(&ascent);
        let centre = map_from_camera * observation.centroid_in_camera();
        let mut sides = [false; 2];
        let mut saw_whole = false;
        for line in &observation.lines {
            let [a, b] = line.ends_in_camera.map(|p| map_from_camera * p);
            if !(band.0..=band.1).contains(&((a.z + b.z) / 2.0)) {
                continue;
            }
            for end in line.ends_seen.iter().filter_map(|e| e.point()) {
                let side = if (map_from_camera * end - centre).dot(&left) > 0.0 { 0 } else { 1 };
                sides[side] = true;
            }
            if let Some([p, q]) = line.whole() {
                let (p, q) = (map_from_camera * p, map_from_camera * q);
                // Every edge seen whole, not the frame's longest: its ends scatter both ways
                // (a few centimetres at a wall's shadow or a baluster's foot), and the longest
                // of several is the far tail of that scatter.
                self.whole.add((p.x - q.x).hypot(p.y - q.y));
                saw_whole = true;
            }
        }
        for (count, seen) in self.sides.iter_mut().zip(sides) {
            *count += u32::from(seen);
        }
        self.whole_frames += u32::from(saw_whole);
        let bin = |bins: &mut std::collections::BTreeMap<i32, u32>, z: f64| {
            if z.is_finite() && z.abs() < 1e4 {
                *bins.entry((z * 100.0).round() as i32).or_default() += 1;
            }
        };
        let foot = observation.foot_in_camera.map(|p| (map_from_camera * p).z);
        if from_above {
            // The robot stands on the head's floor; a floor beyond the lowest nosing is the foot's.
            bin(&mut self.head_cm, floor_z);
            if let Some(z) = foot {
                bin(&mut self.foot_cm, z);
            }
        } else {
            if foot.is_some_and(|z| (z - floor_z).abs() <= FOOT_FLOOR_M) {
                self.foot += 1;
            }
            if let Some(p) = observation.head_in_camera {
                bin(&mut self.head_cm, (map_from_camera * p).z);
            }
        }
    }

    /// What was seen of the flight `model` describes.
    pub(super) fn seen(&self, model: &StairwayModel) -> Seen {
        let enough = |n: u32| n >= MIN_SEEN_OBSERVATIONS;
        let half = model.step_height_m / 2.0;
        let (lo, hi) = (model.top_m[2] - half, model.top_m[2] + half);
        let head: u32 = if lo.is_finite() && hi.is_finite() && lo.abs() < 1e4 && hi.abs() < 1e4 {
            self.head_cm.range((lo * 100.0).ceil() as i32..=(hi * 100.0).floor() as i32).map(|(_, &n)| n).sum()
        } else {
            0
        };
        let foot_z = model.bottom_m[2];
        let foot_below = self.foot_below().is_some_and(|z| (z - foot_z).abs() <= half);
        Seen {
            foot: enough(self.foot) || foot_below,
            head: enough(head),
            sides: self.sides.iter().filter(|&&n| enough(n)).count() as u8,
        }
    }
}

/// The longest step edge of each observation, as a histogram of 5 mm bins
/// (memory bounded by the lengths seen, not by the observations).
///
/// Width comes from these rather than from the aggregate's extent across:
/// odometry drifts between frames, and the aggregate holds every edge as
/// copies shifted across the flight as well as along it, so its extent
/// grows with the drift; one frame's edge is rigid. A frame that sees an
/// edge whole gives the width; frames nearer the flight see edges cut by
/// the image, and a line that runs on past an end gives more. The width is
/// the densest 2.5 cm of the lengths ([`EdgeLengths::mode_width`]): the
/// frames that see an edge whole agree on its length, while the cut and
/// the overlong lengths each scatter by their own amount. A high percentile
/// would sit in the tail of the overlong lines whenever more than one frame
/// in ten has one (3.8 and 4.8 cm over the truth in the two-floor office).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct EdgeLengths {
    bins: std::collections::BTreeMap<u32, u32>,
    count: u64,
}

impl EdgeLengths {
    const BIN_M: f64 = 0.005;

    pub(super) fn add(&mut self, length_m: f64) {
        if length_m.is_finite() && length_m > 0.0 && length_m < 1000.0 {
            *self.bins.entry((length_m / Self::BIN_M) as u32).or_default() += 1;
            self.count += 1;
        }
    }

    pub(super) fn absorb(&mut self, other: &EdgeLengths) {
        for (&k, &n) in &other.bins {
            *self.bins.entry(k).or_default() += n;
        }
        self.count += other.count;
    }

    /// Lengths recorded.
    pub fn len(&self) -> u64 {
        self.count
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The width and its standard error \[m\]: the median of the lengths in
    /// the densest stretch of [`Self::MODE_BINS`] bins, and half their
    /// interquartile range. Frames that see an edge whole agree on its
    /// length; frames that see it cut give less, each by its own amount,
    /// and lines that run on past an end give more: the whole views are
    /// the densest stretch.
    pub fn mode_width(&self) -> Option<(f64, f64)> {
        self.mode_agreed_by(1)
    }

    /// [`Self::mode_width`] when at least `min` lengths lie in its stretch,
    /// else `None`: lengths scattered so that fewer agree come from frames
    /// that each saw the edge cut, by its own amount, and no such stretch
    /// holds the width.
    pub fn mode_agreed_by(&self, min: u64) -> Option<(f64, f64)> {
        let stretch = |start: u32| self.bins.range(start..start.saturating_add(Self::MODE_BINS));
        let mut best: Option<(u32, u64)> = None;
        for &start in self.bins.keys() {
            let n: u64 = stretch(start).map(|(_, &n)| u64::from(n)).sum();
            if best.is_none_or(|(_, most)| n > most) {
                best = Some((start, n));
            }
        }
        let (start, total) = best.filter(|&(_, n)| n >= min)?;
        let at = |q: f64| Self::quantile_of(stretch(start), total, q);
        let (w, lo, hi) = (at(0.5)?, at(0.25)?, at(0.75)?);
        Some((w, ((hi - lo) / 2.0).max(Self::BIN_M)))
    }

    /// Bins of [`Self::mode_width`]'s stretch: 2.5 cm.
    pub const MODE_BINS: u32 = 5;

    /// The `q` quantile \[m\] (bin centre), if any length is recorded.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        Self::quantile_of(&self.bins, self.count, q)
    }

    /// The `q` quantile \[m\] (bin centre) of `bins` (in order), which hold `total` lengths.
    fn quantile_of<'a>(bins: impl IntoIterator<Item = (&'a u32, &'a u32)>, total: u64, q: f64) -> Option<f64> {
        let target = (total.saturating_sub(1) as f64 * q.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0u64;
        bins.into_iter()
            .find(|(_, &n)| {
                seen += u64::from(n);
                seen > target
            })
            .map(|(&k, _)| (f64::from(k) + 0.5) * Self::BIN_M)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn edge_lengths_give_their_quantiles_in_bounded_memory() {
        let mut lengths = EdgeLengths::default();
        for k in 0..10_000 {
            // Frames that see the edge whole (1.20 m) and frames that see it cut.
            lengths.add(if k % 3 == 0 { 1.2 } else { 0.4 + (k % 100) as f64 * 0.005 });
        }
        lengths.add(f64::NAN);
        lengths.add(-1.0);
        assert_eq!(lengths.len(), 10_000);
        assert!(lengths.bins.len() <= 101, "{} bins", lengths.bins.len());
        let p90 = lengths.quantile(0.9).unwrap();
        assert!((p90 - 1.2).abs() <= 0.005, "p90 {p90}");
        assert!(EdgeLengths::default().quantile(0.9).is_none());
        assert!(EdgeLengths::default().mode_width().is_none());
    }

    #[test]
    fn lengths_that_each_saw_the_edge_cut_by_its_own_amount_agree_on_no_width() {
        // Seventeen frames close over a 2 m nosing, each holding another piece of it: the
        // densest 2.5 cm holds two of them, which say nothing of the width.
        let pieces =
            [0.06, 0.07, 0.11, 0.13, 0.17, 0.36, 0.37, 0.59, 0.72, 0.75, 0.8, 0.89, 0.97, 1.0, 1.06, 1.19, 1.23];
        let mut lengths = EdgeLengths::default();
        pieces.iter().for_each(|&l| lengths.add(l));
        assert!(lengths.mode_width().is_some());
        assert_eq!(lengths.mode_agreed_by(5), None);
        // Five frames that see it whole, among them, do.
        (0..5).for_each(|k| lengths.add(2.0 + k as f64 * 0.003));
        let (w, _) = lengths.mode_agreed_by(5).expect("five agree");
        assert!((w - 2.0).abs() <= 0.01, "{w}");
    }

    #[test]
    fn the_width_is_the_whole_views_not_the_cut_ones_or_those_running_past() {
        let mut rng = Pcg64Mcg::seed_from_u64(4);
        let noise = Normal::new(0.0, 0.01).unwrap();
        let mut lengths = EdgeLengths::default();
        for k in 0..1000 {
            lengths.add(match k % 10 {
                // Three in ten see the 1.20 m edge whole, with 1 cm of noise.
                0..=2 => 1.2 + noise.sample(&mut rng),
                // Two in ten have a line that runs on 5-25 cm past an end.
                3 | 4 => 1.2 + rng.random_range(0.05..0.25),
                // The rest see it cut by the image.
                _ => rng.random_range(0.3..1.15),
            });
        }
        let (w, se) = lengths.mode_width().unwrap();
        assert!((w - 1.2).abs() <= 0.006, "width {w}");
        assert!(se < 0.02, "se {se}");
        let p90 = lengths.quantile(0.9).unwrap();
        assert!(p90 > 1.3, "the 90th percentile sits in the tail: {p90}");
    }
}
