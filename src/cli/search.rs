//! `softmanip sim search`: the best periodic open-loop gait a body finds on a task, against doing
//! nothing, to see whether the body can do its task at all (`softmanip_sim::gait`).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Args;
use serde::Serialize;
use softmanip_sim::gait::{self, Episode, Gait, SearchConfig, REST_ACTION};
use softmanip_sim::{make, paper_body, Environment};

use super::CliResult;

#[derive(Debug, Args)]
pub struct SearchArgs {
    /// Task id, one of Pusher-v0, Carrier-v0, Lifter-v0, Catcher-v0, Thrower-v0.
    #[arg(long, default_value = "Pusher-v0")]
    task: String,
    /// Shipped body name or a body file path [default: the task's paper body, e.g. pusher_bot].
    #[arg(long)]
    body: Option<String>,
    /// Candidate gaits to try, one full episode each (11 constant-action episodes come on top).
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Seed of the search.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Seed given to every reset (decides Catcher's layout; as `render --seed`).
    #[arg(long, default_value_t = 0)]
    reset_seed: u64,
    /// Print the report as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Write the best gait's episode as an actions file (`sim rollout --actions`, `render --actions`).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Layouts a Catcher gait is also played on, to show how much it depends on the one it was found on.
const OTHER_LAYOUTS: u64 = 10;

#[derive(Serialize)]
struct Report<'a> {
    task: &'a str,
    body: &'a str,
    seed: u64,
    reset_seed: u64,
    actuators: usize,
    episode_steps: usize,
    /// Candidates plus constant baselines.
    episodes: usize,
    candidates: usize,
    seconds: f64,
    episodes_per_second: f64,
    do_nothing_action: f64,
    do_nothing_return: f64,
    best_constant_action: f64,
    best_constant_return: f64,
    first_candidate_return: f64,
    best_return: f64,
    /// The best gait beats doing nothing (by more than 1e-9).
    beats_do_nothing: bool,
    best: Episode,
    gait: &'a Gait,
    improvements: &'a [(usize, f64)],
    /// Catcher: the gait's mean return on layouts reset_seed+1 ..= reset_seed+10.
    #[serde(skip_serializing_if = "Option::is_none")]
    other_layouts_mean_return: Option<f64>,
}

#[derive(Serialize)]
struct ActionsFile<'a> {
    task: &'a str,
    body: &'a str,
    reset_seed: u64,
    #[serde(rename = "return")]
    episode_return: f64,
    gait: &'a Gait,
    actions: Vec<Vec<f64>>,
}

pub fn run(args: SearchArgs) -> CliResult {
    let body = match (&args.body, paper_body(&args.task)) {
        (Some(body), _) => body.clone(),
        (None, Some(body)) => body.to_owned(),
        (None, None) => return Err(format!("unknown task {:?}", args.task).into()),
    };
    let mut env = make(&args.task, &body)?;
    let config = SearchConfig {
        episodes: args.episodes,
        seed: args.seed,
        reset_seed: args.reset_seed,
        max_steps: None,
    };
    let start = Instant::now();
    let mut last = start;
    let label = format!("search {} / {body}", args.task);
    let report = gait::search(&mut env, &config, |p| {
        let now = Instant::now();
        if now.duration_since(last) >= Duration::from_secs(5) || p.episodes == p.total {
            last = now;
            let rate = p.episodes as f64 / now.duration_since(start).as_secs_f64().max(1e-9);
            let best = p.best.map_or("-".into(), |b| format!("{b:.4}"));
            eprintln!(
                "{label}: {}/{} episodes, {rate:.1} episodes/s, best {best}",
                p.episodes, p.total
            );
        }
    });
    let seconds = start.elapsed().as_secs_f64();
    let other_layouts_mean_return = env.world().random_offset.is_some().then(|| {
        (1..=OTHER_LAYOUTS)
            .map(|k| {
                gait::evaluate(
                    &mut env,
                    &report.best_gait,
                    args.reset_seed + k,
                    report.episode_steps,
                )
                .episode_return
            })
            .sum::<f64>()
            / OTHER_LAYOUTS as f64
    });
    let out = Report {
        task: &args.task,
        body: &body,
        seed: args.seed,
        reset_seed: args.reset_seed,
        actuators: env.action_dim(),
        episode_steps: report.episode_steps,
        episodes: report.episodes,
        candidates: report.candidates,
        seconds,
        episodes_per_second: report.episodes as f64 / seconds.max(1e-9),
        do_nothing_action: REST_ACTION,
        do_nothing_return: report.do_nothing.episode_return,
        best_constant_action: report.best_constant_action,
        best_constant_return: report.best_constant.episode_return,
        first_candidate_return: report.first_candidate.episode_return,
        best_return: report.best.episode_return,
        beats_do_nothing: report.best.episode_return > report.do_nothing.episode_return + 1e-9,
        best: report.best,
        gait: &report.best_gait,
        improvements: &report.improvements,
        other_layouts_mean_return,
    };
    if let Some(path) = &args.out {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        }
        let file = ActionsFile {
            task: &args.task,
            body: &body,
            reset_seed: args.reset_seed,
            episode_return: report.best.episode_return,
            gait: &report.best_gait,
            // The steps the episode played: a replay ends where the search's episode ended.
            actions: report
                .best_gait
                .actions(report.best.steps, env.action_bounds()),
        };
        std::fs::write(path, serde_json::to_string(&file)?)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        print_text(&out);
    }
    Ok(())
}

fn print_text(r: &Report) {
    println!(
        "{} with {} ({} actuators, {}-step episodes): {} episodes in {:.1} s ({:.1} episodes/s), seed {}",
        r.task,
        r.body,
        r.actuators,
        r.episode_steps,
        r.episodes,
        r.seconds,
        r.episodes_per_second,
        r.seed
    );
    println!(
        "  do nothing (action {:.1} everywhere): return {:.4}",
        r.do_nothing_action, r.do_nothing_return
    );
    println!(
        "  best constant action {:.1}: return {:.4}",
        r.best_constant_action, r.best_constant_return
    );
    let ending = match (r.best.success, r.best.unstable) {
        (true, _) => format!(", task succeeded at step {}", r.best.steps),
        (_, true) => format!(", unstable at step {}", r.best.steps),
        _ => String::new(),
    };
    println!(
        "  best gait: return {:.4}{ending} ({} do nothing)",
        r.best_return,
        if r.beats_do_nothing {
            "beats"
        } else {
            "does not beat"
        }
    );
    if let Some(mean) = r.other_layouts_mean_return {
        println!("  the same gait on {OTHER_LAYOUTS} other layouts: mean return {mean:.4}");
    }
    println!("  period {:.2} steps", r.gait.period);
    println!("  actuator  offset  amplitude  phase/2π");
    for i in 0..r.gait.actuators() {
        println!(
            "  {i:8}  {:6.3}  {:9.3}  {:8.3}",
            r.gait.offset[i],
            r.gait.amplitude[i],
            r.gait.phase[i] / (2.0 * std::f64::consts::PI)
        );
    }
}
