//! rmw_zenoh's wire conventions (ROS 2's Zenoh middleware; `docs/design.md`
//! and `liveliness_utils.cpp`, `attachment_helpers.cpp` and `qos.cpp` of
//! `ros2/rmw_zenoh`): the data key of a topic, the liveliness tokens of a
//! node and of its publishers and subscriptions, the QoS string in them, and
//! the attachment every sample carries. Every key, token and attachment
//! Stairway makes for rmw_zenoh comes from here. Nothing here opens a
//! session.

use std::fmt;

/// The type hash of a ROS 2 distribution: computed (REP-2011) from Jazzy
/// on, the literal `TypeHashNotSupported` on Humble.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Distro {
    /// Jazzy and later: `RIHS01_<sha256>`.
    #[default]
    Jazzy,
    /// Humble: no type hashes.
    Humble,
}

/// What Humble's rmw_zenoh puts where a type hash goes.
pub const HUMBLE_HASH: &str = "TypeHashNotSupported";

/// Every `/` of a name as `%`, and an empty name as `%`, as tokens carry names.
pub fn mangle(name: &str) -> String {
    if name.is_empty() {
        return "%".to_owned();
    }
    name.replace('/', "%")
}

/// The DDS name of a ROS message type: `sensor_msgs/msg/Image` is
/// `sensor_msgs::msg::dds_::Image_`.
pub fn dds_type_name(ros_type: &str) -> String {
    match ros_type.rsplit_once('/') {
        Some((package, name)) => format!("{}::dds_::{name}_", package.replace('/', "::")),
        None => format!("{ros_type}_"),
    }
}

/// A topic's fully qualified name: `topic` under `namespace` unless it is
/// absolute, with one leading slash and none trailing.
pub fn qualified_topic(namespace: &str, topic: &str) -> String {
    let absolute = topic.starts_with('/');
    let (topic, namespace) = (topic.trim_matches('/'), namespace.trim_matches('/'));
    if absolute || namespace.is_empty() {
        return format!("/{topic}");
    }
    format!("/{namespace}/{topic}")
}

/// The key a topic's samples are put on:
/// `<domain>/<topic without its leading and trailing slash>/<dds type>/<hash>`.
pub fn data_key(domain: u32, qualified_topic: &str, ros_type: &str, hash: &str) -> String {
    format!("{domain}/{}/{}/{hash}", qualified_topic.trim_matches('/'), dds_type_name(ros_type))
}

/// The key expression of every type and hash a topic's samples may be put
/// with: `<domain>/<topic>/*/*`, for a subscription that counts the wrong
/// ones rather than missing them.
pub fn any_type_key(domain: u32, qualified_topic: &str) -> String {
    format!("{domain}/{}/*/*", qualified_topic.trim_matches('/'))
}

/// The QoS of an endpoint, as far as the token's QoS string tells it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (the default), or best effort.
    pub reliable: bool,
    /// Transient local (late joiners get the last samples), or volatile (the default).
    pub transient_local: bool,
    /// Keep all, or keep the last `depth` (the default).
    pub keep_all: bool,
    /// The history depth.
    pub depth: usize,
}

impl Default for Qos {
    /// ROS 2's default profile: reliable, volatile, keep the last 10.
    fn default() -> Self {
        Self { reliable: true, transient_local: false, keep_all: false, depth: 10 }
    }
}

/// rmw_zenoh's own default depth, which its QoS string leaves out.
const DEFAULT_DEPTH: usize = 42;

impl Qos {
    /// The profile of a latched topic (a map): reliable, transient local, the last one.
    pub fn latched() -> Self {
        Self { transient_local: true, depth: 1, ..Self::default() }
    }

    /// rmw_zenoh's compact string: `reliability:durability:history,depth:`
    /// then deadline, lifespan and liveliness, each value left empty where
    /// it is rmw_zenoh's default (reliable 1, volatile 2, keep last 1, depth
    /// 42, infinite durations, automatic liveliness).
    pub fn to_keyexpr(&self) -> String {
        let reliability = if self.reliable { "" } else { "2" };
        let durability = if self.transient_local { "1" } else { "" };
        let history = if self.keep_all { "2" } else { "" };
        let depth = if self.depth == DEFAULT_DEPTH { String::new() } else { self.depth.to_string() };
        format!("{reliability}:{durability}:{history},{depth}:,:,:,,")
    }
}

/// The kind of an endpoint's liveliness token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndpointKind {
    /// A message publisher (`MP`).
    Publisher,
    /// A message subscription (`MS`).
    Subscription,
}

impl fmt::Display for EndpointKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Publisher => "MP",
            Self::Subscription => "MS",
        })
    }
}

/// A node as its liveliness tokens name it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeName {
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The Zenoh session id, in hex.
    pub zid: String,
    /// The node's id within the session.
    pub node_id: u32,
    /// The SROS enclave (empty: none).
    pub enclave: String,
    /// The namespace (empty or `/`: none).
    pub namespace: String,
    /// The node's name.
    pub name: String,
}

impl NodeName {
    fn prefix(&self, entity_id: u32, kind: &str) -> String {
        let namespace = if self.namespace == "/" { "" } else { self.namespace.as_str() };
        format!(
            "@ros2_lv/{}/{}/{}/{entity_id}/{kind}/{}/{}/{}",
            self.domain,
            self.zid,
            self.node_id,
            mangle(&self.enclave),
            mangle(namespace),
            self.name
        )
    }

    /// The node's token: `@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>`.
    pub fn token(&self) -> String {
        self.prefix(self.node_id, "NN")
    }

    /// An endpoint's token: the node's parts, then the mangled topic, the
    /// DDS type, the hash and the QoS string.
    pub fn endpoint_token(&self, endpoint: &Endpoint) -> String {
        format!(
            "{}/{}/{}/{}/{}",
            self.prefix(endpoint.id, &endpoint.kind.to_string()),
            mangle(&endpoint.topic),
            dds_type_name(&endpoint.ros_type),
            endpoint.hash,
            endpoint.qos.to_keyexpr()
        )
    }
}

/// A publisher or subscription of a node.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Endpoint {
    /// Its id within the node.
    pub id: u32,
    /// Publisher or subscription.
    pub kind: EndpointKind,
    /// Its fully qualified topic (`/stairway/stairways`).
    pub topic: String,
    /// Its ROS type (`stairway_msgs/msg/StairwayArray`).
    pub ros_type: String,
    /// Its type hash, or [`HUMBLE_HASH`].
    pub hash: String,
    /// Its QoS.
    pub qos: Qos,
}

/// The attachment of every sample: the publisher's sequence number (from
/// 1), the source time stamp, and the publisher's GID.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// Sequence number, rising from 1.
    pub sequence: i64,
    /// Source time stamp \[ns since the UNIX epoch\].
    pub timestamp_ns: i64,
    /// The publisher's GID.
    pub gid: [u8; 16],
}

/// The length of an [`Attachment`] in bytes: two i64, a length byte, a 16-byte GID.
pub const ATTACHMENT_BYTES: usize = 8 + 8 + 1 + 16;

/// An attachment that cannot be rmw_zenoh's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AttachmentError {
    /// The sample carried none.
    #[error("no attachment (rmw_zenoh drops such samples)")]
    Missing,
    /// Not 33 bytes.
    #[error("an attachment of {0} bytes, not {ATTACHMENT_BYTES}")]
    Length(usize),
    /// The GID's length byte is not 16.
    #[error("a GID length of {0}, not 16")]
    GidLength(u8),
}

impl Attachment {
    /// Its 33 bytes: sequence and time stamp little-endian, `0x10`, the GID.
    pub fn to_bytes(&self) -> [u8; ATTACHMENT_BYTES] {
        let mut out = [0u8; ATTACHMENT_BYTES];
        out[..8].copy_from_slice(&self.sequence.to_le_bytes());
        out[8..16].copy_from_slice(&self.timestamp_ns.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.gid);
        out
    }

    /// Reads an attachment, or says why it is none.
    pub fn parse(bytes: Option<&[u8]>) -> Result<Self, AttachmentError> {
        let bytes = bytes.ok_or(AttachmentError::Missing)?;
        let fixed: &[u8; ATTACHMENT_BYTES] = bytes.try_into().map_err(|_| AttachmentError::Length(bytes.len()))?;
        if fixed[16] != 16 {
            return Err(AttachmentError::GidLength(fixed[16]));
        }
        let word = |k: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&fixed[k..k + 8]);
            i64::from_le_bytes(b)
        };
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&fixed[17..]);
        Ok(Self { sequence: word(0), timestamp_ns: word(8), gid })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::type_hash::type_hash;

    /// `std_msgs/msg/String`, hashed here from its definition.
    fn string_hash() -> String {
        type_hash("std_msgs/msg/String", "string data\n").expect("hash")
    }

    #[test]
    fn data_keys_are_the_design_documents_examples() {
        let hash = string_hash();
        assert_eq!(hash, "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18");
        let chatter = qualified_topic("", "chatter");
        assert_eq!(
            data_key(0, &chatter, "std_msgs/msg/String", &hash),
            format!("0/chatter/std_msgs::msg::dds_::String_/{hash}")
        );
        let namespaced = qualified_topic("/robot1", "chatter");
        assert_eq!(
            data_key(0, &namespaced, "std_msgs/msg/String", &hash),
            format!("0/robot1/chatter/std_msgs::msg::dds_::String_/{hash}")
        );
        assert_eq!(qualified_topic("/robot1", "/tf"), "/tf", "an absolute topic ignores the namespace");
        assert_eq!(
            data_key(0, "/camera/depth/image_raw", "sensor_msgs/msg/Image", HUMBLE_HASH),
            "0/camera/depth/image_raw/sensor_msgs::msg::dds_::Image_/TypeHashNotSupported"
        );
        assert_eq!(any_type_key(0, "/camera/depth/image_raw"), "0/camera/depth/image_raw/*/*");
    }

    fn listener() -> NodeName {
        NodeName {
            domain: 2,
            zid: "aac3178e146ba6f1fc6e6a4085e77f21".into(),
            node_id: 0,
            enclave: String::new(),
            namespace: String::new(),
            name: "listener".into(),
        }
    }

    #[test]
    fn tokens_are_the_design_documents_examples() {
        let hash = string_hash();
        assert_eq!(listener().token(), "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener");
        let sub = Endpoint {
            id: 10,
            kind: EndpointKind::Subscription,
            topic: "/chatter".into(),
            ros_type: "std_msgs/msg/String".into(),
            hash: hash.clone(),
            qos: Qos::default(),
        };
        assert_eq!(
            listener().endpoint_token(&sub),
            format!("@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/{hash}/::,10:,:,:,,")
        );
        let talker = NodeName { zid: "8b20917502ee955ac4476e0266340d5c".into(), name: "talker".into(), ..listener() };
        let publisher = Endpoint { kind: EndpointKind::Publisher, qos: Qos { depth: 7, ..Qos::default() }, ..sub };
        assert_eq!(
            talker.endpoint_token(&publisher),
            format!("@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/{hash}/::,7:,:,:,,")
        );
    }

    #[test]
    fn qos_strings_leave_rmw_zenohs_defaults_empty() {
        assert_eq!(Qos::latched().to_keyexpr(), ":1:,1:,:,:,,", "as tf_static's publisher writes it");
        let best_effort = Qos { reliable: false, keep_all: true, depth: DEFAULT_DEPTH, ..Qos::default() };
        assert_eq!(best_effort.to_keyexpr(), "2::2,:,:,:,,");
        let namespaced = NodeName { namespace: "/robot1/arm".into(), enclave: "/secure".into(), ..listener() };
        assert!(namespaced.token().ends_with("/NN/%secure/%robot1%arm/listener"), "{}", namespaced.token());
    }

    #[test]
    fn attachments_round_trip_and_bad_ones_are_named() {
        let a = Attachment { sequence: 1, timestamp_ns: 1_700_000_000_123_456_789, gid: [7; 16] };
        let bytes = a.to_bytes();
        assert_eq!(bytes.len(), 33);
        assert_eq!((&bytes[..8], bytes[16]), (&1i64.to_le_bytes()[..], 0x10));
        assert_eq!(Attachment::parse(Some(&bytes)), Ok(a));
        assert_eq!(Attachment::parse(None), Err(AttachmentError::Missing));
        assert_eq!(Attachment::parse(Some(&bytes[..32])), Err(AttachmentError::Length(32)));
        let mut wrong = bytes;
        wrong[16] = 12;
        assert_eq!(Attachment::parse(Some(&wrong)), Err(AttachmentError::GidLength(12)));
    }
}
