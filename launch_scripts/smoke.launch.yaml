# The whole pipeline on Pusher-v0 for 4096 lockstep steps, recorded to bags/smoke/.
#   softmanip launch launch_scripts/smoke.launch.yaml       (exits 0 by itself)
# The agent's `on_exit: shutdown` stops the other nodes when training is done; the recorder then
# finishes the bag. Parameter files resolve from the directory the launch runs in.
launch:
  - node:
      pkg: softmanip
      exec: recorder
      name: recorder
      param:
        - {name: bag, value: bags/smoke}
        - {name: topics, value: [robot/state, object/state, robot/command, step/outcome, reward/intrinsic]}
  - node:
      pkg: softmanip
      exec: simulator
      name: simulator
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: max_steps, value: 4096}
  - node:
      pkg: softmanip
      exec: intrinsic_reward
      name: intrinsic_reward
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: params_file, value: params/smoke.toml}
  - node:
      pkg: softmanip
      exec: ppo_agent
      name: ppo_agent
      on_exit: shutdown
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: params_file, value: params/smoke.toml}
        - {name: total_steps, value: 4096}
        - {name: out, value: runs/smoke}
