//! Integration tests of the `lfgp` command line and the nodes it runs, over real DDS on loopback.
//! One test binary for the crate (each module was its own binary before): the build links
//! the crate and its dependencies once.

mod bag_cli;
mod bag_play_record;
mod common;
mod eval_cli;
mod expert_bags;
mod expert_cli;
mod interop_cyclone;
mod interop_jazzy;
mod launch_cli;
mod learner_node;
mod lerobot_export;
mod policy_node;
mod sim_node;
mod teleop_pty;
mod toy_cli;
