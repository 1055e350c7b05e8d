# State of the soft robot after one simulation step.
#
# Point arrays are interleaved per point: [x0, y0, x1, y1, ...] (simulator length units, one voxel = 0.1; per second of simulated time),
# so point i is at indices 2i and 2i+1 and both arrays have the same even length.

# stamp = simulated time of this step; frame_id = the world frame.
std_msgs/Header header
# Global step index of the run (not reset between episodes); the lockstep key.
uint64 step
# Episode counter, starting at 0.
uint32 episode
float64[] point_positions
float64[] point_velocities
# Mean of the point positions and of the point velocities: [x, y].
float64[2] center_of_mass
float64[2] center_of_mass_velocity
# The robot's part of the policy observation, in the environment's observation-layout order.
float64[] features
# True on an episode's final state (the state its last step reached); the reset state of
# episode + 1 follows with the same step. Lets a consumer that reads no StepOutcome see episode ends.
bool episode_end
