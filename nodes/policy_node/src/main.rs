//! `policy_node`: the multitask policy as a ROS 2 node (also `lfgp policy`).

fn main() -> std::process::ExitCode {
    lfgp_runtime::node_main(
        "policy_node",
        "The LfGP multitask policy as a ROS 2 node: answers each observation with a command from the acting intention, announces scheduler choices on intention, takes weights from policy_checkpoint.",
        lfgp_policy_node::param_specs(),
        lfgp_policy_node::run,
    )
}
