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

impl CameraInfo {
    /// The `plumb_bob` camera info of an undistorted pinhole camera (K, R and P filled in).
    pub fn pinhole(header: Header, camera: &stairway_plugin::PinholeCamera) -> Self {
        let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
        Self {
            header,
            height: camera.height,
            width: camera.width,
            distortion_model: "plumb_bob".to_owned(),
            d: vec![0.0; 5],
            k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            ..Self::default()
        }
    }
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

impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x, y, z }
    }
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

impl From<nalgebra::UnitQuaternion<f64>> for Quaternion {
    fn from(q: nalgebra::UnitQuaternion<f64>) -> Self {
        Self { x: q.i, y: q.j, z: q.k, w: q.w }
    }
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
/// The types Stairway reads are first walked field by field, so that a
/// string or byte-array length past the message's end is refused before
/// anything is allocated (the `cdr` crate allocates and zeroes a declared
/// length before reading it: 4 GB for a garbage length).
pub fn decode<T: serde::de::DeserializeOwned>(type_name: &'static str, bytes: &[u8]) -> Result<T, CdrError> {
    if let Some(fields) = layout::of(type_name) {
        layout::check(fields, bytes).map_err(|m| CdrError { type_name, source: cdr::Error::Message(m) })?;
    }
    cdr::deserialize(bytes).map_err(|source| CdrError { type_name, source })
}

/// The CDR layouts of the messages Stairway reads, to check lengths.
mod layout {
    use super::types;

    /// A field.
    pub enum F {
        /// One byte (`uint8`, `bool`).
        U8,
        /// Four bytes (`int32`, `uint32`).
        U32,
        /// A string: u32 length, then the bytes.
        Str,
        /// A byte array: u32 length, then the bytes.
        Bytes,
        /// A `float64[]`.
        SeqF64,
        /// A `float64[N]`.
        ArrF64(usize),
        /// A sequence of structs.
        Seq(&'static [F]),
        /// A nested struct.
        Struct(&'static [F]),
    }

    const TIME: &[F] = &[F::U32, F::U32];
    const HEADER: &[F] = &[F::Struct(TIME), F::Str];
    const IMAGE: &[F] = &[F::Struct(HEADER), F::U32, F::U32, F::Str, F::U8, F::U32, F::Bytes];
    const ROI: &[F] = &[F::U32, F::U32, F::U32, F::U32, F::U8];
    const CAMERA_INFO: &[F] = &[
        F::Struct(HEADER),
        F::U32,
        F::U32,
        F::Str,
        F::SeqF64,
        F::ArrF64(9),
        F::ArrF64(9),
        F::ArrF64(12),
        F::U32,
        F::U32,
        F::Struct(ROI),
    ];
    const TRANSFORM_STAMPED: &[F] = &[F::Struct(HEADER), F::Str, F::ArrF64(7)];
    const TF: &[F] = &[F::Seq(TRANSFORM_STAMPED)];
    const ODOMETRY: &[F] = &[F::Struct(HEADER), F::Str, F::ArrF64(7), F::ArrF64(36), F::ArrF64(6), F::ArrF64(36)];

    /// The layout of `type_name`, if Stairway reads it.
    pub fn of(type_name: &str) -> Option<&'static [F]> {
        Some(match type_name {
            types::IMAGE => IMAGE,
            types::CAMERA_INFO => CAMERA_INFO,
            types::TF => TF,
            types::ODOMETRY => ODOMETRY,
            _ => return None,
        })
    }

    struct Walk<'a> {
        body: &'a [u8],
        pos: usize,
        big: bool,
    }

    impl Walk<'_> {
        fn align(&mut self, n: usize) {
            self.pos = self.pos.div_ceil(n) * n;
        }

        fn take(&mut self, n: usize) -> Result<&[u8], String> {
            let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len());
            let end =
                end.ok_or_else(|| format!("{n} bytes at offset {} run past its {} bytes", self.pos, self.body.len()))?;
            let out = &self.body[self.pos..end];
            self.pos = end;
            Ok(out)
        }

        fn u32(&mut self) -> Result<usize, String> {
            self.align(4);
            let b: [u8; 4] = self.take(4)?.try_into().map_err(|_| "cut short".to_owned())?;
            Ok((if self.big { u32::from_be_bytes(b) } else { u32::from_le_bytes(b) }) as usize)
        }

        fn fields(&mut self, fields: &[F]) -> Result<(), String> {
            for f in fields {
                match f {
                    F::U8 => drop(self.take(1)?),
                    F::U32 => drop(self.u32()?),
                    F::Str | F::Bytes => {
                        let n = self.u32()?;
                        self.take(n)?;
                    }
                    F::SeqF64 => {
                        let n = self.u32()?;
                        self.align(8);
                        self.take(n.checked_mul(8).ok_or("a float64[] too long")?)?;
                    }
                    F::ArrF64(n) => {
                        self.align(8);
                        self.take(n * 8)?;
                    }
                    F::Seq(inner) => {
                        let n = self.u32()?;
                        if n > self.body.len() - self.pos {
                            return Err(format!("{n} elements cannot fit in {} bytes", self.body.len() - self.pos));
                        }
                        for _ in 0..n {
                            self.fields(inner)?;
                        }
                    }
                    F::Struct(inner) => self.fields(inner)?,
                }
            }
            Ok(())
        }
    }

    /// Checks that every length in `bytes` (a CDR message with its
    /// encapsulation header) fits within it.
    pub fn check(fields: &[F], bytes: &[u8]) -> Result<(), String> {
        let (header, body) = bytes.split_at_checked(4).ok_or("shorter than its encapsulation header")?;
        let big = match header[1] {
            0 => true,
            1 => false,
            k => return Err(format!("encapsulation kind {k} is not CDR_BE or CDR_LE")),
        };
        Walk { body, pos: 0, big }.fields(fields)
    }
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

pub(crate) const TIME: &str = "int32 sec\nuint32 nanosec\n";
pub(crate) const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";

pub(crate) fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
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
        types::OCCUPANCY_GRID => with_deps(
            "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
            &[
                header[0],
                header[1],
                ("nav_msgs/MapMetaData", "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n"),
                POSE,
                POINT,
                QUATERNION,
            ],
        ),
        types::MARKER_ARRAY => with_deps(
            "Marker[] markers\n",
            &[
                ("visualization_msgs/Marker", MARKER),
                header[0],
                header[1],
                POSE,
                POINT,
                QUATERNION,
                ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
                ("std_msgs/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"),
                ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec\n"),
                ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data\n"),
                ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v\n"),
                ("visualization_msgs/MeshFile", "string filename\nuint8[] data\n"),
            ],
        ),
        _ => return None,
    })
}

const POSE: (&str, &str) = ("geometry_msgs/Pose", "Point position\nQuaternion orientation\n");
pub(crate) const POINT: (&str, &str) = ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n");
const QUATERNION: (&str, &str) = ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n");

/// `visualization_msgs/msg/Marker` as ROS 2 Jazzy defines it (its constants
/// left out: they are no fields, and neither the wire nor the hash sees them).
const MARKER: &str = "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\n\
bool mesh_use_embedded_materials\n";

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
    fn a_length_past_the_end_is_refused_before_anything_is_allocated() {
        let img = Image { encoding: "16UC1".into(), data: vec![0; 8], ..Image::default() };
        let mut bytes = encode(types::IMAGE, &img).unwrap();
        let at = bytes.len() - 12; // the data's length prefix
        bytes[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let started = std::time::Instant::now();
        let e = decode::<Image>(types::IMAGE, &bytes).unwrap_err().to_string();
        assert!(e.contains("run past"), "{e}");
        assert!(started.elapsed() < std::time::Duration::from_millis(50));
        for t in [types::CAMERA_INFO, types::TF, types::ODOMETRY] {
            assert!(layout::check(layout::of(t).unwrap(), &[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff]).is_err());
        }
        let info = encode(types::CAMERA_INFO, &CameraInfo::default()).unwrap();
        assert!(layout::check(layout::of(types::CAMERA_INFO).unwrap(), &info).is_ok());
        let odom = encode(types::ODOMETRY, &Odometry::default()).unwrap();
        assert!(layout::check(layout::of(types::ODOMETRY).unwrap(), &odom).is_ok());
        let tf = TfMessage { transforms: vec![TransformStamped::default(); 3] };
        assert!(layout::check(layout::of(types::TF).unwrap(), &encode(types::TF, &tf).unwrap()).is_ok());
    }

    #[test]
    fn big_endian_messages_decode() {
        let t = TfMessage { transforms: vec![TransformStamped { child_frame_id: "b".into(), ..Default::default() }] };
        let be = cdr::serialize::<_, _, cdr::CdrBe>(&t, cdr::Infinite).unwrap();
        assert_eq!(decode::<TfMessage>(types::TF, &be).unwrap(), t);
    }
}
