//! `teleop_expert`: guided play against a running environment over DDS. The guide draws tasks,
//! announces each on `intention`, the demonstrator acts on every `observation` with a `command`
//! carrying the task label, and the bag records what crossed the wire.
//!
//! ```text
//! teleop_expert --main-task stack --pairs-per-task 1000 --out DIR [--ros-args -r __ns:=/actor_1]
//! ```
//! Run `sim_node -p main_task:=stack` (or a robot driver) in the same namespace and domain.

/// Guided-play collection against a live environment (sim_node or a robot driver) over DDS.
#[derive(Debug, clap::Parser)]
#[command(
    name = "teleop_expert",
    version,
    about,
    after_help = "ROS arguments go after --ros-args, e.g. `teleop_expert --out data --ros-args -r __ns:=/actor_1`."
)]
struct Cli {
    #[command(flatten)]
    expert: lfgp_teleop_expert::cli::ExpertArgs,
}

fn main() -> std::process::ExitCode {
    lfgp_runtime::node_main_with_options("teleop_expert", |mut cli: Cli, ros_args| {
        // This executable always drives a live environment; `lfgp expert` simulates in process by default.
        cli.expert.live = true;
        lfgp_teleop_expert::cli::run(&cli.expert, ros_args).map(|_| ())
    })
}
