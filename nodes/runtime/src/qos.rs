//! The QoS profile of every topic in the contract, in one place. ros2-client's own defaults
//! (best effort, keep-last 1 for subscriptions) are not ROS 2's, so nothing uses them.

use ros2_client::{
    qos::{Durability, History, Liveliness, Reliability, WhenFull},
    QosProfile,
};
use std::time::Duration;

/// How long a reliable `publish` waits for room in a full send window (ROS's default
/// `max_blocking_time`).
pub const MAX_BLOCKING: Duration = Duration::from_millis(100);

const fn profile(reliability: Reliability, durability: Durability, depth: usize) -> QosProfile {
    QosProfile {
        reliability,
        durability,
        history: History::KeepLast { depth },
        deadline: None,
        lifespan: None,
        liveliness: Liveliness::Automatic,
        liveliness_lease: None,
    }
}

const RELIABLE: Reliability = Reliability::Reliable { when_full: WhenFull::Wait(MAX_BLOCKING) };

/// The ROS 2 default profile: reliable, volatile, keep-last 10.
pub const fn ros_default() -> QosProfile {
    profile(RELIABLE, Durability::Volatile, 10)
}

/// `observation`, `command`, `task_status`: reliable, volatile, keep-last 100.
pub const fn control_stream() -> QosProfile {
    profile(RELIABLE, Durability::Volatile, 100)
}

/// `intention`: reliable, transient-local, keep-last 10, so a late joiner learns the active one.
pub const fn intention() -> QosProfile {
    profile(RELIABLE, Durability::TransientLocal, 10)
}

/// `policy_checkpoint`: reliable, transient-local, keep-last 1 (the latest weights only).
pub const fn policy_checkpoint() -> QosProfile {
    profile(RELIABLE, Durability::TransientLocal, 1)
}

/// `eval`: reliable, transient-local, keep-last 100 (the report history).
pub const fn eval_report() -> QosProfile {
    profile(RELIABLE, Durability::TransientLocal, 100)
}

/// `joint_states`: best effort, keep-last 10 (a sensor stream; RViz reads it best effort).
pub const fn joint_states() -> QosProfile {
    profile(Reliability::BestEffort, Durability::Volatile, 10)
}

/// `/tf`: tf2's broadcaster default, reliable, volatile, keep-last 100.
pub const fn tf() -> QosProfile {
    profile(RELIABLE, Durability::Volatile, 100)
}

/// `/tf_static` and `robot_description`: reliable, transient-local, keep-last 1 (latched).
pub const fn latched() -> QosProfile {
    profile(RELIABLE, Durability::TransientLocal, 1)
}

/// `wrench`, `markers`: reliable, volatile, keep-last 10.
pub const fn visualisation() -> QosProfile {
    profile(RELIABLE, Durability::Volatile, 10)
}

/// `/clock`: rclcpp's `ClockQoS`, best effort, keep-last 1.
pub const fn clock() -> QosProfile {
    profile(Reliability::BestEffort, Durability::Volatile, 1)
}

/// `/rosout`: reliable, transient-local, keep-last 1000 (what rcl uses).
pub const fn rosout() -> QosProfile {
    profile(RELIABLE, Durability::TransientLocal, 1000)
}
