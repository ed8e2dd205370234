# Published by whoever chooses intentions, at every switch.
std_msgs/Header header
StepId id                # the step at which this intention starts
string task
string[] tasks           # the task list the index refers to
uint8 index
string scheduler         # "wrs", "wrs_hc", "learned", "conditional", "fixed", "recycle", "guide", ...
float32[] probabilities  # the distribution the choice was drawn from (empty if not random)
