//! Publishing and subscribing by type *name*, for the bag player and recorder: every message
//! type compiled into `lfgp_msgs` gets a type-erased publisher (CDR payload in, typed message
//! out on the wire) and a type-erased subscription (typed message in, CDR payload out). Our CDR
//! encoder and the DDS stack's produce the same bytes for the same value, so a payload survives
//! bag → wire → bag unchanged; the tests check that byte for byte.

use anyhow::{Result, anyhow};
use futures::Stream;
use lfgp_bags::{Durability, History, Qos, Reliability};
use lfgp_msgs::RosMessage;
use lfgp_runtime::RosNode;
use ros2_client::QosProfile;
use std::future::Future;
use std::pin::Pin;

/// A publish in progress.
pub type PublishFuture<'a> = Pin<Box<dyn Future<Output = Result<()>> + 'a>>;

/// A publisher that takes CDR payloads.
pub trait RawPublisher {
    /// Decodes `cdr` as the topic's type and publishes it.
    fn publish<'a>(&'a self, cdr: &'a [u8]) -> PublishFuture<'a>;
    /// Matched subscriptions.
    fn subscribers(&self, node: &RosNode) -> usize;
}

struct TypedPublisher<T: ros2_client::Message>(ros2_client::Publisher<T>);

impl<T: RosMessage + ros2_client::Message + std::fmt::Debug> RawPublisher for TypedPublisher<T> {
    fn publish<'a>(&'a self, cdr: &'a [u8]) -> PublishFuture<'a> {
        Box::pin(async move {
            let msg = lfgp_msgs::cdr::from_bytes::<T>(cdr)?;
            self.0.async_publish(msg).await.map_err(|e| anyhow!("cannot publish a {}: {e:?}", T::TYPE_NAME))
        })
    }

    fn subscribers(&self, node: &RosNode) -> usize {
        self.0.get_subscription_count(&node.node)
    }
}

/// One received message, re-encoded as a CDR payload.
#[derive(Clone, Debug)]
pub struct RawSample {
    /// CDR payload with its encapsulation header.
    pub cdr: Vec<u8>,
    /// The sender's source timestamp (ns since the Unix epoch), if it sent one.
    pub source_time: Option<u64>,
}

/// The samples of one subscription.
pub type RawStream = Pin<Box<dyn Stream<Item = Result<RawSample>>>>;

type PublisherFn = fn(&mut RosNode, &str, QosProfile) -> Result<Box<dyn RawPublisher>>;
type SubscriptionFn = fn(&mut RosNode, &str, QosProfile) -> Result<RawStream>;

fn publisher_of<T: RosMessage + ros2_client::Message + std::fmt::Debug>(
    node: &mut RosNode,
    topic: &str,
    qos: QosProfile,
) -> Result<Box<dyn RawPublisher>> {
    Ok(Box::new(TypedPublisher(node.publisher::<T>(topic, qos)?)))
}

fn subscription_of<T: RosMessage + ros2_client::Message>(node: &mut RosNode, topic: &str, qos: QosProfile) -> Result<RawStream> {
    let sub = node.subscription::<T>(topic, qos)?;
    Ok(Box::pin(futures::stream::unfold(sub, |sub| async move {
        let item = match sub.async_take().await {
            Ok((msg, info)) => lfgp_msgs::cdr::to_bytes(&msg).map_err(anyhow::Error::from).map(|cdr| RawSample {
                cdr,
                source_time: info.source_timestamp().map(|t| t.to_nanos()).filter(|t| *t > 0).map(|t| t as u64),
            }),
            Err(e) => Err(anyhow!("a {} did not decode: {e:?}", T::TYPE_NAME)),
        };
        Some((item, sub))
    })))
}

macro_rules! table {
    ($($t:ty),* $(,)?) => {
        &[$((<$t as RosMessage>::TYPE_NAME, publisher_of::<$t> as PublisherFn, subscription_of::<$t> as SubscriptionFn)),*]
    };
}

/// Every message type compiled into `lfgp_msgs`: the bag crate's one list of them.
static TYPES: &[(&str, PublisherFn, SubscriptionFn)] = lfgp_bags::with_message_types!(table);

fn entry(type_name: &str) -> Result<&'static (&'static str, PublisherFn, SubscriptionFn)> {
    let full = lfgp_msgs::registry::normalize(type_name);
    TYPES.iter().find(|(name, _, _)| *name == full).ok_or_else(|| {
        anyhow!("type {type_name} is not compiled into lfgp (known: {})", TYPES.iter().map(|(n, _, _)| *n).collect::<Vec<_>>().join(", "))
    })
}

/// A publisher of the named type on `topic` (resolved by the node: namespace and remaps).
pub fn publisher(node: &mut RosNode, type_name: &str, topic: &str, qos: QosProfile) -> Result<Box<dyn RawPublisher>> {
    (entry(type_name)?.1)(node, topic, qos)
}

/// A subscription to the named type on `topic` (resolved by the node: namespace and remaps).
pub fn subscription(node: &mut RosNode, type_name: &str, topic: &str, qos: QosProfile) -> Result<RawStream> {
    (entry(type_name)?.2)(node, topic, qos)
}

/// The type the interface contract gives a topic, by its last path segment.
pub fn contract_type(topic: &str) -> Option<&'static str> {
    let name = topic.trim_end_matches('/').rsplit('/').next().unwrap_or(topic);
    Some(match name {
        "observation" => lfgp_msgs::msg::Observation::TYPE_NAME,
        "command" => lfgp_msgs::msg::Command::TYPE_NAME,
        "task_status" => lfgp_msgs::msg::TaskStatus::TYPE_NAME,
        "intention" => lfgp_msgs::msg::Intention::TYPE_NAME,
        "policy_checkpoint" => lfgp_msgs::msg::PolicyCheckpoint::TYPE_NAME,
        "eval" => lfgp_msgs::msg::EvalReport::TYPE_NAME,
        "joint_states" => lfgp_msgs::sensor_msgs::msg::JointState::TYPE_NAME,
        "tf" | "tf_static" => lfgp_msgs::tf2_msgs::msg::TFMessage::TYPE_NAME,
        "robot_description" => lfgp_msgs::std_msgs::msg::String::TYPE_NAME,
        "wrench" => lfgp_msgs::geometry_msgs::msg::WrenchStamped::TYPE_NAME,
        "markers" => lfgp_msgs::visualization_msgs::msg::MarkerArray::TYPE_NAME,
        "clock" => lfgp_msgs::rosgraph_msgs::msg::Clock::TYPE_NAME,
        _ => return None,
    })
}

/// The contract's topics a recorder takes with `--all`: relative ones live in the recorder's
/// namespace, absolute ones are global.
pub const CONTRACT_TOPICS: &[&str] = &[
    "observation",
    "command",
    "task_status",
    "intention",
    "policy_checkpoint",
    "eval",
    "joint_states",
    "robot_description",
    "wrench",
    "markers",
    "/tf",
    "/tf_static",
    "/clock",
];

/// The DDS profile of a recorded offered QoS ("system default" and "best available" become
/// what ROS uses by default: reliable, volatile, keep-last 10).
pub fn profile(qos: &Qos) -> QosProfile {
    use ros2_client::qos::{Durability as D, History as H, Liveliness, Reliability as R, WhenFull};
    QosProfile {
        reliability: match qos.reliability {
            Reliability::BestEffort => R::BestEffort,
            _ => R::Reliable { when_full: WhenFull::Wait(lfgp_runtime::qos::MAX_BLOCKING) },
        },
        durability: match qos.durability {
            Durability::TransientLocal => D::TransientLocal,
            _ => D::Volatile,
        },
        history: match qos.history {
            History::KeepLast(depth) => H::KeepLast { depth: depth.max(1) as usize },
            History::KeepAll => H::KeepAll,
            History::SystemDefault => H::KeepLast { depth: 10 },
        },
        deadline: None,
        lifespan: None,
        liveliness: Liveliness::Automatic,
        liveliness_lease: None,
    }
}

/// History depth of the player's and the recorder's reliable, volatile endpoints (samples).
pub const DEEP_HISTORY: usize = 2000;

/// The same profile with at least [`DEEP_HISTORY`] samples of history when it is reliable and
/// volatile. History depth is each endpoint's own business — it takes no part in QoS matching —
/// and a replay faster than the recording, or a recorder stalled for a moment on a loaded
/// machine, would otherwise overwrite samples before they are acknowledged or taken. Latched
/// topics keep their depth, which is what a late joiner receives.
pub fn deep_history(mut profile: QosProfile) -> QosProfile {
    use ros2_client::qos::{Durability as D, History as H, Reliability as R};
    if matches!(profile.reliability, R::Reliable { .. })
        && profile.durability == D::Volatile
        && let H::KeepLast { depth } = profile.history
    {
        profile.history = H::KeepLast { depth: depth.max(DEEP_HISTORY) };
    }
    profile
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_contract_topic_has_a_compiled_type() {
        for topic in CONTRACT_TOPICS {
            let ty = contract_type(topic).unwrap_or_else(|| panic!("{topic}"));
            assert!(entry(ty).is_ok(), "{topic}: {ty}");
        }
        assert_eq!(contract_type("/actor_1/observation"), Some("lfgp_msgs/msg/Observation"));
        assert_eq!(contract_type("/chatter"), None);
        assert!(entry("std_msgs/msg/Int32").unwrap_err().to_string().contains("not compiled"));
        assert!(entry("lfgp_msgs/Observation").is_ok(), "short type names are accepted");
    }

    #[test]
    fn recorded_qos_becomes_the_same_dds_profile() {
        let latched = profile(&Qos::reliable(10).transient_local());
        assert_eq!(latched, lfgp_runtime::qos::intention());
        assert_eq!(profile(&Qos::best_effort(10)), lfgp_runtime::qos::joint_states());
        assert_eq!(profile(&Qos::for_lfgp_topic("/lfgp/observation")), lfgp_runtime::qos::control_stream());
        let deep = deep_history(lfgp_runtime::qos::control_stream());
        assert_eq!(deep.history, ros2_client::qos::History::KeepLast { depth: DEEP_HISTORY });
        assert_eq!(deep.reliability, lfgp_runtime::qos::control_stream().reliability, "only the depth changes");
        assert_eq!(deep_history(lfgp_runtime::qos::intention()), lfgp_runtime::qos::intention(), "latched depth is kept");
        assert_eq!(deep_history(lfgp_runtime::qos::joint_states()), lfgp_runtime::qos::joint_states(), "best effort is kept");
    }
}
