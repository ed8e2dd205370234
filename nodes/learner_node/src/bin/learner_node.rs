//! `learner_node`: the LfGP learner as a ROS 2 node (same as `lfgp learn`).
fn main() -> std::process::ExitCode {
    lfgp_learner_node::node::main()
}
