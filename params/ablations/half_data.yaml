# Stack dataset ablation (the paper's section on dataset ablations): half the expert data,
# 400 + 100 pairs per task (DAC and BC: 2,400 + 600 of the main task).
# Layer it over any method's file, into its own directory:
#   lfgp launch params/stack_lfgp.yaml --out runs/stack_lfgp_half_data --ros-args --params-file params/ablations/half_data.yaml
/**/learner:
  ros__parameters:
    expert_pairs_per_task: 400
    expert_extra_final_pairs: 100
