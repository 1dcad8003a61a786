//! Stairway mapping plugin: the algorithm side of Stairway.
//!
//! A ground robot's mapping stack feeds this crate depth frames with their
//! camera intrinsics and camera poses; the crate finds ascending stairways
//! (Delmerico et al., ICRA 2013, Algorithm 1), models each one as an inclined
//! plane in a bounding box with its steps (Algorithm 2), and anchors it in the
//! robot's map as a portal between floors. It knows nothing of middleware,
//! files or clocks: the application owns those.
//!
//! ```
//! use stairway_plugin::{DepthImage, PinholeCamera};
//!
//! let camera = PinholeCamera::kinect_v1();
//! let depth = DepthImage::from_fn(camera.width, camera.height, |_, _| 2.0);
//! assert_eq!(depth.valid_count(), 640 * 480);
//! ```

pub mod angle;
pub mod camera;
pub mod depth;
pub mod detect;

pub use camera::{CameraError, PinholeCamera};
pub use depth::{DepthError, DepthImage};
pub use detect::{DetectorConfig, EdgeObservation, Rejection, StairEdgeDetector};
pub mod map;
pub mod mapper;
pub mod model;
pub mod simd;

/// Serde helper: a float that JSON wrote as `null` (JSON has no NaN, and
/// serde_json writes NaN and infinities as `null`) reads back as NaN, so
/// what Stairway writes it can read. Use with
/// `#[serde(deserialize_with = "stairway_plugin::nan_if_null")]`.
pub fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

pub use map::{
    AlignConfig, CellIndex, Correction, ElevationConfig, ElevationMap, GridGeometry, Occupancy, OccupancyGrid,
    OctreeConfig, OctreeMap, Portal, WallField, WallScan,
};
pub use mapper::{detect_frame, FrameOutcome, MapperConfig, MapperError, MapperSnapshot, StairwayMapper};
pub use model::{
    BoxSize, ModelConfig, Parameters, Seen, SeenFrom, StairwayModel, StairwayTracker, StdErrors, TrackerState,
};
pub use octomap_sys::{self as octomap, OccupancyTree};
pub use simd::SimdPath;
