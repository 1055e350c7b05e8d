# ROS 2 parameters for rnd on Catcher-v0 (softmanip node ... --ros-args --params-file THIS).
# Wildcard node names, so the file serves every namespace (/env0/simulator, /env1/simulator).
/**/simulator:
  ros__parameters:
    task: Catcher-v0
    body: catcher_bot
    seed: 0
/**/ppo_agent:
  ros__parameters:
    task: Catcher-v0
    body: catcher_bot
    method: rnd
    seed: 0
    total_steps: 1000000
/**/intrinsic_reward:
  ros__parameters:
    task: Catcher-v0
    body: catcher_bot
    method: rnd
    seed: 0
