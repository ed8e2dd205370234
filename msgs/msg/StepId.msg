# Identifies one control step of one environment instance.
string env          # environment instance name, unique per actor (default: the node's namespace)
uint64 episode      # increments at each reset, starting at 0
uint32 step         # 0 for the first observation after a reset
