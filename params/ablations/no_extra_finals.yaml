# Stack dataset ablation: the 200 extra final pairs of each task replaced by 200 regular
# pairs, 1,000 + 0 per task (DAC and BC: 6,000 + 0 of the main task).
#   lfgp launch params/stack_lfgp.yaml --out runs/stack_lfgp_no_extra_finals --ros-args --params-file params/ablations/no_extra_finals.yaml
/**/learner:
  ros__parameters:
    expert_pairs_per_task: 1000
    expert_extra_final_pairs: 0
