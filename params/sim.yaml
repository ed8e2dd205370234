# The simulator node's parameters, with their defaults (sim_node --help explains each).
# Use: sim_node --ros-args --params-file params/sim.yaml
/**/sim:
  ros__parameters:
    seed: 0                  # episode k resets with seed + k
    variant: auto            # auto (the main task's: unstack_stack for it, else ""), "" or "unstack_stack"
    main_task: stack         # the task list judged on task_status
    mode: lockstep           # lockstep | realtime
    rate_hz: 20.0            # realtime mode only
    lockstep_repeat_ms: 100  # re-publish the pending observation while waiting
    auto_reset: true
    max_episodes: 0          # 0: until shut down
    env_name: ""             # StepId.env; default the node's namespace
    frame_id: panda_link0
    visual_rate_hz: 20.0     # cap on tf, joint_states, wrench, markers
    publish_clock: false     # publish /clock (simulation time) and stamp with it
