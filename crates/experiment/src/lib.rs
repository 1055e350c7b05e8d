//! softmanip-experiment, behind `softmanip experiment` and `softmanip results`: the paper's
//! protocol as one command. `plan` lists (or writes as a Slurm array) the jobs of a grid, `run`
//! trains them on this machine, `summarize` imports runs trained elsewhere, and `results` builds
//! the tables and plots from the committed summaries.

// The argument docs below are clap's --help text, where `<DIR>` and `<grid>` are placeholders,
// not HTML.
#![allow(rustdoc::invalid_html_tags)]

mod grid;
mod lock;
mod paper;
mod plots;
mod report;
mod runner;
mod stats;
mod summary;

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use softmanip_run::Method;

use grid::{Grid, Job, Shard};

#[derive(Debug, Subcommand)]
pub enum ExperimentCommand {
    /// List a grid's jobs (text or JSON) or write them as a Slurm array script.
    Plan(PlanArgs),
    /// Train a grid's jobs on this machine: skips finished runs, resumes interrupted ones.
    Run(RunArgs),
    /// Import finished run folders (with eval.json) trained elsewhere as summaries of a grid.
    Summarize(SummarizeArgs),
    /// Tables (Markdown) and plots (PNG) of a grid, from its summaries alone.
    Results(ResultsArgs),
}

/// Which jobs: a grid and what narrows it.
#[derive(Debug, Clone, Args)]
pub struct Selection {
    /// table1 (8 methods × 5 tasks × seeds 0–9, 1M steps), table4 (decomposed-rnd, five (λo, λr)
    /// settings × 5 tasks × seeds 0–9), beta (rnd and decomposed-rnd at β = 0.01 and 0.1 × 5 tasks
    /// × seeds 0–4) or a TOML grid file.
    grid: String,
    /// Only these seeds of the grid, e.g. 0-4 or 0,3.
    #[arg(long)]
    seeds: Option<String>,
    /// Only these tasks of the grid, comma-separated.
    #[arg(long, value_delimiter = ',')]
    tasks: Option<Vec<String>>,
    /// Only these methods of the grid, comma-separated.
    #[arg(long, value_delimiter = ',', value_enum)]
    methods: Option<Vec<Method>>,
    /// Parent of the run folders [default: runs/<grid>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Where summaries go, as <DIR>/<grid>/<run>.json.
    #[arg(long, default_value = "docs/results")]
    results: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PlanFormat {
    Text,
    Json,
    Slurm,
}

#[derive(Debug, Args)]
pub struct PlanArgs {
    #[command(flatten)]
    selection: Selection,
    #[arg(long, value_enum, default_value = "text")]
    format: PlanFormat,
    /// Only the jobs of shard i of n (index modulo n), 0 <= i < n.
    #[arg(long)]
    shard: Option<Shard>,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    selection: Selection,
    /// Worker threads, each training one job single-threaded [default: the number of cores].
    #[arg(long)]
    jobs: Option<usize>,
    /// Only the jobs of shard i of n (index modulo n), 0 <= i < n, e.g. one per machine.
    #[arg(long, conflicts_with = "job")]
    shard: Option<Shard>,
    /// Only job K of the plan (what a Slurm array task runs).
    #[arg(long)]
    job: Option<usize>,
    /// No progress lines.
    #[arg(long)]
    quiet: bool,
}

#[derive(Debug, Args)]
pub struct SummarizeArgs {
    /// Finished run folders (config.json, metrics.jsonl, eval.json), e.g. runs/table1/*/.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// The grid the runs belong to (table1, table4, beta or a TOML file); each run must equal one of its jobs.
    #[arg(long)]
    grid: String,
    /// Where summaries go, as <DIR>/<grid>/<run>.json.
    #[arg(long, default_value = "docs/results")]
    results: PathBuf,
    /// Replace summaries that already exist.
    #[arg(long)]
    overwrite: bool,
    /// Only (re)write the training diagnostics of summaries that already exist, from their run
    /// folders; every other field, the commit included, stays as it was.
    #[arg(long, conflicts_with = "overwrite")]
    diagnostics: bool,
}

#[derive(Debug, Args)]
pub struct ResultsArgs {
    /// table1, table4, beta or a TOML grid file.
    grid: String,
    /// Summaries are read from <DIR>/<grid>/; <DIR>/<grid>.md and <DIR>/<grid>/*.png are written.
    #[arg(long, default_value = "docs/results")]
    results: PathBuf,
    /// Also draw each cell's best seed (its first evaluation episode) as an animated GIF in
    /// <DIR>/<grid>/, from the run folders this machine still has.
    #[arg(long)]
    gifs: bool,
    /// Plot this training metric of metrics.jsonl per task over seeds instead of the diagnostics
    /// the summaries keep (from a summary's copy where it has one, else from the run folders this
    /// machine still has, e.g. `losses/value_loss`); `KEY:log` averages logarithms on a log axis.
    /// Repeatable.
    #[arg(long = "metric", value_name = "KEY[:log]")]
    metrics: Vec<String>,
    /// Where the run folders are for --gifs and --metric (`experiment run --out`; default
    /// runs/<grid>).
    #[arg(long)]
    runs: Option<PathBuf>,
}

/// The selection's jobs, and the `run` arguments that select them again (for Slurm).
fn select(sel: &Selection) -> Result<(Grid, Vec<Job>, Vec<String>, PathBuf)> {
    let mut grid = Grid::load(&sel.grid)?;
    let seeds = sel
        .seeds
        .as_deref()
        .map(grid::parse_seeds)
        .transpose()
        .map_err(|e| anyhow!("--seeds: {e}"))?;
    grid.narrow(
        seeds.as_deref(),
        sel.tasks.as_deref(),
        sel.methods.as_deref(),
    )?;
    let jobs = grid.jobs()?;
    if jobs.is_empty() {
        bail!("the selection holds no job");
    }
    let out = sel
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&grid.name));
    let mut args = vec![sel.grid.clone()];
    if let Some(s) = &sel.seeds {
        args.extend(["--seeds".to_string(), s.clone()]);
    }
    if let Some(t) = &sel.tasks {
        args.extend(["--tasks".to_string(), t.join(",")]);
    }
    if let Some(m) = &sel.methods {
        args.extend([
            "--methods".to_string(),
            m.iter().map(|m| m.as_str()).collect::<Vec<_>>().join(","),
        ]);
    }
    args.extend(["--out".to_string(), out.display().to_string()]);
    args.extend(["--results".to_string(), sel.results.display().to_string()]);
    Ok((grid, jobs, args, out))
}

fn status(job: &Job, out: &Path, summaries: &Path) -> String {
    match summary::is_done(summaries, job) {
        Ok(true) => return "done".to_string(),
        Err(_) => return "summary of other settings".to_string(),
        Ok(false) => {}
    }
    let state = out.join(&job.name).join("checkpoint").join("state.json");
    match std::fs::read_to_string(state)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    {
        Some(s) => format!(
            "at {}",
            runner::format_steps(s["global_step"].as_f64().unwrap_or(0.0))
        ),
        None => "new".to_string(),
    }
}

fn plan(args: PlanArgs) -> Result<()> {
    let (grid, jobs, run_args, out) = select(&args.selection)?;
    let summaries = args.selection.results.join(&grid.name);
    let jobs: Vec<&Job> = jobs
        .iter()
        .filter(|j| args.shard.is_none_or(|s| s.contains(j)))
        .collect();
    match args.format {
        PlanFormat::Text => {
            println!(
                "{:>4}  {:<40} {:<11} {:<12} {:<15} {:>5} {:>8}  status",
                "job", "run", "task", "body", "method", "seed", "steps"
            );
            for j in &jobs {
                println!(
                    "{:>4}  {:<40} {:<11} {:<12} {:<15} {:>5} {:>8}  {}",
                    j.index,
                    j.name,
                    j.config.task,
                    j.config.body,
                    j.config.method.as_str(),
                    j.config.seed,
                    runner::format_steps(j.config.total_steps as f64),
                    status(j, &out, &summaries)
                );
            }
            let done = jobs
                .iter()
                .filter(|j| summary::is_done(&summaries, j).unwrap_or(false))
                .count();
            println!(
                "{} jobs of grid {}, {done} done; run folders in {}, summaries in {}",
                jobs.len(),
                grid.name,
                out.display(),
                summaries.display()
            );
        }
        PlanFormat::Json => {
            let list: Vec<serde_json::Value> = jobs
                .iter()
                .map(|j| {
                    serde_json::json!({
                        "index": j.index,
                        "run": j.name,
                        "variant": j.variant,
                        "config": j.config,
                        "eval_episodes": j.eval_episodes,
                        "eval_seed": j.eval_seed,
                        "status": status(j, &out, &summaries),
                    })
                })
                .collect();
            println!("{}", serde_json::to_string_pretty(&list)?);
        }
        PlanFormat::Slurm => {
            if args.shard.is_some() {
                bail!("--shard does not apply to --format slurm (the array splits the grid)");
            }
            // Slurm opens `--output` before the script runs, in a folder that must exist then: a
            // missing one fails every array task without a log.
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create {} for the Slurm logs", out.display()))?;
            print!("{}", grid::slurm_script(&grid, jobs.len(), &run_args, &out));
        }
    }
    Ok(())
}

fn run(args: RunArgs) -> Result<()> {
    let (grid, jobs, _, out) = select(&args.selection)?;
    let ctx = runner::RunContext {
        grid: grid.name.clone(),
        out,
        summaries: args.selection.results.join(&grid.name),
        git_commit: summary::git_commit(),
    };
    if let Some(k) = args.job {
        let job = jobs
            .get(k)
            .ok_or_else(|| anyhow!("--job {k}: the plan has jobs 0 to {}", jobs.len() - 1))?;
        let report = runner::run_pool(&ctx, std::slice::from_ref(job), 1, !args.quiet);
        if let Some((name, holder)) = report.locked.first() {
            bail!("job {k} ({name}) is being run by {holder}");
        }
        if let Some(failure) = report.failed.first() {
            bail!("{failure}");
        }
        return Ok(());
    }
    let jobs: Vec<Job> = jobs
        .into_iter()
        .filter(|j| args.shard.is_none_or(|s| s.contains(j)))
        .collect();
    let workers = match args.jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let report = runner::run_pool(&ctx, &jobs, workers, !args.quiet);
    println!(
        "{} runs finished now, {} were already done, {} held by other runners, {} failed; summaries in {}",
        report.finished,
        report.already_done,
        report.locked.len(),
        report.failed.len(),
        ctx.summaries.display()
    );
    if !report.failed.is_empty() {
        bail!(
            "{} of {} runs failed: {}",
            report.failed.len(),
            jobs.len(),
            report.failed.join("; ")
        );
    }
    Ok(())
}

fn summarize(args: SummarizeArgs) -> Result<()> {
    let grid = Grid::load(&args.grid)?;
    let jobs = grid.jobs()?;
    let dir = args.results.join(&grid.name);
    let commit = summary::git_commit();
    let mut written = 0;
    for run in &args.runs {
        let job = summary::job_of_run(&jobs, run)?;
        let path = summary::summary_path(&dir, job);
        if args.diagnostics {
            let mut s = summary::read_summary(&path)
                .with_context(|| format!("--diagnostics needs {}'s summary", job.name))?;
            s.diagnostics = summary::read_diagnostics(run)?;
            summary::write_summary(&path, &s)?;
            println!(
                "{}: {} diagnostics → {}",
                job.name,
                s.diagnostics.len(),
                path.display()
            );
            written += 1;
            continue;
        }
        if path.exists() && !args.overwrite {
            println!(
                "{} exists; skipped (--overwrite replaces it)",
                path.display()
            );
            continue;
        }
        let s = summary::summarize(
            &grid.name,
            job,
            run,
            &commit,
            &format!("imported from {}", run.display()),
        )?;
        summary::write_summary(&path, &s)?;
        println!(
            "{}: {:.3} → {}",
            job.name,
            s.eval.mean_return,
            path.display()
        );
        written += 1;
    }
    println!("{written} summaries written to {}", dir.display());
    Ok(())
}

/// `softmanip results GRID` and `softmanip experiment results GRID`.
pub fn results_command(args: ResultsArgs) -> Result<()> {
    results(args)
}

// The results page in the order it is built: tables, statistics, plots, GIFs (~105 lines).
fn results(args: ResultsArgs) -> Result<()> {
    let grid = Grid::load(&args.grid)?;
    let dir = args.results.join(&grid.name);
    let summaries = summary::read_summaries(&dir)?;
    // A grid without PPO rows (Table IV, beta) is tested against Table I's PPO runs.
    let baseline = if grid.paper != Some(grid::PaperTable::Table1) {
        summary::read_summaries(&args.results.join("table1")).unwrap_or_default()
    } else {
        Vec::new()
    };
    let report = report::Report::new(&grid, &summaries, &baseline)?;
    let mut md = report.markdown();
    md.push_str("\n## Plots\n\n");
    for task in &report.tasks {
        let file = format!("curves-{}.png", task.trim_end_matches("-v0").to_lowercase());
        plots::learning_curves(&report, task, &dir.join(&file))?;
        md.push_str(&format!(
            "![{task} learning curves]({}/{file})\n\n",
            grid.name
        ));
    }
    if grid.paper.is_some() {
        plots::bars_vs_paper(&report, &dir.join("bars-vs-paper.png"))?;
        md.push_str(&format!(
            "![ours vs paper]({}/bars-vs-paper.png)\n\n",
            grid.name
        ));
    }
    md.push_str(&plots::sweep_plots(&report, &dir)?);
    // The metrics asked for, else the diagnostics the summaries keep.
    let metrics: Vec<(String, bool)> = if args.metrics.is_empty() {
        summary::DIAGNOSTICS
            .iter()
            .filter(|(key, _)| summaries.iter().any(|s| s.diagnostics.contains_key(*key)))
            .map(|&(key, log10)| (key.to_string(), log10))
            .collect()
    } else {
        args.metrics
            .iter()
            .map(|spec| match spec.strip_suffix(":log") {
                Some(key) => (key.to_string(), true),
                None => (spec.clone(), false),
            })
            .collect()
    };
    if !metrics.is_empty() {
        md.push_str("\n## Training diagnostics\n\n");
    }
    for (key, log10) in &metrics {
        let (key, log10) = (key.as_str(), *log10);
        // A summary's own copy first; the run folder for metrics summaries do not keep.
        let curve_of = |s: &summary::Summary| {
            s.diagnostics
                .get(key)
                .cloned()
                .or_else(|| metric_curve(&run_folder(&args, &grid.name, s), key))
        };
        let slug: String = key
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        for task in &report.tasks {
            let file = format!("{slug}-{}.png", task.trim_end_matches("-v0").to_lowercase());
            let drawn =
                plots::metric_curves(&report, task, key, log10, curve_of, &dir.join(&file))?;
            if drawn == 0 {
                eprintln!("{task}: no run here has {key} (in its summary or folder), so no plot");
                let _ = std::fs::remove_file(dir.join(&file));
                continue;
            }
            md.push_str(&format!("![{task} {key}]({}/{file})\n\n", grid.name));
        }
    }
    if args.gifs {
        let mut drawn = String::new();
        for ((row, task), cell) in &report.cells {
            let label = report::row_label(&grid, row);
            // A run folder this build cannot replay costs its GIF, not the report.
            match best_seed_gif(&args, &grid.name, &dir, task, &label, cell) {
                Ok(Some((file, seed))) => drawn.push_str(&format!(
                    "{task}, {label}, seed {seed}: ![{task} {label}]({}/{file})\n\n",
                    grid.name
                )),
                Ok(None) => eprintln!("{task}, {label}: no run folder here, so no GIF"),
                Err(e) => eprintln!("{task}, {label}: no GIF: {e:#}"),
            }
        }
        if !drawn.is_empty() {
            md.push_str("\n## Best seeds\n\n");
            md.push_str(&drawn);
        }
    }
    let md_path = args.results.join(format!("{}.md", grid.name));
    std::fs::write(&md_path, &md).with_context(|| format!("cannot write {}", md_path.display()))?;
    for name in plots::remove_unshown(&dir, &grid.name, &md)? {
        eprintln!("removed {name}: the page no longer shows it");
    }
    print!("{md}");
    println!(
        "wrote {} and its plots in {}",
        md_path.display(),
        dir.display()
    );
    Ok(())
}

/// Where a summarised run's folder is on this machine, if it still is: the grid's run folder,
/// the folder it was imported from, or for a summary copied from a twin in another grid
/// (`same settings as GRID/RUN (...)`) the twin's folder beside this grid's.
fn run_folder(args: &ResultsArgs, grid: &str, run: &summary::Summary) -> PathBuf {
    let runs = args
        .runs
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(grid));
    let source = &run.source;
    if let Some(imported) = source.strip_prefix("imported from ") {
        return PathBuf::from(imported);
    }
    if let Some((twin, origin)) = source
        .strip_prefix("same settings as ")
        .and_then(|rest| rest.split_once(" ("))
    {
        let origin = origin.strip_suffix(')').unwrap_or(origin);
        return match origin.strip_prefix("imported from ") {
            Some(imported) => PathBuf::from(imported),
            None => runs.parent().unwrap_or(Path::new(".")).join(twin),
        };
    }
    runs.join(&run.run)
}

/// (global_step, value) of one metric over a run's updates; None without its metrics.jsonl.
fn metric_curve(run_dir: &Path, key: &str) -> Option<Vec<(u64, f64)>> {
    let text = std::fs::read_to_string(run_dir.join("metrics.jsonl")).ok()?;
    Some(
        text.lines()
            .filter_map(|line| serde_json::from_str::<serde_json::Value>(line).ok())
            .filter_map(|m| Some((m["global_step"].as_u64()?, m[key].as_f64()?)))
            .collect(),
    )
}

/// Renders the evaluation episode of a cell's best seed; None when its run folder is not here.
fn best_seed_gif(
    args: &ResultsArgs,
    grid: &str,
    dir: &Path,
    task: &str,
    label: &str,
    cell: &report::Cell,
) -> Result<Option<(String, u64)>> {
    let Some(best) = cell
        .runs
        .iter()
        // Ties go to the lower seed.
        .max_by(|a, b| {
            (a.eval.mean_return.total_cmp(&b.eval.mean_return)).then(b.seed.cmp(&a.seed))
        })
    else {
        return Ok(None);
    };
    let run_dir = run_folder(args, grid, best);
    if !run_dir.join("config.json").exists() {
        return Ok(None);
    }
    let slug: String = format!("best-{}-{label}", task.trim_end_matches("-v0"))
        .to_lowercase()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let file = format!("{slug}.gif");
    let output = softmanip_render::Output {
        path: dir.join(&file),
        frame: None,
        fps: 25,
        every: 2,
        options: softmanip_render::RenderOptions {
            width: 320,
            height: 180,
            ..Default::default()
        },
    };
    let failed = |e: String| anyhow!("GIF of {}: {e}", run_dir.display());
    let seed = best.eval.seed.unwrap_or(0);
    let (scene, frames) =
        softmanip_ppo::eval::run_episode_frames(&run_dir, None, seed).map_err(failed)?;
    let gif = output.open().map_err(failed)?;
    output.write(gif, &scene, &frames).map_err(failed)?;
    Ok(Some((file, best.seed)))
}

impl ExperimentCommand {
    /// Whether the command only prints (a plan, tables), so a reader that closes the pipe early
    /// may end it; `run` and `summarize` must finish what they write.
    pub fn only_prints(&self) -> bool {
        matches!(
            self,
            ExperimentCommand::Plan(_) | ExperimentCommand::Results(_)
        )
    }
}

pub fn run_command(cmd: ExperimentCommand) -> Result<()> {
    match cmd {
        ExperimentCommand::Plan(a) => plan(a),
        ExperimentCommand::Run(a) => run(a),
        ExperimentCommand::Summarize(a) => summarize(a),
        ExperimentCommand::Results(a) => results_command(a),
    }
}
