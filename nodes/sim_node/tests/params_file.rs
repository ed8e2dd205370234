//! `params/sim.yaml` is a valid parameter file for the simulator node and states its defaults;
//! every experiment file starts the simulator with its main task's resets.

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

/// A simulator started from an experiment's file resets as that experiment trains: green on
/// blue for every `unstack_stack_*` file, the default elsewhere; an explicit `variant` wins.
#[test]
fn experiment_files_start_the_simulator_with_their_main_tasks_resets() {
    use lfgp_sim::ResetVariant;
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../params");
    let node = NodeIdentity { namespace: "/actor_1".into(), name: "sim".into() };
    let mut unstack_files = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let file = entry.unwrap().path();
        let name = file.file_name().unwrap().to_string_lossy().to_string();
        if !name.ends_with(".yaml") || name == "sim.yaml" {
            continue;
        }
        let (_, args) = RosArgs::split(["--ros-args".to_string(), "--params-file".into(), file.display().to_string()]).unwrap();
        let params = Params::resolve(lfgp_sim_node::param_specs(), &args, &node).unwrap();
        let expected = if name.starts_with("unstack_stack_") { ResetVariant::UnstackStack } else { ResetVariant::Default };
        unstack_files += usize::from(expected == ResetVariant::UnstackStack);
        assert_eq!(lfgp_sim_node::reset_variant(&params).unwrap(), expected, "{name}");
    }
    assert!(unstack_files >= 8, "{unstack_files} unstack_stack files");
    let file = format!("{dir}/stack_lfgp.yaml");
    let (_, args) = RosArgs::split(["--ros-args", "--params-file", &file, "-p", "variant:=unstack_stack"]).unwrap();
    let params = Params::resolve(lfgp_sim_node::param_specs(), &args, &node).unwrap();
    assert_eq!(lfgp_sim_node::reset_variant(&params).unwrap(), ResetVariant::UnstackStack);
}
