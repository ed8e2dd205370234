# Laptop-scale Stack, LfGP (weighted random + handcrafted scheduler).
# Round 2 of the comparison sized for a 2-core machine (one run in at most 2 h, two runs at a time;
# round 1's files are in docs/results/2026-12-24-laptop-stack-final/params/). Departures from the
# paper, each with its reason, are the comments below and the table in
# docs/experiments/laptop-stack.md. Every method of this family shares the settings two of them
# share (LfGP and DAC: all but the method, the scheduler and the trunk; the BC methods: all of theirs).
# Run: lfgp launch params/laptop/stack_lfgp.yaml            (round 2's final seeds 4, 5, 6, two at a time)
#      lfgp launch params/laptop/stack_lfgp.yaml --seeds 0  (the held-out tuning seed)
/**:
  ros__parameters:
    main_task: stack
launch:
  ros__parameters:
    mode: in_process
    seeds: [4, 5, 6]           # round 1's were 1, 2, 3; 0 is the tuning seed, 10 a probe's
/**/learner:
  ros__parameters:
    method: lfgp
    scheduler: wrs_hc
    shared_trunk: false        # round 1 had the paper's shared trunk: at 64 units LfGP's Stack head never learnt
                               # on it (probes 5-8); every task gets DAC's separate policy and twin Q networks
    hidden: 64                 # paper 256: the budget (64-unit LfGP updates ~4x faster here)
    disc_hidden: 128           # paper 256; round 1 had 64: six tasks on one 64-unit discriminator gave LfGP's
                               # Stack head no Stack reward (probes 4 and 8); DAC gets the same width
    batch_size: 64             # paper 256
    threads: 1                 # at 64 units one thread is as fast as two: two runs at a time
    total_env_steps: 600000    # paper 2M, round 1 1M: LfGP without the trunk runs at 100-150 env steps/s here
                               # (probe 8: 96 min to 600k), two runs at a time
    buffer_warmup: 10000       # paper 25k, about halved with the budget
    exploration_steps: 25000   # paper 50k, halved with the budget
    updates_per_step: 1.0
    replay_capacity: 1000000   # holds the whole run (no overwrite), as the paper
    policy_lr: 3.0e-4          # paper 1e-5: at 1e-5 the quick start learned too slowly for its budget
    critic_lr: 3.0e-4
    alpha_lr: 3.0e-4
    disc_lr: 3.0e-6            # paper 3e-4: tuning trials 1-2 (3e-5) saw the discriminator win within 100k updates
                               # (BCE 0.01) and every head collapse; at 3e-6 its BCE stayed at 0.12-0.24
    reward_clip: 0.0           # none, as the paper: at the quick start's 3, trial 1 saw every reward at the clip
                               # (discriminator BCE 0.01 by 200k) and no head learn; unclipped the logits keep
                               # ranking states by how far they are from the demonstrations
    weight_decay: 1.0e-2
    tau: 5.0e-3                # paper 1e-4: the quick start's faster target for a shorter run
    gamma: 0.95                # paper 0.99: with 90-step episodes (tuning trial 4); Q stays in tens, not hundreds
    initial_alpha: 0.01
    gp_lambda: 10.0
    normalize_obs: true        # not in the paper: the quick start's expert-statistics normalisation
    episode_steps: 90          # paper 360: more resets, more starts near the blocks (the quick start's finding;
                               # tuning trial 4); evaluation episodes stay 360 steps
    eval_every_steps: 100000
    eval_episodes: 50
    eval_episode_steps: 360
    eval_threads: 1
    expert_pairs_per_task: 800
    expert_extra_final_pairs: 200
    publish_every_updates: 500
    checkpoint_every_updates: 50000
    out_dir: runs/laptop-round2/stack_lfgp
