# Round 2 of docs/results/2026-12-25-quickstart-lift, seeds 7 and 8: round2.yaml with all five methods
# (BC and BC with early stopping read the same bag as the others, as bc.yaml did on seeds 4-6);
# nothing else changes.
/**:
  ros__parameters:
    main_task: lift
launch:
  ros__parameters:
    mode: in_process
    parallel_runs: 2
    seeds: [7, 8]
    methods: [lfgp, dac, multitask_bc, bc, bc_early_stop]
/**/learner:
  ros__parameters:
    method: lfgp
    scheduler: wrs_hc
    seed: 1
    hidden: 64
    disc_hidden: 128
    shared_trunk: false
    batch_size: 64
    total_env_steps: 80000
    bc_updates: 78000
    buffer_warmup: 2000
    exploration_steps: 2000
    updates_per_step: 1.0
    replay_capacity: 100000
    policy_lr: 3.0e-4
    critic_lr: 3.0e-4
    alpha_lr: 3.0e-4
    disc_lr: 3.0e-5            # 10x slower than the paper: a discriminator that separates perfectly
                               # within a few thousand updates drives every reward to about -7 and
                               # the critic apart (loss in the thousands)
    reward_clip: 3.0           # rewards (discriminator logits) within +-3: without, a discriminator
                               # that keeps winning drove rewards to about -5 and the critic loss
                               # to 70-90 after 40k, and seed 3 fell from 0.84 to 0.52
    tau: 5.0e-3
    gamma: 0.95                # short horizon: reach needs about 20 steps, and Q stays in tens
    normalize_obs: true        # expert mean and spread: positions of a few cm become visible
    initial_alpha: 0.01
    eval_every_steps: 10000    # BC: every 10k updates, so it is a curve too (two points)
    eval_episodes: 50          # the reference's 50: with 20, actors of about 0.75 scored 0.45-0.90
    eval_episode_steps: 90
    eval_threads: 2
    episode_steps: 90          # short episodes: more resets, more varied starts in a short run
    expert_pairs_per_task: 800     # the paper's 800 + 200 per task: with 200 + 50 LfGP plateaued at 0.55-0.7
    expert_extra_final_pairs: 200
    bc_lr: 3.0e-4
    publish_every_updates: 500
    checkpoint_every_updates: 5000
    out_dir: runs/qs-lift/round2-seeds78
