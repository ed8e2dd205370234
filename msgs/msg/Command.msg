# One action answering one observation.
std_msgs/Header header
StepId id                # the observation this command answers
float32[4] action        # [dx, dy, dz, grip] in [-1, 1]; 1.0 on an axis = 1 cm per control step;
                         # grip < 0 opens, grip >= 0 closes (the reference code's rule)
string task              # the intention / demonstrated task that produced this action
string source            # who produced it: "policy", "scheduler:<name>", "expert:scripted", "teleop:keyboard", ...
