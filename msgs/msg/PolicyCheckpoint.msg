# Learner to policy nodes: a whole set of policy weights.
std_msgs/Header header
uint64 version
uint64 env_steps
string[] tasks
string format            # "safetensors"
uint8[] data
