//! Every parameter file in `params/` is valid for the nodes it addresses, and the paper's files
//! say what the code's defaults say (one source of truth, checked both ways).

use lfgp_learner_node::{RunSettings, param_specs};
use lfgp_runtime::{NodeIdentity, Params, RosArgs};
use std::path::{Path, PathBuf};

fn params_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")
}

fn resolve(file: &Path, node: &str, specs: Vec<lfgp_runtime::ParamSpec>) -> Params {
    let args = RosArgs::split(["--ros-args".to_string(), "--params-file".into(), file.display().to_string()]).unwrap().1;
    let identity = NodeIdentity::resolve("/lfgp", node, &args).unwrap();
    Params::resolve(specs, &args, &identity).unwrap_or_else(|e| panic!("{}: {e}", file.display()))
}

#[test]
fn every_experiment_file_is_complete_and_valid() {
    let tasks = ["stack", "unstack_stack", "bring", "insert"];
    let methods = ["lfgp", "lfgp_wrs", "lfgp_learned", "lfgp_no_sched", "dac", "multitask_bc", "bc", "bc_early_stop"];
    for task in tasks {
        for method in methods {
            let file = params_dir().join(format!("{task}_{method}.yaml"));
            assert!(file.is_file(), "{} is missing", file.display());
            let s = RunSettings::from_params(&resolve(&file, "learner", param_specs())).unwrap();
            assert_eq!(s.main.name(), task, "{}", file.display());
            let expected_method = if method.starts_with("lfgp") { "lfgp" } else { method };
            assert_eq!(s.method.name(), expected_method, "{}", file.display());
            let scheduler = match method {
                "lfgp" => "wrs_hc",
                "lfgp_wrs" => "wrs",
                "lfgp_learned" => "learned",
                _ => "fixed",
            };
            assert_eq!(s.scheduler.name(), scheduler, "{}", file.display());
            assert_eq!(s.total_env_steps, if task == "insert" { 4_000_000 } else { 2_000_000 }, "{}", file.display());
            assert_eq!((s.eval_every, s.eval_episodes, s.seed), (100_000, 50, 1), "{}", file.display());
            // The paper's hyperparameters are the code's defaults, both ways.
            assert_eq!(s.online.learner, lfgp_learner::LearnerConfig::default(), "{}", file.display());
            let defaults = RunSettings::from_params(&resolve(&file, "nobody", param_specs())).unwrap();
            assert_eq!(s.online.learner, defaults.online.learner, "{}", file.display());
            assert_eq!(
                (s.online.batch_size, s.online.buffer_warmup, s.exploration_steps, s.online.replay_capacity),
                (256, 25_000, 50_000, 4_000_000),
                "{}",
                file.display()
            );
            assert_eq!((s.online.sizes.hidden, s.online.sizes.disc_hidden), (256, 256), "{}", file.display());
            assert_eq!(s.bc.lr, 1e-5, "{}", file.display());
            // The reference's expert sampling, and raw observations.
            assert_eq!((s.online.final_proportion, s.online.expert_rate, s.online.normalize_obs), (0.95, 0.1, false), "{}", file.display());
            assert_eq!(s.expert_noise, lfgp_expert::DEFAULT_NOISE, "{}: the collections' one noise level", file.display());
            assert_eq!(s.tasks.len(), if s.method.multitask() { lfgp_sim::tasks::task_list(s.main).len() } else { 1 });
        }
    }
}

#[test]
fn the_quickstart_file_is_valid() {
    let file = params_dir().join("quickstart.yaml");
    let s = RunSettings::from_params(&resolve(&file, "learner", param_specs())).unwrap();
    assert_eq!(s.main.name(), "lift");
    // The settings LfGP shares with DAC (the discriminator) and with multitask BC (the trunk).
    assert_eq!((s.online.sizes.disc_hidden, s.online.sizes.shared_trunk), (128, false));
    assert!(s.total_env_steps <= 100_000);
    assert_eq!(s.online.learner.reward_clip, 3.0, "the quick start bounds its rewards");
}

/// The run settings of a learner section holding `lines` (each indented by four spaces), written to `file`.
fn learner_settings(file: &Path, lines: &str) -> anyhow::Result<RunSettings> {
    std::fs::write(file, format!("/**/learner:\n  ros__parameters:\n{lines}")).unwrap();
    RunSettings::from_params(&resolve(file, "learner", param_specs()))
}

/// `grad_clip` sets the clipping norm of the three SAC groups (10 by default, the reference's),
/// 0 turns it off; the discriminator stays unclipped either way.
#[test]
fn grad_clip_reaches_every_sac_group() {
    let dir_scratch = lfgp_test_support::scratch("grad-clip");
    let file = dir_scratch.path().join("clip.yaml");
    let groups = |text: &str| {
        let l = learner_settings(&file, &format!("    method: lfgp\n{text}")).unwrap().online.learner;
        let sac = l.sac;
        assert_eq!(l.disc_optimizer.max_grad_norm, None, "{text}");
        [sac.critic_optimizer.max_grad_norm, sac.policy_optimizer.max_grad_norm, sac.alpha_optimizer.max_grad_norm]
    };
    assert_eq!(groups(""), [Some(10.0); 3]);
    assert_eq!(groups("    grad_clip: 2.5\n"), [Some(2.5); 3]);
    assert_eq!(groups("    grad_clip: 0.0\n"), [None; 3]);
}

/// `shared_trunk` reaches the network sizes (and so the checkpoints, which refuse a resume into
/// the other layout): true by default, the paper's network.
#[test]
fn shared_trunk_reaches_the_network_sizes() {
    let dir_scratch = lfgp_test_support::scratch("shared-trunk");
    let file = dir_scratch.path().join("trunk.yaml");
    let shared = |text: &str| learner_settings(&file, &format!("    method: lfgp\n{text}")).unwrap().online.sizes.shared_trunk;
    assert!(shared(""));
    assert!(!shared("    shared_trunk: false\n"));
}

/// `auxiliary_tasks: false` gives a multitask method the main task alone (one head, one
/// expert buffer of the multitask share), and LfGP then only the fixed scheduler.
#[test]
fn without_auxiliary_tasks_a_multitask_method_learns_the_main_task_alone() {
    let dir_scratch = lfgp_test_support::scratch("aux-tasks");
    let file = dir_scratch.path().join("aux.yaml");
    let settings = |text: &str| learner_settings(&file, &format!("    main_task: stack\n{text}"));
    let full = settings("    method: lfgp\n    scheduler: fixed\n").unwrap();
    assert_eq!((full.tasks.len(), full.main_index, full.online.sizes.tasks), (6, 2, 6));
    for method in ["lfgp", "multitask_bc"] {
        let alone = settings(&format!("    method: {method}\n    scheduler: fixed\n    auxiliary_tasks: false\n")).unwrap();
        assert_eq!(alone.task_names(), ["stack"], "{method}");
        assert_eq!((alone.main_index, alone.online.sizes.tasks, alone.online.main_index), (0, 1, 0), "{method}");
        assert_eq!(lfgp_learner_node::experts::expert_shares(&alone), [(800, 200)], "{method}: the multitask share of one task");
    }
    let err = settings("    method: lfgp\n    auxiliary_tasks: false\n").unwrap_err().to_string();
    assert!(err.contains("auxiliary_tasks") && err.contains("scheduler fixed"), "{err}");
}

#[test]
fn wrong_values_are_refused_with_the_parameter_named() {
    let dir_scratch = lfgp_test_support::scratch("params");
    let dir = dir_scratch.path().to_path_buf();
    let file = dir.join("bad.yaml");
    for (text, name) in [
        ("method: ppo", "method"),
        ("hidden: -3", "hidden"),
        ("main_task: fly", "main_task"),
        ("updates_per_step: many", "updates_per_step"),
        ("expert_noise: -0.1", "expert_noise"),
        ("reward_clip: -1.0", "reward_clip"),
        ("grad_clip: -1.0", "grad_clip"),
    ] {
        std::fs::write(&file, format!("/**/learner:\n  ros__parameters:\n    {text}\n")).unwrap();
        let args = RosArgs::split(["--ros-args".to_string(), "--params-file".into(), file.display().to_string()]).unwrap().1;
        let identity = NodeIdentity::resolve("/lfgp", "learner", &args).unwrap();
        let err = Params::resolve(param_specs(), &args, &identity).unwrap_err().to_string();
        assert!(err.contains(name), "{text}: {err}");
    }
}

/// `expert_noise` reaches the scripted collection: the same seed and sizes with and without
/// noise give demonstrations whose actions differ, and the noisy ones stay in [−1, 1].
#[test]
fn expert_noise_perturbs_the_collected_demonstrations() {
    let dir_scratch = lfgp_test_support::scratch("expert-noise");
    let dir = dir_scratch.path().join("expert-noise");
    let collect = |noise: f64| {
        let out = dir.join(format!("noise_{noise}"));
        let text = format!(
            "/**/learner:\n  ros__parameters:\n    method: lfgp\n    main_task: reach\n    expert_pairs_per_task: 2\n    expert_extra_final_pairs: 0\n    expert_noise: {noise:?}\n    out_dir: {}\n",
            out.display()
        );
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join(format!("noise_{noise}.yaml"));
        std::fs::write(&file, text).unwrap();
        let s = RunSettings::from_params(&resolve(&file, "learner", param_specs())).unwrap();
        assert_eq!(s.expert_noise, noise as f32);
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let bags = lfgp_learner_node::experts::expert_bags(&s, &stop).unwrap();
        let data = lfgp_bags::read_expert_buffers(&bags).unwrap();
        data.tasks.get("reach").expect("reach demonstrations").actions.clone()
    };
    let (quiet, noisy) = (collect(0.0), collect(0.2));
    assert!(!quiet.is_empty() && !noisy.is_empty());
    assert!(noisy.iter().all(|a| (-1.0..=1.0).contains(a)));
    let n = quiet.len().min(noisy.len());
    let differing = quiet[..n].iter().zip(&noisy[..n]).filter(|(a, b)| (*a - *b).abs() > 1e-6).count();
    assert!(differing > n / 2, "{differing} of {n} action components differ");
}

/// `bc_updates` sets the length of BC runs only: LfGP from the same file keeps
/// `total_env_steps`, and 0 leaves BC at `total_env_steps` too.
#[test]
fn bc_updates_lengthens_bc_runs_only() {
    let dir_scratch = lfgp_test_support::scratch("bc-updates");
    let dir = dir_scratch.path().to_path_buf();
    let total = |method: &str, bc_updates: u64| {
        let file = dir.join(format!("{method}_{bc_updates}.yaml"));
        std::fs::write(&file, format!("/**/learner:\n  ros__parameters:\n    method: {method}\n    main_task: reach\n    total_env_steps: 70000\n    bc_updates: {bc_updates}\n")).unwrap();
        let s = RunSettings::from_params(&resolve(&file, "learner", param_specs())).unwrap();
        if !s.method.online() {
            assert_eq!(s.bc.total_updates, s.total_env_steps);
        }
        s.total_env_steps
    };
    assert_eq!(total("lfgp", 20_000), 70_000);
    assert_eq!(total("multitask_bc", 20_000), 20_000);
    assert_eq!(total("bc", 20_000), 20_000);
    assert_eq!(total("multitask_bc", 0), 70_000);
}

/// The ablation files layer over any experiment file and change only what their ablation is.
#[test]
fn ablation_files_change_only_their_ablations_settings() {
    let resolve_with = |base: &str, ablation: &str| {
        let (base, ablation) = (params_dir().join(base), params_dir().join("ablations").join(ablation));
        let args = RosArgs::split([
            "--ros-args".to_string(),
            "--params-file".into(),
            base.display().to_string(),
            "--params-file".into(),
            ablation.display().to_string(),
        ])
        .unwrap()
        .1;
        let identity = NodeIdentity::resolve("/lfgp", "learner", &args).unwrap();
        RunSettings::from_params(&Params::resolve(param_specs(), &args, &identity).unwrap()).unwrap()
    };
    let plain = RunSettings::from_params(&resolve(&params_dir().join("stack_lfgp.yaml"), "learner", param_specs())).unwrap();
    let pairs = |s: &RunSettings| (s.expert_pairs_per_task, s.expert_extra_final_pairs);
    assert_eq!(pairs(&plain), (800, 200));
    assert_eq!(pairs(&resolve_with("stack_lfgp.yaml", "half_data.yaml")), (400, 100));
    assert_eq!(pairs(&resolve_with("stack_dac.yaml", "one_and_a_half_data.yaml")), (1200, 300));
    assert_eq!(pairs(&resolve_with("stack_bc.yaml", "no_extra_finals.yaml")), (1000, 0));
    let sub = resolve_with("stack_multitask_bc.yaml", "subsample_20.yaml");
    assert_eq!((sub.expert_subsample_every, pairs(&sub)), (20, (800, 200)));
    assert_eq!(plain.expert_subsample_every, 1);
    let uniform = resolve_with("stack_dac.yaml", "uniform_expert_sampling.yaml");
    assert!(uniform.online.uniform_expert_sampling && !plain.online.uniform_expert_sampling);
    assert_eq!((uniform.online.expert_rate, plain.online.expert_rate), (0.0, 0.1));
    // Nothing else moves.
    let mut same = uniform.clone();
    same.online.uniform_expert_sampling = false;
    same.online.expert_rate = 0.1;
    assert_eq!(format!("{:?}", same.online), format!("{:?}", resolve_with("stack_dac.yaml", "half_data.yaml").online));
}

/// Single-task baselines read as many main-task pairs as the multitask methods read in all.
#[test]
fn single_task_baselines_read_the_task_lists_total_of_the_main_task() {
    for (task, tasks) in [("stack", 6), ("unstack_stack", 6), ("bring", 6), ("insert", 7)] {
        for method in ["dac", "bc", "bc_early_stop"] {
            let s =
                RunSettings::from_params(&resolve(&params_dir().join(format!("{task}_{method}.yaml")), "learner", param_specs())).unwrap();
            assert_eq!(lfgp_learner_node::experts::expert_shares(&s), vec![(800 * tasks, 200 * tasks)], "{task}_{method}");
        }
        let s = RunSettings::from_params(&resolve(&params_dir().join(format!("{task}_lfgp.yaml")), "learner", param_specs())).unwrap();
        assert_eq!(lfgp_learner_node::experts::expert_shares(&s), vec![(800, 200); tasks], "{task}_lfgp");
    }
}

/// One collection serves every method: a DAC run's collection holds the multitask share of
/// every task and the task list's total of the main task; DAC reads that total, LfGP from the
/// same bag the multitask share of each task.
#[test]
fn one_collection_gives_every_method_its_share() {
    let scratch = lfgp_test_support::scratch("fair-data");
    let out = scratch.path().join("dac");
    let file = scratch.path().join("dac.yaml");
    let text = format!(
        "/**/learner:\n  ros__parameters:\n    method: dac\n    main_task: reach\n    expert_pairs_per_task: 6\n    expert_extra_final_pairs: 2\n    out_dir: {}\n",
        out.display()
    );
    std::fs::write(&file, text).unwrap();
    let dac = RunSettings::from_params(&resolve(&file, "learner", param_specs())).unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let bags = lfgp_learner_node::experts::expert_bags(&dac, &stop).unwrap();
    let tasks = lfgp_sim::tasks::task_list(lfgp_sim::Task::Reach);
    let data = lfgp_bags::read_expert_buffers(&bags).unwrap();
    for task in &tasks {
        let buffer = data.task(task.name()).unwrap();
        let share = if *task == lfgp_sim::Task::Reach { tasks.len() } else { 1 };
        assert_eq!(buffer.len(), (6 + 2) * share, "{task}: collected");
        assert_eq!(buffer.protocol_share(6 * share, 2 * share).buffer, *buffer, "{task}: read back whole at its own share");
    }
    let read = lfgp_learner_node::experts::load_expert_buffers(&dac, &bags).unwrap();
    assert_eq!((read.tasks(), read.transitions()), (1, (6 + 2) * tasks.len()));
    let mut lfgp = dac.clone();
    lfgp.method = lfgp_learner::trainer::Method::Lfgp;
    lfgp.tasks = tasks.clone();
    let read = lfgp_learner_node::experts::load_expert_buffers(&lfgp, &bags).unwrap();
    assert_eq!(read.tasks(), tasks.len());
    for (i, task) in tasks.iter().enumerate() {
        assert_eq!(read.task(i).len(), 6 + 2, "{task}");
    }
}

/// The laptop-scale family: one file per method of Stack, every setting that two methods share
/// the same in both (LfGP and DAC all but the method, scheduler and trunk, the two BC methods all of
/// theirs, BC's learning rate the online policy's), the paper's data protocol, and a budget that
/// fits the family's two hours a run.
#[test]
fn laptop_files_share_every_setting_their_methods_share() {
    let laptop = |method: &str| {
        let file = params_dir().join("laptop").join(format!("stack_{method}.yaml"));
        assert!(file.is_file(), "{} is missing", file.display());
        let s = RunSettings::from_params(&resolve(&file, "learner", param_specs())).unwrap();
        assert_eq!((s.main.name(), s.method.name()), ("stack", method), "{}", file.display());
        assert_eq!((s.expert_pairs_per_task, s.expert_extra_final_pairs), (800, 200), "{}", file.display());
        assert_eq!(s.expert_noise, lfgp_expert::DEFAULT_NOISE, "{}", file.display());
        assert_eq!((s.eval_episodes, s.eval_episode_steps, s.threads), (50, 360, 1), "{}", file.display());
        s
    };
    let (lfgp, dac, mbc, bc, early) = (laptop("lfgp"), laptop("dac"), laptop("multitask_bc"), laptop("bc"), laptop("bc_early_stop"));
    assert_eq!((lfgp.scheduler.name(), dac.scheduler.name()), ("wrs_hc", "fixed"));
    let online = |s: &RunSettings| {
        let o = &s.online;
        format!(
            "{:?}",
            (
                &o.learner,
                o.sizes.hidden,
                o.sizes.disc_hidden,
                o.batch_size,
                o.buffer_warmup,
                o.updates_per_step,
                o.replay_capacity,
                o.final_proportion,
                o.uniform_expert_sampling,
                o.expert_rate,
                o.normalize_obs,
                (s.exploration_steps, s.total_env_steps, s.episode_steps, s.eval_every),
            )
        )
    };
    assert_eq!(online(&lfgp), online(&dac), "LfGP and DAC differ in more than the method");
    assert!(lfgp.total_env_steps <= 1_000_000 && lfgp.online.replay_capacity as u64 >= lfgp.total_env_steps);
    // The settings the tuning trials chose (docs/experiments/laptop-stack.md), for both.
    assert_eq!((lfgp.online.learner.sac.gamma, lfgp.episode_steps, lfgp.online.learner.reward_clip), (0.95, 90, 0.0));
    assert_eq!(lfgp.online.learner.disc_optimizer.lr, 3e-6);
    // Round 2's changes: a 128-unit discriminator for both online methods, 600 k env steps, and
    // every task on networks of its own for both multitask methods.
    assert_eq!((lfgp.online.sizes.disc_hidden, lfgp.total_env_steps), (128, 600_000));
    assert!(!lfgp.online.sizes.shared_trunk && !mbc.online.sizes.shared_trunk, "LfGP and multitask BC without the trunk");
    assert_eq!(format!("{:?}", mbc.bc), format!("{:?}", bc.bc), "the BC methods differ in more than the method");
    assert_eq!(format!("{:?}", early.bc), format!("{:?}", bc.bc), "the BC methods differ in more than the method");
    assert_eq!(early.bc_patience, 100);
    assert_eq!((mbc.online.sizes.hidden, mbc.online.normalize_obs), (lfgp.online.sizes.hidden, lfgp.online.normalize_obs));
    assert_eq!(mbc.bc.lr, lfgp.online.learner.sac.policy_optimizer.lr, "BC learns at the online methods' policy rate");
    assert_eq!(lfgp_learner_node::experts::expert_shares(&dac), vec![(4_800, 1_200)]);
    assert_eq!(lfgp_learner_node::experts::expert_shares(&bc), vec![(4_800, 1_200)]);
    assert_eq!(lfgp_learner_node::experts::expert_shares(&early), vec![(4_800, 1_200)]);
    assert_eq!(lfgp_learner_node::experts::expert_shares(&mbc), vec![(800, 200); 6]);
}
