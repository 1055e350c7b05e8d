//! The recorder under strain: killed with SIGKILL (its bag recovered), and a 100,000-step lockstep
//! run recorded without losing a message.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::{check, lockstep_commander, ros_args, start_peer, stdout, ENV_DOMAIN};
use crate::util::{assert_loopback_only, scratch_dir, softmanip, NodeProcess};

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
