# One evaluation round of the learner or the evaluator.
std_msgs/Header header
uint64 env_steps
uint64 updates
string[] tasks
float32[] success_rate
float32[] mean_return    # hand-crafted return, where known
uint32 episodes_per_task
