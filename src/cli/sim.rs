//! `softmanip sim ...`: run the simulator without any learner.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use serde::Serialize;
use softmanip_sim::{make, Environment, TASK_NAMES};

use super::CliResult;

#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Play an action sequence and write every step's state as JSON (EvoGym's reference format).
    Rollout(RolloutArgs),
    /// Print a task's observation layout, actuators and point counts for a body.
    Describe(DescribeArgs),
    /// Search a periodic open-loop gait for a body on a task; report it against doing nothing.
    Search(super::search::SearchArgs),
}

#[derive(Debug, Args)]
pub struct RolloutArgs {
    /// Task id, one of Pusher-v0, Carrier-v0, Lifter-v0, Catcher-v0, Thrower-v0.
    #[arg(long, default_value = "Pusher-v0")]
    task: String,
    /// Shipped body name (carry_bot, pusher_bot, ...) or a body file path.
    #[arg(long, default_value = "carry_bot")]
    body: String,
    /// JSON file `{"actions": [[...], ...]}`: one action vector per step, EvoGym's units [0.6, 1.6].
    /// Without it, a sine sequence of `--steps` steps is played.
    #[arg(long)]
    actions: Option<PathBuf>,
    /// Steps of the built-in sine sequence when no `--actions` file is given (one episode at
    /// most: the task's episode length caps it).
    #[arg(long, default_value_t = 100)]
    steps: usize,
    /// Seed given to reset (decides Catcher's layout).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the rollout JSON; without it, only a summary is printed.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct DescribeArgs {
    #[arg(long, default_value = "Pusher-v0")]
    task: String,
    #[arg(long, default_value = "carry_bot")]
    body: String,
}

#[derive(Serialize)]
struct Rollout {
    task: String,
    body: String,
    seed: u64,
    n_steps: usize,
    #[serde(rename = "return")]
    episode_return: f64,
    obs: Vec<Vec<f64>>,
    action: Vec<Vec<f64>>,
    reward: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    robot_com: Vec<[f64; 2]>,
    package_com: Vec<[f64; 2]>,
    package_orientation: Vec<f64>,
    robot_points: Vec<[Vec<f64>; 2]>,
    package_points: Vec<[Vec<f64>; 2]>,
}

pub fn run(cmd: SimCommand) -> CliResult {
    match cmd {
        SimCommand::Rollout(args) => rollout(args),
        SimCommand::Describe(args) => describe(args),
        SimCommand::Search(args) => super::search::run(args),
    }
}

/// The reference rollouts' sine sequence: 1.1 + 0.5·sin(2π t/20 + 2π i/n).
pub fn sine_actions(steps: usize, n: usize) -> Vec<Vec<f64>> {
    use std::f64::consts::PI;
    (0..steps)
        .map(|t| {
            (0..n)
                .map(|i| {
                    1.1 + 0.5 * (2.0 * PI * t as f64 / 20.0 + 2.0 * PI * i as f64 / n as f64).sin()
                })
                .collect()
        })
        .collect()
}

pub(super) fn read_actions(path: &PathBuf) -> Result<Vec<Vec<f64>>, String> {
    #[derive(serde::Deserialize)]
    struct ActionsFile {
        actions: Vec<Vec<f64>>,
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read actions file {}: {e}", path.display()))?;
    let file: ActionsFile = serde_json::from_str(&text)
        .map_err(|e| format!("malformed actions file {}: {e}", path.display()))?;
    Ok(file.actions)
}

fn split_points(points: &[[f64; 2]]) -> [Vec<f64>; 2] {
    [
        points.iter().map(|p| p[0]).collect(),
        points.iter().map(|p| p[1]).collect(),
    ]
}

fn rollout(args: RolloutArgs) -> CliResult {
    let mut env = make(&args.task, &args.body)?;
    let actions = match &args.actions {
        Some(path) => read_actions(path)?,
        // An episode ends by `max_episode_steps` at the latest: more actions would never be played.
        None => sine_actions(args.steps.min(env.max_episode_steps()), env.action_dim()),
    };
    let obs0 = env.reset(Some(args.seed));
    let mut out = Rollout {
        task: args.task.clone(),
        body: args.body.clone(),
        seed: args.seed,
        n_steps: 0,
        episode_return: 0.0,
        obs: vec![obs0],
        action: Vec::new(),
        reward: Vec::new(),
        terminated: Vec::new(),
        truncated: Vec::new(),
        robot_com: Vec::new(),
        package_com: Vec::new(),
        package_orientation: Vec::new(),
        robot_points: Vec::new(),
        package_points: Vec::new(),
    };
    let record_state = |env: &softmanip_sim::Env, out: &mut Rollout| {
        let (robot, object) = (env.robot_state(), env.object_state());
        out.robot_com.push(robot.com);
        out.package_com.push(object.com);
        out.package_orientation.push(object.orientation);
        out.robot_points.push(split_points(&robot.positions));
        out.package_points.push(split_points(&object.positions));
    };
    record_state(&env, &mut out);
    for (t, action) in actions.iter().enumerate() {
        let step = env.step(action).map_err(|e| format!("step {t}: {e}"))?;
        out.n_steps += 1;
        out.episode_return += step.reward;
        out.action.push(action.clone());
        out.reward.push(step.reward);
        out.terminated.push(step.terminated);
        out.truncated.push(step.truncated);
        out.obs.push(step.obs);
        record_state(&env, &mut out);
        if step.terminated || step.truncated {
            break;
        }
    }
    let last = out.robot_com.last().copied().unwrap_or_default();
    let package = out.package_com.last().copied().unwrap_or_default();
    println!(
        "{} with {}: {} steps, return {:.6}, robot COM ({:.4}, {:.4}), package COM ({:.4}, {:.4}){}",
        args.task,
        args.body,
        out.n_steps,
        out.episode_return,
        last[0],
        last[1],
        package[0],
        package[1],
        if out.terminated.last() == Some(&true) { ", terminated" } else { "" }
    );
    if let Some(path) = &args.out {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        let text = serde_json::to_string(&out)?;
        std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn describe(args: DescribeArgs) -> CliResult {
    let env = make(&args.task, &args.body)?;
    let layout = env.obs_layout();
    let (moving, fixed) = env.sim().point_counts();
    println!(
        "task {} (episode length {}), body {}",
        args.task,
        env.max_episode_steps(),
        args.body
    );
    println!(
        "  actuators: {} (voxel indices {:?})",
        env.action_dim(),
        env.body().actuator_indices()
    );
    println!("  points: {} moving, {} fixed", moving, fixed);
    println!("  observation: {} entries", layout.dim);
    for (part, fields) in [("robot", &layout.robot), ("object", &layout.object)] {
        for f in fields {
            println!(
                "    {part:6} {:26} [{}..{})",
                f.name, f.range.start, f.range.end
            );
        }
    }
    let _ = TASK_NAMES;
    Ok(())
}
