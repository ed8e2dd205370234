# insert / bc: single-task behavioural cloning on the main task.
# Expert data: 5,600 + 1,400 pairs of the main task (expert_pairs_per_task and
# expert_extra_final_pairs times the task list's 7 tasks), as many as the multitask methods read in all.
# The paper's settings (reference implementation: run_lfgp.py, train_lfgp_sac.py).
# Run: lfgp launch params/insert_bc.yaml   (add --mode processes for separate nodes over DDS)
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
    method: bc
    scheduler: fixed
    seed: 1
    hidden: 256
    disc_hidden: 256
    batch_size: 256
    total_env_steps: 4000000     # updates (the same count as LfGP)
    eval_every_steps: 100000
    eval_episodes: 50
    eval_episode_steps: 360
    episode_steps: 360
    expert_pairs_per_task: 800
    expert_extra_final_pairs: 200
    out_dir: runs/insert_bc
    bc_lr: 1.0e-5
