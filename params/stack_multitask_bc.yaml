# stack / multitask_bc: multitask behavioural cloning (every task of the list, same update count and evaluation cadence).
# The paper's settings (reference implementation: run_lfgp.py, train_lfgp_sac.py).
# Run: lfgp launch params/stack_multitask_bc.yaml   (add --mode processes for separate nodes over DDS)
/**:
  ros__parameters:
    main_task: stack
launch:
  ros__parameters:
    mode: in_process        # in_process | processes
    actors: 1               # processes mode: simulator + policy node pairs
    seeds: [1, 2, 3, 4, 5]  # the paper's five seeds, each into out_dir/seed_<k> (--seeds 1 runs one)
/**/learner:
  ros__parameters:
    method: multitask_bc
    scheduler: fixed
    seed: 1
    hidden: 256
    disc_hidden: 256
    batch_size: 256
    total_env_steps: 2000000     # updates (the same count as LfGP)
    eval_every_steps: 100000
    eval_episodes: 50
    eval_episode_steps: 360
    episode_steps: 360
    expert_pairs_per_task: 800
    expert_extra_final_pairs: 200
    out_dir: runs/stack_multitask_bc
    bc_lr: 1.0e-5
