# Actuator targets the agent chose for one step.

std_msgs/Header header
# The step whose state this command answers; the simulator applies it to that step only.
uint64 step
# One entry per actuator, in the robot's actuator order; clipped to the action bounds.
float64[] targets
