//! `lfgp learn`: the learner node (same as the `learner_node` executable).

use lfgp_runtime::RosArgs;
use std::process::ExitCode;

/// Entry point of the subcommand: runs the node until its run ends or shutdown.
pub fn run(ros_args: RosArgs) -> anyhow::Result<ExitCode> {
    lfgp_learner_node::node::run(ros_args).map(|()| ExitCode::SUCCESS)
}
