//! The DDS QoS profile of every topic, built from the contract table in
//! [`lfgp_msgs::contract`] (which the bag writer uses too). ros2-client's own defaults (best
//! effort, keep-last 1 for subscriptions) are not ROS 2's, so nothing uses them.

use lfgp_msgs::contract::{self, TopicQos};
use ros2_client::{
    QosProfile,
    qos::{Durability, History, Liveliness, Reliability, WhenFull},
};
use std::time::Duration;

/// How long a reliable `publish` waits for room in a full send window (ROS's default
/// `max_blocking_time`).
pub const MAX_BLOCKING: Duration = Duration::from_millis(100);

/// The DDS profile of a contract entry.
pub const fn profile(q: TopicQos) -> QosProfile {
    QosProfile {
        reliability: if q.reliable { Reliability::Reliable { when_full: WhenFull::Wait(MAX_BLOCKING) } } else { Reliability::BestEffort },
        durability: if q.transient_local { Durability::TransientLocal } else { Durability::Volatile },
        history: History::KeepLast { depth: q.depth as usize },
        deadline: None,
        lifespan: None,
        liveliness: Liveliness::Automatic,
        liveliness_lease: None,
    }
}

/// The ROS 2 default profile: reliable, volatile, keep-last 10.
pub const fn ros_default() -> QosProfile {
    profile(contract::ROS_DEFAULT)
}

/// `observation`, `command`, `task_status`: reliable, volatile, keep-last 100.
pub const fn control_stream() -> QosProfile {
    profile(contract::CONTROL_STREAM)
}

/// `intention`: reliable, transient-local, keep-last 10, so a late joiner learns the active one.
pub const fn intention() -> QosProfile {
    profile(contract::INTENTION)
}

/// `policy_checkpoint`: reliable, transient-local, keep-last 1 (the latest weights only).
pub const fn policy_checkpoint() -> QosProfile {
    profile(contract::POLICY_CHECKPOINT)
}

/// `eval`: reliable, transient-local, keep-last 100 (the report history).
pub const fn eval_report() -> QosProfile {
    profile(contract::EVAL_REPORT)
}

/// `joint_states`: best effort, keep-last 10 (a sensor stream; RViz reads it best effort).
pub const fn joint_states() -> QosProfile {
    profile(contract::JOINT_STATES)
}

/// `/tf`: tf2's broadcaster default, reliable, volatile, keep-last 100.
pub const fn tf() -> QosProfile {
    profile(contract::TF)
}

/// `/tf_static` and `robot_description`: reliable, transient-local, keep-last 1 (latched).
pub const fn latched() -> QosProfile {
    profile(contract::LATCHED)
}

/// `wrench`, `markers`: reliable, volatile, keep-last 10.
pub const fn visualisation() -> QosProfile {
    profile(contract::VISUALISATION)
}

/// `/clock`: rclcpp's `ClockQoS`, best effort, keep-last 1.
pub const fn clock() -> QosProfile {
    profile(contract::CLOCK)
}

/// `/rosout`: reliable, transient-local, keep-last 1000 (what rcl uses).
pub const fn rosout() -> QosProfile {
    profile(contract::ROSOUT)
}
