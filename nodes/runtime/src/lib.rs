//! The ROS 2 node runtime every lfgp node uses.
//!
//! ros2-client gives topics, services and discovery, but leaves the ROS conventions to the
//! application: it reads no environment, parses no `--ros-args`, has ROS-incompatible QoS
//! defaults and listens to `/clock` with the wrong type. This crate supplies those parts once:
//!
//! - [`DdsConfig`]: `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE` / `ROS_LOCALHOST_ONLY`;
//! - [`RosArgs`]: `--ros-args` with `-r` remaps (`__ns`, `__node`, topics), `-p`, `--params-file`,
//!   `--log-level`;
//! - [`ParamSpec`] / [`Params`]: typed parameters with defaults, descriptions and allowed values,
//!   rejected before the node starts when wrong, and served to `ros2 param` by
//!   [`param_services`] (descriptions, ranges, read-only flags; changes to dynamic ones);
//! - [`logging`]: ROS-style stderr lines and `/rosout`;
//! - [`progress`]: a progress bar for long work on a terminal, throttled log lines elsewhere;
//! - [`qos`]: the contract's QoS profile for every topic;
//! - [`NodeClock`]: system time, or `/clock` (`rosgraph_msgs/Clock`) under `use_sim_time`;
//! - [`shutdown_signal`]: SIGINT / SIGTERM for a clean stop;
//! - [`affinity`]: pinning an actor's threads and processes to one CPU;
//! - [`allocator`]: malloc thresholds that keep freed blocks for reuse;
//! - [`node_main`]: the `main` of every node executable (help, version, exit codes).
//!
//! ```no_run
//! # async fn run() -> Result<(), lfgp_runtime::Error> {
//! use lfgp_runtime::{DdsConfig, NodeSpec, ParamSpec, RosArgs, RosNode, qos};
//! let (_, args) = RosArgs::split(["--ros-args", "-r", "__ns:=/actor_1", "-p", "rate_hz:=10.0"])?;
//! let context = DdsConfig::from_env()?.context()?;
//! let spec = NodeSpec::new("sim", vec![ParamSpec::double("rate_hz", 20.0, "control rate (Hz)").range(0.1, 1000.0)]);
//! let mut node = RosNode::start(&context, spec, args)?;
//! assert_eq!(node.resolve("observation")?, "/actor_1/observation");
//! let publisher = node.publisher::<lfgp_msgs::msg::Observation>("observation", qos::control_stream())?;
//! # Ok(()) }
//! ```
#![warn(missing_docs)]

pub mod affinity;
pub mod allocator;
pub mod args;
pub mod clock;
mod entry;
mod error;
pub mod logging;
pub mod names;
mod node;
pub mod param_services;
pub mod params;
pub mod progress;
pub mod qos;

pub use args::{LogLevel, RosArgs};
pub use clock::NodeClock;
pub use entry::{node_main, node_main_with_options};
pub use error::{Error, Result};
pub use names::NodeIdentity;
pub use node::{DdsConfig, DiscoveryRange, MAX_DOMAIN_ID, NodeSpec, RosNode, init_from_env_args, shutdown_signal, wait_for_service};
pub use params::{ParamSpec, ParamValue, Params, help_text};
