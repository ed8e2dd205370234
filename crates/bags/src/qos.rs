//! Offered QoS as rosbag2 stores it: per channel the `offered_qos_profiles` metadata string (the
//! `YAML::Dump` of a one-element sequence, v9 string policies), and in `metadata.yaml` the same
//! sequence as YAML. The player re-creates publishers with it, so a `transient_local` topic keeps
//! latching after a replay; yaml-cpp throws on a missing key, hence every key is always written.

use serde::{Deserialize, Serialize};

/// `RMW_DURATION_INFINITE` as rosbag2 writes it: what real recordings contain for
/// deadline, lifespan and liveliness lease.
pub const INFINITE_SEC: i64 = 9_223_372_036;
/// Nanosecond part of `RMW_DURATION_INFINITE`.
pub const INFINITE_NSEC: u32 = 854_775_807;

/// Reliability policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reliability {
    /// Every sample is delivered (retransmitted if lost).
    Reliable,
    /// Samples may be dropped.
    BestEffort,
    /// The RMW's default.
    SystemDefault,
    /// Match whatever the peers offer.
    BestAvailable,
}

/// Durability policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Durability {
    /// Late subscribers get only new samples.
    Volatile,
    /// Late subscribers get the last `depth` samples ("latched").
    TransientLocal,
    /// The RMW's default.
    SystemDefault,
    /// Match whatever the peers offer.
    BestAvailable,
}

/// History policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum History {
    /// Keep the last N samples.
    KeepLast(u32),
    /// Keep everything.
    KeepAll,
    /// The RMW's default.
    SystemDefault,
}

/// The part of a QoS profile that matters for recording and replay; the time policies are
/// always written as infinite and liveliness as automatic, as rosbag2 does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Qos {
    /// Reliability.
    pub reliability: Reliability,
    /// Durability.
    pub durability: Durability,
    /// History (and depth).
    pub history: History,
}

impl Default for Qos {
    /// rclcpp's default: reliable, volatile, keep-last 10.
    fn default() -> Self {
        Qos::reliable(10)
    }
}

impl Qos {
    /// Reliable, volatile, keep-last `depth`.
    pub fn reliable(depth: u32) -> Self {
        Qos { reliability: Reliability::Reliable, durability: Durability::Volatile, history: History::KeepLast(depth) }
    }

    /// Best effort, volatile, keep-last `depth`.
    pub fn best_effort(depth: u32) -> Self {
        Qos { reliability: Reliability::BestEffort, ..Qos::reliable(depth) }
    }

    /// The same profile, transient-local ("latched").
    pub fn transient_local(self) -> Self {
        Qos { durability: Durability::TransientLocal, ..self }
    }

    /// The QoS the suite's interface contract gives a topic ([`lfgp_msgs::contract`], the same
    /// table the nodes publish with), looked up by the topic's last path segment
    /// (`/actor_3/intention` → `intention`); rclcpp's default for anything else.
    pub fn for_lfgp_topic(topic: &str) -> Self {
        match lfgp_msgs::contract::for_topic(topic) {
            Some(q) => {
                let base = if q.reliable { Qos::reliable(q.depth) } else { Qos::best_effort(q.depth) };
                if q.transient_local { base.transient_local() } else { base }
            }
            None => Qos::default(),
        }
    }

    /// The `offered_qos_profiles` channel metadata string, byte for byte what Jazzy's
    /// `serialize_rclcpp_qos_vector(qos, 9)` produces (yaml-cpp block style, no final newline).
    pub fn offered_qos_profiles(&self) -> String {
        let p = QosProfileYaml::from(*self);
        let inf = |name: &str, d: &DurationYaml| format!("  {name}:\n    sec: {}\n    nsec: {}\n", d.sec, d.nsec);
        let mut out = String::new();
        out.push_str(&format!("- history: {}\n  depth: {}\n", p.history, p.depth));
        out.push_str(&format!("  reliability: {}\n  durability: {}\n", p.reliability, p.durability));
        out.push_str(&inf("deadline", &p.deadline));
        out.push_str(&inf("lifespan", &p.lifespan));
        out.push_str(&format!("  liveliness: {}\n", p.liveliness));
        out.push_str(&inf("liveliness_lease_duration", &p.liveliness_lease_duration));
        out.push_str(&format!("  avoid_ros_namespace_conventions: {}", p.avoid_ros_namespace_conventions));
        out
    }

    /// Parses an `offered_qos_profiles` string: v9 string policies or v≤8 integers, as Jazzy's
    /// reader accepts both. An empty string means "default QoS" and gives an empty list.
    pub fn parse_offered(text: &str) -> Result<Vec<Qos>, String> {
        if text.trim().is_empty() {
            return Ok(Vec::new());
        }
        let profiles: Vec<QosProfileYaml> = serde_norway::from_str::<Vec<serde_norway::Value>>(text)
            .map_err(|e| format!("offered_qos_profiles is not a YAML sequence: {e}"))?
            .into_iter()
            .map(QosProfileYaml::from_value)
            .collect::<Result<_, _>>()?;
        profiles.iter().map(QosProfileYaml::to_qos).collect()
    }
}

/// A `builtin_interfaces/Duration`-like `{sec, nsec}` pair as rosbag2 writes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DurationYaml {
    /// Seconds.
    pub sec: i64,
    /// Nanoseconds.
    pub nsec: u32,
}

const INFINITE: DurationYaml = DurationYaml { sec: INFINITE_SEC, nsec: INFINITE_NSEC };

/// One full QoS profile in rosbag2's v9 YAML form (every key yaml-cpp requires).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct QosProfileYaml {
    /// `keep_last`, `keep_all` or `system_default`.
    pub history: String,
    /// History depth (only meaningful for `keep_last`).
    pub depth: u32,
    /// `reliable`, `best_effort`, `system_default`, `best_available`.
    pub reliability: String,
    /// `volatile`, `transient_local`, `system_default`, `best_available`.
    pub durability: String,
    /// Deadline.
    pub deadline: DurationYaml,
    /// Lifespan.
    pub lifespan: DurationYaml,
    /// `automatic`, `manual_by_topic`, ...
    pub liveliness: String,
    /// Liveliness lease.
    pub liveliness_lease_duration: DurationYaml,
    /// Always false for our topics.
    pub avoid_ros_namespace_conventions: bool,
}

impl From<Qos> for QosProfileYaml {
    fn from(q: Qos) -> Self {
        let (history, depth) = match q.history {
            History::KeepLast(d) => ("keep_last", d),
            History::KeepAll => ("keep_all", 0),
            History::SystemDefault => ("system_default", 0),
        };
        let reliability = match q.reliability {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
            Reliability::SystemDefault => "system_default",
            Reliability::BestAvailable => "best_available",
        };
        let durability = match q.durability {
            Durability::Volatile => "volatile",
            Durability::TransientLocal => "transient_local",
            Durability::SystemDefault => "system_default",
            Durability::BestAvailable => "best_available",
        };
        QosProfileYaml {
            history: history.into(),
            depth,
            reliability: reliability.into(),
            durability: durability.into(),
            deadline: INFINITE,
            lifespan: INFINITE,
            liveliness: "automatic".into(),
            liveliness_lease_duration: INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }
}

impl QosProfileYaml {
    /// Reads one profile, mapping v≤8 integer policies onto their v9 names.
    fn from_value(value: serde_norway::Value) -> Result<Self, String> {
        let map = value.as_mapping().ok_or("a QoS profile is not a mapping")?;
        let get = |key: &str| map.get(key).ok_or_else(|| format!("QoS profile lacks '{key}' (yaml-cpp requires every key)"));
        let policy = |key: &str, names: &[&str]| -> Result<String, String> {
            match get(key)? {
                serde_norway::Value::String(s) => Ok(s.clone()),
                serde_norway::Value::Number(n) => n
                    .as_u64()
                    .and_then(|i| names.get(i as usize))
                    .map(|s| s.to_string())
                    .ok_or_else(|| format!("QoS '{key}' has an unknown value {n}")),
                other => Err(format!("QoS '{key}' is {other:?}, not a policy")),
            }
        };
        let duration = |key: &str| -> Result<DurationYaml, String> {
            serde_norway::from_value(get(key)?.clone()).map_err(|e| format!("QoS '{key}': {e}"))
        };
        // rmw enum order: 0 system_default, then the values; index 3 is "unknown" in rmw.
        Ok(QosProfileYaml {
            history: policy("history", &["system_default", "keep_last", "keep_all", "unknown"])?,
            depth: get("depth")?.as_u64().map(|d| d as u32).ok_or("QoS 'depth' is not an integer")?,
            reliability: policy("reliability", &["system_default", "reliable", "best_effort", "unknown", "best_available"])?,
            durability: policy("durability", &["system_default", "transient_local", "volatile", "unknown", "best_available"])?,
            deadline: duration("deadline")?,
            lifespan: duration("lifespan")?,
            liveliness: policy(
                "liveliness",
                &["system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown", "best_available"],
            )?,
            liveliness_lease_duration: duration("liveliness_lease_duration")?,
            avoid_ros_namespace_conventions: get("avoid_ros_namespace_conventions")?
                .as_bool()
                .ok_or("QoS 'avoid_ros_namespace_conventions' is not a bool")?,
        })
    }

    /// The policies we model.
    pub fn to_qos(&self) -> Result<Qos, String> {
        let history = match self.history.as_str() {
            "keep_last" => History::KeepLast(self.depth),
            "keep_all" => History::KeepAll,
            "system_default" => History::SystemDefault,
            other => return Err(format!("unknown QoS history '{other}'")),
        };
        let reliability = match self.reliability.as_str() {
            "reliable" => Reliability::Reliable,
            "best_effort" => Reliability::BestEffort,
            "system_default" => Reliability::SystemDefault,
            "best_available" => Reliability::BestAvailable,
            other => return Err(format!("unknown QoS reliability '{other}'")),
        };
        let durability = match self.durability.as_str() {
            "volatile" => Durability::Volatile,
            "transient_local" => Durability::TransientLocal,
            "system_default" => Durability::SystemDefault,
            "best_available" => Durability::BestAvailable,
            other => return Err(format!("unknown QoS durability '{other}'")),
        };
        Ok(Qos { reliability, durability, history })
    }
}

impl std::fmt::Display for Qos {
    /// `reliable transient_local keep_last(10)`, the way `ros2 bag info` users read it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = QosProfileYaml::from(*self);
        match self.history {
            History::KeepLast(d) => write!(f, "{} {} keep_last({d})", p.reliability, p.durability),
            _ => write!(f, "{} {} {}", p.reliability, p.durability, p.history),
        }
    }
}
