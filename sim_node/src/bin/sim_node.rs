//! `sim_node`: the LfGP play environment as a ROS 2 node (also `lfgp sim`).

use std::process::ExitCode;

fn main() -> ExitCode {
    let (args, ros_args) = match lfgp_runtime::init_from_env_args() {
        Ok(split) => split,
        Err(e) => {
            eprintln!("sim_node: {e}");
            return ExitCode::from(2);
        }
    };
    clap::Command::new("sim_node")
        .about("The LfGP Panda play environment (rapier3d) as a ROS 2 node: observation, task_status, tf, markers; command in, reset service.")
        .version(env!("CARGO_PKG_VERSION"))
        .after_help(lfgp_runtime::help_text(&lfgp_sim::node::param_specs()))
        .get_matches_from(args);
    match lfgp_sim::node::run(ros_args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim_node: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
