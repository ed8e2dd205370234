# Laptop-scale Stack, multitask BC (every task of Stack's list).
# Round 2 of the comparison sized for a 2-core machine (one run in at most 2 h, two runs at a time;
# round 1's files are in docs/results/2026-12-24-laptop-stack-final/params/). Departures from the
# paper, each with its reason, are the comments below and the table in
# docs/experiments/laptop-stack.md. Every method of this family shares the settings two of them
# share (LfGP and DAC: all but the method, the scheduler and the trunk; the BC methods: all of theirs).
# Run: lfgp launch params/laptop/stack_multitask_bc.yaml            (round 2's final seeds 4, 5, 6, two at a time)
#      lfgp launch params/laptop/stack_multitask_bc.yaml --seeds 0  (the held-out tuning seed)
/**:
  ros__parameters:
    main_task: stack
launch:
  ros__parameters:
    mode: in_process
    seeds: [4, 5, 6]           # round 1's were 1, 2, 3; 0 is the tuning seed, 10 a probe's
/**/learner:
  ros__parameters:
    method: multitask_bc
    scheduler: fixed
    shared_trunk: false        # as LfGP's: every task's policy a network of its own (round 1: the paper's shared trunk)
    hidden: 64                 # as the online methods
    batch_size: 64
    threads: 1
    bc_updates: 100000         # updates; BC at this learning rate settles within tens of thousands
    bc_lr: 3.0e-4              # the policy learning rate of LfGP and DAC (paper 1e-5 for both)
    weight_decay: 1.0e-2
    normalize_obs: true        # as LfGP and DAC
    eval_every_steps: 10000    # updates
    eval_episodes: 50
    eval_episode_steps: 360
    eval_threads: 1
    expert_pairs_per_task: 800
    expert_extra_final_pairs: 200
    checkpoint_every_updates: 50000
    out_dir: runs/laptop-round2/stack_multitask_bc
