# Stack expert-sampling ablation (LfGP and DAC in the paper): without the two additions to
# plain adversarial imitation, i.e. no expert rows in the policy and Q batches
# (expert_sac_rate 0) and the discriminator's expert rows drawn uniformly from each buffer
# instead of 95 % from the final pairs.
#   lfgp launch params/stack_dac.yaml --out runs/stack_dac_uniform --ros-args --params-file params/ablations/uniform_expert_sampling.yaml
/**/learner:
  ros__parameters:
    expert_sampling: uniform
    expert_sac_rate: 0.0
