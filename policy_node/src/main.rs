//! `policy_node`: the multitask policy as a ROS 2 node (also `lfgp policy`).

use std::process::ExitCode;

fn main() -> ExitCode {
    let (args, ros_args) = match lfgp_runtime::init_from_env_args() {
        Ok(split) => split,
        Err(e) => {
            eprintln!("policy_node: {e}");
            return ExitCode::from(2);
        }
    };
    clap::Command::new("policy_node")
        .about("The LfGP multitask policy as a ROS 2 node: answers each observation with a command from the acting intention, announces scheduler choices on intention, takes weights from policy_checkpoint.")
        .version(env!("CARGO_PKG_VERSION"))
        .after_help(lfgp_runtime::help_text(&lfgp_policy::node::param_specs()))
        .get_matches_from(args);
    match lfgp_policy::node::run(ros_args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("policy_node: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
