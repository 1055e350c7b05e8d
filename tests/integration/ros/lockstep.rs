//! Lockstep DDS runs against in-process `softmanip train` with the same seed: every method, the
//! observation warm-up, and two environments in one launch.

use std::path::Path;

use super::{check, launch_from, launch_in, metrics, only_output, softmanip_on, stdout};
use crate::util::{assert_loopback_only, root, scratch_dir, softmanip};

/// `softmanip train` and a lockstep launch (simulator, agent and, for intrinsic methods, the
/// intrinsic_reward node) with the same seed; returns (train metrics, DDS metrics, launch stderr).
fn train_and_lockstep(
    domain: u16,
    dir: &Path,
    method: &str,
    seed: u64,
    steps: u64,
) -> LockstepRuns {
    train_and_lockstep_with(domain, dir, method, seed, steps, &[])
}

/// [`train_and_lockstep`] with hyper-parameter overrides (`KEY=VALUE`) for both runs.
fn train_and_lockstep_with(
    domain: u16,
    dir: &Path,
    method: &str,
    seed: u64,
    steps: u64,
    overrides: &[&str],
) -> LockstepRuns {
    let train_out = dir.join("train");
    let params = root().join("params/smoke.toml");
    train_in_process_with(&train_out, method, seed, steps, 1, overrides);
    let set: Vec<String> = overrides.iter().map(|o| format!("'{o}'")).collect();
    let mut common = format!(
        "{{name: body, value: pusher_bot}}, {{name: method, value: {method}}}, {{name: seed, value: {seed}}}, {{name: params_file, value: {}}}",
        params.display(),
    );
    if !set.is_empty() {
        common += &format!(", {{name: set, value: [{}]}}", set.join(", "));
    }
    // A warm-up adds steps the simulator must take; without one it stops after the run's.
    let max_steps = if overrides.is_empty() { steps } else { 0 };
    let mut launch = format!(
        "launch:\n  - node: {{pkg: softmanip, exec: simulator, name: simulator, param: [{{name: body, value: pusher_bot}}, {{name: seed, value: {seed}}}, {{name: max_steps, value: {max_steps}}}]}}\n"
    );
    if method != "ppo" && method != "gsde" {
        launch += &format!(
            "  - node: {{pkg: softmanip, exec: intrinsic_reward, name: intrinsic_reward, param: [{common}]}}\n"
        );
    }
    launch += &format!(
        "  - node: {{pkg: softmanip, exec: ppo_agent, name: ppo_agent, on_exit: shutdown, param: [{common}, {{name: total_steps, value: {steps}}}, {{name: out, value: {}}}]}}\n",
        dir.join("dds").display()
    );
    let file = dir.join("lockstep.launch.yaml");
    std::fs::write(&file, launch).unwrap();
    let output = softmanip_on(domain, &["launch", file.to_str().unwrap()]);
    check(&output, "lockstep launch");
    LockstepRuns {
        train: metrics(&train_out),
        dds: metrics(&dir.join("dds")),
        log: String::from_utf8_lossy(&output.stderr).into_owned(),
    }
}

/// `softmanip train` on Pusher-v0 with the smoke hyper-parameters into `out`.
fn train_in_process(out: &Path, method: &str, seed: u64, steps: u64, envs: usize) {
    train_in_process_with(out, method, seed, steps, envs, &[]);
}

fn train_in_process_with(
    out: &Path,
    method: &str,
    seed: u64,
    steps: u64,
    envs: usize,
    overrides: &[&str],
) {
    let mut set = Vec::new();
    for o in overrides {
        set.extend(["--set", *o]);
    }
    let output = softmanip(
        &[
            "train",
            "--task",
            "Pusher-v0",
            "--body",
            "pusher_bot",
            "--method",
            method,
            "--seed",
            &seed.to_string(),
            "--steps",
            &steps.to_string(),
            "--envs",
            &envs.to_string(),
            "--params",
            root().join("params/smoke.toml").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]
        .into_iter()
        .chain(set)
        .collect::<Vec<_>>(),
    );
    check(&output, "softmanip train");
}

struct LockstepRuns {
    train: Vec<serde_json::Map<String, serde_json::Value>>,
    dds: Vec<serde_json::Map<String, serde_json::Value>>,
    log: String,
}

fn column(lines: &[serde_json::Map<String, serde_json::Value>], key: &str) -> Vec<Option<f64>> {
    lines
        .iter()
        .map(|m| m.get(key).and_then(serde_json::Value::as_f64))
        .collect()
}

/// A lockstep DDS run and `softmanip train` with the same seed give the same episode returns.
#[test]
fn lockstep_dds_run_matches_in_process_training() {
    assert_loopback_only();
    let dir = scratch_dir("ros-lockstep-vs-train");
    let runs = train_and_lockstep(12, &dir, "ppo", 3, 1024);
    assert!(!runs.train.is_empty());
    assert_eq!(
        column(&runs.train, "charts/episodic_return"),
        column(&runs.dds, "charts/episodic_return"),
        "episode returns differ between train and the DDS run"
    );
}

/// Decomposed RND over DDS: the agent trains on the bonuses the intrinsic_reward node publishes,
/// and the run equals `softmanip train` with the same seed: episode returns, every intrinsic/*
/// bonus metric, and the node's predictor losses (logged per rollout) against train's.
#[test]
fn decomposed_rnd_over_dds_matches_in_process_training() {
    assert_loopback_only();
    let dir = scratch_dir("ros-lockstep-decomposed");
    let runs = train_and_lockstep(13, &dir, "decomposed-rnd", 5, 1024);
    assert_eq!(runs.train.len(), 2, "two updates of 512 steps");
    assert_eq!(runs.dds.len(), runs.train.len());
    assert_eq!(
        column(&runs.train, "charts/episodic_return"),
        column(&runs.dds, "charts/episodic_return"),
        "episode returns differ between train and the DDS run"
    );
    for key in ["intrinsic/robot", "intrinsic/object", "intrinsic/total"] {
        let (a, b) = (column(&runs.train, key), column(&runs.dds, key));
        assert!(a.iter().all(Option::is_some), "train lacks {key}");
        assert_eq!(a, b, "{key} differs between train and the DDS run");
    }
    // The bonuses decide the policy update, so its losses match too.
    assert_eq!(
        column(&runs.train, "losses/value_loss"),
        column(&runs.dds, "losses/value_loss")
    );
    // The agent does not train predictors; the node does, and logs its losses per rollout.
    let logged: Vec<Vec<f64>> = runs
        .log
        .lines()
        .filter(|l| l.starts_with("[intrinsic_reward]"))
        .filter_map(|l| l.split_once("predictor losses [").map(|(_, r)| r))
        .map(|r| {
            r.trim_end_matches(']')
                .split(", ")
                .map(|x| x.parse().unwrap())
                .collect()
        })
        .collect();
    let expected: Vec<Vec<f64>> = runs
        .train
        .iter()
        .map(|m| {
            [
                "intrinsic/robot_predictor_loss",
                "intrinsic/object_predictor_loss",
            ]
            .iter()
            .map(|k| m[*k].as_f64().unwrap())
            .collect()
        })
        .collect();
    assert_eq!(
        logged, expected,
        "the node's predictor losses differ from train's"
    );
}

/// The observation warm-up over DDS: the agent drives the simulator through the warm-up's random
/// steps, the intrinsic node feeds the same transitions to its module's `warmup`, and the run
/// equals `softmanip train` with the same warm-up (returns and every bonus metric).
#[test]
fn decomposed_rnd_with_warm_up_over_dds_matches_in_process_training() {
    assert_loopback_only();
    let dir = scratch_dir("ros-lockstep-warm-up");
    let runs = train_and_lockstep_with(
        19,
        &dir,
        "decomposed-rnd",
        7,
        1024,
        &["obs_warmup_steps=300"],
    );
    assert_eq!(runs.train.len(), 2, "two updates of 512 steps");
    for key in [
        "charts/episodic_return",
        "intrinsic/robot",
        "intrinsic/object",
        "intrinsic/total",
        "losses/value_loss",
    ] {
        let (a, b) = (column(&runs.train, key), column(&runs.dds, key));
        assert!(a.iter().all(Option::is_some), "train lacks {key}");
        assert_eq!(a, b, "{key} differs between train and the DDS run");
    }
}

/// Every other method over DDS equals in-process training too (ppo and decomposed-rnd have
/// their own tests above): gSDE's noise lives in the agent, whole-state RND in the intrinsic
/// node, and the methods that learn from actions take the agent's raw policy samples from
/// `agent/policy_action` (commands are clipped).
#[test]
fn every_other_method_over_dds_matches_in_process_training() {
    assert_loopback_only();
    for (i, method) in ["gsde", "rnd", "e3b", "pseudo-counts", "disagreement", "ngu"]
        .into_iter()
        .enumerate()
    {
        let dir = scratch_dir(&format!("ros-lockstep-{method}"));
        let runs = train_and_lockstep(40 + i as u16, &dir, method, 8, 1024);
        assert_eq!(runs.train.len(), 2, "{method}: two updates of 512 steps");
        let keys: &[&str] = if method == "gsde" {
            &[
                "charts/episodic_return",
                "losses/value_loss",
                "losses/approx_kl",
            ]
        } else {
            &[
                "charts/episodic_return",
                "intrinsic/total",
                "losses/value_loss",
                "losses/approx_kl",
            ]
        };
        for &key in keys {
            let (a, b) = (column(&runs.train, key), column(&runs.dds, key));
            assert!(a.iter().all(Option::is_some), "{method}: train lacks {key}");
            assert_eq!(
                a, b,
                "{method}: {key} differs between train and the DDS run"
            );
        }
    }
}

/// launch_scripts/two_envs.launch.yaml: two simulator namespaces feed one agent and one
/// intrinsic-reward node, and the run equals `softmanip train --envs 2` with the same seed
/// (returns and bonuses), with both namespaces recorded.
#[test]
fn two_env_launch_matches_two_env_training() {
    assert_loopback_only();
    let dir = scratch_dir("ros-two-envs");
    let steps = 2048;
    let file = launch_in(&dir, "two_envs.launch.yaml", steps);
    check(&launch_from(14, &dir, &file), "softmanip launch two_envs");
    train_in_process(&dir.join("train"), "decomposed-rnd", 0, steps, 2);
    let run = only_output(&dir.join("runs"), "ppo_agent_");
    let (train, dds) = (metrics(&dir.join("train")), metrics(&run));
    assert_eq!(train.len(), 2, "two updates of 2 × 512 steps");
    for key in [
        "global_step",
        "charts/episodic_return",
        "intrinsic/robot",
        "intrinsic/object",
        "intrinsic/total",
    ] {
        assert_eq!(column(&train, key), column(&dds, key), "{key} differs");
    }
    let bag = only_output(&dir.join("bags"), "rosbag2_");
    let info = softmanip(&["bag", "info", bag.to_str().unwrap()]);
    check(&info, "bag info");
    for topic in [
        "/env0/robot/state",
        "/env1/robot/state",
        "/env1/reward/intrinsic",
    ] {
        assert!(stdout(&info).contains(topic), "{topic}: {}", stdout(&info));
    }
}
