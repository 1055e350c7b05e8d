# The extrinsic (task) outcome of one step, as the environment's step() returns it.

std_msgs/Header header
uint64 step
uint32 episode
float64 reward
bool terminated
bool truncated
# The task's success condition fired (the reward already carries its bonus).
bool success
# The robot self-collision test fired (the reward already carries its penalty).
bool unstable
