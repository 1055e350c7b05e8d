# ROS 2 parameters for ppo on Lifter-v0 (softmanip node ... --ros-args --params-file THIS).
# Wildcard node names, so the file serves every namespace (/env0/simulator, /env1/simulator).
/**/simulator:
  ros__parameters:
    task: Lifter-v0
    body: lifter_bot
    seed: 0
/**/ppo_agent:
  ros__parameters:
    task: Lifter-v0
    body: lifter_bot
    method: ppo
    seed: 0
    total_steps: 1000000
