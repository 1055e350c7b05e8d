# The whole pipeline on Pusher-v0 for 4096 lockstep steps, recorded to bags/smoke/ with the
# simulator's robot/markers, so Foxglove and RViz draw the robot from the bag.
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
        - {name: topics, value: [robot/state, object/state, robot/command, step/outcome, reward/intrinsic, robot/markers]}
  - node:
      pkg: softmanip
      exec: simulator
      name: simulator
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: max_steps, value: 4096}
        # robot/markers (MarkerArray) for RViz and Foxglove; false keeps bags small.
        - {name: markers, value: true}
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
