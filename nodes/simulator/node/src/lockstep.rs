//! `softmanip bench lockstep`: lockstep env steps per second over DDS with one simulator node,
//! and samples lost on the way (gaps in the writers' sequence numbers).

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Result};
use clap::Args;
use softmanip_ros::ros_drop_input;
use softmanip_sim::Environment;

use softmanip_bridge::dds_env::{connect, LossCounter};
use softmanip_ros::shell::{self, RosNode};

#[derive(Debug, Clone, Args)]
pub struct LockstepBenchArgs {
    /// Environment steps to time.
    #[arg(long, default_value_t = 100_000)]
    pub steps: u64,
    #[arg(long, default_value = "Pusher-v0")]
    pub task: String,
    #[arg(long, default_value = "pusher_bot")]
    pub body: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Namespace of the simulator and its topics (default: /bench_PID), e.g. to record them.
    #[arg(long)]
    pub ns: Option<String>,
    /// Skip timing the same steps in process afterwards.
    #[arg(long)]
    pub no_in_process: bool,
}

/// What the benchmark measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LockstepReport {
    pub steps: u64,
    pub seconds: f64,
    pub steps_per_second: f64,
    pub median_step_us: f64,
    pub p99_step_us: f64,
    pub messages_received: u64,
    pub messages_lost: u64,
    pub in_process_steps_per_second: f64,
}

/// Random actions in the bounds, from a fixed-seed generator.
fn actions(state: &mut u64, (low, high): (f64, f64), out: &mut [f64]) {
    for a in out {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = (*state >> 11) as f64 / (1u64 << 53) as f64;
        *a = low + u * (high - low);
    }
}

pub fn run_bench_lockstep(args: LockstepBenchArgs) -> Result<LockstepReport> {
    let runtime = shell::runtime()?;
    let ns = args
        .ns
        .clone()
        .unwrap_or_else(|| format!("/bench_{}", std::process::id()));
    let sim_args: Vec<String> = [
        "--ros-args",
        "-r",
        &format!("__ns:={ns}"),
        "-p",
        &format!("task:={}", args.task),
        "-p",
        &format!("body:={}", args.body),
        "-p",
        &format!("seed:={}", args.seed),
        "-p",
        &format!("max_steps:={}", args.steps),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let sim = std::thread::spawn(move || crate::run(&sim_args));
    let template = softmanip_sim::make(&args.task, &args.body).map_err(|e| anyhow!("{e}"))?;
    let mut in_process = template.clone();
    let losses = Arc::new(LossCounter::default());
    let (report_tx, mut reports) = tokio::sync::mpsc::unbounded_channel();
    let (node, mut env) = runtime.block_on(async {
        let started = RosNode::start(&["--ros-args".to_owned()], &ns, "bench_agent", Vec::new())?;
        let mut node = started.node;
        let env = connect(
            &mut node,
            "",
            &template,
            Duration::from_secs(20),
            Arc::new(AtomicBool::new(false)),
            report_tx,
            losses.clone(),
        )?;
        Ok::<_, anyhow::Error>((node, env))
    })?;
    let bounds = env.action_bounds();
    let mut action = vec![0.0; env.action_dim()];
    let mut rng = 0x5eed ^ args.seed;
    let _guard = runtime.enter();
    if env.reset(None).is_empty() {
        bail!("the simulator node did not answer (is DDS on loopback?)");
    }
    let mut times = Vec::with_capacity(args.steps as usize);
    let start = Instant::now();
    for _ in 0..args.steps {
        actions(&mut rng, bounds, &mut action);
        let t = Instant::now();
        let outcome = env.step(&action).map_err(|e| anyhow!("{e}"))?;
        if (outcome.terminated || outcome.truncated) && env.reset(None).is_empty() {
            bail!("the simulator node did not send the reset state");
        }
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let seconds = start.elapsed().as_secs_f64();
    while let Ok((reason, detail)) = reports.try_recv() {
        ros_drop_input!(node, &reason, &detail);
    }
    sim.join()
        .map_err(|_| anyhow!("the simulator thread panicked"))??;
    // The same actions in process, for the cost of the simulation alone.
    let mut in_process_sps = f64::NAN;
    if !args.no_in_process {
        let mut rng = 0x5eed ^ args.seed;
        in_process.reset(None);
        let t = Instant::now();
        for _ in 0..args.steps {
            actions(&mut rng, bounds, &mut action);
            let o = in_process.step(&action).map_err(|e| anyhow!("{e}"))?;
            if o.terminated || o.truncated {
                in_process.reset(None);
            }
        }
        in_process_sps = args.steps as f64 / t.elapsed().as_secs_f64();
    }
    times.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        times
            .get(((times.len() as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or(0.0)
    };
    Ok(LockstepReport {
        steps: args.steps,
        seconds,
        steps_per_second: args.steps as f64 / seconds,
        median_step_us: pick(0.5),
        p99_step_us: pick(0.99),
        messages_received: losses.received(),
        messages_lost: losses.lost(),
        in_process_steps_per_second: in_process_sps,
    })
}
