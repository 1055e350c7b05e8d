//! Environment-level checks: determinism, settling, actuator saturation, layouts, bad input.

use crate::{make, Body, Environment, SimError, Task, TASK_NAMES};

fn ones(env: &crate::Env) -> Vec<f64> {
    vec![1.0; env.action_dim()]
}

#[test]
fn point_counts_and_observation_sizes_match_evogym() {
    // (task, total points, package points, obs dim) for carry_bot, from the spec's table.
    let expected = [
        ("Pusher-v0", 246, 12, 70),
        ("Carrier-v0", 246, 12, 70),
        ("Lifter-v0", 78, 6, 71),
        ("Catcher-v0", 270, 12, 71),
        ("Thrower-v0", 266, 12, 70),
    ];
    for (task, total, package, dim) in expected {
        let mut env = make(task, "carry_bot").unwrap();
        assert_eq!(env.sim().num_points(), total, "{task}");
        assert_eq!(env.object_state().positions.len(), package, "{task}");
        assert_eq!(env.robot_state().positions.len(), 32, "{task}");
        assert_eq!(env.obs_layout().dim, dim, "{task}");
        assert_eq!(env.reset(Some(0)).len(), dim, "{task}");
        let layout = env.obs_layout();
        let mut all: Vec<usize> = layout
            .robot_indices()
            .into_iter()
            .chain(layout.object_indices())
            .collect();
        all.sort();
        assert_eq!(
            all,
            (0..dim).collect::<Vec<_>>(),
            "{task}: robot and object parts cover the observation once"
        );
    }
}

#[test]
fn actuator_order_follows_the_flat_row_major_index() {
    let body = Body::load("carry_bot").unwrap();
    assert_eq!(
        body.actuator_indices(),
        vec![5, 6, 7, 8, 9, 11, 12, 13, 16, 18, 21, 23]
    );
}

#[test]
fn shipped_bodies_load_and_hand_designed_ones_have_10_to_25_actuators() {
    for (name, _) in crate::SHIPPED_BODIES {
        let body = Body::load(name).unwrap();
        body.validate_robot().unwrap();
        let n = body.actuator_indices().len();
        if name.ends_with("_bot") && !["carry_bot", "speed_bot"].contains(name) {
            assert!((10..=25).contains(&n), "{name} has {n} actuators");
        }
        for task in TASK_NAMES {
            make(task, name).unwrap_or_else(|e| panic!("{task} with {name}: {e}"));
        }
    }
}

#[test]
fn same_seed_and_actions_give_bit_identical_states() {
    for task in TASK_NAMES {
        let mut a = make(task, "carry_bot").unwrap();
        let mut b = make(task, "carry_bot").unwrap();
        assert_eq!(a.reset(Some(7)), b.reset(Some(7)));
        for t in 0..60 {
            let action: Vec<f64> = (0..a.action_dim())
                .map(|i| 1.1 + 0.5 * ((t * 7 + i * 3) as f64).sin())
                .collect();
            let (sa, sb) = (a.step(&action).unwrap(), b.step(&action).unwrap());
            assert_eq!(
                sa.obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                sb.obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!(sa.reward.to_bits(), sb.reward.to_bits());
        }
        assert_eq!(a.robot_state(), b.robot_state());
    }
}

#[test]
fn catcher_layout_comes_from_the_seed() {
    let mut env = make("Catcher-v0", "carry_bot").unwrap();
    let mut layouts = std::collections::BTreeSet::new();
    for seed in 0..20 {
        let obs = env.reset(Some(seed));
        let offset = env.layout_offset();
        assert!(
            (-6..=4).contains(&offset[0]) && (0..=5).contains(&offset[1]),
            "{offset:?}"
        );
        layouts.insert(offset);
        assert_eq!(
            env.reset(Some(seed)),
            obs,
            "seed {seed} reproduces its layout"
        );
    }
    assert!(
        layouts.len() > 5,
        "20 seeds gave only {} layouts",
        layouts.len()
    );
    // Without a seed the environment continues its own stream.
    env.reset(Some(3));
    let next = env.reset(None);
    env.reset(Some(3));
    assert_eq!(env.reset(None), next);
}

#[test]
fn a_passive_robot_settles_at_rest() {
    // EvoGym's contact law keeps a resting body trembling (its depth offset pushes even at zero
    // depth), so "settled" means the COM stops travelling, not that every point is still.
    let mut env = make("Pusher-v0", "carry_bot").unwrap();
    let action = ones(&env);
    for _ in 0..300 {
        env.step(&action).unwrap();
    }
    let settled = env.robot_state().com;
    for _ in 0..200 {
        env.step(&action).unwrap();
    }
    let robot = env.robot_state();
    let drift = (robot.com[0] - settled[0]).hypot(robot.com[1] - settled[1]);
    assert!(drift < 5e-3, "COM drifted {drift} in the last 200 steps");
    assert!(
        robot.com_velocity[0].hypot(robot.com_velocity[1]) < 0.2,
        "{:?}",
        robot.com_velocity
    );
    // Resting on the floor (top at y = 0.1), not sinking through it.
    let lowest = robot
        .positions
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min);
    assert!((0.09..0.101).contains(&lowest), "lowest point at {lowest}");
}

/// Length of the free top side of carry_bot's H-actuator at row 1, column 1, relative to 0.1.
fn top_strain(env: &crate::Env) -> f64 {
    let p = env.sim().voxel_corner_points(0, 1, 1).unwrap();
    env.sim().point_distance(p[0], p[1]) / 0.1
}

#[test]
fn actuator_strain_saturates_near_the_projection_bounds() {
    // The spec's measurements: all-0.6 reaches 0.745 after 3 steps; the sine sequence peaks at 1.265.
    let mut env = make("Pusher-v0", "carry_bot").unwrap();
    let contract = vec![0.6; env.action_dim()];
    for _ in 0..3 {
        env.step(&contract).unwrap();
    }
    let low = top_strain(&env);
    assert!((low - 0.745).abs() < 0.01, "contracted strain {low}");
    let mut env = make("Pusher-v0", "carry_bot").unwrap();
    let n = env.action_dim();
    let mut peak: f64 = 0.0;
    for t in 0..100 {
        let action: Vec<f64> = (0..n)
            .map(|i| {
                1.1 + 0.5
                    * (2.0 * std::f64::consts::PI * (t as f64 / 20.0 + i as f64 / n as f64)).sin()
            })
            .collect();
        env.step(&action).unwrap();
        peak = peak.max(top_strain(&env));
    }
    assert!((peak - 1.265).abs() < 0.01, "sine peak strain {peak}");
}

#[test]
fn actions_are_clipped_to_evogym_bounds() {
    let mut a = make("Pusher-v0", "carry_bot").unwrap();
    let mut b = a.clone();
    let n = a.action_dim();
    let (sa, sb) = (
        a.step(&vec![0.0; n]).unwrap(),
        b.step(&vec![0.6; n]).unwrap(),
    );
    assert_eq!(sa, sb);
}

#[test]
fn episodes_truncate_at_the_time_limit() {
    let mut env = make("Lifter-v0", "carry_bot").unwrap();
    let action = ones(&env);
    for t in 1..=300 {
        let out = env.step(&action).unwrap();
        assert_eq!(out.truncated, t == 300, "step {t}");
        assert!(out.obs.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn bad_actions_are_rejected_with_the_reason() {
    let mut env = make("Pusher-v0", "carry_bot").unwrap();
    let err = env.step(&[1.0; 3]).unwrap_err();
    assert!(
        matches!(&err, SimError::InvalidAction(m) if m.contains("expected 12") && m.contains("got 3")),
        "{err}"
    );
    let mut action = ones(&env);
    action[4] = f64::NAN;
    let err = env.step(&action).unwrap_err();
    assert!(err.to_string().contains("entry 4 is NaN"), "{err}");
    action[4] = f64::INFINITY;
    assert!(env
        .step(&action)
        .unwrap_err()
        .to_string()
        .contains("entry 4 is inf"));
    // The rejected steps did not advance the episode.
    assert_eq!(env.episode_step(), 0);
}

#[test]
fn bad_bodies_are_rejected_with_the_reason() {
    let cases: [(&str, &str); 6] = [
        ("3 0\n0 3", "not one connected piece"),
        ("1 2\n2 1", "no actuator"),
        ("3 7", "unknown voxel code 7"),
        ("3 3\n3", "row 1 has 1 entries"),
        ("{\"body\": [[3, 3]], \"extra\": 1}", "malformed body file"),
        (
            "{\"body\": [[3, 0, 3]], \"connections\": [[0, 1]]}",
            "touches an empty voxel",
        ),
    ];
    for (text, needle) in cases {
        let err = Body::parse(text, "test")
            .and_then(|b| b.validate_robot().map(|_| b))
            .unwrap_err();
        assert!(err.to_string().contains(needle), "{text:?}: {err}");
    }
    assert!(Body::parse("", "empty").is_err());
    let err = make("Pusher-v0", "no_such_bot").unwrap_err();
    assert!(matches!(err, SimError::UnknownBody(_)), "{err}");
    let err = make("Walker-v0", "carry_bot").unwrap_err();
    assert!(
        err.to_string().contains("unknown task \"Walker-v0\""),
        "{err}"
    );
}

#[test]
fn custom_connections_split_shared_corners() {
    // Two voxels side by side, not connected: they do not share points, so the body is two pieces.
    let err = Body::parse("{\"body\": [[3, 3]], \"connections\": []}", "t").unwrap_err();
    assert!(err.to_string().contains("not one connected piece"));
    let body = Body::parse("{\"body\": [[3, 3]], \"connections\": [[0, 1]]}", "t").unwrap();
    assert_eq!(body, Body::parse("3 3", "t").unwrap());
}

#[test]
fn malformed_worlds_are_rejected() {
    let bad = [
        ("{", "malformed world file"),
        (
            r#"{"task":"t","robot_position":[1,1],"objects":[{"name":"ground","position":[0,0],"rows":["5x"]}]}"#,
            "not a voxel code",
        ),
        (
            r#"{"task":"t","robot_position":[1,1],"objects":[{"name":"robot","position":[0,0],"rows":["5"]}]}"#,
            "reserved",
        ),
        (
            r#"{"task":"t","robot_position":[1,1],"objects":[],"random_offset":{"x":[0,1],"y":[0,0],"objects":["peg"]}}"#,
            "unknown object",
        ),
    ];
    for (text, needle) in bad {
        let err = crate::world::World::parse(text, "w").unwrap_err();
        assert!(err.to_string().contains(needle), "{text}: {err}");
    }
    let world =
        crate::world::World::parse(r#"{"task":"t","robot_position":[1,1],"objects":[]}"#, "w")
            .unwrap();
    let err =
        crate::Env::with_world(Task::Pusher, Body::load("carry_bot").unwrap(), world).unwrap_err();
    assert!(
        err.to_string().contains("no object named \"package\""),
        "{err}"
    );
}

#[test]
fn an_unstable_step_ends_the_episode_with_the_previous_observation() {
    let mut env = make("Pusher-v0", "carry_bot").unwrap();
    crate::physics::tests::collapse_robot(env.sim_mut());
    let before = env.observation();
    let out = env.step(&ones(&env)).unwrap();
    assert!(out.info.unstable && out.terminated && !out.info.success);
    assert_eq!(out.reward, -3.0);
    assert_eq!(
        out.obs, before,
        "EvoGym keeps the last snapshot when a step aborts"
    );
    assert!(out.obs.iter().all(|v| v.is_finite()));
}
