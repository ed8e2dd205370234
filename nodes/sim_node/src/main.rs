//! `sim_node`: the LfGP play environment as a ROS 2 node (also `lfgp sim`).

fn main() -> std::process::ExitCode {
    lfgp_runtime::node_main(
        "sim_node",
        "The LfGP Panda play environment (rapier3d) as a ROS 2 node: observation, task_status, tf, markers; command in, reset service.",
        lfgp_sim_node::param_specs(),
        lfgp_sim_node::run,
    )
}
