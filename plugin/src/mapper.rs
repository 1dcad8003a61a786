//! The plugin as one object: feed it depth frames with their camera poses;
//! read the stairways, the floors, the maps and the portals.
//!
//! Per frame: Algorithm 1 on the depth image, the observation to the
//! tracker (Algorithm 2 every k observations), and the frame into the
//! elevation grid. The octree, whose ray casting costs about 30 ms a frame,
//! takes a frame only when the camera has moved `octree_min_motion_m` or
//! turned `octree_min_turn_deg` since the last one it took: a map needs new
//! viewpoints, not every frame of the same one (at 0.5 m/s, two frames a
//! second; a place 4.5 m ahead is still cast into from about 18 of them
//! before it is reached). The floor under the camera is estimated from
//! the elevation grid around it (the most common height below the camera);
//! floors are the levels those estimates cluster at.

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::PinholeCamera;
use crate::depth::DepthImage;
use crate::detect::{DetectError, DetectorConfig, EdgeObservation, StairEdgeDetector};
use crate::map::floor;
use crate::map::octree::{bands, keep_supported_floor};
use crate::map::{
    ElevationConfig, ElevationMap, GridGeometry, Occupancy, OccupancyGrid, OctreeConfig, OctreeMap, Portal,
};
use crate::model::{ModelConfig, ModelConfigError, StairwayModel, StairwayTracker, TrackerState};
use octomap_sys::OccupancyTree;

/// Everything the mapper is tuned by. Unknown keys are an error.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapperConfig {
    /// The detector (Algorithm 1).
    pub detector: DetectorConfig,
    /// The tracker and modeler (Algorithm 2).
    pub model: ModelConfig,
    /// The octree.
    pub octree: OctreeConfig,
    /// The elevation grid.
    pub elevation: ElevationConfig,
    /// The rest.
    pub schedule: Schedule,
}

/// How often each part runs, and the map's size.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Schedule {
    /// The octree takes a frame when the camera moved this far since the last it took \[m\]. Default `0.25`.
    pub octree_min_motion_m: f64,
    /// ... or turned this far \[deg\]. Default `10`.
    pub octree_min_turn_deg: f64,
    /// Side of the square elevation grid, centred on the first pose \[m\]. Default `60`.
    pub elevation_size_m: f64,
    /// Elevation grid cell \[m\]. Default `0.05`.
    pub elevation_resolution_m: f64,
    /// Floors closer than this are one floor \[m\]. Default `0.25`.
    pub floor_merge_m: f64,
    /// Frames a floor level needs to count. Default `10`.
    pub floor_min_frames: usize,
    /// The floor grids take the floor as seen within this radius of where
    /// the camera stood over it \[m\]: no camera sees the floor under its
    /// own robot. Default `0.15`, inside the smallest profile's footprint
    /// (the humanoid's 0.28 m width). Farther out, up to where the camera's
    /// view meets the floor (at most 2 m), so is a cell whose space above
    /// was seen free: a robot that starts or arrives there has not seen it.
    pub stood_radius_m: f64,
}

impl Default for Schedule {
    fn default() -> Self {
        Self {
            octree_min_motion_m: 0.25,
            octree_min_turn_deg: 10.0,
            elevation_size_m: 60.0,
            elevation_resolution_m: 0.05,
            floor_merge_m: 0.25,
            floor_min_frames: 10,
            stood_radius_m: 0.15,
        }
    }
}

/// A frame or a config the mapper refuses.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MapperError {
    /// The detector refused the frame or its config.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// The modeler's config is out of range.
    #[error(transparent)]
    Model(#[from] ModelConfigError),
    /// OctoMap refused a call.
    #[error(transparent)]
    Octree(#[from] octomap_sys::OctomapError),
    /// A pose that is not a rigid transform of finite numbers.
    #[error("camera pose is not finite")]
    Pose,
    /// A schedule value out of range.
    #[error("schedule: {0}")]
    Schedule(String),
    /// A frame with no valid depth reading (all zero, NaN, negative or infinite).
    #[error("no valid depth reading in the frame")]
    NoDepth,
    /// A stored state that cannot be restored.
    #[error("snapshot: {0}")]
    Restore(String),
}

/// What a mapper keeps across restarts: the stairways with their
/// aggregates, the floors, the counts, and the octree as OctoMap's binary
/// (`.bt`) bytes (occupied and free; log-odds restart from the clamps).
/// The elevation grid is not kept: it refills in a few frames.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MapperSnapshot {
    /// Stairways and aggregates.
    pub tracker: TrackerState,
    /// Floor candidates: (sum of heights \[m\], frames).
    pub levels: Vec<(f64, usize)>,
    /// Frames fed.
    pub frames: usize,
    /// Frames with a detection.
    pub detections: usize,
    /// Frames the octree took.
    pub octree_frames: usize,
    /// Where the camera stood: its position, the floor's level, and the
    /// radius of the floor it could not see around it there \[m\].
    #[serde(default)]
    pub stood_m: Vec<[f64; 4]>,
    /// The octree, `.bt` bytes (not in the JSON: stored beside it).
    #[serde(skip)]
    pub octree_bt: Vec<u8>,
}

/// What one frame gave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameOutcome {
    /// Whether Algorithm 1 found a stairway in it.
    pub detected: bool,
    /// The floor height estimated under the camera \[m\], once known.
    pub floor_z: Option<f64>,
}

#[derive(Clone, Debug)]
struct Level {
    sum: f64,
    frames: usize,
}

/// Detector, tracker, modeler and maps, fed frame by frame.
pub struct StairwayMapper {
    config: MapperConfig,
    detector: StairEdgeDetector,
    tracker: StairwayTracker,
    octree: OctreeMap,
    elevation: Option<ElevationMap>,
    levels: Vec<Level>,
    frames: usize,
    detections: usize,
    last_octree_pose: Option<Isometry3<f64>>,
    octree_frames: usize,
    stood_m: Vec<[f64; 4]>,
    floor_hold: floor::FloorHold,
}

/// The stair edges of one frame for [`StairwayMapper::feed_detected`]:
/// the frame checked as the mapper checks it, gravity from the pose.
pub fn detect_frame(
    detector: &mut StairEdgeDetector,
    depth: &DepthImage,
    camera: &PinholeCamera,
    map_from_camera: &Isometry3<f64>,
) -> Result<Option<EdgeObservation>, MapperError> {
    check_frame(depth, camera, map_from_camera)?;
    detect_checked(detector, depth, camera, map_from_camera)
}

/// [`detect_frame`] of a frame [`check_frame`] passed.
fn detect_checked(
    detector: &mut StairEdgeDetector,
    depth: &DepthImage,
    camera: &PinholeCamera,
    map_from_camera: &Isometry3<f64>,
) -> Result<Option<EdgeObservation>, MapperError> {
    let up = map_from_camera.rotation.inverse() * Vector3::z();
    Ok(detector.detect(depth, camera, Some(up))?)
}

/// A pose of finite numbers, at least one depth reading, and an image that fits the camera.
fn check_frame(
    depth: &DepthImage,
    camera: &PinholeCamera,
    map_from_camera: &Isometry3<f64>,
) -> Result<(), MapperError> {
    let finite =
        map_from_camera.translation.vector.iter().chain(map_from_camera.rotation.coords.iter()).all(|v| v.is_finite());
    if !finite {
        return Err(MapperError::Pose);
    }
    // The first reading ends the search.
    if !depth.data().iter().any(|&z| crate::depth::is_valid(z)) {
        return Err(MapperError::NoDepth);
    }
    Ok(crate::detect::check_fit(depth, camera)?)
}

impl StairwayMapper {
    /// A mapper with nothing seen yet.
    pub fn new(config: MapperConfig) -> Result<Self, MapperError> {
        let s = &config.schedule;
        let motion_ok = s.octree_min_motion_m >= 0.0 && s.octree_min_turn_deg >= 0.0;
        if !(motion_ok && s.elevation_size_m > 0.0 && s.elevation_size_m <= 1000.0) {
            return Err(MapperError::Schedule(
                "octree_min_motion_m and octree_min_turn_deg must be at least 0, elevation_size_m in (0, 1000]".into(),
            ));
        }
        if !(s.elevation_resolution_m >= 0.01 && s.elevation_resolution_m <= 1.0) {
            return Err(MapperError::Schedule("elevation_resolution_m must lie in [0.01, 1]".into()));
        }
        if !(0.0..=2.0).contains(&s.stood_radius_m) {
            return Err(MapperError::Schedule("stood_radius_m must lie in [0, 2]".into()));
        }
        Ok(Self {
            detector: StairEdgeDetector::new(config.detector.clone())?,
            tracker: StairwayTracker::new(config.model.clone())?,
            octree: OctreeMap::new(config.octree.clone())?,
            elevation: None,
            levels: Vec::new(),
            frames: 0,
            detections: 0,
            last_octree_pose: None,
            octree_frames: 0,
            stood_m: Vec::new(),
            floor_hold: floor::FloorHold::default(),
            config,
        })
    }

    /// Feeds one depth frame with its camera pose (`map_from_camera`,
    /// optical frame). A frame that does not fit the camera, or a pose
    /// that is not finite, is an error and changes nothing.
    pub fn feed(
        &mut self,
        depth: &DepthImage,
        camera: &PinholeCamera,
        map_from_camera: &Isometry3<f64>,
    ) -> Result<FrameOutcome, MapperError> {
        check_frame(depth, camera, map_from_camera)?;
        let observation = detect_checked(&mut self.detector, depth, camera, map_from_camera)?;
        self.update(depth, camera, map_from_camera, observation)
    }

    /// [`StairwayMapper::feed`] with the frame's detection already made by
    /// [`detect_frame`], with a detector of this mapper's config (so that
    /// a caller can run the detector on another thread, ahead of the maps).
    pub fn feed_detected(
        &mut self,
        depth: &DepthImage,
        camera: &PinholeCamera,
        map_from_camera: &Isometry3<f64>,
        observation: Option<EdgeObservation>,
    ) -> Result<FrameOutcome, MapperError> {
        check_frame(depth, camera, map_from_camera)?;
        self.update(depth, camera, map_from_camera, observation)
    }

    /// The maps, the floors and the tracker, from a frame [`check_frame`] passed and its detection.
    fn update(
        &mut self,
        depth: &DepthImage,
        camera: &PinholeCamera,
        map_from_camera: &Isometry3<f64>,
        observation: Option<EdgeObservation>,
    ) -> Result<FrameOutcome, MapperError> {
        let elevation = self.elevation.get_or_insert_with(|| {
            let c = map_from_camera.translation.vector;
            let half = self.config.schedule.elevation_size_m / 2.0;
            let g = GridGeometry::covering(
                [c.x - half, c.y - half, c.x + half, c.y + half],
                self.config.schedule.elevation_resolution_m,
            );
            ElevationMap::new(g, self.config.elevation.clone())
        });
        elevation.fuse(depth, camera, map_from_camera);
        let moved = self.last_octree_pose.is_none_or(|last| {
            let d = last.inverse() * map_from_camera;
            let s = &self.config.schedule;
            d.translation.vector.norm() >= s.octree_min_motion_m
                || d.rotation.angle().to_degrees() >= s.octree_min_turn_deg
        });
        if moved {
            self.octree.insert_depth(depth, camera, map_from_camera)?;
            self.last_octree_pose = Some(*map_from_camera);
            self.octree_frames += 1;
        }
        self.frames += 1;
        let floor_z = self.floor_under(map_from_camera);
        let t = map_from_camera.translation.vector;
        // On a flight, the treads under the camera are no floor.
        if let Some(z) = floor_z.filter(|_| !self.on_a_flight([t.x, t.y])) {
            self.add_level(z);
            self.add_stood([t.x, t.y, z, blind_radius_m(camera, map_from_camera, z)]);
        }
        let detected = observation.is_some();
        if let (Some(o), Some(z)) = (observation, floor_z) {
            self.detections += 1;
            self.tracker.observe(&o, map_from_camera, z);
        }
        Ok(FrameOutcome { detected, floor_z })
    }

    /// The floor under the camera: the level of the elevation map around it
    /// that the robot stands on ([`floor::FloorHold`]).
    fn floor_under(&mut self, map_from_camera: &Isometry3<f64>) -> Option<f64> {
        let c = map_from_camera.translation.vector;
        let levels = floor::levels_around(self.elevation.as_ref()?, [c.x, c.y, c.z]);
        self.floor_hold.choose(&levels, c.z, self.config.schedule.floor_merge_m)
    }

    /// Whether `xy` lies over a modelled flight, between its foot and its head.
    fn on_a_flight(&self, xy: [f64; 2]) -> bool {
        self.tracker.stairways().into_iter().any(|m| Portal::from_model(m, None, None).covers(xy))
    }

    /// Records where the camera stood, once per `stood_radius_m` moved.
    fn add_stood(&mut self, p: [f64; 4]) {
        let (r, merge) = (self.config.schedule.stood_radius_m, self.config.schedule.floor_merge_m);
        let near = |q: &[f64; 4]| (q[0] - p[0]).hypot(q[1] - p[1]) < r && (q[2] - p[2]).abs() < merge;
        // The last few are where a moving robot was a moment ago.
        if !self.stood_m.iter().rev().take(8).any(near) {
            self.stood_m.push(p);
        }
    }

    /// Marks free the unknown cells of `grid` within `stood_radius_m` of
    /// where the camera stood over its floor, and the cells of
    /// `floor_unseen` (free above, the floor under them not seen) within the
    /// floor the camera could not see around it there: the robot stood on
    /// that floor, and looked over the space above it.
    fn mark_stood_on(&self, grid: &mut OccupancyGrid, floor_unseen: &[bool]) {
        let g = grid.geometry;
        let (merge, z) = (self.config.schedule.floor_merge_m, grid.elevation_m);
        for p in self.stood_m.iter().filter(|p| (p[2] - z).abs() < merge) {
            let r = self.config.schedule.stood_radius_m.max(p[3]);
            for (cell, d) in g.cells_within([p[0], p[1]], r) {
                let stood = d <= self.config.schedule.stood_radius_m;
                let hidden = d <= p[3] && floor_unseen[g.index(cell)];
                if (stood || hidden) && grid.get(cell) == Occupancy::Unknown {
                    grid.set(cell, Occupancy::Free);
                }
            }
        }
    }

    fn add_level(&mut self, z: f64) {
        let merge = self.config.schedule.floor_merge_m;
        match self.levels.iter_mut().find(|l| (l.sum / l.frames as f64 - z).abs() < merge) {
            Some(l) => {
                l.sum += z;
                l.frames += 1;
            }
            None => self.levels.push(Level { sum: z, frames: 1 }),
        }
    }

    /// Everything to keep across a restart.
    pub fn snapshot(&self) -> Result<MapperSnapshot, MapperError> {
        Ok(MapperSnapshot {
            tracker: self.tracker.state(),
            levels: self.levels.iter().map(|l| (l.sum, l.frames)).collect(),
            frames: self.frames,
            detections: self.detections,
            octree_frames: self.octree_frames,
            stood_m: self.stood_m.clone(),
            octree_bt: self.octree.tree().to_bt_bytes()?,
        })
    }

    /// A mapper with `config` that carries on from `snapshot`.
    pub fn restore(config: MapperConfig, snapshot: MapperSnapshot) -> Result<Self, MapperError> {
        let mut mapper = Self::new(config)?;
        mapper.tracker =
            StairwayTracker::restore(mapper.config.model.clone(), snapshot.tracker).map_err(MapperError::Restore)?;
        if snapshot.levels.iter().any(|(sum, n)| !sum.is_finite() || *n == 0) {
            return Err(MapperError::Restore("a floor candidate is not finite or has no frames".into()));
        }
        mapper.levels = snapshot.levels.into_iter().map(|(sum, frames)| Level { sum, frames }).collect();
        (mapper.frames, mapper.detections, mapper.octree_frames) =
            (snapshot.frames, snapshot.detections, snapshot.octree_frames);
        if snapshot.stood_m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(MapperError::Restore("a position stood on is not finite".into()));
        }
        mapper.stood_m = snapshot.stood_m;
        if !snapshot.octree_bt.is_empty() {
            let mut tree = OccupancyTree::from_bt_bytes(&snapshot.octree_bt)?;
            if (tree.resolution_m() - mapper.config.octree.resolution_m).abs() > 1e-9 {
                return Err(MapperError::Restore(format!(
                    "the stored octree is at {} m, the config says {} m",
                    tree.resolution_m(),
                    mapper.config.octree.resolution_m
                )));
            }
            tree.set_sensor_model(&mapper.octree.tree().sensor_model())?;
            mapper.octree = OctreeMap::from_tree(tree, mapper.config.octree.clone());
        }
        Ok(mapper)
    }

    /// Refits every stairway on all it has (call at the end of a run).
    pub fn finish(&mut self) {
        self.tracker.refit_all();
    }

    /// Frames fed and frames with a detection.
    pub fn counts(&self) -> (usize, usize) {
        (self.frames, self.detections)
    }

    /// Frames the octree took.
    pub fn octree_frames(&self) -> usize {
        self.octree_frames
    }

    /// The reported stairway models.
    pub fn stairways(&self) -> Vec<&StairwayModel> {
        self.tracker.stairways()
    }

    /// The floors' elevations, lowest first \[m\].
    pub fn floors(&self) -> Vec<f64> {
        let min = self.config.schedule.floor_min_frames;
        let mut out: Vec<f64> =
            self.levels.iter().filter(|l| l.frames >= min).map(|l| l.sum / l.frames as f64).collect();
        out.sort_by(f64::total_cmp);
        out
    }

    /// Each stairway as a portal: its foot on the floor nearest its bottom,
    /// its head on the floor nearest its top, either on an unexplored floor
    /// when no mapped floor lies within `floor_merge_m` of it (a flight
    /// seen from its head has its foot there until the floor below is mapped). A flight
    /// seen only part of the way up (the camera at its foot rarely sees
    /// the top steps past the ceiling) is carried on at its pitch to the
    /// next floor above, when that floor is mapped where the flight would
    /// arrive; its head is then where the flight meets that floor.
    pub fn portals(&self) -> Vec<Portal> {
        let floors = self.floors();
        let merge = self.config.schedule.floor_merge_m;
        let nearest = |z: f64| {
            floors
                .iter()
                .enumerate()
                .min_by(|a, b| (a.1 - z).abs().total_cmp(&(b.1 - z).abs()))
                .filter(|(_, f)| (*f - z).abs() < merge)
                .map(|(i, _)| i)
        };
        let mut portals: Vec<Portal> = self
            .stairways()
            .into_iter()
            .filter_map(|m| {
                let bottom = nearest(m.bottom_m[2]);
                let top = nearest(m.top_m[2]).filter(|&t| bottom.is_none_or(|b| t > b)).map(|t| (t, m.top_m));
                let top = top.or_else(|| bottom.and_then(|b| self.carried_on(m, &floors, b)));
                // A flight with neither end on a mapped floor is anchored nowhere yet.
                if bottom.is_none() && top.is_none() {
                    return None;
                }
                let mut portal = Portal::from_model(m, bottom, top.map(|t| t.0));
                if let Some((_, head)) = top {
                    portal.top_m = head;
                }
                Some(portal)
            })
            .collect();
        join_landings(&mut portals);
        portals
    }

    /// The first floor above a partly seen flight, and where the flight,
    /// carried on at its pitch, meets it: the first point at most 2 m on
    /// (a landing part-way lengthens a flight) where the octree knows the
    /// space half a metre above that floor; `None` when it knows none.
    fn carried_on(&self, m: &StairwayModel, floors: &[f64], bottom: usize) -> Option<(usize, [f64; 3])> {
        let (j, &z) = floors.iter().enumerate().find(|(j, z)| *j > bottom && **z > m.top_m[2])?;
        let slope = m.pitch_deg.to_radians().tan();
        if slope.is_nan() || slope <= 0.05 {
            return None;
        }
        let run = (z - m.bottom_m[2]) / slope;
        let (c, s) = (m.yaw_rad.cos(), m.yaw_rad.sin());
        let tree = self.octree.tree();
        (0..=20).map(|k| run + 0.1 * f64::from(k)).find_map(|along| {
            let beyond = [m.bottom_m[0] + (along + 0.3) * c, m.bottom_m[1] + (along + 0.3) * s, z + 0.5];
            let known = tree.query(beyond).0 != octomap_sys::Occupancy::Unknown;
            known.then_some((j, [m.bottom_m[0] + along * c, m.bottom_m[1] + along * s, z]))
        })
    }

    /// The tracker, with each stairway's aggregate of edge points.
    pub fn tracker(&self) -> &StairwayTracker {
        &self.tracker
    }

    /// The octree.
    pub fn octree(&self) -> &OctreeMap {
        &self.octree
    }

    /// The elevation grid, once a frame has been fed.
    pub fn elevation(&self) -> Option<&ElevationMap> {
        self.elevation.as_ref()
    }

    /// A 2D occupancy grid per floor, from the octree (it holds every
    /// floor at once, where the 2.5D elevation grid holds one height per
    /// cell): occupied where an occupied leaf reaches into 0.1-1.0 m above
    /// the floor and free where only free leaves do, kept free where the
    /// floor's surface was seen, a drop where the space below its level was
    /// seen empty instead (see
    /// [`keep_supported_floor`]),
    /// and free where the robot stood; the cells under each flight are stairs.
    pub fn floor_grids(&self) -> Vec<OccupancyGrid> {
        let portals = self.portals();
        let floors = self.floors();
        let slices: Vec<(f64, f64, f64)> = floors.iter().map(|&z| (z + 0.1, z + 1.0, z)).collect();
        let mut grids = bands(self.octree.tree(), &slices);
        for (i, grid) in grids.iter_mut().enumerate() {
            let floor_unseen = keep_supported_floor(self.octree.tree(), grid, self.config.octree.min_drop_m);
            self.mark_stood_on(grid, &floor_unseen);
            for p in portals.iter().filter(|p| p.bottom_floor == Some(i) || p.top_floor == Some(i)) {
                mark_flight(grid, p);
            }
        }
        grids
    }
}

/// Joins each flight to the one that carries it on past a landing
/// ([`Portal::continues_into`]): a flight with a landing part-way is often
/// modelled as two (one inclined plane fits neither whole), its landing
/// then a floor of its own, too small to drive across from the one
/// flight's head to the other's foot. The planner crosses it as one.
fn join_landings(portals: &mut Vec<Portal>) {
    let mut i = 0;
    while i < portals.len() {
        let Some(j) = (0..portals.len()).find(|&j| j != i && portals[i].continues_into(&portals[j])) else {
            i += 1;
            continue;
        };
        let upper = portals.remove(j);
        let lower = if j < i { i - 1 } else { i };
        portals[lower] = portals[lower].joined(&upper);
        i = lower;
    }
}

/// How far around the camera the floor at `floor_z` lies below its view
/// (the image's lowest row, straight ahead), at most 2 m \[m\].
fn blind_radius_m(camera: &PinholeCamera, map_from_camera: &Isometry3<f64>, floor_z: f64) -> f64 {
    const MOST_M: f64 = 2.0;
    let ray = map_from_camera.rotation * camera.ray(camera.cx, f64::from(camera.height.saturating_sub(1)));
    let down = (-ray.z).atan2(ray.x.hypot(ray.y));
    let height = map_from_camera.translation.z - floor_z;
    if down <= 0.0 || height <= 0.0 {
        return MOST_M;
    }
    (height / down.tan()).min(MOST_M)
}

/// Marks the cells under a portal's flight as stairs.
fn mark_flight(grid: &mut OccupancyGrid, p: &Portal) {
    let g = grid.geometry;
    for (i, cell) in grid.cells.iter_mut().enumerate() {
        if p.covers(g.center_of(g.cell_at(i))) {
            *cell = Occupancy::Stairs;
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;

    #[test]
    fn bad_frames_and_poses_change_nothing_and_never_panic() {
        let mut mapper = StairwayMapper::new(MapperConfig::default()).unwrap();
        let camera = PinholeCamera::kinect_v1();
        let level =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::from_euler_angles(-1.7, 0.0, 0.0));
        for value in [f32::NAN, 0.0, -1.0, f32::INFINITY, f32::NEG_INFINITY] {
            let depth = DepthImage::from_fn(640, 480, |_, _| value);
            assert!(matches!(mapper.feed(&depth, &camera, &level), Err(MapperError::NoDepth)), "{value}");
        }
        for value in [1e9, 0.001] {
            let depth = DepthImage::from_fn(640, 480, |_, _| value);
            let outcome = mapper.feed(&depth, &camera, &level).unwrap();
            assert!(!outcome.detected, "{value}");
        }
        let fine = DepthImage::from_fn(640, 480, |_, _| 2.0);
        let nan_pose = Isometry3::from_parts(Translation3::new(f64::NAN, 0.0, 0.0), UnitQuaternion::identity());
        assert!(matches!(mapper.feed(&fine, &camera, &nan_pose), Err(MapperError::Pose)));
        let small = DepthImage::from_fn(320, 240, |_, _| 2.0);
        assert!(mapper.feed(&small, &camera, &level).is_err(), "an image that does not fit the camera");
        assert!(mapper.stairways().is_empty() && mapper.portals().is_empty());
        assert_eq!(mapper.counts(), (2, 0));
    }

    #[test]
    fn a_bad_schedule_is_refused() {
        let mut config = MapperConfig::default();
        config.schedule.octree_min_motion_m = -1.0;
        assert!(StairwayMapper::new(config).is_err());
        let text = "[schedule]\noctree_min_motion_m = 0.5\nbogus = 1\n";
        assert!(toml::from_str::<MapperConfig>(text).is_err(), "unknown keys are refused");
    }
}
