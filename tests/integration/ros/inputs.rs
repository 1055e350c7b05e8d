//! What nodes make of the input they get: a Python state source standing in for the simulator,
//! bad input on every topic, and an agent that sends no raw policy samples.

use std::process::Command;
use std::time::Duration;

use super::{lockstep_commander, metrics, ros_args, stdout, ENV_DOMAIN};
use crate::util::{assert_loopback_only, peer_python, root, scratch_dir, NodeProcess};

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
