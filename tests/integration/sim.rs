//! Simulator: fidelity against EvoGym 2.0.0 reference rollouts, and the `sim` / `bench` commands.

use serde_json::Value;
use softmanip_sim::{make, Environment};

use crate::util::{data, scratch_dir, softmanip};

/// The reference files: real EvoGym rollouts of carry_bot (see `tests/data/evogym/README.md`).
const REFERENCES: [&str; 2] = ["evogym/Pusher-v0_sin.json", "evogym/Lifter-v0_ones.json"];
/// Agreement we require; the simulator reaches about 1e-14 on these rollouts.
const TOLERANCE: f64 = 1e-9;
/// The reference stores point positions with 9 significant digits.
const POINT_TOLERANCE: f64 = 1e-8;

fn load(rel: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(data(rel)).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Orientation wraps at 2π (EvoGym reads ≈ 2π for a tiny clockwise tilt), with EvoGym's π.
fn angle_gap(a: f64, b: f64) -> f64 {
    #[allow(clippy::approx_constant)] // EvoGym's truncated π, which its wrap uses
    const TWO_PI_EVOGYM: f64 = 2.0 * 3.1415926;
    let d = (a - b).rem_euclid(TWO_PI_EVOGYM);
    d.min(TWO_PI_EVOGYM - d)
}

struct Deviation {
    com: f64,
    reward: f64,
    obs: f64,
    points: f64,
}

fn compare_with_reference(rel: &str) -> Deviation {
    let reference = load(rel);
    let task = reference["task"].as_str().unwrap();
    let mut env = make(task, "carry_bot").unwrap();
    let orientation_index = env
        .obs_layout()
        .object
        .iter()
        .find(|f| f.name == "package_orientation")
        .map(|f| f.range.start);
    let actions: Vec<Vec<f64>> = reference["action"]
        .as_array()
        .unwrap()
        .iter()
        .map(floats)
        .collect();
    let mut dev = Deviation {
        com: 0.0,
        reward: 0.0,
        obs: 0.0,
        points: 0.0,
    };
    let mut obs = env.reset(Some(0));
    for t in 0..=actions.len() {
        let ref_obs = floats(&reference["obs"][t]);
        assert_eq!(
            obs.len(),
            ref_obs.len(),
            "{rel}: observation length at step {t}"
        );
        for (i, (a, b)) in obs.iter().zip(&ref_obs).enumerate() {
            let gap = if Some(i) == orientation_index {
                angle_gap(*a, *b)
            } else {
                (a - b).abs()
            };
            // Orientation is a sum of rounding residues at rest (spec G7): held to 1e-7, not 1e-9.
            let scale = if Some(i) == orientation_index {
                100.0
            } else {
                1.0
            };
            dev.obs = dev.obs.max(gap / scale);
        }
        let (robot, package) = (env.robot_state(), env.object_state());
        for (got, key) in [(robot.com, "robot_com"), (package.com, "package_com")] {
            let want = floats(&reference[key][t]);
            dev.com = dev
                .com
                .max((got[0] - want[0]).abs())
                .max((got[1] - want[1]).abs());
        }
        for (got, key) in [
            (&robot.positions, "robot_points"),
            (&package.positions, "package_points"),
        ] {
            let (xs, ys) = (floats(&reference[key][t][0]), floats(&reference[key][t][1]));
            assert_eq!(xs.len(), got.len(), "{rel}: {key} count");
            for (p, (x, y)) in got.iter().zip(xs.iter().zip(&ys)) {
                dev.points = dev.points.max((p[0] - x).abs()).max((p[1] - y).abs());
            }
        }
        if t == actions.len() {
            break;
        }
        let step = env.step(&actions[t]).unwrap();
        dev.reward = dev
            .reward
            .max((step.reward - reference["reward"][t].as_f64().unwrap()).abs());
        assert_eq!(
            step.terminated,
            reference["terminated"][t].as_bool().unwrap(),
            "{rel}: terminated at {t}"
        );
        assert_eq!(
            step.truncated,
            reference["truncated"][t].as_bool().unwrap(),
            "{rel}: truncated at {t}"
        );
        obs = step.obs;
    }
    dev
}

#[test]
fn simulator_matches_evogym_reference_rollouts() {
    for rel in REFERENCES {
        let dev = compare_with_reference(rel);
        eprintln!(
            "{rel}: max |COM| {:.2e}, |reward| {:.2e}, |obs| {:.2e}, |points| {:.2e}",
            dev.com, dev.reward, dev.obs, dev.points
        );
        assert!(
            dev.com < TOLERANCE,
            "{rel}: centre of mass off by {:e}",
            dev.com
        );
        assert!(
            dev.reward < TOLERANCE,
            "{rel}: reward off by {:e}",
            dev.reward
        );
        assert!(
            dev.obs < TOLERANCE,
            "{rel}: observation off by {:e}",
            dev.obs
        );
        assert!(
            dev.points < POINT_TOLERANCE,
            "{rel}: a point off by {:e}",
            dev.points
        );
    }
}

#[test]
fn rollout_command_writes_the_reference_format() {
    let reference = load(REFERENCES[0]);
    let dir = scratch_dir("rollout_command");
    let actions = dir.join("actions.json");
    std::fs::write(
        &actions,
        serde_json::json!({"actions": reference["action"]}).to_string(),
    )
    .unwrap();
    let out = dir.join("out.json");
    let run = softmanip(&[
        "sim",
        "rollout",
        "--task",
        "Pusher-v0",
        "--body",
        "carry_bot",
        "--actions",
        actions.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let got: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    for key in [
        "obs",
        "reward",
        "terminated",
        "truncated",
        "robot_com",
        "package_com",
        "package_orientation",
        "robot_points",
        "package_points",
    ] {
        assert_eq!(
            got[key].as_array().unwrap().len(),
            reference[key].as_array().unwrap().len(),
            "{key}"
        );
    }
    assert_eq!(got["robot_points"][0][0].as_array().unwrap().len(), 32);
    let (want, have) = (floats(&reference["reward"]), floats(&got["reward"]));
    assert!(want
        .iter()
        .zip(&have)
        .all(|(a, b)| (a - b).abs() < TOLERANCE));
}

#[test]
fn cli_errors_are_one_line_with_exit_code_2() {
    let dir = scratch_dir("cli_errors");
    let broken = dir.join("broken_body.json");
    std::fs::write(&broken, "{\"body\": [[3, 0], [0, 3]]}").unwrap();
    let short = dir.join("short_actions.json");
    std::fs::write(&short, "{\"actions\": [[1.0, 1.0]]}").unwrap();
    let cases: [(Vec<&str>, &str); 4] = [
        (
            vec!["sim", "rollout", "--task", "Walker-v0"],
            "unknown task \"Walker-v0\"",
        ),
        (
            vec!["sim", "rollout", "--body", "nobody_bot"],
            "unknown body",
        ),
        (
            vec!["sim", "rollout", "--body", broken.to_str().unwrap()],
            "not one connected piece",
        ),
        (
            vec!["sim", "rollout", "--actions", short.to_str().unwrap()],
            "step 0: invalid action: expected 12 entries",
        ),
    ];
    for (args, needle) in cases {
        let run = softmanip(&args);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

#[test]
fn bench_sim_prints_json_lines() {
    let run = softmanip(&[
        "bench",
        "sim",
        "--task",
        "Lifter-v0",
        "--steps",
        "50",
        "--threads",
        "2",
        "--json",
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let lines: Vec<Value> = String::from_utf8_lossy(&run.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    for line in &lines {
        assert_eq!(line["task"], "Lifter-v0");
        assert!(line["env_steps_per_sec"].as_f64().unwrap() > 0.0);
        assert_eq!(line["moving_points"], 38);
        assert_eq!(line["fixed_points"], 40);
    }
    assert_eq!(lines[1]["threads"], 2);
}

/// Issue 17: every task's shipped body can do better than standing still. A short `sim search`
/// (40 candidate gaits, full-length episodes) must find a return above doing nothing, and the gait
/// it writes (`--out`) must replay to exactly that return.
#[test]
fn a_short_gait_search_beats_doing_nothing_with_every_task_body() {
    let dir = scratch_dir("gait-search");
    for task in softmanip_sim::TASK_NAMES {
        let actions = dir.join(format!("{task}.json"));
        let run = softmanip(&[
            "sim",
            "search",
            "--task",
            task,
            "--episodes",
            "40",
            "--json",
            "--out",
            actions.to_str().unwrap(),
        ]);
        assert!(
            run.status.success(),
            "{task}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let report: Value = serde_json::from_slice(&run.stdout).unwrap();
        let (best, still) = (
            report["best_return"].as_f64().unwrap(),
            report["do_nothing_return"].as_f64().unwrap(),
        );
        assert_eq!(report["body"], softmanip_sim::paper_body(task).unwrap());
        assert_eq!(report["candidates"], 40);
        assert!(
            best > still + 1e-3,
            "{task}: best {best} vs doing nothing {still}"
        );
        assert_eq!(report["beats_do_nothing"], true);
        // The written gait, played by another command, gives the same episode.
        let mut env = make(task, softmanip_sim::paper_body(task).unwrap()).unwrap();
        let file: Value =
            serde_json::from_str(&std::fs::read_to_string(&actions).unwrap()).unwrap();
        env.reset(Some(0));
        let mut total = 0.0;
        for action in file["actions"].as_array().unwrap() {
            total += env.step(&floats(action)).unwrap().reward;
        }
        assert_eq!(
            total, best,
            "{task}: the actions file replays to its return"
        );
    }
}
