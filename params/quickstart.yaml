# The quick start (the README's main command): on a 2-core CPU, in one process.
# Collects scripted demonstrations of lift's task list, trains a reduced LfGP (small networks,
# short warm-up, faster policy learning rate, normalised observations, a slower discriminator,
# clipped rewards, gamma 0.95), DAC with the same settings, and multitask BC on the same bag,
# evaluates each every 10k env steps (BC: updates) and at the end, and writes
# runs/quickstart/<method>/{eval.csv,learning_curves.png,eval_table.md} and
# runs/quickstart/comparison.png. Why each reduction: docs/experiments/quickstart.md.
/**:
  ros__parameters:
    main_task: lift             # reach until 25 Dec: too short a task to separate the methods
launch:
  ros__parameters:
    mode: in_process
    methods: [lfgp, dac, multitask_bc]   # two at a time on two cores, same expert bag; DAC reads the main task's single-task share
/**/learner:
  ros__parameters:
    method: lfgp
    scheduler: wrs_hc          # the handcrafted lists for lift (seed-0 trial: 0.76 against wrs's 0.38)
    seed: 1
    hidden: 64
    disc_hidden: 128           # LfGP and DAC: 64 units for every task's discriminator held LfGP's lift head back
    shared_trunk: false        # LfGP and multitask BC: every task on networks of its own (with the trunk LfGP's
                               # lift ended at 0.42 +- 0.06 over seeds 1-3, without it 0.85 +- 0.04 over 4-6)
    batch_size: 64
    total_env_steps: 80000     # LfGP's lift head still rose at 70k; 80k fits the 20-minute budget
    bc_updates: 78000          # as many updates as LfGP's, as the paper (seed-0 trial: 0.76 against 0.64 at 20k)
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
    gamma: 0.95                # short horizon: 90-step episodes, and Q stays in tens
    normalize_obs: true        # expert mean and spread: positions of a few cm become visible
    initial_alpha: 0.01
    eval_every_steps: 10000    # BC: every 10k updates, so it is a curve too
    eval_episodes: 50          # the reference's 50: with 20, actors of about 0.75 scored 0.45-0.90
    eval_episode_steps: 90
    eval_threads: 2
    episode_steps: 90          # short episodes: more resets, more varied starts in a short run
    expert_pairs_per_task: 800     # the paper's 800 + 200 per task: with 200 + 50 LfGP's reach plateaued at 0.55-0.7
    expert_extra_final_pairs: 200
    bc_lr: 3.0e-4
    publish_every_updates: 500
    checkpoint_every_updates: 5000
    out_dir: runs/quickstart
