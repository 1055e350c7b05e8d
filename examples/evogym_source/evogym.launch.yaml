# The learning side of the pipeline without the simulator node: real EvoGym is the state source
# (examples/evogym_source/evogym_source.py, started beside this launch by run.sh). Pusher-v0,
# decomposed RND, seed 0, 100,352 steps (49 rollouts), recorded to bags/.
#   softmanip launch examples/evogym_source/evogym.launch.yaml   (then start evogym_source.py)
launch:
  - node:
      pkg: softmanip
      exec: recorder
      name: recorder
      param:
        - {name: topics, value: [robot/state, object/state, robot/command, step/outcome, reward/intrinsic]}
  - node:
      pkg: softmanip
      exec: intrinsic_reward
      name: intrinsic_reward
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
  - node:
      pkg: softmanip
      exec: ppo_agent
      name: ppo_agent
      on_exit: shutdown
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: total_steps, value: 100352}
        - {name: out, value: runs/evogym-pusher-decomposed-rnd-s0}
