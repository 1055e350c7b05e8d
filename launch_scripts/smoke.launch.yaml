# The whole pipeline on Pusher-v0 for 4096 lockstep steps, recorded with the simulator's
# robot/markers, so Foxglove and RViz draw the robot from the bag.
#   softmanip launch launch_scripts/smoke.launch.yaml       (exits 0 by itself)
# The agent's `on_exit: shutdown` stops the other nodes when training is done; the recorder then
# finishes the bag. Parameter files resolve from the directory the launch runs in. Outputs get
# rosbag2-style timestamped names (one stamp per launch, UTC), so this runs again as is:
# bags/rosbag2_YYYY_MM_DD-HH_MM_SS/ and runs/ppo_agent_YYYY_MM_DD-HH_MM_SS/.
launch:
  - node:
      pkg: softmanip
      exec: recorder
      name: recorder
      param:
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
