# Two simulators in their own namespaces feed one agent and one intrinsic-reward node: how a run
# grows past one machine (start the simulators on other hosts with the same namespaces).
#   softmanip launch launch_scripts/two_envs.launch.yaml
# Outputs: runs/ppo_agent_STAMP/ and bags/rosbag2_STAMP/ (one UTC stamp per launch).
launch:
  - node:
      pkg: softmanip
      exec: simulator
      name: simulator
      namespace: env0
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: env_index, value: 0}
  - node:
      pkg: softmanip
      exec: simulator
      name: simulator
      namespace: env1
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: env_index, value: 1}
  - node:
      pkg: softmanip
      exec: intrinsic_reward
      name: intrinsic_reward
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: params_file, value: params/smoke.toml}
        - {name: envs, value: [/env0, /env1]}
  - node:
      pkg: softmanip
      exec: ppo_agent
      name: ppo_agent
      on_exit: shutdown
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: params_file, value: params/smoke.toml}
        - {name: envs, value: [/env0, /env1]}
        - {name: total_steps, value: 4096}
  - node:
      pkg: softmanip
      exec: recorder
      name: recorder
      param:
