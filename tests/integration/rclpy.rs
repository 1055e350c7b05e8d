//! The node suite as a real rclpy (ROS 2 Kilted's wheels, Fast DDS, softmanip_msgs built with
//! colcon by scripts/setup-rclpy.sh) sees it: the graph, default-QoS subscribers on every topic,
//! /rosout logger names, the parameter services and /parameter_events, and an rclpy node as the
//! state source. Every test here opens DDS, so it runs only inside a loopback-only network
//! namespace (scripts/test.sh).

use std::process::Stdio;
use std::time::Duration;

use serde_json::Value;

use crate::util::{assert_loopback_only, rclpy_command, root, scratch_dir, NodeProcess};

fn params_file() -> String {
    root().join("params/smoke.toml").display().to_string()
}

fn ros_args(ns: &str, params: &[String]) -> Vec<String> {
    let mut out = vec!["-r".to_owned(), format!("__ns:={ns}")];
    for p in params {
        out.extend(["-p".to_owned(), p.clone()]);
    }
    out
}

/// Reads lines of a child's stdout until one equals `want`.
fn wait_for_line(child: &mut std::process::Child, want: &str) {
    use std::io::BufRead;
    let stdout = child.stdout.as_mut().unwrap();
    let mut reader = std::io::BufReader::new(stdout);
    let mut line = String::new();
    loop {
        line.clear();
        assert!(
            reader.read_line(&mut line).unwrap() > 0,
            "the peer ended before printing {want:?}"
        );
        if line.trim() == want {
            return;
        }
    }
}

/// Starts `script` under rclpy on `domain` and waits for its `ready` line.
fn start_rclpy(domain: u16, script: &str, args: &[String]) -> std::process::Child {
    use std::io::BufRead;
    let mut child = rclpy_command(script)
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert_eq!(first.trim(), "ready", "{script} did not start");
    child
}

fn last_json_line(output: &std::process::Output, what: &str) -> Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{what} failed: {}\n{stdout}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{what}: {e}: {line}"))
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap_or_else(|| panic!("not a list: {v}"))
        .iter()
        .map(|s| s.as_str().unwrap().to_owned())
        .collect()
}

/// Steps `first..=last` each exactly once, in order: what a coherent stream delivers.
fn assert_contiguous(topic: &str, steps: &[u64]) {
    assert!(!steps.is_empty(), "{topic}: nothing received");
    let first = steps[0];
    let expected: Vec<u64> = (first..first + steps.len() as u64).collect();
    assert_eq!(steps, expected, "{topic}: not a gapless stream");
}

/// One pipeline run with an rclpy probe beside it: graph, a default-QoS subscriber on every
/// topic, /rosout names, parameters (list, get, describe, set) and /parameter_events.
// One scenario on purpose (~285 lines): starting the four nodes and the rclpy probe is the cost,
// so every check an rclpy user would make runs against that one live graph.
#[test]
fn rclpy_sees_graph_topics_logs_and_parameters_as_ros_2_nodes() {
    assert_loopback_only();
    let domain = 31;
    let dir = scratch_dir("rclpy-graph");
    // Four rollouts of 512: a λ change made when the first bonus arrives applies from a later
    // one (which, depends on how fast the probe answers).
    let steps = 2048;
    let nodes = ["simulator", "intrinsic_reward", "ppo_agent", "recorder"];
    let seen_path = dir.join("seen.json");
    let mut args = vec![
        "/peer".to_owned(),
        "120".to_owned(),
        seen_path.display().to_string(),
    ];
    // The agent joins after the probe looked at the graph.
    args.extend(["simulator", "intrinsic_reward", "recorder"].map(String::from));
    let mut probe = start_rclpy(domain, "rclpy_graph.py", &args);
    let common = [
        "body:=pusher_bot".to_owned(),
        format!("params_file:={}", params_file()),
        "method:=decomposed-rnd".to_owned(),
    ];
    let bag = dir.join("bag");
    let topics =
        "topics:=[robot/state, object/state, robot/command, step/outcome, reward/intrinsic]";
    let mut recorder = NodeProcess::start(
        domain,
        &dir,
        "recorder",
        &ros_args(
            "/peer",
            &[format!("bag:={}", bag.display()), topics.to_owned()],
        ),
    );
    let mut simulator =
        NodeProcess::start(domain, &dir, "simulator", &ros_args("/peer", &common[..1]));
    let mut intrinsic = NodeProcess::start(
        domain,
        &dir,
        "intrinsic_reward",
        &ros_args("/peer", &common),
    );
    // The run starts once rclpy has discovered the nodes (which takes it about a second), so
    // its default-QoS subscribers see the whole run.
    wait_for_line(&mut probe, "seen");
    let mut agent_params = common.to_vec();
    agent_params.extend([
        format!("total_steps:={steps}"),
        format!("out:={}", dir.join("run").display()),
    ]);
    let mut agent =
        NodeProcess::start(domain, &dir, "ppo_agent", &ros_args("/peer", &agent_params));
    let status = agent.wait(Duration::from_secs(120));
    assert!(
        status.is_some_and(|s| s.success()),
        "agent: {status:?}\n{}",
        agent.log()
    );
    for node in [&mut simulator, &mut intrinsic, &mut recorder] {
        let status = node.interrupt();
        assert!(status.is_some_and(|s| s.success()), "{}", node.log());
    }
    let output = probe.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "rclpy_graph.py failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let seen: Value = serde_json::from_str(&std::fs::read_to_string(&seen_path).unwrap()).unwrap();

    // The graph: every topic has one type, every endpoint a node, and our nodes are listed.
    let graph = &seen["graph"];
    let listed = strings(&graph["nodes"]);
    for n in ["simulator", "intrinsic_reward", "recorder"] {
        assert!(
            listed.contains(&format!("/peer/{n}")),
            "{n} not in {listed:?}"
        );
    }
    for (topic, info) in graph["topics"].as_object().unwrap() {
        assert_eq!(
            info["types"].as_array().unwrap().len(),
            1,
            "{topic}: {info}"
        );
        for endpoint in strings(&info["endpoints"]) {
            assert!(
                !endpoint.contains("_NODE_NAME_UNKNOWN_") && !endpoint.ends_with('/'),
                "{topic} has an endpoint without a node: {info}"
            );
        }
    }
    assert_eq!(
        graph["topics"]["/clock"]["types"],
        serde_json::json!(["rosgraph_msgs/msg/Clock"])
    );

    // A default-QoS (KeepLast 10) subscriber on every run topic decodes our messages through to
    // the run's last step. The lockstep topics come faster than a Python callback takes them
    // (about 2,800 steps/s), so such a reader skips some, as it would between two rclpy nodes;
    // the bonuses are paced for it (it keeps up unless starved of CPU) and arrive in step order.
    // A reader with a rollout-deep history gets every bonus.
    let received = &seen["steps"];
    let steps_of = |topic: &str| -> Vec<u64> {
        received[topic]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_u64().unwrap())
            .collect()
    };
    for topic in [
        "robot/state",
        "object/state",
        "robot/command",
        "step/outcome",
    ] {
        let got = steps_of(topic);
        assert!(
            got.iter().max().is_some_and(|&s| s + 1 >= steps),
            "{topic}: not received to the end of the run: {got:?}"
        );
    }
    let bonuses = steps_of("reward/intrinsic");
    assert!(
        bonuses.windows(2).all(|w| w[0] < w[1]),
        "reward/intrinsic out of step order: {bonuses:?}"
    );
    assert_eq!(
        bonuses.last(),
        Some(&(steps - 1)),
        "reward/intrinsic to the last step"
    );
    let deep = steps_of("reward/intrinsic (deep)");
    assert_contiguous("reward/intrinsic (deep)", &deep);
    assert_eq!(
        deep.first(),
        Some(&0),
        "reward/intrinsic from the first step"
    );
    assert_eq!(
        deep.last(),
        Some(&(steps - 1)),
        "reward/intrinsic to the last step"
    );
    assert!(seen["clock_samples"].as_u64().unwrap() > 0);

    // /rosout: rclcpp's logger names in a namespace, and the caller's file, line and function
    // (rclcpp's `__func__`: the bare name, as rqt_console shows it).
    let logs = seen["rosout"].as_array().unwrap();
    for n in nodes {
        let name = format!("peer.{n}");
        let ours: Vec<&Value> = logs.iter().filter(|l| l["name"] == name.as_str()).collect();
        assert!(!ours.is_empty(), "no /rosout line named {name}: {logs:?}");
        for line in ours {
            let file = line["file"].as_str().unwrap();
            let function = line["function"].as_str().unwrap();
            assert!(
                file.ends_with(".rs") && line["line"].as_u64().unwrap() > 0,
                "{line}"
            );
            assert!(
                !function.is_empty() && !function.contains("::"),
                "a /rosout line of {name} without its bare function name: {line}"
            );
        }
    }
    let started = logs
        .iter()
        .find(|l| {
            l["name"] == "peer.simulator"
                && l["msg"]
                    .as_str()
                    .unwrap()
                    .contains(" with body pusher_bot: ")
        })
        .unwrap_or_else(|| panic!("no start-up line of the simulator: {logs:?}"));
    assert_eq!(started["function"], "serve", "{started}");
    assert!(
        started["file"].as_str().unwrap() == "nodes/simulator/node/src/lib.rs",
        "{started}"
    );

    // Declarations announced on /parameter_events, then the accepted change.
    let events = seen["parameter_events"].as_array().unwrap();
    for (n, some) in [
        ("simulator", "resend_period_s"),
        ("intrinsic_reward", "lambda_robot"),
        ("ppo_agent", "total_steps"),
        ("recorder", "bag"),
    ] {
        let node = format!("/peer/{n}");
        assert!(
            events.iter().any(|e| e["node"] == node.as_str()
                && strings(&e["new"]).iter().any(|p| p == some)
                && strings(&e["new"]).iter().any(|p| p == "use_sim_time")),
            "{node} did not announce its parameters: {events:?}"
        );
    }
    assert!(
        events.iter().any(|e| e["node"] == "/peer/intrinsic_reward"
            && e["changed"]["lambda_robot"] == serde_json::json!(0.2)),
        "no change event for lambda_robot: {events:?}"
    );

    // The parameter services, as `ros2 param list/get/describe/set` use them.
    let params = &seen["params"];
    let list = strings(&params["list"]);
    for p in [
        "lambda_robot",
        "lambda_object",
        "seed",
        "method",
        "use_sim_time",
    ] {
        assert!(list.iter().any(|l| l == p), "{p} not listed: {list:?}");
    }
    assert_eq!(params["get"]["lambda_object"], serde_json::json!(0.9));
    let describe = &params["describe"];
    for p in ["seed", "lambda_robot", "lambda_object", "method"] {
        assert!(
            !describe[p]["description"].as_str().unwrap().is_empty(),
            "{p}: {describe}"
        );
    }
    assert_eq!(describe["seed"]["read_only"], true);
    assert_eq!(describe["seed"]["integer_range"][0][0], 0);
    assert_eq!(describe["lambda_robot"]["read_only"], false);
    assert_eq!(
        describe["lambda_object"]["float_range"],
        serde_json::json!([[0.0, 1.0]])
    );
    assert!(!describe["method"]["constraints"]
        .as_str()
        .unwrap()
        .is_empty());
    let set = &params["set"];
    assert_eq!(set["lambda_robot"]["successful"], true, "{set}");
    assert_eq!(set["seed"]["successful"], false, "{set}");
    assert!(set["seed"]["reason"]
        .as_str()
        .unwrap()
        .contains("read-only"));
    assert_eq!(set["lambda_object"]["successful"], false, "{set}");
    assert!(set["lambda_object"]["reason"]
        .as_str()
        .unwrap()
        .contains("[0, 1]"));

    // One source of truth for λ: the agent records what the node used, and when it changed.
    assert_eq!(params["mid_run"]["successful"], true, "{params}");
    let run = dir.join("run");
    let config: Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["params"]["lambda_robot"], serde_json::json!(0.2));
    assert_eq!(config["params"]["lambda_object"], serde_json::json!(0.9));
    let record: Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("lambda.json")).unwrap()).unwrap();
    let changes = record["changes"].as_array().unwrap();
    assert_eq!(changes.len(), 2, "{record}");
    assert_eq!(
        changes[0],
        serde_json::json!({"global_step": 0, "lambda_robot": 0.2, "lambda_object": 0.9})
    );
    let changed_at = changes[1]["global_step"].as_u64().unwrap();
    assert!([512, 1024, 1536].contains(&changed_at), "{record}");
    assert_eq!(changes[1]["lambda_object"], serde_json::json!(0.5));
    let metrics: Vec<Value> = std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(metrics.len(), 4);
    for (k, m) in metrics.iter().enumerate() {
        let expected = if (k as u64) * 512 < changed_at {
            0.9
        } else {
            0.5
        };
        assert_eq!(
            m["intrinsic/lambda_object"],
            serde_json::json!(expected),
            "update {k}: {m}"
        );
    }
}

/// An rclpy node as the state source: with no simulator node, it drives the intrinsic-reward node
/// and the agent. The agent answers each step with a command of the robot's length, and the
/// intrinsic node publishes every step's bonus with total = β(λr·ir + λo·io) (checked by the
/// script), and the agent trains two updates on them.
#[test]
fn rclpy_state_source_drives_intrinsic_node_and_agent() {
    use softmanip_sim::Environment;
    assert_loopback_only();
    let domain = 32;
    let dir = scratch_dir("rclpy-state-source");
    let env = softmanip_sim::make("Pusher-v0", "pusher_bot").unwrap();
    let layout = env.obs_layout();
    let (n_robot, n_object, actions) = (
        layout.robot_indices().len(),
        layout.object_indices().len(),
        env.action_dim(),
    );
    let steps = 128;
    let common = [
        format!("params_file:={}", params_file()),
        "set:=['n_steps=64']".to_owned(),
    ];
    let mut intrinsic_params = common.to_vec();
    intrinsic_params.extend([
        "lambda_robot:=0.25".to_owned(),
        "lambda_object:=0.75".to_owned(),
    ]);
    let mut intrinsic = NodeProcess::start(
        domain,
        &dir,
        "intrinsic_reward",
        &ros_args("/rclpy_src", &intrinsic_params),
    );
    let mut agent_params = common.to_vec();
    agent_params.extend([
        "method:=decomposed-rnd".to_owned(),
        format!("total_steps:={steps}"),
        format!("out:={}", dir.join("run").display()),
        "reply_timeout_s:=20.0".to_owned(),
    ]);
    let mut agent = NodeProcess::start(
        domain,
        &dir,
        "ppo_agent",
        &ros_args("/rclpy_src", &agent_params),
    );
    let source = start_rclpy(
        domain,
        "rclpy_state_source.py",
        &[
            "/rclpy_src".to_owned(),
            steps.to_string(),
            n_robot.to_string(),
            n_object.to_string(),
            actions.to_string(),
            "0.25".to_owned(),
            "0.75".to_owned(),
            "1.0".to_owned(),
            "60".to_owned(),
        ],
    );
    let summary = last_json_line(&source.wait_with_output().unwrap(), "rclpy_state_source.py");
    assert_eq!(summary["commands"], steps, "{summary}");
    assert_eq!(summary["bonuses"], steps, "{summary}");
    let status = agent.wait(Duration::from_secs(30));
    assert!(
        status.is_some_and(|s| s.success()),
        "agent: {status:?}\n{}",
        agent.log()
    );
    let metrics = std::fs::read_to_string(dir.join("run/metrics.jsonl")).unwrap();
    assert_eq!(metrics.lines().count(), 2, "two updates of 64 steps");
    let status = intrinsic.interrupt();
    assert!(status.is_some_and(|s| s.success()), "{}", intrinsic.log());
}
