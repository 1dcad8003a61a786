//! Key expressions: ROS topics as `zenoh-bridge-ros2dds` maps them (the
//! topic without its leading slash, under the bridge's namespace), and
//! Stairway's own keys under `stairway/<robot-id>/`.

use serde::{Deserialize, Serialize};

/// The root of Stairway's own keys.
pub const ROOT: &str = "stairway";

/// The fleet merger's id in `stairway/<id>/...`; no robot may take it.
pub const FLEET: &str = "fleet";

/// The ROS topics a node listens to.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Topics {
    /// Depth images (`sensor_msgs/msg/Image`, `16UC1` or `32FC1`).
    pub depth: String,
    /// Their intrinsics (`sensor_msgs/msg/CameraInfo`).
    pub camera_info: String,
    /// Dynamic transforms (`tf2_msgs/msg/TFMessage`).
    pub tf: String,
    /// Static transforms.
    pub tf_static: String,
}

impl Default for Topics {
    /// The names of the OpenNI and freenect drivers, and TF's.
    fn default() -> Self {
        Self {
            depth: "/camera/depth/image_raw".into(),
            camera_info: "/camera/depth/camera_info".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
        }
    }
}

/// The key of ROS topic `topic` under `namespace`, as the bridge maps it:
/// `camera/depth/image_raw`, or `robot1/camera/depth/image_raw`.
pub fn topic_key(namespace: Option<&str>, topic: &str) -> String {
    let topic = topic.trim_start_matches('/');
    match namespace.map(|n| n.trim_matches('/')).filter(|n| !n.is_empty()) {
        Some(ns) => format!("{ns}/{topic}"),
        None => topic.to_owned(),
    }
}

/// `stairway/<id>/<leaf>`.
pub fn robot_key(id: &str, leaf: &str) -> String {
    format!("{ROOT}/{id}/{leaf}")
}

/// The robot id in a key `stairway/<id>/...`, if it is one.
pub fn robot_of(key: &str) -> Option<&str> {
    let mut parts = key.split('/');
    (parts.next() == Some(ROOT)).then(|| parts.next()).flatten().filter(|id| valid_id(id).is_ok())
}

/// Whether `id` can name a robot: 1-64 characters of `A-Z a-z 0-9 _ -`
/// (one key chunk, no wildcard).
pub fn valid_id(id: &str) -> Result<(), String> {
    let chars_ok = id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if id.is_empty() || id.len() > 64 || !chars_ok {
        return Err(format!("robot id {id:?}: use 1-64 characters of A-Z, a-z, 0-9, '_' and '-'"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_map_as_the_bridge_maps_them() {
        assert_eq!(topic_key(None, "/camera/depth/image_raw"), "camera/depth/image_raw");
        assert_eq!(topic_key(Some("/bot1/"), "/tf"), "bot1/tf");
        assert_eq!(topic_key(Some(""), "tf_static"), "tf_static");
        assert_eq!(robot_key("bot1", "state"), "stairway/bot1/state");
        assert_eq!(robot_of("stairway/bot1/stairways"), Some("bot1"));
        assert_eq!(robot_of("stairway/**"), None);
        assert_eq!(robot_of("other/bot1/stairways"), None);
        assert!(valid_id("a b").is_err() && valid_id("").is_err() && valid_id("x*").is_err());
    }
}
