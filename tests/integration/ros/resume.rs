//! Resumed runs over DDS: the intrinsic-reward node restores its module, and a fresh simulator
//! serves a resumed agent.

use super::{check, metrics, softmanip_on};
use crate::util::{assert_loopback_only, root, scratch_dir};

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
