//! Time for stamps: the system clock, or the simulated time of `/clock` when `use_sim_time` is
//! set. ros2-client's own sim-time subscription listens for the wrong type
//! (`builtin_interfaces/Time`), so this one subscribes with `rosgraph_msgs/Clock` like rclcpp.

use lfgp_msgs::builtin_interfaces::msg::Time;
use std::sync::Arc;
use std::sync::atomic::{AtomicI64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

/// A clock shared by everything in a node.
#[derive(Clone, Debug)]
pub struct NodeClock {
    /// Latest `/clock` time in nanoseconds, or `None` if the system clock is used.
    sim_nanos: Option<Arc<AtomicI64>>,
}

/// Converts nanoseconds since the epoch to a ROS time stamp.
pub fn time_from_nanos(nanos: i64) -> Time {
    Time { sec: nanos.div_euclid(1_000_000_000) as i32, nanosec: nanos.rem_euclid(1_000_000_000) as u32 }
}

/// Converts a ROS time stamp to nanoseconds since the epoch.
pub fn nanos_from_time(t: &Time) -> i64 {
    t.sec as i64 * 1_000_000_000 + t.nanosec as i64
}

impl NodeClock {
    /// The system clock.
    pub fn system() -> NodeClock {
        NodeClock { sim_nanos: None }
    }

    /// A simulated clock, advanced by [`NodeClock::set_sim_time`]; zero until the first `/clock`.
    pub fn simulated() -> NodeClock {
        NodeClock { sim_nanos: Some(Arc::new(AtomicI64::new(0))) }
    }

    /// Whether this clock follows `/clock`.
    pub fn is_simulated(&self) -> bool {
        self.sim_nanos.is_some()
    }

    /// Records a `/clock` time (ignored by a system clock).
    pub fn set_sim_time(&self, t: &Time) {
        if let Some(n) = &self.sim_nanos {
            n.store(nanos_from_time(t), Ordering::Release);
        }
    }

    /// Now, in nanoseconds since the epoch (or since the simulation's start).
    pub fn now_nanos(&self) -> i64 {
        match &self.sim_nanos {
            Some(n) => n.load(Ordering::Acquire),
            None => SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64),
        }
    }

    /// Now, as a ROS time stamp.
    pub fn now(&self) -> Time {
        time_from_nanos(self.now_nanos())
    }
}
