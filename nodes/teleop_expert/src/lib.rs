//! `lfgp-teleop-expert`: the expert guide's ROS 2 side and its people, around the ROS-free
//! `lfgp-expert` (scripted experts, the guided-play protocol, in-process collection):
//!
//! - [`ros_env`]: the guide against a live environment over DDS (`sim_node` or a robot driver),
//!   recording what crossed the wire;
//! - [`teleop`]: a person at the keyboard as the demonstrator, in a terminal interface;
//! - [`cli`]: the collection's command line, shared by `lfgp expert` and `teleop_expert`.
#![warn(missing_docs)]

pub mod cli;
pub mod ros_env;
pub mod teleop;
