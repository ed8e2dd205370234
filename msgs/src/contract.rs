//! The QoS the interface contract fixes for every topic of the suite (the table in the contract's
//! "Topics and QoS" section), in one place: the node runtime builds its DDS profiles from it and
//! the bag writer its `offered_qos_profiles`, so live topics and recordings cannot disagree.

/// Reliability, durability and history depth of a topic.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TopicQos {
    /// Reliable (else best effort).
    pub reliable: bool,
    /// Transient-local, "latched" (else volatile).
    pub transient_local: bool,
    /// Keep-last depth.
    pub depth: u32,
}

const fn qos(reliable: bool, transient_local: bool, depth: u32) -> TopicQos {
    TopicQos { reliable, transient_local, depth }
}

/// ROS 2's default profile: reliable, volatile, keep-last 10.
pub const ROS_DEFAULT: TopicQos = qos(true, false, 10);
/// `observation`, `command`, `task_status`.
pub const CONTROL_STREAM: TopicQos = qos(true, false, 100);
/// `intention`: a late joiner learns the active intention.
pub const INTENTION: TopicQos = qos(true, true, 10);
/// `policy_checkpoint`: the latest weights only.
pub const POLICY_CHECKPOINT: TopicQos = qos(true, true, 1);
/// `eval`: the report history.
pub const EVAL_REPORT: TopicQos = qos(true, true, 100);
/// `joint_states`: a sensor stream.
pub const JOINT_STATES: TopicQos = qos(false, false, 10);
/// `/tf`: tf2's broadcaster default.
pub const TF: TopicQos = qos(true, false, 100);
/// `/tf_static`, `robot_description`.
pub const LATCHED: TopicQos = qos(true, true, 1);
/// `wrench`, `markers`.
pub const VISUALISATION: TopicQos = qos(true, false, 10);
/// `/clock`: rclcpp's ClockQoS.
pub const CLOCK: TopicQos = qos(false, false, 1);
/// `/rosout`: what rcl uses.
pub const ROSOUT: TopicQos = qos(true, true, 1000);

/// The contract QoS of a topic, by its last path segment (`/actor_3/intention` → `intention`).
pub fn for_topic(topic: &str) -> Option<TopicQos> {
    let name = topic.trim_end_matches('/').rsplit('/').next().unwrap_or(topic);
    Some(match name {
        "observation" | "command" | "task_status" => CONTROL_STREAM,
        "intention" => INTENTION,
        "policy_checkpoint" => POLICY_CHECKPOINT,
        "eval" => EVAL_REPORT,
        "joint_states" => JOINT_STATES,
        "tf" => TF,
        "tf_static" | "robot_description" => LATCHED,
        "wrench" | "markers" => VISUALISATION,
        "clock" => CLOCK,
        "rosout" => ROSOUT,
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_map_to_the_contract_table() {
        assert_eq!(for_topic("/actor_3/observation"), Some(CONTROL_STREAM));
        assert_eq!(for_topic("intention"), Some(TopicQos { reliable: true, transient_local: true, depth: 10 }));
        assert_eq!(for_topic("/tf_static"), Some(LATCHED));
        assert_eq!(for_topic("/lfgp/joint_states").map(|q| q.reliable), Some(false));
        assert_eq!(for_topic("/chatter"), None);
    }
}
