//! The design's state-source swap, tried as a user would: a real rclpy node (ROS 2 Kilted, Fast
//! DDS) replaces the simulator node and publishes a recorded run's states (with or without its
//! outcomes), and no agent runs at all. The intrinsic-reward node, started afresh with the run's
//! seed and hyper-parameters, must answer every step with the bonus the run itself published.
//! Every test here opens DDS, so it runs only inside a loopback-only network namespace.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

use softmanip_msgs::{IntrinsicReward, ObjectState, RobotState, StepOutcome};
use softmanip_recorder::Bag;

use crate::util::{assert_loopback_only, rclpy_command, root, scratch_dir, NodeProcess};

/// Run steps after the warm-up: two rollouts of smoke.toml's 512.
const TRAIN_STEPS: u64 = 1024;
/// A warm-up ends at the first episode end on or after this many steps (Pusher's episodes are
/// 500 steps): so the replayed node must find that episode end to place the rollouts right.
const WARMUP: &str = "obs_warmup_steps=64";

struct Recorded {
    /// The run's states and outcomes, one `{"topic", "message"}` per line, in recorded order.
    messages: PathBuf,
    /// The bonuses the run's intrinsic-reward node published: step → (ir, io, total).
    bonuses: BTreeMap<u64, [f64; 3]>,
}

/// One lockstep run of simulator, intrinsic-reward node and agent (decomposed RND with a
/// warm-up), recorded; shared by the tests of this module.
fn recorded_run() -> &'static Recorded {
    static RUN: OnceLock<Recorded> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = scratch_dir("swap-recorded");
        let bag = dir.join("bag");
        let params = root().join("params/pusher-v0.decomposed-rnd.yaml");
        let smoke = root().join("params/smoke.toml");
        let common = format!(
            "{{from: {}}}, {{name: params_file, value: {}}}, {{name: set, value: ['{WARMUP}']}}",
            params.display(),
            smoke.display()
        );
        let launch = format!(
            "launch:\n  - node: {{pkg: softmanip, exec: recorder, name: recorder, param: [{{name: bag, value: {}}}, {{name: topics, value: [robot/state, object/state, step/outcome, reward/intrinsic]}}]}}\n  - node: {{pkg: softmanip, exec: simulator, name: simulator, param: [{{from: {}}}]}}\n  - node: {{pkg: softmanip, exec: intrinsic_reward, name: intrinsic_reward, param: [{common}]}}\n  - node: {{pkg: softmanip, exec: ppo_agent, name: ppo_agent, on_exit: shutdown, param: [{common}, {{name: total_steps, value: {TRAIN_STEPS}}}, {{name: out, value: {}}}]}}\n",
            bag.display(),
            params.display(),
            dir.join("run").display()
        );
        let file = dir.join("recorded.launch.yaml");
        std::fs::write(&file, launch).unwrap();
        let output = Command::new(env!("CARGO_BIN_EXE_softmanip"))
            .args(["launch", file.to_str().unwrap()])
            .current_dir(&dir)
            .env("ROS_DOMAIN_ID", "61")
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "recorded launch: {}\n{}",
            output.status,
            String::from_utf8_lossy(&output.stderr)
        );
        read_recording(&bag, &dir.join("messages.jsonl"))
    })
}

/// Writes the bag's states and outcomes for the peer and returns the bonuses it holds.
fn read_recording(bag: &Path, out: &Path) -> Recorded {
    use std::io::Write;
    let bag = Bag::open(bag).unwrap();
    let mut lines = std::io::BufWriter::new(std::fs::File::create(out).unwrap());
    let mut bonuses = BTreeMap::new();
    for m in bag.messages() {
        let m = m.unwrap();
        let topic = m.topic.trim_start_matches('/');
        let message = match topic {
            "robot/state" => serde_json::to_value(m.decode::<RobotState>().unwrap()),
            "object/state" => serde_json::to_value(m.decode::<ObjectState>().unwrap()),
            "step/outcome" => serde_json::to_value(m.decode::<StepOutcome>().unwrap()),
            "reward/intrinsic" => {
                let b: IntrinsicReward = m.decode().unwrap();
                bonuses.insert(b.step, [b.ir, b.io, b.total]);
                continue;
            }
            other => panic!("unexpected topic {other} in the bag"),
        }
        .unwrap();
        let record = serde_json::json!({"topic": topic, "message": message});
        writeln!(lines, "{record}").unwrap();
    }
    lines.flush().unwrap();
    assert!(
        bonuses.len() as u64 >= TRAIN_STEPS,
        "the run published {} bonuses",
        bonuses.len()
    );
    Recorded {
        messages: out.to_owned(),
        bonuses,
    }
}

/// A fresh intrinsic-reward node (the run's seed and hyper-parameters) fed by the rclpy replay
/// source; returns the bonuses it published, step → (ir, io, total).
fn replay(domain: u16, name: &str, with_outcomes: bool) -> BTreeMap<u64, [f64; 3]> {
    let recorded = recorded_run();
    let dir = scratch_dir(name);
    let params = root().join("params/pusher-v0.decomposed-rnd.yaml");
    let ros_args: Vec<String> = [
        "-r",
        "__ns:=/replay",
        "--params-file",
        params.to_str().unwrap(),
        "-p",
        &format!(
            "params_file:={}",
            root().join("params/smoke.toml").display()
        ),
        "-p",
        &format!("set:=['{WARMUP}']"),
    ]
    .map(str::to_owned)
    .to_vec();
    let mut intrinsic = NodeProcess::start(domain, &dir, "intrinsic_reward", &ros_args);
    let output = rclpy_command("rclpy_replay_source.py")
        .args([
            "/replay",
            recorded.messages.to_str().unwrap(),
            if with_outcomes { "1" } else { "0" },
            &recorded.bonuses.len().to_string(),
            "120",
        ])
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "rclpy_replay_source.py: {}\n{stdout}\n{}\nintrinsic node:\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr),
        intrinsic.log()
    );
    assert!(intrinsic.running(), "{}", intrinsic.log());
    let status = intrinsic.interrupt();
    assert!(status.is_some_and(|s| s.success()), "{}", intrinsic.log());
    let summary: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).unwrap();
    summary["bonuses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            let v: Vec<f64> = b
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            (v[0] as u64, [v[1], v[2], v[3]])
        })
        .collect()
}

/// Every step's bonus, and no other, equal to the run's within 1e-9; returns the largest deviation.
fn assert_same_bonuses(got: &BTreeMap<u64, [f64; 3]>, want: &BTreeMap<u64, [f64; 3]>) -> f64 {
    let got_steps: Vec<u64> = got.keys().copied().collect();
    let want_steps: Vec<u64> = want.keys().copied().collect();
    assert_eq!(got_steps, want_steps, "the steps that got a bonus");
    let mut worst = 0.0f64;
    for (step, w) in want {
        for (part, (g, w)) in ["ir", "io", "total"].iter().zip(got[step].iter().zip(w)) {
            let deviation = (g - w).abs();
            assert!(deviation <= 1e-9, "step {step} {part}: {g} != {w}");
            worst = worst.max(deviation);
        }
    }
    eprintln!("{} bonuses, max deviation {worst:e}", want.len());
    worst
}

#[test]
fn a_states_only_source_gets_every_decomposed_rnd_bonus_of_the_run() {
    assert_loopback_only();
    let got = replay(62, "swap-states-only", false);
    assert_same_bonuses(&got, &recorded_run().bonuses);
}

#[test]
fn a_source_of_states_and_outcomes_gets_every_decomposed_rnd_bonus_of_the_run() {
    assert_loopback_only();
    let got = replay(63, "swap-with-outcomes", true);
    assert_same_bonuses(&got, &recorded_run().bonuses);
}

/// A method that reads actions, fed states by a source with no agent, says once at WARN which
/// topic it waits for, and keeps running.
#[test]
fn an_action_reading_method_names_the_topic_it_waits_for() {
    assert_loopback_only();
    let recorded = recorded_run();
    let dir = scratch_dir("swap-e3b-waits");
    let ros_args: Vec<String> = [
        "-r",
        "__ns:=/replay",
        "-p",
        "method:=e3b",
        "-p",
        "set:=['n_steps=64']",
    ]
    .map(str::to_owned)
    .to_vec();
    let mut intrinsic = NodeProcess::start(64, &dir, "intrinsic_reward", &ros_args);
    // No bonus can come: the peer gives up after its timeout, which outlasts the node's 5 s.
    let output = rclpy_command("rclpy_replay_source.py")
        .args([
            "/replay",
            recorded.messages.to_str().unwrap(),
            "0",
            "1",
            "8",
        ])
        .env("ROS_DOMAIN_ID", "64")
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("FAIL: 0 of 1 bonuses"),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    std::thread::sleep(Duration::from_millis(200));
    assert!(intrinsic.running(), "{}", intrinsic.log());
    let status = intrinsic.interrupt();
    assert!(status.is_some_and(|s| s.success()), "{}", intrinsic.log());
    let log = intrinsic.log();
    let warnings: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("learns from actions"))
        .collect();
    assert_eq!(warnings.len(), 1, "one warning, not a stream:\n{log}");
    assert!(
        warnings[0].contains("WARN") && warnings[0].contains("agent/policy_action"),
        "{log}"
    );
}
