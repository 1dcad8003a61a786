//! The tracker: each observation joins the stairway it lies near, or
//! starts one; stairways that come to lie together are merged.

use super::*;

/// A tracker's stairways with their aggregates, as stored.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrackerState {
    /// The next stairway's id.
    pub next_id: usize,
    /// Every tracked stairway.
    pub stairways: Vec<Stairway>,
}

/// Turns detector observations and camera poses into stairway models.
#[derive(Clone, Debug)]
pub struct StairwayTracker {
    config: ModelConfig,
    next_id: usize,
    stairways: Vec<Stairway>,
}

impl StairwayTracker {
    /// A tracker with `config`, checked.
    pub fn new(config: ModelConfig) -> Result<Self, ModelConfigError> {
        config.validate()?;
        Ok(Self { config, next_id: 0, stairways: Vec::new() })
    }

    /// The config.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Everything tracked, aggregates included, to be stored and restored
    /// with [`StairwayTracker::restore`].
    pub fn state(&self) -> TrackerState {
        TrackerState { next_id: self.next_id, stairways: self.stairways.clone() }
    }

    /// A tracker with `config` holding a stored [`TrackerState`]; a state
    /// whose aggregates are on another voxel size, or whose ids collide,
    /// is refused.
    pub fn restore(config: ModelConfig, state: TrackerState) -> Result<Self, String> {
        config.validate().map_err(|e| e.to_string())?;
        let bad = |message: String| message;
        if let Some(s) = state.stairways.iter().find(|s| (s.grid.size_m() - config.voxel_m).abs() > 1e-12) {
            return Err(bad(format!(
                "stored stairway {} is on {} m voxels, the config says {} m",
                s.id,
                s.grid.size_m(),
                config.voxel_m
            )));
        }
        let mut ids: Vec<usize> = state.stairways.iter().map(|s| s.id).collect();
        ids.sort_unstable();
        ids.dedup();
        if ids.len() != state.stairways.len() || ids.last().is_some_and(|&i| i >= state.next_id) {
            return Err(bad("stored stairway ids collide or run past next_id".into()));
        }
        Ok(Self { config, next_id: state.next_id, stairways: state.stairways })
    }

    /// Adds one frame's observation, seen with the camera at
    /// `map_from_camera` while the robot stood on the floor at height
    /// `floor_z_m` (the bottom of an ascending flight). Returns the id of the
    /// stairway it joined or started. Refits that stairway every
    /// `refit_every` observations.
    pub fn observe(
        &mut self,
        observation: &EdgeObservation,
        map_from_camera: &Isometry3<f64>,
        floor_z_m: f64,
    ) -> usize {
        let centroid = map_from_camera * observation.centroid_in_camera();
        let join = self.config.join_distance_m;
        let nearest = self
            .stairways
            .iter()
            .enumerate()
            .map(|(i, s)| (i, (s.tracked_centroid() - centroid).norm()))
            .filter(|&(i, d)| d <= join || self.stairways[i].model.as_ref().is_some_and(|m| m.over_flight(&centroid)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i);
        let index = match nearest {
            Some(i) => i,
            None => {
                self.stairways.push(Stairway::new(self.next_id, self.config.voxel_m));
                self.next_id += 1;
                self.stairways.len() - 1
            }
        };
        let s = &mut self.stairways[index];
        // Seen from above when the edges lie below the robot's floor: it stands at the head.
        let from_above = centroid.z < floor_z_m;
        let model_rise = s.model.as_ref().map(|m| m.step_height_m);
        let lift_above = floor_z_m + self.config.min_edge_height_m;
        let mut points = points_in_map(observation, map_from_camera, (from_above, lift_above), model_rise);
        if self.config.register_observations {
            if let Some(model) = s.model.as_ref() {
                register_to_lattice(model, model.bottom_m[2], &mut points, self.config.nosing_window_m);
            }
        }
        s.grid.insert(points);
        // The step edges stand a riser or more above the floor at the foot, and
        // at most at the floor at the head (its edge is the top nosing).
        let band = if from_above {
            (f64::NEG_INFINITY, floor_z_m + self.config.min_edge_height_m)
        } else {
            (floor_z_m + self.config.min_edge_height_m, f64::INFINITY)
        };
        let on_flight = |[a, b]: &[Point3<f64>; 2]| (band.0..=band.1).contains(&((a.z + b.z) / 2.0));
        // The observation's longest edge, across the map's XY plane.
        let longest = observation
            .lines
            .iter()
            .map(|l| l.ends_in_camera.map(|p| map_from_camera * p))
            .filter(on_flight)
            .map(|[a, b]| (a.x - b.x).hypot(a.y - b.y))
            .fold(0.0, f64::max);
        s.lengths.add(longest);
        s.extent.add(observation, map_from_camera, (floor_z_m, from_above), band);
        s.observations += 1;
        s.since_refit += 1;
        s.centroid_sum += centroid.coords;
        s.stands.add(&Point3::from(map_from_camera.translation.vector));
        if from_above {
            s.head_sum += floor_z_m;
            s.heads.add(floor_z_m);
            s.above += 1;
        } else {
            s.floor_sum += floor_z_m;
            s.feet.add(floor_z_m);
        }
        let id = s.id;
        if s.since_refit >= self.config.refit_every {
            self.refit(index);
            self.merge_overlapping();
        }
        id
    }

    /// Refits every stairway that has observations since its last refit (at the end of a run).
    pub fn refit_all(&mut self) {
        for i in 0..self.stairways.len() {
            if self.stairways[i].since_refit > 0 {
                self.refit(i);
            }
        }
        self.merge_overlapping();
    }

    /// Every tracked stairway, reported or not.
    pub fn tracked(&self) -> &[Stairway] {
        &self.stairways
    }

    /// The models of the stairways with enough observations, risers no
    /// higher than stairs have (`ModelConfig::max_riser_m`: tiers and
    /// platforms are tracked, not reported), and seen mostly from the side
    /// their treads face.
    ///
    /// A flight's step edges show as such only from over the plane of its
    /// nosings: from before its foot, and from its head only within the
    /// camera's height over tan(pitch), where the line of sight is steeper
    /// than the flight. Edges that fit a flight only with the camera under
    /// it (shelves whose higher boards stand out further) are no stairway.
    /// It is a majority, not every observation: a frame from farther back
    /// that joins a flight (its balusters, its rail) stands under the plane.
    pub fn stairways(&self) -> Vec<&StairwayModel> {
        self.stairways
            .iter()
            .filter(|s| s.observations >= self.config.min_observations && !s.seen_from_under)
            .filter_map(|s| s.model.as_ref())
            .filter(|m| m.step_height_m <= self.config.max_riser_m)
            .collect()
    }

    fn refit(&mut self, index: usize) {
        let config = self.config.clone();
        let s = &mut self.stairways[index];
        s.since_refit = 0;
        if config.prune_after_observations > 0 {
            s.grid.prune(u32::try_from(config.prune_after_observations).unwrap_or(u32::MAX));
        }
        let fitted = fit_model(&s.grid, s.floors(config.min_edge_height_m), &config, s.id as u64);
        let Some(mut model) = fitted else { return };
        // A refit that holds too few edges for a lattice (two, whose difference has no error
        // estimate) and is off the lattice fit before it by more than the quarter step by which
        // the lattice drops an edge does not replace it: its two edges are not neighbours (one
        // between them pruned, or hidden from a camera riding the flight).
        let off_lattice = |m: &StairwayModel| {
            (model.step_height_m - m.step_height_m).abs() > m.step_height_m / 4.0
                || (model.step_depth_m - m.step_depth_m).abs() > m.step_depth_m / 4.0
        };
        if let Some(kept) = s.model.as_mut().filter(|m| {
            m.estimate == StepEstimate::Lattice && model.estimate == StepEstimate::Differences && off_lattice(m)
        }) {
            kept.observations = s.observations;
            return;
        }
        model.seen = s.extent.seen(&model);
        model.seen_from = s.seen_from(config.min_edge_height_m);
        let whole = (model.seen.sides == 2 && u64::from(s.extent.whole_frames) >= MIN_WIDTH_OBSERVATIONS)
            .then(|| s.extent.whole.mode_width())
            .flatten()
            .map(|w| (w, WidthSource::WholeEdges));
        // Lengths of which fewer agree come from frames that each saw the edge cut by its own
        // amount: the aggregate's widest edges bound the width better.
        let any = s.lengths.mode_agreed_by(MIN_WIDTH_OBSERVATIONS).map(|w| (w, WidthSource::EdgeLengths));
        let sides_seen = model.seen.sides;
        if let Some(((w, se), source)) = whole.or(any) {
            model.size_m.width = w;
            model.std_error.width_m = se;
            model.width_source = source;
        }
        // Both sides count only where edges seen whole give the width: with
        // fewer of them the width is the lower bound that one side promises.
        if model.width_source != WidthSource::WholeEdges {
            model.seen.sides = model.seen.sides.min(1);
        }
        // Where a side was not seen, the aggregate's widest edges, each cut by its own amount,
        // bound the width from below; their spread is not the bound's error, which is one
        // edge's extent's: a voxel.
        if sides_seen < 2 && model.width_source == WidthSource::Aggregate {
            model.std_error.width_m = config.voxel_m;
        }
        s.seen_from_under = s.stands.mostly_under(&model);
        model.id = s.id;
        model.observations = s.observations;
        s.history.push(model.parameters());
        let n = config.converge_refits.max(1);
        // Only the last n refits are ever read: the history keeps no more.
        let excess = s.history.len().saturating_sub(n);
        s.history.drain(..excess);
        let recent = &s.history[..];
        let spread = |value: fn(&Parameters) -> f64| {
            let (lo, hi) =
                recent.iter().map(value).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
            hi - lo
        };
        model.converged = recent.len() >= n
            && spread(|p| p.step_height_m) <= config.converge_step_m
            && spread(|p| p.step_depth_m) <= config.converge_step_m
            && spread(|p| p.width_m) <= config.converge_width_m
            && spread(|p| p.pitch_deg) <= config.converge_pitch_deg;
        s.model = Some(model);
    }

    /// Merges stairways whose models lie within the join distance of each other.
    fn merge_overlapping(&mut self) {
        loop {
            let mut pair = None;
            'search: for i in 0..self.stairways.len() {
                for j in i + 1..self.stairways.len() {
                    let (a, b) = (&self.stairways[i], &self.stairways[j]);
                    let (Some(ma), Some(mb)) = (&a.model, &b.model) else { continue };
                    let (ca, cb) = (a.tracked_centroid(), b.tracked_centroid());
                    // One flight seen from both ends: each model over the other's
                    // part, rising the same way.
                    let same_way = (ma.yaw_rad - mb.yaw_rad).cos() > 20f64.to_radians().cos();
                    let over = same_way && (ma.over_flight(&cb) || mb.over_flight(&ca));
                    if (ca - cb).norm() <= self.config.join_distance_m || over {
                        pair = Some((i, j));
                        break 'search;
                    }
                }
            }
            let Some((i, j)) = pair else { return };
            let absorbed = self.stairways.remove(j);
            let keep = &mut self.stairways[i];
            keep.grid.absorb(&absorbed.grid);
            keep.observations += absorbed.observations;
            keep.centroid_sum += absorbed.centroid_sum;
            keep.floor_sum += absorbed.floor_sum;
            keep.head_sum += absorbed.head_sum;
            keep.feet.absorb(&absorbed.feet);
            keep.heads.absorb(&absorbed.heads);
            keep.above += absorbed.above;
            keep.stands.absorb(&absorbed.stands);
            keep.lengths.absorb(&absorbed.lengths);
            keep.extent.absorb(&absorbed.extent);
            keep.history.clear();
            self.refit(i);
        }
    }
}

/// An observation's edge points in the map. Seen from below, a crease's
/// points move up by one rise onto the nosing that stands over it (the
/// crease at a tread's back lies under the next nosing, behind it by the
/// overhang), so that the aggregate holds one lattice: mixed with the
/// creases as they are, it holds a second one a rise lower, which the
/// model's front picking and the registration read as edges a step back.
/// Only a frame whose edges rise evenly ([`even_rise`]), by the
/// stairway's model's rise (`model_rise`) where it has one, places its
/// creases: among stray lines (a foot on a step, a shadow's edge) a
/// concave line is not known to be a tread's back. A crease lower than
/// `lift_above` (the first riser's foot, on the floor) stays where it is:
/// the model leaves out what lies on the floor, and the foot's line often
/// runs along the floor before it, where a lift would put a nosing. Seen
/// from above, every point stays where it is: the concave edge there is
/// the first riser's foot, the floor below, which the count down uses.
fn points_in_map(
    observation: &EdgeObservation,
    map_from_camera: &Isometry3<f64>,
    (from_above, lift_above): (bool, f64),
    model_rise: Option<f64>,
) -> Vec<Point3<f64>> {
    let up = map_from_camera.inverse_transform_vector(&Vector3::z());
    let creases = !from_above && observation.lines.iter().any(|l| l.is_crease());
    let model_rise = model_rise.filter(|r| r.is_finite() && *r > 0.0);
    let rise = creases.then(|| even_rise(observation, &up, model_rise));
    let mut points = Vec::with_capacity(observation.points_in_camera.len());
    for (line, on_line) in observation.points_of() {
        let lift = match (line, rise.flatten()) {
            (Some(l), Some(rise)) if l.is_crease() && (map_from_camera * l.ends_in_camera[0]).z >= lift_above => {
                up * rise
            }
            _ => Vector3::zeros(),
        };
        points.extend(on_line.iter().map(|p| map_from_camera * (p + lift)));
    }
    points
}

/// The rise between a frame's edges (midpoints, along `up`) where they rise
/// evenly. Against the model's rise `known`, each rise between adjacent
/// edges counts where it lies within a quarter of one to three of it (an
/// edge or two missed); with none known, where it lies within a quarter of
/// the median rise, and at least three must. Two thirds of the rises must
/// count, and one must be a single rise. A frame with stray lines (a foot on a step, a shadow's edge)
/// among few edges has none.
fn even_rise(observation: &EdgeObservation, up: &Vector3<f64>, known: Option<f64>) -> Option<f64> {
    let mut heights: Vec<f64> = observation
        .lines
        .iter()
        .map(|l| nalgebra::center(&l.ends_in_camera[0], &l.ends_in_camera[1]).coords.dot(up))
        .collect();
    heights.sort_unstable_by(f64::total_cmp);
    let mut rises: Vec<f64> = heights.windows(2).map(|w| w[1] - w[0]).collect();
    rises.sort_unstable_by(f64::total_cmp);
    let (rise, multiples, fewest) = match known {
        Some(rise) => (rise, 3.0, 2),
        None => (*rises.get(rises.len() / 2)?, 1.0, 3),
    };
    let near = |r: f64, k: f64| (r - k * rise).abs() <= rise / 4.0;
    let even = rises.iter().filter(|&&r| near(r, (r / rise).round().clamp(1.0, multiples))).count();
    let once = rises.iter().any(|&r| near(r, 1.0));
    (rise > 0.0 && once && even >= fewest && 3 * even >= 2 * rises.len()).then_some(rise)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::{extent::EndSeen, EdgeLine, Segment};

    /// Two nosings and, above them, the creases at the backs of the third
    /// and fourth treads, of a flight rising along x (rise `h`, run `d`)
    /// from a first nosing at the origin, seen with the map's axes; each
    /// line 100 points across 1 m.
    fn nosings_then_creases(h: f64, d: f64) -> EdgeObservation {
        // (ahead, up, convexity): nosing k at ((k - 1) d, k h); crease k at ((k - 1) d, (k - 1) h).
        let edges = [(0.0, h, 0.9), (d, 2.0 * h, 0.8), (3.0 * d, 3.0 * h, -0.7), (4.0 * d, 4.0 * h, -0.9)];
        let mut points = Vec::new();
        let mut lines = Vec::new();
        for (x, z, convexity) in edges {
            let along = |t: f64| Point3::new(x, t - 0.5, z);
            points.extend((0..100).map(|i| along(f64::from(i) / 99.0)));
            lines.push(EdgeLine {
                image: Segment::default(),
                ends_in_camera: [along(0.0), along(1.0)],
                support: 100,
                ends_seen: [EndSeen::Cut; 2],
                convexity,
            });
        }
        EdgeObservation { lines, ..super::super::tests::of_points(points) }
    }

    #[test]
    fn a_crease_seen_from_below_moves_onto_the_nosing_over_it() {
        let (h, d) = (0.17, 0.28);
        let observation = nosings_then_creases(h, d);
        let pose = Isometry3::identity();
        // On the nosings' lattice: height (1 + ahead / d) rises.
        let off_lattice = |p: &Point3<f64>| (p.z - h * (1.0 + p.x / d)).abs();
        let lifted = points_in_map(&observation, &pose, (false, 0.05), None);
        assert_eq!(lifted.len(), 400);
        assert!(lifted.iter().all(|p| off_lattice(p) < 1e-9), "every point on the nosings' lattice");
        // Taken as they are, the creases lie a rise below it; from above nothing moves.
        let raw = points_in_map(&observation, &pose, (true, 0.05), None);
        assert_eq!(raw, observation.points_in_camera);
        assert!(raw[200..].iter().all(|p| (off_lattice(p) - h).abs() < 1e-9));
        // A line read as neither stays: a nosing.
        let mut unsure = observation.clone();
        unsure.lines[2].convexity = -0.1;
        let kept = points_in_map(&unsure, &pose, (false, 0.05), None);
        assert!((off_lattice(&kept[200]) - h).abs() < 1e-9 && off_lattice(&kept[300]) < 1e-9);
        // A crease under the floor's band stays (here the band is put over the lower one).
        let floor = points_in_map(&observation, &pose, (false, 3.5 * h), None);
        assert!((off_lattice(&floor[250]) - h).abs() < 1e-9 && off_lattice(&floor[350]) < 1e-9);
        // The model's rise comes first; a frame with uneven rises moves nothing.
        let by_model = points_in_map(&observation, &pose, (false, 0.05), Some(0.16));
        assert!((by_model[300].z - (observation.points_in_camera[300].z + 0.16)).abs() < 1e-9);
        let mut uneven = observation.clone();
        for p in &mut uneven.points_in_camera[100..200] {
            p.z -= 0.12;
        }
        uneven.lines[1].ends_in_camera.iter_mut().for_each(|p| p.z -= 0.12);
        assert_eq!(even_rise(&uneven, &Vector3::z(), None), None);
        assert_eq!(even_rise(&observation, &Vector3::z(), Some(h / 2.0)), None, "a rise the model does not have");
        assert_eq!(points_in_map(&uneven, &pose, (false, 0.05), Some(0.17)), uneven.points_in_camera);
    }
}
