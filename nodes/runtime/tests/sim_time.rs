//! Under `use_sim_time` a node's clock follows `/clock` published as `rosgraph_msgs/Clock` (the
//! type real ROS 2 publishers use, which ros2-client's built-in subscription misses).

use lfgp_msgs::builtin_interfaces::msg::Time;
use lfgp_msgs::rosgraph_msgs::msg::Clock;
use lfgp_runtime::{DdsConfig, DiscoveryRange, NodeSpec, RosArgs, RosNode, qos};
use std::time::{Duration, Instant};

#[tokio::test(flavor = "current_thread")]
async fn sim_time_follows_rosgraph_clock() {
    let domain_id = lfgp_test_support::domain();
    let context = DdsConfig { domain_id, range: DiscoveryRange::Localhost }.context().unwrap();
    let (_, args) = RosArgs::split(["--ros-args", "-p", "use_sim_time:=true"]).unwrap();
    let follower = RosNode::start(&context, NodeSpec::new("follower", Vec::new()), args).unwrap();
    // The clock source is another participant, as a simulator in another process would be.
    let source_context = DdsConfig { domain_id, range: DiscoveryRange::Localhost }.context().unwrap();
    let mut source = RosNode::start(&source_context, NodeSpec::new("clock_source", Vec::new()), RosArgs::default()).unwrap();
    let wall = RosNode::start(&context, NodeSpec::new("wall", Vec::new()), RosArgs::default()).unwrap();
    let clock = source.publisher::<Clock>("/clock", qos::clock()).unwrap();
    assert!(follower.clock().is_simulated() && !wall.clock().is_simulated());
    assert_eq!(follower.clock().now(), Time { sec: 0, nanosec: 0 }, "zero until the first /clock");
    let start = Instant::now();
    while follower.clock().now().sec != 42 {
        assert!(start.elapsed() < Duration::from_secs(10), "the follower never saw /clock");
        clock.async_publish(Clock { clock: Time { sec: 42, nanosec: 500_000_000 } }).await.unwrap();
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(follower.clock().now(), Time { sec: 42, nanosec: 500_000_000 });
    assert!(wall.clock().now().sec > 1_700_000_000, "without use_sim_time, the system clock");
}
