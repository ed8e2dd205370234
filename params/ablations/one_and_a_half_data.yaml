# Stack dataset ablation: one and a half times the expert data, 1,200 + 300 pairs per task
# (DAC and BC: 7,200 + 1,800 of the main task).
#   lfgp launch params/stack_lfgp.yaml --out runs/stack_lfgp_1.5x_data --ros-args --params-file params/ablations/one_and_a_half_data.yaml
/**/learner:
  ros__parameters:
    expert_pairs_per_task: 1200
    expert_extra_final_pairs: 300
