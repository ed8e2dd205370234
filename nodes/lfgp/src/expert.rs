//! `lfgp expert`: guided-play collection with the scripted experts into a rosbag2 bag directory,
//! in process by default, or against a running environment over DDS with `--live` (what the
//! `teleop_expert` executable does). The options live in `lfgp_teleop_expert::cli`, shared by both.

use anyhow::Result;
use lfgp_runtime::RosArgs;
use std::process::ExitCode;

/// Options of `lfgp expert`.
pub use lfgp_teleop_expert::cli::ExpertArgs;

/// Entry point of `lfgp expert`.
pub fn run(args: ExpertArgs, ros_args: RosArgs) -> Result<ExitCode> {
    lfgp_teleop_expert::cli::run(&args, ros_args)?;
    Ok(ExitCode::SUCCESS)
}
