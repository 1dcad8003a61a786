//! The ROS 2 messages Stairway reads and writes, as serde structs laid out
//! field for field like their `.msg` definitions, so that the `cdr` crate
//! (de)serialises them as ROS 2 does (XCDR1 with a 4-byte encapsulation
//! header, either endianness on reading, little-endian on writing).

use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

impl Time {
    /// Seconds as a float.
    pub fn seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// The time of `seconds` (non-negative, under 2^31 s).
    pub fn from_seconds(seconds: f64) -> Self {
        let sec = seconds.floor();
        Self { sec: sec as i32, nanosec: ((seconds - sec) * 1e9).round().min(999_999_999.0) as u32 }
    }

    /// Nanoseconds since the epoch.
    pub fn nanos(&self) -> u64 {
        (i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)).max(0) as u64
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame.
    pub frame_id: String,
}

/// `sensor_msgs/msg/Image`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Header.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`16UC1`, `32FC1`, ...).
    pub encoding: String,
    /// Whether multi-byte values are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// Pixels.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl Image {
    /// A depth image as `16UC1` in millimetres, little-endian, unpadded.
    pub fn depth_16uc1(header: Header, depth: &stairway_plugin::DepthImage) -> Self {
        let data = depth.to_u16(1000.0).iter().flat_map(|v| v.to_le_bytes()).collect();
        Self {
            header,
            height: depth.height(),
            width: depth.width(),
            encoding: "16UC1".to_owned(),
            is_bigendian: 0,
            step: depth.width() * 2,
            data,
        }
    }
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether to rectify.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Header.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// `plumb_bob`, `equidistant`, `rational_polynomial`, ...
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major.
    pub k: [f64; 9],
    /// Rectification rotation.
    pub r: [f64; 9],
    /// Projection matrix, row-major 3 x 4.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation \[m\].
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Header: the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// Transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `geometry_msgs/msg/Pose` (`Point` is three float64 as `Vector3`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position \[m\].
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Row-major 6 x 6 covariance.
    pub covariance: [[f64; 6]; 6],
}

/// `geometry_msgs/msg/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// Twist.
    pub twist: Twist,
    /// Row-major 6 x 6 covariance.
    pub covariance: [[f64; 6]; 6],
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Header: the odometry frame.
    pub header: Header,
    /// The body frame.
    pub child_frame_id: String,
    /// `header.frame_id` from `child_frame_id`.
    pub pose: PoseWithCovariance,
    /// Velocity.
    pub twist: TwistWithCovariance,
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRgba {
    /// Red, 0-1.
    pub r: f32,
    /// Green, 0-1.
    pub g: f32,
    /// Blue, 0-1.
    pub b: f32,
    /// Opacity, 0-1.
    pub a: f32,
}

/// `nav_msgs/msg/MapMetaData`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    /// When the map was made.
    pub map_load_time: Time,
    /// Cell size \[m\].
    pub resolution: f32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The pose of cell (0, 0)'s corner in the map frame.
    pub origin: Pose,
}

/// `nav_msgs/msg/OccupancyGrid`: row-major from the origin, -1 unknown,
/// 0-100 occupancy probability (or nav2's costmap values scaled to 0-100).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGridMsg {
    /// Header: the map frame.
    pub header: Header,
    /// Geometry.
    pub info: MapMetaData,
    /// Cells.
    pub data: Vec<i8>,
}

/// `sensor_msgs/msg/CompressedImage` (a marker's texture; Stairway leaves it empty).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Header.
    pub header: Header,
    /// `jpeg`, `png`, ...
    pub format: String,
    /// Bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// Name.
    pub filename: String,
    /// Bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker`, in the layout of ROS 2 Humble and
/// later (with the texture and mesh-file fields).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Header.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape ([`Marker::CUBE`], [`Marker::LINE_LIST`], ...).
    #[serde(rename = "type")]
    pub kind: i32,
    /// 0 add, 2 delete, 3 delete all.
    pub action: i32,
    /// Pose.
    pub pose: Pose,
    /// Size \[m\] (line width in x for lines).
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRgba,
    /// Lifetime (0: forever).
    pub lifetime: Duration,
    /// Whether it moves with its frame.
    pub frame_locked: bool,
    /// Points for lines and lists.
    pub points: Vec<Vector3>,
    /// Per-point colours.
    pub colors: Vec<ColorRgba>,
    /// Texture URI.
    pub texture_resource: String,
    /// Texture.
    pub texture: CompressedImage,
    /// Texture coordinates.
    pub uv_coordinates: Vec<UvCoordinate>,
    /// Text for [`Marker::TEXT_VIEW_FACING`].
    pub text: String,
    /// Mesh URI.
    pub mesh_resource: String,
    /// Mesh.
    pub mesh_file: MeshFile,
    /// Whether the mesh brings its own materials.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// A box.
    pub const CUBE: i32 = 1;
    /// Pairs of points, each a segment.
    pub const LINE_LIST: i32 = 5;
    /// A label that faces the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Adds or replaces.
    pub const ADD: i32 = 0;
    /// Deletes every marker of the namespace.
    pub const DELETE_ALL: i32 = 3;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// Markers.
    pub markers: Vec<Marker>,
}

/// A message that is not valid CDR of its type.
#[derive(Debug, thiserror::Error)]
#[error("{type_name}: not valid CDR ({source})")]
pub struct CdrError {
    /// The ROS type.
    pub type_name: &'static str,
    /// Why.
    #[source]
    pub source: cdr::Error,
}

/// Decodes a CDR message (with its encapsulation header) of a known type.
pub fn decode<T: serde::de::DeserializeOwned>(type_name: &'static str, bytes: &[u8]) -> Result<T, CdrError> {
    cdr::deserialize(bytes).map_err(|source| CdrError { type_name, source })
}

/// Encodes a message as little-endian CDR with its encapsulation header.
pub fn encode<T: Serialize>(type_name: &'static str, msg: &T) -> Result<Vec<u8>, CdrError> {
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite).map_err(|source| CdrError { type_name, source })
}

/// The ROS type names.
pub mod types {
    /// Depth images.
    pub const IMAGE: &str = "sensor_msgs/msg/Image";
    /// Intrinsics.
    pub const CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";
    /// Transforms.
    pub const TF: &str = "tf2_msgs/msg/TFMessage";
    /// Odometry.
    pub const ODOMETRY: &str = "nav_msgs/msg/Odometry";
    /// 2D maps and costmaps.
    pub const OCCUPANCY_GRID: &str = "nav_msgs/msg/OccupancyGrid";
    /// RViz markers.
    pub const MARKER_ARRAY: &str = "visualization_msgs/msg/MarkerArray";
}

const SEPARATOR: &str = "================================================================================\n";

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";

fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
    let mut out = main.to_owned();
    for (name, text) in deps {
        out.push_str(SEPARATOR);
        out.push_str(&format!("MSG: {name}\n{text}"));
    }
    out
}

/// The full `ros2msg` definition of a type (with its dependencies, as
/// rosbag2 writes them into MCAP schemas), for the types Stairway writes.
pub fn definition(type_name: &str) -> Option<String> {
    let header = [("std_msgs/Header", HEADER), ("builtin_interfaces/Time", TIME)];
    Some(match type_name {
        types::IMAGE => with_deps(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
            &header,
        ),
        types::CAMERA_INFO => with_deps(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
            &[header[0], header[1], ("sensor_msgs/RegionOfInterest", "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n")],
        ),
        types::TF => with_deps(
            "geometry_msgs/TransformStamped[] transforms\n",
            &[
                ("geometry_msgs/TransformStamped", "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"),
                header[0],
                header[1],
                ("geometry_msgs/Transform", "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"),
                ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
                ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
            ],
        ),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_round_trips_and_has_the_ros_layout() {
        let img = Image {
            header: Header { stamp: Time { sec: 5, nanosec: 7 }, frame_id: "cam".into() },
            height: 1,
            width: 2,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: 4,
            data: vec![1, 2, 3, 4],
        };
        let bytes = encode(types::IMAGE, &img).unwrap();
        // Encapsulation CDR_LE, sec, nanosec, "cam\0" (length 4), height, width, ...
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&bytes[4..12], &[5, 0, 0, 0, 7, 0, 0, 0]);
        assert_eq!(&bytes[12..20], &[4, 0, 0, 0, b'c', b'a', b'm', 0]);
        assert_eq!(decode::<Image>(types::IMAGE, &bytes).unwrap(), img);
        assert!(decode::<Image>(types::IMAGE, &bytes[..bytes.len() - 3]).is_err());
        assert!(decode::<Image>(types::IMAGE, b"garbage").is_err());
    }

    #[test]
    fn big_endian_messages_decode() {
        let t = TfMessage { transforms: vec![TransformStamped { child_frame_id: "b".into(), ..Default::default() }] };
        let be = cdr::serialize::<_, _, cdr::CdrBe>(&t, cdr::Infinite).unwrap();
        assert_eq!(decode::<TfMessage>(types::TF, &be).unwrap(), t);
    }
}
