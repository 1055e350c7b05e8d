//! Runs a grid's jobs on this machine: a pool of worker threads, each training one job at a time
//! single-threaded, with one progress line per worker and an overall ETA. A job is skipped when
//! its summary exists, resumed from its checkpoint when its run folder has one, and locked while
//! it runs. Each job's numbers depend only on its own seed, so `--jobs` never changes them.

use std::collections::VecDeque;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, ensure, Context, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use softmanip_ppo::{ActionChoice, Trainer};
use softmanip_run::RunConfig;
use softmanip_run::CHECKPOINT_DIR;

use super::grid::Job;
use super::lock::RunLock;
use super::summary::{self, summary_path, write_atomic, EVAL_FILE};

pub struct RunContext {
    pub grid: String,
    /// Parent of the run folders (`runs/<grid>`).
    pub out: PathBuf,
    /// Where summaries go (`docs/results/<grid>`).
    pub summaries: PathBuf,
    pub git_commit: String,
}

#[derive(Debug, PartialEq)]
pub enum Outcome {
    Finished,
    /// Another grid's summary had exactly the job's settings (e.g. Table IV's (0.9, 0.1) row is
    /// Table I's decomposed-rnd); it was copied instead of training the same run again.
    Reused(String),
    AlreadyDone,
    /// Another runner holds the job's lock (it says who).
    Locked(String),
}

/// Steps of a run folder's checkpoint (0 when it has none).
fn checkpointed_steps(dir: &Path) -> u64 {
    [CHECKPOINT_DIR.to_string(), format!("{CHECKPOINT_DIR}.old")]
        .iter()
        .find_map(|d| fs::read_to_string(dir.join(d).join("state.json")).ok())
        .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
        .and_then(|state| state["global_step"].as_u64())
        .unwrap_or(0)
}

/// Names the build that started a run folder. The settings alone do not say which code trained
/// the first part of a run: a folder resumed by another build would finish as a hybrid of two
/// implementations, so a run is only resumed by the build that started it.
pub const BUILD_FILE: &str = "build_commit.txt";

fn check_same_build(dir: &Path, build: &str) -> Result<()> {
    let started = fs::read_to_string(dir.join(BUILD_FILE)).ok();
    match started.as_deref().map(str::trim) {
        Some(started) if started == build => Ok(()),
        started => bail!(
            "{} was started by build {} and this binary is build {build}: resuming it would \
             mix two implementations in one run; move it away to train the job afresh",
            dir.display(),
            started.unwrap_or("(not recorded)")
        ),
    }
}

fn has_checkpoint(dir: &Path) -> bool {
    [CHECKPOINT_DIR.to_string(), format!("{CHECKPOINT_DIR}.old")]
        .iter()
        .any(|d| dir.join(d).join("state.json").exists())
}

/// Trains (or resumes), evaluates and summarises one job; `progress(global_step)` after each update.
pub fn run_job(ctx: &RunContext, job: &Job, progress: &mut dyn FnMut(u64)) -> Result<Outcome> {
    let summary_file = summary_path(&ctx.summaries, job);
    if summary::is_done(&ctx.summaries, job)? {
        return Ok(Outcome::AlreadyDone);
    }
    fs::create_dir_all(&ctx.out).with_context(|| format!("cannot create {}", ctx.out.display()))?;
    let _lock = match RunLock::try_acquire(&ctx.out.join(format!("{}.lock", job.name)))? {
        Ok(lock) => lock,
        Err(holder) => return Ok(Outcome::Locked(holder)),
    };
    // Another runner may have finished it between the first look and the lock.
    if summary::is_done(&ctx.summaries, job)? {
        return Ok(Outcome::AlreadyDone);
    }
    if let Some(twin) = find_twin(ctx, job)? {
        let origin = format!("{}/{}", twin.grid, twin.run);
        let copy = summary::Summary {
            grid: ctx.grid.clone(),
            run: job.name.clone(),
            variant: job.variant.clone(),
            source: format!("same settings as {origin} ({})", twin.source),
            ..twin
        };
        summary::write_summary(&summary_file, &copy)?;
        return Ok(Outcome::Reused(origin));
    }
    let dir = ctx.out.join(&job.name);
    let config = &job.config;
    let env = softmanip_sim::make(&config.task, &config.body).map_err(|e| anyhow!("{e}"))?;
    let envs = vec![env; config.params.n_envs];
    let mut trainer = if has_checkpoint(&dir) {
        let saved = RunConfig::load(&dir).map_err(|e| anyhow!("{e:#}"))?;
        ensure!(
            RunConfig {
                total_steps: config.total_steps,
                ..saved.clone()
            } == *config
                && saved.total_steps <= config.total_steps,
            "{} holds a run with other settings than job {} of grid {}; move it away",
            dir.display(),
            job.name,
            ctx.grid
        );
        check_same_build(&dir, &ctx.git_commit)?;
        Trainer::resume(config.clone(), &dir, envs)?
    } else {
        if dir.exists() {
            // Only a run that never reached its first checkpoint is thrown away.
            let entries: Vec<_> = fs::read_dir(&dir)?.filter_map(|e| e.ok()).collect();
            let known = [
                "config.json",
                "metrics.jsonl",
                "learning_curve.png",
                BUILD_FILE,
            ];
            let is_known = |name: &str| {
                known.contains(&name)
                    || name.starts_with(softmanip_ppo::tensorboard::EVENT_FILE_PREFIX)
            };
            if entries
                .iter()
                .any(|e| !is_known(e.file_name().to_str().unwrap_or("")))
            {
                bail!(
                    "{} has files but no checkpoint; move it away",
                    dir.display()
                );
            }
            fs::remove_dir_all(&dir).with_context(|| format!("cannot clear {}", dir.display()))?;
        }
        let trainer = Trainer::new(config.clone(), &dir, envs)?;
        let stamp = dir.join(BUILD_FILE);
        fs::write(&stamp, format!("{}\n", ctx.git_commit))
            .with_context(|| format!("cannot write {}", stamp.display()))?;
        trainer
    };
    progress(trainer.global_step());
    loop {
        let before = trainer.updates();
        trainer.run(Some(1), false).map_err(|e| anyhow!("{e:#}"))?;
        if trainer.updates() == before {
            break;
        }
        progress(trainer.global_step());
    }
    drop(trainer);
    let evaluate = |choice| {
        softmanip_ppo::evaluate_run(&dir, job.eval_episodes, job.eval_seed, choice)
            .map_err(|e| anyhow!("evaluating {}: {e:#}", dir.display()))
    };
    let eval = evaluate(ActionChoice::Deterministic)?;
    let stochastic = evaluate(ActionChoice::Stochastic)?;
    let eval_json = serde_json::json!({
        "mean_return": eval.mean_return,
        "std_return": eval.std_return,
        "episodes": eval.episodes,
        "seed": job.eval_seed,
        "stochastic": {
            "mean_return": stochastic.mean_return,
            "std_return": stochastic.std_return,
            "episodes": stochastic.episodes,
            "seed": job.eval_seed,
        },
    });
    write_atomic(&dir.join(EVAL_FILE), &format!("{eval_json}\n"))?;
    let summary = summary::summarize(&ctx.grid, job, &dir, &ctx.git_commit, "experiment run")?;
    summary::write_summary(&summary_file, &summary)?;
    Ok(Outcome::Finished)
}

/// A summary of another grid (beside this one under the results folder) made with exactly this
/// job's run settings and evaluation.
fn find_twin(ctx: &RunContext, job: &Job) -> Result<Option<summary::Summary>> {
    let Some(results) = ctx.summaries.parent() else {
        return Ok(None);
    };
    let Ok(entries) = fs::read_dir(results) else {
        return Ok(None);
    };
    let config = serde_json::to_value(&job.config)?;
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir() && *p != ctx.summaries)
        .collect();
    dirs.sort();
    for dir in dirs {
        // Folders that are not summary folders (or hold a malformed file) are not twins.
        let Ok(summaries) = summary::read_summaries(&dir) else {
            continue;
        };
        // The queue's eval.json names no seed; it evaluates with seed 0.
        if let Some(twin) = summaries.into_iter().find(|s| {
            s.config == config
                && s.eval.episodes == job.eval_episodes
                && s.eval.seed.unwrap_or(0) == job.eval_seed
        }) {
            return Ok(Some(twin));
        }
    }
    Ok(None)
}

pub fn format_steps(steps: f64) -> String {
    if steps >= 1e6 {
        format!("{:.2}M", steps / 1e6)
    } else if steps >= 1e3 {
        format!("{:.0}k", steps / 1e3)
    } else {
        format!("{steps:.0}")
    }
}

pub fn format_duration(seconds: f64) -> String {
    if !seconds.is_finite() {
        return "?".to_string();
    }
    let s = seconds.round() as u64;
    match s {
        0..=59 => format!("{s}s"),
        60..=3599 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, (s % 3600) / 60),
    }
}

/// The pool's shared progress: steps per job, counts, and the session's training rate.
struct Progress {
    total_steps: u64,
    steps: Vec<u64>,
    session_steps: u64,
    start: Instant,
    finished: usize,
    running: usize,
    failed: Vec<String>,
    locked: Vec<(String, String)>,
    jobs: usize,
    last_log: Instant,
}

impl Progress {
    fn line(&self) -> String {
        let done: u64 = self.steps.iter().sum();
        let rate = self.session_steps as f64 / self.start.elapsed().as_secs_f64().max(1e-9);
        let eta = if self.session_steps == 0 {
            "?".to_string()
        } else {
            format_duration(self.total_steps.saturating_sub(done) as f64 / rate)
        };
        let mut counts = format!(
            "{}/{} runs done, {} running",
            self.finished, self.jobs, self.running
        );
        if !self.failed.is_empty() {
            counts += &format!(", {} failed", self.failed.len());
        }
        if !self.locked.is_empty() {
            counts += &format!(", {} held elsewhere", self.locked.len());
        }
        format!(
            "all: {counts} · {}/{} steps · {rate:.0} steps/s · ETA {eta}",
            format_steps(done as f64),
            format_steps(self.total_steps as f64),
        )
    }
}

pub struct PoolReport {
    pub finished: usize,
    pub already_done: usize,
    /// (run, who holds it) of the jobs another runner holds.
    pub locked: Vec<(String, String)>,
    pub failed: Vec<String>,
}

/// Runs `jobs` with `workers` threads. Failures do not stop the other jobs; they are reported.
// One scheduler on purpose (~150 lines): the workers, the progress bars and the resume
// bookkeeping share its state, and it reads top to bottom.
pub fn run_pool(ctx: &RunContext, jobs: &[Job], workers: usize, show_progress: bool) -> PoolReport {
    let initial: Vec<u64> = jobs
        .iter()
        .map(|j| {
            if summary::is_done(&ctx.summaries, j).unwrap_or(false) {
                j.config.total_steps
            } else {
                checkpointed_steps(&ctx.out.join(&j.name)).min(j.config.total_steps)
            }
        })
        .collect();
    let pending: VecDeque<usize> = (0..jobs.len())
        // A summary of other settings stays pending, so run_job reports it.
        .filter(|&i| !summary::is_done(&ctx.summaries, &jobs[i]).unwrap_or(false))
        .collect();
    let already_done = jobs.len() - pending.len();
    let workers = workers.clamp(1, pending.len().max(1));
    let multi = MultiProgress::with_draw_target(if show_progress {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let multi = &multi;
    let log = |line: String| {
        if multi.is_hidden() {
            if show_progress {
                eprintln!("{line}");
            }
        } else {
            let _ = multi.println(line);
        }
    };
    let overall = multi.add(ProgressBar::new_spinner());
    overall.set_style(ProgressStyle::with_template("{msg}").expect("valid template"));
    let progress = Mutex::new(Progress {
        total_steps: jobs.iter().map(|j| j.config.total_steps).sum(),
        steps: initial,
        session_steps: 0,
        start: Instant::now(),
        finished: already_done,
        running: 0,
        failed: Vec::new(),
        locked: Vec::new(),
        jobs: jobs.len(),
        last_log: Instant::now(),
    });
    overall.set_message(progress.lock().unwrap().line());
    if already_done > 0 {
        log(format!(
            "{already_done} of {} runs already have summaries in {}",
            jobs.len(),
            ctx.summaries.display()
        ));
    }
    let queue = Mutex::new(pending);
    let bar_style = ProgressStyle::with_template("{prefix:>3} [{bar:20}] {msg}")
        .expect("valid template")
        .progress_chars("=> ");
    std::thread::scope(|scope| {
        for w in 0..workers {
            let bar = multi.insert_before(&overall, ProgressBar::new(1));
            bar.set_style(bar_style.clone());
            bar.set_prefix(format!("w{}", w + 1));
            let (queue, progress, log, overall) = (&queue, &progress, &log, &overall);
            scope.spawn(move || loop {
                let Some(i) = queue.lock().unwrap().pop_front() else {
                    bar.finish_and_clear();
                    break;
                };
                let job = &jobs[i];
                bar.set_length(job.config.total_steps);
                bar.set_position(0);
                bar.set_message(format!("{} starting", job.name));
                progress.lock().unwrap().running += 1;
                let job_start = Instant::now();
                let mut first_step: Option<u64> = None;
                let mut update = |step: u64| {
                    let start_step = *first_step.get_or_insert(step);
                    let rate =
                        (step - start_step) as f64 / job_start.elapsed().as_secs_f64().max(1e-9);
                    let left = job.config.total_steps.saturating_sub(step) as f64;
                    bar.set_position(step);
                    bar.set_message(format!(
                        "{} {}/{}, {:.0} steps/s, ETA {}",
                        job.name,
                        format_steps(step as f64),
                        format_steps(job.config.total_steps as f64),
                        rate,
                        if step > start_step {
                            format_duration(left / rate)
                        } else {
                            "?".into()
                        }
                    ));
                    let mut p = progress.lock().unwrap();
                    p.session_steps += step.saturating_sub(p.steps[i].max(start_step));
                    p.steps[i] = step;
                    overall.set_message(p.line());
                    if multi.is_hidden() && p.last_log.elapsed() > Duration::from_secs(60) {
                        p.last_log = Instant::now();
                        log(p.line());
                    }
                };
                let outcome = run_job(ctx, job, &mut update);
                let mut p = progress.lock().unwrap();
                p.running -= 1;
                match outcome {
                    Ok(Outcome::Finished) => {
                        p.finished += 1;
                        p.steps[i] = job.config.total_steps;
                        log(format!(
                            "{} finished in {}",
                            job.name,
                            format_duration(job_start.elapsed().as_secs_f64())
                        ));
                    }
                    Ok(Outcome::Reused(origin)) => {
                        p.finished += 1;
                        p.steps[i] = job.config.total_steps;
                        log(format!(
                            "{}: the same run as {origin}; its summary was copied",
                            job.name
                        ));
                    }
                    Ok(Outcome::AlreadyDone) => p.finished += 1,
                    Ok(Outcome::Locked(holder)) => {
                        log(format!("{} skipped: it is being run by {holder}", job.name));
                        p.locked.push((job.name.clone(), holder));
                    }
                    Err(e) => {
                        log(format!("{} FAILED: {e:#}", job.name));
                        p.failed.push(format!("{}: {e:#}", job.name));
                    }
                }
                overall.set_message(p.line());
            });
        }
    });
    let p = progress.into_inner().unwrap();
    overall.finish_and_clear();
    if show_progress {
        eprintln!("{}", p.line());
    }
    PoolReport {
        finished: p.finished - already_done,
        already_done,
        locked: p.locked,
        failed: p.failed,
    }
}
