# Stack dataset ablation: the expert data subsampled, every 20th step of each demonstration
# kept (and its last), as DAC and GAIL subsample theirs; the extra final pairs stay.
#   lfgp launch params/stack_lfgp.yaml --out runs/stack_lfgp_subsample_20 --ros-args --params-file params/ablations/subsample_20.yaml
/**/learner:
  ros__parameters:
    expert_subsample_every: 20
