//! Writes a depth recording as a rosbag2 folder with MCAP storage:
//! `metadata.yaml` and one `.mcap` with `ros2msg` schemas and CDR messages,
//! so that ROS 2 tools (`ros2 bag play`, Foxglove) and `stairway run` read it.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion};
use stairway_plugin::{DepthImage, PinholeCamera};

use super::msgs::{self, types, CameraInfo, Header, Image, Time, TransformStamped, Vector3};

/// The topics and frames the writer uses (those of the OpenNI and freenect drivers).
pub mod names {
    /// Depth images, `16UC1` in millimetres.
    pub const DEPTH: &str = "/camera/depth/image_raw";
    /// Intrinsics.
    pub const INFO: &str = "/camera/depth/camera_info";
    /// Dynamic transforms.
    pub const TF: &str = "/tf";
    /// Static transforms.
    pub const TF_STATIC: &str = "/tf_static";
    /// The camera body frame (REP-103 axes).
    pub const CAMERA_LINK: &str = "camera_link";
    /// The depth camera's optical frame.
    pub const OPTICAL: &str = "camera_depth_optical_frame";
}

/// A rosbag2 writing error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagWriteError {
    /// The file system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer refused.
    #[error("{path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: mcap::McapError,
    },
    /// A message could not be encoded.
    #[error(transparent)]
    Cdr(#[from] msgs::CdrError),
}

/// `camera_link_from_optical`: optical z forward is body x, x right is -y, y down is -z.
pub fn link_from_optical() -> UnitQuaternion<f64> {
    let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// A transform message `parent_from_child` at `stamp`.
pub fn transform(parent: &str, child: &str, stamp: Time, pose: &Isometry3<f64>) -> TransformStamped {
    let (t, q) = (pose.translation.vector, pose.rotation);
    TransformStamped {
        header: Header { stamp, frame_id: parent.to_owned() },
        child_frame_id: child.to_owned(),
        transform: msgs::Transform { translation: Vector3 { x: t.x, y: t.y, z: t.z }, rotation: q.into() },
    }
}

struct Topic {
    name: &'static str,
    type_name: &'static str,
    channel: u16,
    count: u64,
    qos: &'static str,
}

/// An open rosbag2 folder.
pub struct BagWriter {
    dir: PathBuf,
    mcap_path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    topics: Vec<Topic>,
    first_ns: Option<u64>,
    last_ns: u64,
    sequence: u32,
}

const VOLATILE: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";

impl BagWriter {
    /// Creates `dir` with its `.mcap` inside (named after the folder).
    pub fn create(dir: &Path) -> Result<Self, BagWriteError> {
        std::fs::create_dir_all(dir).map_err(|source| BagWriteError::Io { path: dir.to_owned(), source })?;
        let stem = dir.file_name().map_or_else(|| "recording".to_owned(), |n| n.to_string_lossy().into_owned());
        let mcap_path = dir.join(format!("{stem}_0.mcap"));
        let file = File::create(&mcap_path).map_err(|source| BagWriteError::Io { path: mcap_path.clone(), source })?;
        let mcap_err = |source| BagWriteError::Mcap { path: mcap_path.clone(), source };
        let mut writer = mcap::WriteOptions::new().profile("ros2").create(BufWriter::new(file)).map_err(mcap_err)?;
        let mut topics = Vec::new();
        let specs = [
            (names::DEPTH, types::IMAGE, ""),
            (names::INFO, types::CAMERA_INFO, ""),
            (names::TF, types::TF, ""),
            (names::TF_STATIC, types::TF, "static"),
        ];
        for (name, type_name, qos) in specs {
            let definition = msgs::definition(type_name).unwrap_or_default();
            let schema = writer.add_schema(type_name, "ros2msg", definition.as_bytes()).map_err(mcap_err)?;
            let mut metadata = BTreeMap::new();
            metadata.insert(
                "offered_qos_profiles".to_owned(),
                if qos.is_empty() {
                    VOLATILE.to_owned()
                } else {
                    VOLATILE.replace("durability: 2", "durability: 1").replace("depth: 0", "depth: 1")
                },
            );
            let channel = writer.add_channel(schema, name, "cdr", &metadata).map_err(mcap_err)?;
            topics.push(Topic {
                name,
                type_name,
                channel,
                count: 0,
                qos: if qos.is_empty() { "volatile" } else { "transient_local" },
            });
        }
        Ok(Self { dir: dir.to_owned(), mcap_path, writer, topics, first_ns: None, last_ns: 0, sequence: 0 })
    }

    fn write<T: serde::Serialize>(&mut self, topic: usize, stamp: Time, msg: &T) -> Result<(), BagWriteError> {
        let data = msgs::encode(self.topics[topic].type_name, msg)?;
        let ns = stamp.nanos();
        self.first_ns = Some(self.first_ns.map_or(ns, |f| f.min(ns)));
        self.last_ns = self.last_ns.max(ns);
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: self.topics[topic].channel,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        let path = self.mcap_path.clone();
        self.writer.write_to_known_channel(&header, &data).map_err(|source| BagWriteError::Mcap { path, source })?;
        self.topics[topic].count += 1;
        Ok(())
    }

    /// Writes the static mount `base_link -> camera_link -> camera_depth_optical_frame`.
    pub fn write_static(&mut self, stamp_s: f64, base_from_optical: &Isometry3<f64>) -> Result<(), BagWriteError> {
        let stamp = Time::from_seconds(stamp_s);
        let link_from_opt = Isometry3::from_parts(nalgebra::Translation3::identity(), link_from_optical());
        let base_from_link = base_from_optical * link_from_opt.inverse();
        let msg = msgs::TfMessage {
            transforms: vec![
                transform("base_link", names::CAMERA_LINK, stamp, &base_from_link),
                transform(names::CAMERA_LINK, names::OPTICAL, stamp, &link_from_opt),
            ],
        };
        self.write(3, stamp, &msg)
    }

    /// Writes one frame: `/tf` with `map -> odom` and `odom -> base_link`,
    /// camera info, then depth (16UC1, mm).
    pub fn write_frame(
        &mut self,
        stamp_s: f64,
        depth: &DepthImage,
        camera: &PinholeCamera,
        map_from_odom: &Isometry3<f64>,
        odom_from_base: &Isometry3<f64>,
    ) -> Result<(), BagWriteError> {
        let stamp = Time::from_seconds(stamp_s);
        let tf = msgs::TfMessage {
            transforms: vec![
                transform("map", "odom", stamp, map_from_odom),
                transform("odom", "base_link", stamp, odom_from_base),
            ],
        };
        self.write(2, stamp, &tf)?;
        let header = Header { stamp, frame_id: names::OPTICAL.to_owned() };
        let info = CameraInfo::pinhole(header.clone(), camera);
        self.write(1, stamp, &info)?;
        let image = Image::depth_16uc1(header, depth);
        self.write(0, stamp, &image)?;
        Ok(())
    }

    /// Closes the MCAP and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<PathBuf, BagWriteError> {
        let path = self.mcap_path.clone();
        self.writer.finish().map_err(|source| BagWriteError::Mcap { path: path.clone(), source })?;
        let first = self.first_ns.unwrap_or(0);
        let file = path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let total: u64 = self.topics.iter().map(|t| t.count).sum();
        let mut yaml = format!(
            "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: {first}\n  message_count: {total}\n  topics_with_message_count:\n",
            self.last_ns - first
        );
        for t in &self.topics {
            let qos = if t.qos == "volatile" {
                VOLATILE.to_owned()
            } else {
                VOLATILE.replace("durability: 2", "durability: 1").replace("depth: 0", "depth: 1")
            };
            let qos = qos.replace('\n', "\\n").replace('"', "\\\"");
            yaml.push_str(&format!(
                "    - topic_metadata:\n        name: {}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles: \"{qos}\"\n      message_count: {}\n",
                t.name, t.type_name, t.count
            ));
        }
        yaml.push_str(&format!(
            "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - {file}\n  files:\n    - path: {file}\n      starting_time:\n        nanoseconds_since_epoch: {first}\n      duration:\n        nanoseconds: {}\n      message_count: {total}\n",
            self.last_ns - first
        ));
        let meta = self.dir.join("metadata.yaml");
        std::fs::write(&meta, yaml).map_err(|source| BagWriteError::Io { path: meta, source })?;
        Ok(path)
    }
}
