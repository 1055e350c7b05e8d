//! The ROS 2 node suite with real peers: launch files, bags read by mcap-ros2-support and
//! rosbags, replay, offline rewards, recovery after SIGKILL, and lockstep DDS vs in-process
//! training. Every test here opens DDS, so it runs only inside a loopback-only network
//! namespace (scripts/test.sh runs `cargo test` under scripts/loopback-only).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{
    assert_loopback_only, bag_as_json, decode_value, peer_python, root, scratch_dir, softmanip,
    NodeProcess,
};

/// Each test runs its DDS processes on its own ROS domain: the tests run in parallel, and several
/// use the same topic names.
const ENV_DOMAIN: &str = "ROS_DOMAIN_ID";

/// `softmanip ARGS` with its DDS participants on `domain`.
fn softmanip_on(domain: u16, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(args)
        .current_dir(root())
        .env(ENV_DOMAIN, domain.to_string())
        .output()
        .expect("run softmanip")
}

/// A launch file copied into `dir` with its parameter files made absolute, to be run from `dir`
/// ([`launch_from`]) so its default, timestamped outputs land in `dir/runs` and `dir/bags`.
fn launch_in(dir: &Path, file: &str, steps: u64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("launch_scripts").join(file)).unwrap();
    let text = text
        .replace("params/", &format!("{}/params/", root().display()))
        .replace("value: 4096", &format!("value: {steps}"));
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    path
}

/// `softmanip launch FILE` run from `dir`, with its DDS participants on `domain`.
fn launch_from(domain: u16, dir: &Path, file: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_softmanip"))
        .args(["launch", file.to_str().unwrap()])
        .current_dir(dir)
        .env(ENV_DOMAIN, domain.to_string())
        .output()
        .expect("run softmanip launch")
}

/// The one entry of `dir` whose name starts with `prefix` (a default, timestamped output).
fn only_output(dir: &Path, prefix: &str) -> PathBuf {
    let found: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(prefix))
        .collect();
    assert_eq!(
        found.len(),
        1,
        "outputs {prefix}* in {}: {found:?}",
        dir.display()
    );
    found.into_iter().next().unwrap()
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
    let domain = 11;
    let dir = scratch_dir("ros-smoke");
    let file = launch_in(&dir, "smoke.launch.yaml", 1024);
    let echoed = dir.join("echoed.jsonl");
    let echo = start_peer(
        domain,
        &["echo_all.py", echoed.to_str().unwrap(), "60"],
        &[
            "/robot/state=softmanip_msgs/RobotState",
            "/object/state=softmanip_msgs/ObjectState",
            "/step/outcome=softmanip_msgs/StepOutcome",
            "/robot/command=softmanip_msgs/ActuatorCommand",
            "/reward/intrinsic=softmanip_msgs/IntrinsicReward",
            "/clock=rosgraph_msgs/Clock:best_effort",
            "/rosout=rcl_interfaces/Log:latched",
        ],
    );
    let output = launch_from(domain, &dir, &file);
    check(&output, "softmanip launch smoke");
    let echo = echo.wait_with_output().unwrap();
    check(&echo, "echo_all.py (Cyclone DDS)");
    let bag = only_output(&dir.join("bags"), "rosbag2_");
    let run = only_output(&dir.join("runs"), "ppo_agent_");
    let stamp = |p: &Path, prefix: &str| {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        name.strip_prefix(prefix).unwrap().to_owned()
    };
    assert_eq!(
        stamp(&bag, "rosbag2_"),
        stamp(&run, "ppo_agent_"),
        "a launch gives its bag and run folder one stamp"
    );
    check_echoed_against_bag(&echoed, &bag);
    let info = softmanip(&["bag", "info", bag.to_str().unwrap()]);
    check(&info, "bag info");
    let info_text = stdout(&info);
    for topic in [
        "/robot/state",
        "/object/state",
        "/robot/command",
        "/step/outcome",
        "/robot/markers",
    ] {
        assert!(
            info_text.contains(topic),
            "{topic} missing from:\n{info_text}"
        );
    }
    assert!(run.join("metrics.jsonl").exists());
    assert!(run.join("checkpoint").exists());

    // Expected values from the Rust reader, checked by mcap-ros2-support and rosbags.
    let expected = bag_as_json(&bag);
    let expected_path = dir.join("expected.json");
    std::fs::write(&expected_path, expected).unwrap();
    let peer = Command::new(peer_python())
        .arg(root().join("tests/peers/check_bag.py"))
        .arg(&bag)
        .arg(&expected_path)
        .output()
        .unwrap();
    check(&peer, "check_bag.py");
    let markers = Command::new(peer_python())
        .arg(root().join("tests/peers/check_markers.py"))
        .arg(&bag)
        .output()
        .unwrap();
    check(&markers, "check_markers.py");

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

    replayed_bag_records_identically(domain, &dir, &bag);
}

/// Starts a peer script from tests/peers with `args` then `more`, and waits for its `ready`.
fn start_peer(domain: u16, args: &[&str], more: &[&str]) -> std::process::Child {
    use std::io::BufRead;
    let mut child = Command::new(peer_python())
        .env(ENV_DOMAIN, domain.to_string())
        .arg(root().join("tests/peers").join(args[0]))
        .args(&args[1..])
        .args(more)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert_eq!(first.trim(), "ready", "{} did not start", args[0]);
    child
}

/// What Cyclone decoded on each topic equals what the recorder wrote (same values, field by
/// field, with the types built from msgs/), and /clock and /rosout carry sensible content.
fn check_echoed_against_bag(echoed: &Path, bag: &Path) {
    use softmanip_recorder::Bag;
    let mut recorded: std::collections::HashMap<String, Vec<serde_json::Value>> =
        Default::default();
    for m in Bag::open(bag).unwrap().messages() {
        let m = m.unwrap();
        let kind = softmanip_msgs::MessageKind::from_type_name(&m.type_name).unwrap();
        recorded
            .entry(m.topic.to_string())
            .or_default()
            .push(decode_value(kind, &m.data));
    }
    let mut seen = std::collections::BTreeMap::<String, usize>::new();
    for line in std::fs::read_to_string(echoed).unwrap().lines() {
        let sample: serde_json::Value = serde_json::from_str(line).unwrap();
        let (topic, value) = (sample["topic"].as_str().unwrap(), &sample["value"]);
        *seen.entry(topic.to_owned()).or_default() += 1;
        match topic {
            "/clock" => assert!(value["clock"]["sec"].as_i64().unwrap() >= 0, "{value}"),
            "/rosout" => {
                let name = value["name"].as_str().unwrap();
                assert!(
                    ["simulator", "intrinsic_reward", "ppo_agent", "recorder"].contains(&name),
                    "{value}"
                );
                assert!(
                    [10, 20, 30, 40, 50].contains(&value["level"].as_u64().unwrap()),
                    "{value}"
                );
                assert!(!value["msg"].as_str().unwrap().is_empty(), "{value}");
            }
            _ => assert!(
                recorded.get(topic).is_some_and(|r| r.contains(value)),
                "Cyclone decoded a {topic} sample that the bag does not hold: {value}"
            ),
        }
    }
    assert_eq!(seen.len(), 7, "topics Cyclone decoded: {seen:?}");
}

/// `softmanip bag play --fast` of a bag, recorded by a second recorder, gives the same topics,
/// the same messages in the same order on each topic, byte for byte.
fn replayed_bag_records_identically(domain: u16, dir: &Path, bag: &Path) {
    use softmanip_recorder::Bag;
    let by_topic = |path: &Path| {
        let mut out = std::collections::BTreeMap::<String, Vec<Vec<u8>>>::new();
        for m in Bag::open(path).unwrap().messages() {
            let m = m.unwrap();
            out.entry(m.topic.to_string()).or_default().push(m.data);
        }
        out
    };
    let original = by_topic(bag);
    let topics: Vec<&str> = original.keys().map(String::as_str).collect();
    let replay = dir.join("bags/replay");
    let mut recorder = NodeProcess::start(
        domain,
        dir,
        "recorder",
        &ros_args(&[
            "-r",
            "__node:=rerecorder",
            "-p",
            &format!("bag:={}", replay.display()),
            "-p",
            &format!("topics:=[{}]", topics.join(", ")),
            "-p",
            "idle_timeout_s:=2.0",
        ]),
    );
    let play = softmanip_on(domain, &["bag", "play", bag.to_str().unwrap(), "--fast"]);
    check(&play, "bag play --fast");
    let status = recorder.wait(Duration::from_secs(30));
    assert!(
        status.is_some_and(|s| s.success()),
        "the second recorder did not finish: {status:?}\n{}",
        recorder.log()
    );
    let again = by_topic(&replay);
    assert_eq!(
        again.keys().collect::<Vec<_>>(),
        original.keys().collect::<Vec<_>>()
    );
    for (topic, messages) in &original {
        let replayed = &again[topic];
        assert_eq!(
            replayed.len(),
            messages.len(),
            "{topic}: {} messages replayed and recorded, {} in the bag",
            replayed.len(),
            messages.len()
        );
        if let Some(i) = (0..messages.len()).find(|&i| replayed[i] != messages[i]) {
            panic!("{topic}: message {i} differs after replay");
        }
    }
    // With nobody listening any more, the player plays anyway and says which topics went unheard.
    let unheard = softmanip_on(
        domain,
        &[
            "bag",
            "play",
            bag.to_str().unwrap(),
            "--fast",
            "--wait-s",
            "0.5",
        ],
    );
    check(&unheard, "bag play --fast --wait-s 0.5 without subscribers");
    let stderr = String::from_utf8_lossy(&unheard.stderr);
    assert!(
        stderr.contains("no subscriber after 0.5 s on ") && stderr.contains("/step/outcome"),
        "{stderr}"
    );
}

fn metrics(run: &Path) -> Vec<serde_json::Map<String, serde_json::Value>> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| match serde_json::from_str(l).unwrap() {
            serde_json::Value::Object(m) => m,
            other => panic!("metrics line is not an object: {other}"),
        })
        .collect()
}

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

/// A recorder killed with SIGKILL leaves a bag that `softmanip bag recover` finishes.
#[test]
fn sigkilled_recorder_bag_is_recovered() {
    assert_loopback_only();
    let dir = scratch_dir("ros-sigkill");
    let bag = dir.join("bag");
    let exe = env!("CARGO_BIN_EXE_softmanip");
    let domain = "15";
    let mut recorder = Command::new(exe)
        .env(ENV_DOMAIN, domain)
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
        .env(ENV_DOMAIN, domain)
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

fn ros_args(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

/// (robot features, object features, actuators) of the Pusher-v0 body the peers stand in for.
fn pusher_sizes() -> (usize, usize, usize) {
    use softmanip_sim::Environment;
    let env = softmanip_sim::make("Pusher-v0", "pusher_bot").unwrap();
    let layout = env.obs_layout();
    (
        layout.robot_indices().len(),
        layout.object_indices().len(),
        env.action_dim(),
    )
}

fn run_peer(domain: u16, args: &[String], what: &str) -> std::process::Output {
    let output = Command::new(peer_python())
        .env(ENV_DOMAIN, domain.to_string())
        .arg(root().join("tests/peers").join(&args[0]))
        .args(&args[1..])
        .output()
        .unwrap();
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(output.status.success(), "{what} failed: {text}");
    output
}

/// The rclpy stand-in: a Python state source, with no simulator node, drives the intrinsic-reward
/// node and the agent. The agent answers each step with a command of the robot's length, and the
/// node publishes every step's bonus with total = β(λr·ir + λo·io) (checked by the script).
#[test]
fn python_state_source_drives_intrinsic_node_and_agent() {
    assert_loopback_only();
    let domain = 16;
    let dir = scratch_dir("ros-python-source");
    let (n_robot, n_object, actions) = pusher_sizes();
    let steps = 128;
    let params = format!(
        "params_file:={}",
        root().join("params/smoke.toml").display()
    );
    let mut intrinsic = NodeProcess::start(
        domain,
        &dir,
        "intrinsic_reward",
        &ros_args(&[
            "-r",
            "__ns:=/py",
            "-p",
            &params,
            "-p",
            "set:=['n_steps=64']",
            "-p",
            "lambda_robot:=0.25",
            "-p",
            "lambda_object:=0.75",
        ]),
    );
    let mut agent = NodeProcess::start(
        domain,
        &dir,
        "ppo_agent",
        &ros_args(&[
            "-r",
            "__ns:=/py",
            "-p",
            "method:=decomposed-rnd",
            "-p",
            &params,
            "-p",
            "set:=['n_steps=64']",
            "-p",
            &format!("total_steps:={steps}"),
            "-p",
            &format!("out:={}", dir.join("run").display()),
            "-p",
            "reply_timeout_s:=20.0",
        ]),
    );
    let output = run_peer(
        domain,
        &ros_args(&[
            "state_source.py",
            "/py",
            &steps.to_string(),
            &n_robot.to_string(),
            &n_object.to_string(),
            &actions.to_string(),
            "0.25",
            "0.75",
            "1.0",
            "30",
        ]),
        "state_source.py",
    );
    let summary: serde_json::Value =
        serde_json::from_str(stdout(&output).lines().last().unwrap()).unwrap();
    assert_eq!(summary["commands"], steps, "{summary}");
    assert_eq!(summary["bonuses"], steps, "{summary}");
    let status = agent.wait(Duration::from_secs(30));
    assert!(
        status.is_some_and(|s| s.success()),
        "the agent did not finish: {status:?}\n{}",
        agent.log()
    );
    let lines = metrics(&dir.join("run"));
    assert_eq!(lines.len(), 2, "two updates of 64 steps");
    assert!(lines
        .iter()
        .all(|m| m["intrinsic/total"].as_f64().unwrap() > 0.0));
    assert!(intrinsic.running(), "{}", intrinsic.log());
    let status = intrinsic.interrupt();
    assert!(status.is_some_and(|s| s.success()), "{}", intrinsic.log());
}

/// Bad input (a command with one target too many, a NaN target, a robot state with one feature
/// too many, an object state with a NaN feature) is logged on /rosout as Cyclone sees it,
/// counted, dropped, and the nodes still handle the good messages that follow.
#[test]
fn bad_input_is_logged_on_rosout_dropped_and_survived() {
    assert_loopback_only();
    let domain = 17;
    let dir = scratch_dir("ros-bad-input");
    let (n_robot, n_object, actions) = pusher_sizes();
    let mut sim = NodeProcess::start(
        domain,
        &dir,
        "simulator",
        &ros_args(&["-r", "__ns:=/bad", "-p", "body:=pusher_bot"]),
    );
    let mut intrinsic = NodeProcess::start(
        domain,
        &dir,
        "intrinsic_reward",
        &ros_args(&[
            "-r",
            "__ns:=/badi",
            "-p",
            "set:=['n_steps=8', 'obs_warmup_steps=0']",
        ]),
    );
    run_peer(
        domain,
        &ros_args(&[
            "bad_input.py",
            "/bad",
            "/badi",
            &n_robot.to_string(),
            &n_object.to_string(),
            &actions.to_string(),
            "8",
            "30",
        ]),
        "bad_input.py",
    );
    for (node, reasons) in [
        (&mut sim, "dropped input: bad command: 2"),
        (
            &mut intrinsic,
            "dropped input: bad ObjectState: 1, bad RobotState: 1",
        ),
    ] {
        assert!(node.running(), "a node died on bad input: {}", node.log());
        let status = node.interrupt();
        assert!(status.is_some_and(|s| s.success()), "{}", node.log());
        assert!(node.log().contains(reasons), "{}", node.log());
    }
}

/// The lockstep benchmark's commander (commands only, no raw policy samples) driving a simulator
/// node of its own in namespace `ns` for `steps` steps.
fn lockstep_commander(domain: u16, ns: &str, steps: u64) -> std::process::Output {
    let bench = softmanip_on(
        domain,
        &[
            "bench",
            "lockstep",
            "--steps",
            &steps.to_string(),
            "--body",
            "pusher_bot",
            "--ns",
            ns,
            "--no-in-process",
        ],
    );
    check(&bench, "bench lockstep");
    bench
}

/// An agent that publishes commands but no raw policy samples (the lockstep benchmark's
/// commander) leaves an action-based intrinsic-reward node waiting: it says so, naming the fix,
/// and keeps running.
#[test]
fn intrinsic_node_says_when_raw_policy_samples_never_come() {
    assert_loopback_only();
    let domain = 48;
    let dir = scratch_dir("ros-no-policy-action");
    let mut intrinsic = NodeProcess::start(
        domain,
        &dir,
        "intrinsic_reward",
        &ros_args(&[
            "-r",
            "__ns:=/np",
            "-p",
            "method:=e3b",
            "-p",
            "set:=['n_steps=64']",
        ]),
    );
    std::thread::sleep(Duration::from_secs(3));
    // About 8 s of commands at the simulator's pace, longer than the node's 5 s patience.
    lockstep_commander(domain, "/np", 25_000);
    assert!(intrinsic.running(), "{}", intrinsic.log());
    let status = intrinsic.interrupt();
    assert!(status.is_some_and(|s| s.success()), "{}", intrinsic.log());
    let log = intrinsic.log();
    assert!(
        log.contains("agent/policy_action") && log.contains("action_source:=command"),
        "{log}"
    );
}

/// The recorder keeps every message of a 100,000-step lockstep run (the lockstep benchmark's
/// commander against a simulator node): each step's outcome and command is in the bag, the
/// recorder reports no gap in any writer's sequence numbers, and an independent deep reader
/// (Cyclone DDS, KeepAll) received exactly the steps the bag holds.
#[test]
fn recorder_keeps_every_message_of_a_100k_step_lockstep_run() {
    use softmanip_msgs::{ActuatorCommand, RosMessage, StepOutcome};
    use softmanip_recorder::Bag;
    assert_loopback_only();
    let domain = 18;
    let steps: u64 = 100_000;
    let dir = scratch_dir("ros-recorder-100k");
    let bag = dir.join("bag");
    let deep_path = dir.join("deep.json");
    let deep = start_peer(
        domain,
        &["deep_steps.py", deep_path.to_str().unwrap(), "480"],
        &[
            "/rec/step/outcome=softmanip_msgs/StepOutcome",
            "/rec/robot/command=softmanip_msgs/ActuatorCommand",
        ],
    );
    let mut recorder = NodeProcess::start(
        domain,
        &dir,
        "recorder",
        &ros_args(&[
            "-r",
            "__ns:=/rec",
            "-p",
            &format!("bag:={}", bag.display()),
            "-p",
            "topics:=[robot/state, object/state, step/outcome, robot/command]",
            "-p",
            "idle_timeout_s:=3.0",
        ]),
    );
    // Both readers must be matched before the first step, or they miss it (Volatile topics).
    std::thread::sleep(Duration::from_secs(3));
    let bench = lockstep_commander(domain, "/rec", steps);
    println!("{}", stdout(&bench).trim());
    let status = recorder.wait(Duration::from_secs(60));
    assert!(
        status.is_some_and(|s| s.success()),
        "the recorder did not finish: {status:?}\n{}",
        recorder.log()
    );
    let log = recorder.log();
    assert!(
        log.contains("no gaps in any writer's sequence numbers"),
        "the recorder reports lost samples:\n{log}"
    );
    check(&deep.wait_with_output().unwrap(), "deep_steps.py");

    let mut outcomes = Vec::new();
    let mut commands = std::collections::BTreeSet::new();
    for m in Bag::open(&bag).unwrap().messages() {
        let m = m.unwrap();
        match &*m.topic {
            "/rec/step/outcome" => outcomes.push(StepOutcome::from_cdr(&m.data).unwrap().step),
            "/rec/robot/command" => {
                commands.insert(ActuatorCommand::from_cdr(&m.data).unwrap().step);
            }
            _ => {}
        }
    }
    let all: Vec<u64> = (0..steps).collect();
    assert!(
        outcomes == all,
        "the bag's step/outcome is not steps 0..{steps} once each ({} messages)",
        outcomes.len()
    );
    assert!(
        commands.iter().copied().eq(0..steps),
        "the bag lacks commands of some steps ({} distinct)",
        commands.len()
    );
    let deep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&deep_path).unwrap()).unwrap();
    let deep_outcomes: Vec<u64> = deep["/rec/step/outcome"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    assert!(
        deep_outcomes == outcomes,
        "the deep reader got {} outcomes, the bag holds {}",
        deep_outcomes.len(),
        outcomes.len()
    );
}

/// The intrinsic-reward node saves its module after every rollout and, serving a resumed agent,
/// restores it: the resumed run's module continues from the first run's rollouts.
#[test]
fn resumed_dds_run_restores_the_intrinsic_module() {
    assert_loopback_only();
    let domain = 47;
    let dir = scratch_dir("ros-resume-module");
    let (run, module) = (dir.join("run"), dir.join("module"));
    let params = root().join("params/smoke.toml");
    let launch = |total: u64, resume: bool| {
        let common = format!(
            "{{name: body, value: pusher_bot}}, {{name: method, value: decomposed-rnd}}, {{name: seed, value: 6}}, {{name: params_file, value: {}}}, {{name: resume, value: {resume}}}",
            params.display()
        );
        let text = format!(
            "launch:
  - node: {{pkg: softmanip, exec: simulator, name: simulator, param: [{{name: body, value: pusher_bot}}, {{name: seed, value: 6}}]}}
  - node: {{pkg: softmanip, exec: intrinsic_reward, name: intrinsic_reward, param: [{common}, {{name: checkpoint, value: {}}}]}}
  - node: {{pkg: softmanip, exec: ppo_agent, name: ppo_agent, on_exit: shutdown, param: [{common}, {{name: total_steps, value: {total}}}, {{name: out, value: {}}}]}}
",
            module.display(),
            run.display()
        );
        let file = dir.join(format!("resume-{total}.launch.yaml"));
        std::fs::write(&file, text).unwrap();
        softmanip_on(domain, &["launch", file.to_str().unwrap()])
    };
    let rollouts = || {
        let text = std::fs::read_to_string(module.join("state.json")).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()["rollouts"]
            .as_u64()
            .unwrap()
    };
    check(&launch(512, false), "the first launch");
    assert_eq!(rollouts(), 1);
    let resumed = launch(1024, true);
    check(&resumed, "the resumed launch");
    let log = String::from_utf8_lossy(&resumed.stderr);
    assert!(log.contains("module restored from"), "{log}");
    assert_eq!(metrics(&run).len(), 2, "one more update after the resume");
    assert_eq!(
        rollouts(),
        2,
        "the restored module counted on from the first run"
    );
}

/// Resuming an agent over DDS does not replay the environment: a fresh simulator (which cannot
/// rebuild the interrupted episode) serves the resumed run, which starts a new episode and
/// finishes its remaining updates.
#[test]
fn resumed_agent_over_dds_starts_a_fresh_episode() {
    assert_loopback_only();
    let domain = 20;
    let dir = scratch_dir("ros-resume");
    let run = dir.join("run");
    let params = root().join("params/smoke.toml");
    let launch = |total: u64, resume: bool| {
        let text = format!(
            "launch:
  - node: {{pkg: softmanip, exec: simulator, name: simulator, param: [{{name: body, value: pusher_bot}}, {{name: seed, value: 2}}]}}
  - node: {{pkg: softmanip, exec: ppo_agent, name: ppo_agent, on_exit: shutdown, param: [{{name: body, value: pusher_bot}}, {{name: method, value: ppo}}, {{name: seed, value: 2}}, {{name: params_file, value: {}}}, {{name: total_steps, value: {total}}}, {{name: out, value: {}}}, {{name: resume, value: {resume}}}]}}
",
            params.display(),
            run.display()
        );
        let file = dir.join(format!("resume-{total}.launch.yaml"));
        std::fs::write(&file, text).unwrap();
        softmanip_on(domain, &["launch", file.to_str().unwrap()])
    };
    check(&launch(512, false), "the first launch");
    assert_eq!(metrics(&run).len(), 1);
    let resumed = launch(1024, true);
    check(&resumed, "the resumed launch, with a fresh simulator");
    assert_eq!(metrics(&run).len(), 2, "one more update after the resume");
}
