//! The `main` every node executable shares: logging and `--ros-args` from the command line,
//! `--help` with the node's parameter table, `--version`, and the exit codes (2: the command
//! line is wrong, 1: the node failed, 0: it ended cleanly).

use crate::args::RosArgs;
use crate::params::{ParamSpec, help_text};
use std::process::ExitCode;

/// Runs the node `name` whose only options are ROS arguments: `run` gets them after `--help` and
/// `--version` have been answered (`about` and the table of `params`).
pub fn node_main(
    name: &'static str,
    about: &'static str,
    params: Vec<ParamSpec>,
    run: impl FnOnce(RosArgs) -> anyhow::Result<()>,
) -> ExitCode {
    node_main_with(
        name,
        |args| {
            clap::Command::new(name).about(about).version(env!("CARGO_PKG_VERSION")).after_help(help_text(&params)).get_matches_from(args);
        },
        |(), ros_args| run(ros_args),
    )
}

/// Runs the node `name` with its own command-line options `A` (parsed with clap) besides the ROS
/// arguments.
pub fn node_main_with_options<A: clap::Parser>(name: &'static str, run: impl FnOnce(A, RosArgs) -> anyhow::Result<()>) -> ExitCode {
    node_main_with(name, A::parse_from, run)
}

fn node_main_with<A>(name: &str, parse: impl FnOnce(Vec<String>) -> A, run: impl FnOnce(A, RosArgs) -> anyhow::Result<()>) -> ExitCode {
    let (args, ros_args) = match crate::init_from_env_args() {
        Ok(split) => split,
        Err(e) => {
            eprintln!("{name}: {e}");
            return ExitCode::from(2);
        }
    };
    let options = parse(args);
    match run(options, ros_args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
