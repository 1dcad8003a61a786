//! The ROS 2 side of a Zenoh session, in one of two conventions:
//!
//! - [`RosMode::Bridge`]: the keys of `zenoh-bridge-ros2dds` (the topic
//!   without its leading slash, under an optional namespace), bare CDR;
//! - [`RosMode::RmwZenoh`]: ROS 2's own Zenoh middleware, with no bridge:
//!   keys with the type and its hash, a liveliness token for the node and
//!   for each of its publishers and subscriptions (so that `ros2 topic list`
//!   shows them), and the attachment every sample carries.
//!
//! Transient-local topics (maps and markers, that a late RViz must see at
//! once) are published as rmw_zenoh publishes them in both modes: with a
//! cache of the last samples that late subscribers query
//! (`zenoh_ext::AdvancedPublisher`) and the publisher's own liveliness, so
//! that a subscriber started first finds it when it comes.
//!
//! The strings of keys, tokens and attachments come from [`super::rmw_zenoh`].

use std::str::FromStr;
use std::sync::atomic::{AtomicI64, AtomicU32, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use anyhow::{anyhow, Result};
use sha2::{Digest, Sha256};
use zenoh::bytes::ZBytes;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};
use zenoh_ext::{
    AdvancedPublisher, AdvancedPublisherBuilderExt, AdvancedSubscriber, AdvancedSubscriberBuilderExt, CacheConfig,
    HistoryConfig, MissDetectionConfig,
};

use super::keys::topic_key;
use super::rmw_zenoh::{
    any_type_key, data_key, dds_type_name, qualified_topic, Attachment, Distro, Endpoint, EndpointKind, NodeName, Qos,
    HUMBLE_HASH,
};
use super::session::{wait_for_matching, zenoh_error};
use crate::ros::type_hash::type_hash;
use crate::ros::{msgs, stairway_msgs};

/// Which Zenoh convention the ROS 2 topics follow.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RosMode {
    /// `zenoh-bridge-ros2dds`'s keys (the default).
    #[default]
    Bridge,
    /// rmw_zenoh's keys, liveliness tokens and attachments.
    RmwZenoh,
}

impl FromStr for RosMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "bridge" => Ok(Self::Bridge),
            "rmw_zenoh" => Ok(Self::RmwZenoh),
            _ => Err(format!("{s:?}: give bridge or rmw_zenoh")),
        }
    }
}

impl FromStr for Distro {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            // Every distribution from Jazzy on hashes its types (REP-2011).
            "jazzy" | "kilted" | "rolling" => Ok(Self::Jazzy),
            "humble" => Ok(Self::Humble),
            _ => Err(format!("{s:?}: give jazzy (also kilted, rolling) or humble")),
        }
    }
}

/// The ROS 2 identity of a node on Zenoh.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RosOptions {
    /// The convention.
    pub mode: RosMode,
    /// `ROS_DOMAIN_ID`: the first part of every rmw_zenoh key. Default 0.
    pub domain_id: u32,
    /// Which type hashes the keys carry.
    pub distro: Distro,
    /// The node's name in the ROS graph. Default `stairway`.
    pub node_name: String,
    /// The node's namespace (`/` or empty for none), which relative topics go under.
    pub namespace: Option<String>,
}

impl Default for RosOptions {
    fn default() -> Self {
        Self {
            mode: RosMode::Bridge,
            domain_id: 0,
            distro: Distro::Jazzy,
            node_name: "stairway".into(),
            namespace: None,
        }
    }
}

/// Why a sample on a subscribed topic was not handed on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refused {
    /// The skip reason it is counted under.
    pub reason: &'static str,
    /// The key and what was wrong with it.
    pub detail: String,
}

/// The hash a distribution gives `ros_type`, from Stairway's definition of it.
pub fn hash_of(distro: Distro, ros_type: &str) -> Result<String> {
    hash_with(distro, ros_type, None)
}

/// The hash a distribution gives `ros_type`: from `definition` (a
/// recording's `ros2msg` schema, with its dependencies) where given, else
/// from Stairway's own.
pub fn hash_with(distro: Distro, ros_type: &str, definition: Option<&str>) -> Result<String> {
    if distro == Distro::Humble {
        return Ok(HUMBLE_HASH.to_owned());
    }
    let definition = match definition.filter(|d| !d.trim().is_empty()) {
        Some(d) => d.to_owned(),
        None => msgs::definition(ros_type)
            .or_else(|| stairway_msgs::definition(ros_type))
            .ok_or_else(|| anyhow!("{ros_type}: a type Stairway has no definition of"))?,
    };
    type_hash(ros_type, &definition).map_err(|e| anyhow!("{ros_type}: {e}"))
}

/// A ROS 2 publisher on Zenoh.
pub struct RosPublisher {
    inner: AdvancedPublisher<'static>,
    /// The attachment's GID, in rmw_zenoh mode.
    gid: Option<[u8; 16]>,
    sequence: AtomicI64,
    topic: String,
}

impl RosPublisher {
    /// Puts one CDR message (with its encapsulation header), stamped `stamp_ns`.
    pub fn put(&self, cdr: Vec<u8>, stamp_ns: i64) -> Result<()> {
        let mut put = self.inner.put(cdr);
        if let Some(gid) = self.gid {
            let sequence = self.sequence.fetch_add(1, Ordering::SeqCst) + 1;
            put = put.attachment(Attachment { sequence, timestamp_ns: stamp_ns, gid }.to_bytes().to_vec());
        }
        put.wait().map_err(|e| anyhow!("{}: {e}", self.topic))
    }

    /// The Zenoh key it puts on.
    pub fn key(&self) -> String {
        self.inner.key_expr().to_string()
    }

    /// Waits (bounded) until a subscriber matches, on Zenoh's matching listener.
    pub fn wait_for_match(&self, timeout: Duration) -> bool {
        let matching_now = || self.inner.matching_status().wait().is_ok_and(|s| s.matching());
        wait_for_matching(self.inner.matching_listener(), matching_now, timeout)
    }
}

/// The publishers, subscriptions and tokens of one node.
pub struct RosLink {
    session: Session,
    options: RosOptions,
    node: NodeName,
    next_entity: AtomicU32,
    tokens: Mutex<Vec<LivelinessToken>>,
    congestion: CongestionControl,
}

/// How often a transient-local publisher's heartbeat lets subscribers
/// notice missed samples: rmw_zenoh's period.
const HEARTBEAT: Duration = Duration::from_millis(500);

impl RosLink {
    /// The link of a node on `session`; in rmw_zenoh mode, the node's token is declared.
    pub fn new(session: &Session, options: RosOptions) -> Result<Self> {
        if options.node_name.is_empty() || !options.node_name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(anyhow!("node name {:?}: use letters, digits and '_'", options.node_name));
        }
        let namespace = options.namespace.as_deref().map(|n| n.trim_end_matches('/')).unwrap_or("");
        let namespace = if namespace.is_empty() || namespace.starts_with('/') {
            namespace.to_owned()
        } else {
            format!("/{namespace}")
        };
        let node = NodeName {
            domain: options.domain_id,
            zid: session.zid().to_string(),
            node_id: 0,
            enclave: "/".into(),
            namespace,
            name: options.node_name.clone(),
        };
        let link = Self {
            session: session.clone(),
            options,
            node,
            next_entity: AtomicU32::new(1),
            tokens: Mutex::default(),
            congestion: CongestionControl::default(),
        };
        if link.options.mode == RosMode::RmwZenoh {
            link.declare_token(link.node.token())?;
        }
        Ok(link)
    }

    /// Publishers that wait for a congested link rather than drop samples (a player's).
    pub fn blocking(mut self) -> Self {
        self.congestion = CongestionControl::Block;
        self
    }

    /// The session.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The options.
    pub fn options(&self) -> &RosOptions {
        &self.options
    }

    /// The node's own liveliness token (rmw_zenoh mode).
    pub fn node_token(&self) -> String {
        self.node.token()
    }

    fn declare_token(&self, key: String) -> Result<()> {
        let token = self.session.liveliness().declare_token(key.clone()).wait().map_err(|e| anyhow!("{key}: {e}"))?;
        self.tokens.lock().unwrap_or_else(std::sync::PoisonError::into_inner).push(token);
        Ok(())
    }

    fn endpoint(&self, kind: EndpointKind, topic: &str, ros_type: &str, hash: &str, qos: Qos) -> Endpoint {
        Endpoint {
            id: self.next_entity.fetch_add(1, Ordering::SeqCst),
            kind,
            topic: qualified_topic(&self.node.namespace, topic),
            ros_type: ros_type.to_owned(),
            hash: hash.to_owned(),
            qos,
        }
    }

    /// The key `topic` of `ros_type` (whose hash is `hash`) is put on, in this link's convention.
    fn key(&self, topic: &str, ros_type: &str, hash: &str) -> String {
        match self.options.mode {
            RosMode::Bridge => topic_key(self.options.namespace.as_deref(), topic),
            RosMode::RmwZenoh => {
                data_key(self.options.domain_id, &qualified_topic(&self.node.namespace, topic), ros_type, hash)
            }
        }
    }

    /// A publisher of `ros_type` on `topic`. Transient-local QoS keeps the
    /// last `qos.depth` samples for late subscribers.
    pub fn publisher(&self, topic: &str, ros_type: &str, qos: Qos) -> Result<RosPublisher> {
        self.publisher_hashed(topic, ros_type, &hash_of(self.options.distro, ros_type)?, qos)
    }

    /// [`Self::publisher`] of a type whose hash the caller has (from a recording's schema).
    pub fn publisher_hashed(&self, topic: &str, ros_type: &str, hash: &str, qos: Qos) -> Result<RosPublisher> {
        let key = self.key(topic, ros_type, hash);
        let mut builder = self.session.declare_publisher(key.clone()).congestion_control(self.congestion).advanced();
        if qos.transient_local {
            builder = builder
                .cache(CacheConfig::default().max_samples(qos.depth.max(1)))
                .publisher_detection()
                .sample_miss_detection(MissDetectionConfig::default().sporadic_heartbeat(HEARTBEAT));
        }
        let inner = builder.wait().map_err(|e| anyhow!("{key}: {e}"))?;
        let gid = match self.options.mode {
            RosMode::Bridge => None,
            RosMode::RmwZenoh => {
                let endpoint = self.endpoint(EndpointKind::Publisher, topic, ros_type, hash, qos);
                let token = self.node.endpoint_token(&endpoint);
                let gid = gid_of(&token);
                self.declare_token(token)?;
                Some(gid)
            }
        };
        Ok(RosPublisher { inner, gid, sequence: AtomicI64::new(0), topic: topic.to_owned() })
    }

    /// A subscription to `ros_type` on `topic`: `on_sample` gets each
    /// sample that passes, or why it did not. In rmw_zenoh mode it listens
    /// on every type and hash of the topic, so that a sample of another
    /// type, of another distribution's hash, or without its attachment is
    /// counted rather than unseen. A transient-local one first asks every
    /// publisher's cache for what it kept, and each publisher that comes later.
    pub fn subscribe<F>(&self, topic: &str, ros_type: &str, qos: Qos, on_sample: F) -> Result<RosSubscription>
    where
        F: Fn(Result<&Sample, Refused>) + Send + Sync + 'static,
    {
        let hash = hash_of(self.options.distro, ros_type)?;
        let key = match self.options.mode {
            RosMode::Bridge => self.key(topic, ros_type, &hash),
            RosMode::RmwZenoh => any_type_key(self.options.domain_id, &qualified_topic(&self.node.namespace, topic)),
        };
        let check = match self.options.mode {
            RosMode::Bridge => None,
            RosMode::RmwZenoh => {
                let endpoint = self.endpoint(EndpointKind::Subscription, topic, ros_type, &hash, qos);
                self.declare_token(self.node.endpoint_token(&endpoint))?;
                Some((dds_type_name(ros_type), hash))
            }
        };
        let callback = move |sample: Sample| match &check {
            None => on_sample(Ok(&sample)),
            Some((type_name, hash)) => on_sample(checked(&sample, type_name, hash).map(|()| &sample)),
        };
        let builder = self.session.declare_subscriber(key.clone()).callback(callback);
        let subscription = if qos.transient_local {
            let history = HistoryConfig::default().detect_late_publishers().max_samples(qos.depth.max(1));
            RosSubscription::History(builder.advanced().history(history).wait().map_err(|e| anyhow!("{key}: {e}"))?)
        } else {
            RosSubscription::Plain(builder.wait().map_err(|e| anyhow!("{key}: {e}"))?)
        };
        Ok(subscription)
    }
}

/// A subscription of a [`RosLink`].
pub enum RosSubscription {
    /// Volatile: what is put from now on.
    Plain(Subscriber<()>),
    /// Transient local: the publishers' caches first.
    History(AdvancedSubscriber<()>),
}

impl RosSubscription {
    /// Undeclares it.
    pub fn undeclare(self) -> Result<()> {
        match self {
            Self::Plain(s) => s.undeclare().wait().map_err(zenoh_error),
            Self::History(s) => s.undeclare().wait().map_err(zenoh_error),
        }
    }
}

/// An rmw_zenoh sample's key ends in its type and hash, which must be the
/// subscription's, and it carries its attachment.
fn checked(sample: &Sample, type_name: &str, hash: &str) -> Result<(), Refused> {
    let key = sample.key_expr().as_str();
    let mut parts = key.rsplitn(3, '/');
    let (got_hash, got_type) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    if got_type != type_name {
        return Err(Refused { reason: "wrong_type", detail: format!("{key}: {got_type}, not {type_name}") });
    }
    if got_hash != hash {
        let reason = if got_hash == HUMBLE_HASH { "humble_hash" } else { "wrong_type_hash" };
        return Err(Refused { reason, detail: format!("{key}: type hash {got_hash}, not {hash}") });
    }
    Attachment::parse(sample.attachment().map(ZBytes::to_bytes).as_deref())
        .map(|_| ())
        .map_err(|e| Refused { reason: "bad_attachment", detail: format!("{key}: {e}") })
}

/// A publisher's GID: the first 16 bytes of the SHA-256 of its token,
/// which names its session, node and entity, so no two are alike.
fn gid_of(token: &str) -> [u8; 16] {
    let digest = Sha256::digest(token.as_bytes());
    let mut gid = [0u8; 16];
    gid.copy_from_slice(&digest[..16]);
    gid
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_and_distros_read_as_the_flags_spell_them() {
        assert_eq!("rmw_zenoh".parse::<RosMode>(), Ok(RosMode::RmwZenoh));
        assert_eq!("bridge".parse::<RosMode>(), Ok(RosMode::Bridge));
        assert!("dds".parse::<RosMode>().is_err());
        assert_eq!("humble".parse::<Distro>(), Ok(Distro::Humble));
        assert_eq!("jazzy".parse::<Distro>(), Ok(Distro::Jazzy));
        assert!("foxy".parse::<Distro>().is_err());
    }

    #[test]
    fn humble_keys_carry_no_hash_and_jazzy_ones_the_computed_one() {
        assert_eq!(hash_of(Distro::Humble, msgs::types::IMAGE).unwrap(), HUMBLE_HASH);
        assert_eq!(
            hash_of(Distro::Jazzy, msgs::types::IMAGE).unwrap(),
            "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"
        );
        assert!(hash_of(Distro::Jazzy, "std_msgs/msg/Unknown").is_err());
    }

    #[test]
    fn gids_differ_by_token() {
        assert_ne!(gid_of("@ros2_lv/0/a/0/1/MP"), gid_of("@ros2_lv/0/a/0/2/MP"));
    }
}
