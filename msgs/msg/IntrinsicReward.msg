# The intrinsic (RND) bonus of one step with its components.
# total = lambda_robot * ir + lambda_object * io.

std_msgs/Header header
uint64 step
# Bonus from the robot-state predictor.
float64 ir
# Bonus from the object-state predictor.
float64 io
float64 lambda_robot
float64 lambda_object
float64 total
