# One observation of the LfGP play environment (simulator or real robot).
std_msgs/Header header   # stamp: simulation (or robot) time; frame_id: robot base frame
StepId id
float32[59] state        # the 59-D observation layout, in reference order
bool truncated           # true on the last observation of an episode (time limit reached)
