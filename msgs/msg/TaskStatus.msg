# Privileged task state, published by the simulator only (a real robot need not).
std_msgs/Header header
StepId id
string[] tasks
bool[] success           # latched success per task (reference hold rule)
float32[] reward         # hand-crafted dense reward per task, for SAC-X experts
