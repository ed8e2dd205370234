//! `lfgp policy`: the policy node (same as the `policy_node` executable).

use lfgp_runtime::RosArgs;
use std::process::ExitCode;

/// Entry point of the subcommand: runs the node until shutdown.
pub fn run(ros_args: RosArgs) -> anyhow::Result<ExitCode> {
    lfgp_policy_node::run(ros_args).map(|()| ExitCode::SUCCESS)
}
