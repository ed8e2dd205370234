//! `params/sim.yaml` is a valid parameter file for the simulator node and states its defaults.

use lfgp_runtime::{NodeIdentity, Params, RosArgs};

#[test]
fn shipped_sim_params_file_loads_and_matches_the_declared_defaults() {
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/sim.yaml");
    let (_, args) = RosArgs::split(["--ros-args", "--params-file", file]).unwrap();
    let node = NodeIdentity { namespace: "/actor_1".into(), name: "sim".into() };
    let params = Params::resolve(lfgp_sim_node::param_specs(), &args, &node).unwrap();
    let from_file = lfgp_runtime::params::read_params_file(std::path::Path::new(file), &node).unwrap();
    assert_eq!(from_file.len(), lfgp_sim_node::param_specs().len(), "the file lists every parameter");
    for spec in lfgp_sim_node::param_specs() {
        assert_eq!(params.get(&spec.name), spec.default, "{} in params/sim.yaml differs from the node's default", spec.name);
    }
}
