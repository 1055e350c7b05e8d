//! The ROS 2 node suite with real peers: launch files, bags read by mcap-ros2-support and
//! rosbags, replay, offline rewards, recovery after SIGKILL, and lockstep DDS vs in-process
//! training. Every test here opens DDS, so it runs only inside a loopback-only network
//! namespace (scripts/test.sh runs `cargo test` under scripts/loopback-only).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{root, scratch_dir, softmanip};

fn assert_loopback_only() {
    // /proc/net/dev is per network namespace (unlike /sys/class/net).
    let interfaces: Vec<String> = std::fs::read_to_string("/proc/net/dev")
        .unwrap_or_default()
        .lines()
        .skip(2)
        .filter_map(|line| line.split(':').next().map(|name| name.trim().to_owned()))
        .collect();
    assert_eq!(
        interfaces,
        ["lo"],
        "this test opens DDS and must run in a loopback-only network namespace: \
         scripts/test.sh (or scripts/loopback-only cargo test ...)"
    );
}

fn peer_python() -> PathBuf {
    let python = std::env::var_os("SOFTMANIP_PEER_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv-peers/bin/python"));
    assert!(
        python.exists(),
        "no peer python at {}: run tests/peers/setup-venv.sh",
        python.display()
    );
    python
}

/// A launch file rewritten to put its outputs under `dir` (runs and bags must not exist yet).
fn launch_in(dir: &Path, file: &str, steps: u64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("launch_scripts").join(file)).unwrap();
    let text = text
        .replace("bags/", &format!("{}/bags/", dir.display()))
        .replace("runs/", &format!("{}/runs/", dir.display()))
        .replace("value: 4096", &format!("value: {steps}"));
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    path
}

fn stdout(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn check(output: &std::process::Output, what: &str) {
    assert!(
        output.status.success(),
        "{what} failed: {}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The smoke launch exits 0 by itself; its bag is complete, the third-party readers decode every
/// message to what the Rust reader sees, and the offline rewards equal the recorded ones.
#[test]
fn smoke_launch_records_a_bag_peers_read_and_rewards_recompute() {
    assert_loopback_only();
    let dir = scratch_dir("ros-smoke");
    let file = launch_in(&dir, "smoke.launch.yaml", 1024);
    let output = softmanip(&["launch", file.to_str().unwrap()]);
    check(&output, "softmanip launch smoke");
    let bag = dir.join("bags/smoke");
    let info = softmanip(&["bag", "info", bag.to_str().unwrap()]);
    check(&info, "bag info");
    let info_text = stdout(&info);
    for topic in [
        "/robot/state",
        "/object/state",
        "/robot/command",
        "/step/outcome",
    ] {
        assert!(
            info_text.contains(topic),
            "{topic} missing from:\n{info_text}"
        );
    }
    assert!(dir.join("runs/smoke/metrics.jsonl").exists());
    assert!(dir.join("runs/smoke/checkpoint").exists());

    // Expected values from the Rust reader, checked by mcap-ros2-support and rosbags.
    let expected = expected_json(&bag);
    let expected_path = dir.join("expected.json");
    std::fs::write(&expected_path, expected).unwrap();
    let peer = Command::new(peer_python())
        .arg(root().join("tests/peers/check_bag.py"))
        .arg(&bag)
        .arg(&expected_path)
        .output()
        .unwrap();
    check(&peer, "check_bag.py");

    let rewards = softmanip(&[
        "bag",
        "rewards",
        bag.to_str().unwrap(),
        "--params",
        root().join("params/smoke.toml").to_str().unwrap(),
        "--json",
    ]);
    check(&rewards, "bag rewards");
    let report: serde_json::Value = serde_json::from_str(stdout(&rewards).trim()).unwrap();
    assert!(report["rollouts"].as_u64().unwrap() >= 1, "{report}");
    if report["compared"].as_u64().unwrap() > 0 {
        assert_eq!(report["max_abs_diff"].as_f64().unwrap(), 0.0, "{report}");
    }
}

fn expected_json(bag: &Path) -> String {
    use softmanip_recorder::Bag;
    let bag = Bag::open(bag).unwrap();
    let messages: Vec<serde_json::Value> = bag
        .messages()
        .map(|m| {
            let m = m.unwrap();
            let kind = softmanip_nodes::msgs::MessageKind::from_type_name(&m.type_name).unwrap();
            serde_json::json!({
                "topic": &*m.topic, "type": &*m.type_name, "log_time": m.log_time_ns,
                "publish_time": m.publish_time_ns, "value": decode_value(kind, &m.data),
            })
        })
        .collect();
    serde_json::json!({"compression": "zstd", "messages": messages}).to_string()
}

fn decode_value(kind: softmanip_nodes::msgs::MessageKind, data: &[u8]) -> serde_json::Value {
    use softmanip_nodes::msgs::*;
    match kind {
        MessageKind::RobotState => serde_json::to_value(RobotState::from_cdr(data).unwrap()),
        MessageKind::ObjectState => serde_json::to_value(ObjectState::from_cdr(data).unwrap()),
        MessageKind::ActuatorCommand => {
            serde_json::to_value(ActuatorCommand::from_cdr(data).unwrap())
        }
        MessageKind::IntrinsicReward => {
            serde_json::to_value(IntrinsicReward::from_cdr(data).unwrap())
        }
        MessageKind::StepOutcome => serde_json::to_value(StepOutcome::from_cdr(data).unwrap()),
    }
    .unwrap()
}

/// A lockstep DDS run and `softmanip train` with the same seed give the same episode returns.
#[test]
fn lockstep_dds_run_matches_in_process_training() {
    assert_loopback_only();
    let dir = scratch_dir("ros-lockstep-vs-train");
    let steps = 1024;
    let train_out = dir.join("train");
    let output = softmanip(&[
        "train",
        "--task",
        "Pusher-v0",
        "--body",
        "pusher_bot",
        "--method",
        "ppo",
        "--seed",
        "3",
        "--steps",
        &steps.to_string(),
        "--params",
        root().join("params/smoke.toml").to_str().unwrap(),
        "--out",
        train_out.to_str().unwrap(),
        "--quiet",
    ]);
    check(&output, "softmanip train");
    let launch = dir.join("lockstep.launch.yaml");
    std::fs::write(
        &launch,
        format!(
            "launch:\n  - node: {{pkg: softmanip, exec: simulator, name: simulator, param: [{{name: body, value: pusher_bot}}, {{name: seed, value: 3}}, {{name: max_steps, value: {steps}}}]}}\n  - node: {{pkg: softmanip, exec: ppo_agent, name: ppo_agent, on_exit: shutdown, param: [{{name: body, value: pusher_bot}}, {{name: method, value: ppo}}, {{name: seed, value: 3}}, {{name: total_steps, value: {steps}}}, {{name: params_file, value: {}}}, {{name: out, value: {}}}]}}\n",
            root().join("params/smoke.toml").display(),
            dir.join("dds").display()
        ),
    )
    .unwrap();
    check(
        &softmanip(&["launch", launch.to_str().unwrap()]),
        "lockstep launch",
    );
    let returns = |run: &Path| -> Vec<Option<f64>> {
        std::fs::read_to_string(run.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["charts/episodic_return"]
                    .as_f64()
            })
            .collect()
    };
    let (a, b) = (returns(&train_out), returns(&dir.join("dds")));
    assert!(!a.is_empty());
    assert_eq!(a, b, "episode returns differ between train and the DDS run");
}

/// A recorder killed with SIGKILL leaves a bag that `softmanip bag recover` finishes.
#[test]
fn sigkilled_recorder_bag_is_recovered() {
    assert_loopback_only();
    let dir = scratch_dir("ros-sigkill");
    let bag = dir.join("bag");
    let exe = env!("CARGO_BIN_EXE_softmanip");
    let mut recorder = Command::new(exe)
        .args(["node", "recorder", "--ros-args", "-r", "__ns:=/kill", "-p"])
        .arg(format!("bag:={}", bag.display()))
        .args([
            "-p",
            "topics:=[robot/state, object/state, step/outcome]",
            "-p",
            "flush_period_s:=0.2",
        ])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let sim = Command::new(exe)
        .args([
            "node",
            "simulator",
            "--ros-args",
            "-r",
            "__ns:=/kill",
            "-p",
            "body:=pusher_bot",
            "-p",
            "resend_period_s:=0.05",
        ])
        .stderr(Stdio::null())
        .spawn();
    let mut sim = sim.unwrap();
    // The simulator resends its first state until a command comes: enough traffic to record.
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(500));
        let size = std::fs::read_dir(&bag)
            .ok()
            .and_then(|d| {
                d.filter_map(Result::ok)
                    .find(|e| e.path().extension().is_some_and(|x| x == "mcap"))
            })
            .and_then(|e| e.metadata().ok())
            .map_or(0, |m| m.len());
        if size > 20_000 {
            break;
        }
    }
    recorder.kill().unwrap();
    recorder.wait().unwrap();
    sim.kill().unwrap();
    sim.wait().unwrap();
    let recovered = softmanip(&["bag", "recover", bag.to_str().unwrap()]);
    check(&recovered, "bag recover");
    let info = softmanip(&["bag", "info", bag.to_str().unwrap()]);
    check(&info, "bag info after recover");
    assert!(
        stdout(&info).contains("/kill/robot/state"),
        "{}",
        stdout(&info)
    );
}
