# Makes the example bag shipped in bags/example_pusher (scripts/make-example-bag.sh runs it): the
# smoke pipeline (decomposed RND on Pusher-v0) for 256 lockstep steps, two rollouts of 128,
# recorded with robot/markers. Run from the repository root.
launch:
  - node:
      pkg: softmanip
      exec: recorder
      name: recorder
      param:
        - {name: bag, value: bags/example_pusher}
        - {name: topics, value: [robot/state, object/state, robot/command, step/outcome, reward/intrinsic, robot/markers]}
  - node:
      pkg: softmanip
      exec: simulator
      name: simulator
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: max_steps, value: 256}
        - {name: markers, value: true}
  - node:
      pkg: softmanip
      exec: intrinsic_reward
      name: intrinsic_reward
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: params_file, value: params/smoke.toml}
        - {name: set, value: ['n_steps=128']}
  - node:
      pkg: softmanip
      exec: ppo_agent
      name: ppo_agent
      on_exit: shutdown
      param:
        - {from: params/pusher-v0.decomposed-rnd.yaml}
        - {name: params_file, value: params/smoke.toml}
        - {name: set, value: ['n_steps=128']}
        - {name: total_steps, value: 256}
        - {name: out, value: runs/example_pusher}
