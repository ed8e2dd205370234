//! `learner_node`: the LfGP learner as a ROS 2 node (same as `lfgp learn`).

fn main() -> std::process::ExitCode {
    lfgp_runtime::node_main(
        "learner_node",
        "The LfGP learner as a ROS 2 node: joins observation and command topics of one or many actors into transitions, trains LfGP, DAC or BC, publishes policy_checkpoint and eval.",
        lfgp_learner_node::param_specs(),
        lfgp_learner_node::node::run,
    )
}
