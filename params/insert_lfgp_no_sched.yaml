# insert / lfgp_no_sched: LfGP without a scheduler: only the main intention acts (LfGP-NS).
# The paper's settings (reference implementation: run_lfgp.py, train_lfgp_sac.py).
# Run: lfgp launch params/insert_lfgp_no_sched.yaml   (add --mode processes for separate nodes over DDS)
/**:
  ros__parameters:
    main_task: insert
launch:
  ros__parameters:
    mode: in_process        # in_process | processes
    actors: 1               # processes mode: simulator + policy node pairs
    seeds: [1, 2, 3, 4, 5]  # the paper's five seeds, each into out_dir/seed_<k> (--seeds 1 runs one)
/**/learner:
  ros__parameters:
    method: lfgp
    scheduler: fixed
    seed: 1
    hidden: 256
    disc_hidden: 256
    batch_size: 256
    total_env_steps: 4000000     # env steps
    eval_every_steps: 100000
    eval_episodes: 50
    eval_episode_steps: 360
    episode_steps: 360
    expert_pairs_per_task: 800
    expert_extra_final_pairs: 200
    out_dir: runs/insert_lfgp_no_sched
    buffer_warmup: 25000
    exploration_steps: 50000
    updates_per_step: 1.0
    replay_capacity: 4000000
    policy_lr: 1.0e-5
    critic_lr: 3.0e-4
    alpha_lr: 3.0e-4
    disc_lr: 3.0e-4
    weight_decay: 1.0e-2
    tau: 1.0e-4
    gamma: 0.99
    initial_alpha: 0.01
    gp_lambda: 10.0
    publish_every_updates: 200
    checkpoint_every_updates: 10000
