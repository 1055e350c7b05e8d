//! `softmanip bench ...`: throughput figures, printed (never asserted).

use std::time::Instant;

use clap::{Args, Subcommand};
use softmanip_seeds::BenchActions;
use softmanip_sim::{make, Environment, TASK_NAMES};

use super::CliResult;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Environment steps per second: one thread per task, then one environment per core.
    Sim(SimBenchArgs),
    /// Messages per second the MCAP recorder writes to disk (serialise, compress, fsync).
    Recorder(RecorderBenchArgs),
    /// End-to-end training throughput and where the time goes (simulation, policy, PPO, RND).
    #[cfg(feature = "learning")]
    Train(TrainBenchArgs),
    /// Lockstep env steps per second over DDS with one simulator node, and lost messages.
    Lockstep(softmanip_simulator_node::LockstepBenchArgs),
}

#[cfg(feature = "learning")]
#[derive(Debug, Args)]
pub struct TrainBenchArgs {
    #[arg(long, default_value = "Pusher-v0")]
    task: String,
    /// Robot body (default: the task's hand-designed robot, as `train` uses).
    #[arg(long)]
    body: Option<String>,
    /// Any of `train`'s methods.
    #[arg(long, default_value = "decomposed-rnd")]
    method: String,
    /// Environment steps (a multiple of 2048 × envs gives whole updates).
    #[arg(long, default_value_t = 20_480)]
    steps: u64,
    #[arg(long, default_value_t = 1)]
    envs: usize,
    /// Training parameters to override, as `train --set` takes them (e.g. env_threads=2).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Trainings side by side in this process, as `experiment run --jobs N` runs a grid: prints
    /// their aggregate steps/s (the first one's time split).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Directory for the temporary run (removed afterwards).
    #[arg(long, default_value = "runs/.bench-train")]
    dir: std::path::PathBuf,
}

#[derive(Debug, Args)]
pub struct RecorderBenchArgs {
    /// Simulation steps to record (five messages each).
    #[arg(long, default_value_t = 20_000)]
    steps: u64,
    /// Directory for the temporary bag (removed afterwards).
    #[arg(long, default_value = "bags/.bench-recorder")]
    dir: std::path::PathBuf,
}

#[derive(Debug, Args)]
pub struct SimBenchArgs {
    /// Only this task (default: all five).
    #[arg(long)]
    task: Option<String>,
    /// Steps per measurement.
    #[arg(long, default_value_t = 20_000)]
    steps: usize,
    /// Body to simulate.
    #[arg(long, default_value = "carry_bot")]
    body: String,
    /// Parallel environments (default: the number of cores).
    #[arg(long)]
    threads: Option<usize>,
    /// One JSON object per line instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: BenchCommand) -> CliResult {
    match cmd {
        BenchCommand::Sim(args) => bench_sim(args),
        #[cfg(feature = "learning")]
        BenchCommand::Train(args) => bench_train(args),
        BenchCommand::Lockstep(args) => {
            let report =
                softmanip_simulator_node::run_bench_lockstep(args).map_err(|e| format!("{e:#}"))?;
            println!(
                "lockstep over DDS: {} steps in {:.2} s = {:.0} env steps/s (median step {:.0} µs, p99 {:.0} µs); \
                 {} messages received, {} lost (sequence gaps); the same steps in process: {}",
                report.steps,
                report.seconds,
                report.steps_per_second,
                report.median_step_us,
                report.p99_step_us,
                report.messages_received,
                report.messages_lost,
                if report.in_process_steps_per_second.is_nan() {
                    "not timed (--no-in-process)".to_owned()
                } else {
                    format!("{:.0} steps/s", report.in_process_steps_per_second)
                }
            );
            Ok(())
        }
        BenchCommand::Recorder(args) => {
            let _ = std::fs::remove_dir_all(&args.dir);
            let mut options = softmanip_recorder::BenchOptions::new(&args.dir);
            options.steps = args.steps;
            println!("{}", softmanip_recorder::bench_recorder(&options)?);
            Ok(())
        }
    }
}

/// Steps one environment `steps` times with random actions, resetting at episode ends; returns seconds.
fn run_env(task: &str, body: &str, steps: usize, seed: u64) -> Result<f64, String> {
    let mut env = make(task, body).map_err(|e| e.to_string())?;
    let mut action = vec![0.0; env.action_dim()];
    let mut actions = BenchActions::new(seed);
    env.reset(Some(seed));
    let start = Instant::now();
    for _ in 0..steps {
        actions.fill(&mut action);
        let out = env.step(&action).map_err(|e| e.to_string())?;
        if out.terminated || out.truncated {
            env.reset(None);
        }
    }
    Ok(start.elapsed().as_secs_f64())
}

fn bench_sim(args: SimBenchArgs) -> CliResult {
    let tasks: Vec<String> = match &args.task {
        Some(t) => vec![t.clone()],
        None => TASK_NAMES.iter().map(|s| s.to_string()).collect(),
    };
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if !args.json {
        println!(
            "{:11} {:>7} {:>6} {:>13} {:>9} {:>16}",
            "task", "moving", "fixed", "1 thread/s", "threads", "parallel steps/s"
        );
    }
    for task in &tasks {
        let env = make(task, &args.body)?;
        let (moving, fixed) = env.sim().point_counts();
        let single = args.steps as f64 / run_env(task, &args.body, args.steps, 1)?;
        let start = Instant::now();
        let handles: Vec<_> = (0..threads)
            .map(|i| {
                let (task, body, steps) = (task.clone(), args.body.clone(), args.steps);
                std::thread::spawn(move || run_env(&task, &body, steps, 100 + i as u64))
            })
            .collect();
        for h in handles {
            h.join().map_err(|_| "benchmark thread panicked")??;
        }
        let parallel = (threads * args.steps) as f64 / start.elapsed().as_secs_f64();
        if args.json {
            for (n, rate) in [(1, single), (threads, parallel)] {
                println!(
                    "{}",
                    serde_json::json!({"task": task, "body": args.body, "env_steps_per_sec": rate, "threads": n,
                        "moving_points": moving, "fixed_points": fixed, "steps": args.steps})
                );
            }
        } else {
            println!(
                "{task:11} {moving:>7} {fixed:>6} {single:>13.0} {threads:>9} {parallel:>16.0}"
            );
        }
    }
    Ok(())
}

/// Peak resident memory of this process (Linux `VmHWM`), in MiB.
#[cfg(feature = "learning")]
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

#[cfg(feature = "learning")]
fn bench_train(args: TrainBenchArgs) -> CliResult {
    use clap::ValueEnum;
    let _ = std::fs::remove_dir_all(&args.dir);
    let method = softmanip_run::Method::from_str(&args.method, false)
        .map_err(|e| format!("unknown method {:?}: {e}", args.method))?;
    let train = softmanip_ppo::TrainArgs {
        task: Some(args.task.clone()),
        body: args.body.clone(),
        method: Some(method),
        steps: Some(args.steps),
        seed: Some(0),
        lambda_object: None,
        lambda_robot: None,
        envs: Some(args.envs),
        params: None,
        overrides: args.overrides.clone(),
        out: args.dir.clone(),
        resume: false,
        quiet: true,
    };
    if args.jobs == 0 {
        return Err("--jobs must be at least 1".into());
    }
    let start = Instant::now();
    // Jobs 1.. train copies in their own folders (seeds 1..), as grid workers would.
    let others: Vec<_> = (1..args.jobs)
        .map(|j| {
            let mut copy = train.clone();
            copy.seed = Some(j as u64);
            copy.out = args.dir.with_extension(format!("job{j}"));
            let _ = std::fs::remove_dir_all(&copy.out);
            std::thread::spawn(move || {
                let out = copy.out.clone();
                let result = softmanip_ppo::run_train(copy).map(|s| s.global_step);
                let _ = std::fs::remove_dir_all(out);
                result
            })
        })
        .collect();
    let summary = softmanip_ppo::run_train(train).map_err(|e| format!("{e:#}"))?;
    let first_wall = start.elapsed().as_secs_f64();
    let mut all_steps = summary.global_step;
    for handle in others {
        all_steps += handle
            .join()
            .map_err(|_| "a benchmark training panicked")?
            .map_err(|e| format!("{e:#}"))?;
    }
    let all_wall = start.elapsed().as_secs_f64();
    let wall = first_wall;
    let metrics = std::fs::read_to_string(args.dir.join("metrics.jsonl"))?;
    let (mut sim, mut policy, mut ppo, mut intrinsic, mut update) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for line in metrics.lines() {
        let m: serde_json::Value = serde_json::from_str(line)?;
        let get = |k: &str| m[k].as_f64().unwrap_or(0.0);
        sim += get("time/sim_s");
        policy += get("time/policy_s");
        ppo += get("time/ppo_s");
        intrinsic += get("time/intrinsic_s");
        update += get("time/update_s");
    }
    let _ = std::fs::remove_dir_all(&args.dir);
    let rate = summary.global_step as f64 / wall;
    let body = args
        .body
        .clone()
        .or_else(|| softmanip_sim::paper_body(&args.task).map(str::to_owned))
        .unwrap_or_default();
    println!(
        "{} {} {} envs={}: {} steps in {wall:.1} s = {rate:.0} env steps/s end to end (1,000,000 steps: {:.1} min)",
        args.task,
        body,
        args.method,
        args.envs,
        summary.global_step,
        1e6 / rate / 60.0
    );
    let share = |t: f64| 100.0 * t / update.max(1e-9);
    println!(
        "  time: simulation {sim:.2} s ({:.0} %), policy inference {policy:.2} s ({:.0} %), PPO update {ppo:.2} s ({:.0} %), intrinsic reward {intrinsic:.2} s ({:.0} %), rest (buffers, GAE, logging, checkpoints, start-up) {:.2} s",
        share(sim),
        share(policy),
        share(ppo),
        share(intrinsic),
        wall - sim - policy - ppo - intrinsic
    );
    if args.jobs > 1 {
        println!(
            "  {} trainings side by side: {all_steps} steps in {all_wall:.1} s = {:.0} env steps/s together",
            args.jobs,
            all_steps as f64 / all_wall
        );
    }
    if let Some(mib) = peak_rss_mib() {
        println!("  peak memory: {mib:.0} MiB");
    }
    Ok(())
}
