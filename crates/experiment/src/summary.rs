//! The per-run summary kept in the repository (`docs/results/<grid>/<run>.json`): kilobytes that
//! hold everything the results tables and plots need, so they never need the run folders.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use softmanip_run::RunConfig;
use softmanip_run::{CONFIG_FILE, METRICS_FILE};

use super::grid::Job;

/// Training-curve points kept per run.
pub const MAX_CURVE_POINTS: usize = 200;

/// Training metrics every summary keeps (at most [`MAX_DIAGNOSTIC_POINTS`] each, 4 significant
/// digits), so their plots can be redrawn without the run folders; `true`: plotted on a log axis.
pub const DIAGNOSTICS: [(&str, bool); 3] = [
    ("intrinsic/bonus_to_extrinsic", true),
    ("charts/action_std", true),
    ("losses/explained_variance", false),
];
pub const MAX_DIAGNOSTIC_POINTS: usize = 100;
pub const EVAL_FILE: &str = "eval.json";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    pub mean_return: f64,
    /// Over episodes (population, as SB3's `evaluate_policy`).
    pub std_return: f64,
    pub episodes: usize,
    /// Seed of the evaluation resets; None where the run folder's eval.json did not say.
    pub seed: Option<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub grid: String,
    pub run: String,
    pub task: String,
    pub method: String,
    /// The grid variant (e.g. `lo0.95-lr0.05`); empty when the grid has none.
    pub variant: String,
    pub seed: u64,
    /// The run's config.json as written (kept as JSON so later parameter changes still read it).
    pub config: Value,
    /// Final deterministic evaluation on the extrinsic reward (the headline).
    pub eval: EvalSummary,
    /// The same episodes with sampled actions (absent from summaries written before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_stochastic: Option<EvalSummary>,
    /// (environment step, mean training episode return) subsampled to at most 200 points.
    pub curve: Vec<(u64, f64)>,
    pub steps: u64,
    /// Seconds spent in training updates over all sessions of the run (from metrics.jsonl).
    pub wall_time_s: f64,
    pub steps_per_s: f64,
    /// The commit the summarising binary was built from (see [`git_commit`]).
    pub git_commit: String,
    /// [`DIAGNOSTICS`] metrics over training (absent from summaries written before them, and for
    /// a metric the run does not log).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub diagnostics: std::collections::BTreeMap<String, Curve>,
    /// `experiment run`, `imported from DIR` for a run trained elsewhere (`experiment summarize`),
    /// or `same settings as GRID/RUN (its source)` for a copy of another grid's identical run.
    pub source: String,
}

/// Keeps at most `max` points, evenly spread, always the first and the last.
pub fn subsample<T: Clone>(points: &[T], max: usize) -> Vec<T> {
    if points.len() <= max {
        return points.to_vec();
    }
    if max < 2 {
        return points.last().into_iter().take(max).cloned().collect();
    }
    (0..max)
        .map(|i| points[i * (points.len() - 1) / (max - 1)].clone())
        .collect()
}

/// (environment step, mean training episode return) points.
pub type Curve = Vec<(u64, f64)>;

/// What metrics.jsonl says: the curve, the last global step and the summed update time.
/// Each line of a run folder's metrics.jsonl with its `global_step`, read and checked once for
/// everything a summary takes from it.
fn metric_records(run_dir: &Path) -> Result<Vec<(u64, Value)>> {
    let path = run_dir.join(METRICS_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, line)| {
            let m: Value = serde_json::from_str(line)
                .map_err(|e| anyhow!("{} line {}: {e}", path.display(), i + 1))?;
            let step = m["global_step"]
                .as_u64()
                .ok_or_else(|| anyhow!("{} line {} has no global_step", path.display(), i + 1))?;
            Ok((step, m))
        })
        .collect()
}

/// (training curve, last step, seconds in updates) of a run's metric records.
fn curve_steps_and_time(records: &[(u64, Value)]) -> (Curve, u64, f64) {
    let (mut curve, mut last_step, mut seconds) = (Vec::new(), 0, 0.0);
    for (step, m) in records {
        last_step = *step;
        seconds += m["time/update_s"].as_f64().unwrap_or(0.0);
        if let Some(ret) = m["charts/recent_return"].as_f64() {
            curve.push((*step, ret));
        }
    }
    (curve, last_step, seconds)
}

/// The [`DIAGNOSTICS`] of a run folder's metrics.jsonl, subsampled and rounded for keeping.
pub fn read_diagnostics(run_dir: &Path) -> Result<std::collections::BTreeMap<String, Curve>> {
    Ok(diagnostics_of(&metric_records(run_dir)?))
}

fn diagnostics_of(records: &[(u64, Value)]) -> std::collections::BTreeMap<String, Curve> {
    let mut out = std::collections::BTreeMap::<String, Curve>::new();
    for (step, m) in records {
        for (key, _) in DIAGNOSTICS {
            if let Some(v) = m[key].as_f64().filter(|v| v.is_finite()) {
                out.entry(key.to_string())
                    .or_default()
                    .push((*step, round_significant(v, 4)));
            }
        }
    }
    for curve in out.values_mut() {
        *curve = subsample(curve, MAX_DIAGNOSTIC_POINTS);
    }
    out
}

/// `v` to `digits` significant digits (plots need no more, and the summaries stay small).
fn round_significant(v: f64, digits: i32) -> f64 {
    if v == 0.0 {
        return 0.0;
    }
    let scale = 10f64.powi(digits - 1 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// A run folder's eval.json: the deterministic evaluation at the top level and, when it was made,
/// the stochastic one under `"stochastic"`.
pub fn read_eval(run_dir: &Path) -> Result<(EvalSummary, Option<EvalSummary>)> {
    let path = run_dir.join(EVAL_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let v: Value =
        serde_json::from_str(&text).map_err(|e| anyhow!("{} is malformed: {e}", path.display()))?;
    let parse = |v: &Value, part: &str| -> Result<EvalSummary> {
        let num = |k: &str| {
            v[k].as_f64()
                .ok_or_else(|| anyhow!("{}{part} has no number {k:?}", path.display()))
        };
        Ok(EvalSummary {
            mean_return: num("mean_return")?,
            std_return: num("std_return")?,
            episodes: v["episodes"]
                .as_u64()
                .ok_or_else(|| anyhow!("{}{part} has no \"episodes\"", path.display()))?
                as usize,
            seed: v["seed"].as_u64(),
        })
    };
    let deterministic = parse(&v, "")?;
    let stochastic = match v.get("stochastic") {
        Some(part) => Some(parse(part, "'s \"stochastic\"")?),
        None => None,
    };
    Ok((deterministic, stochastic))
}

/// Writes `text` to `path` through a temporary file and a rename, so a kill never leaves half a file.
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

/// The summary of a finished, evaluated run folder of `job`.
pub fn summarize(
    grid: &str,
    job: &Job,
    run_dir: &Path,
    git_commit: &str,
    source: &str,
) -> Result<Summary> {
    let config_text = std::fs::read_to_string(run_dir.join(CONFIG_FILE))
        .with_context(|| format!("{} has no readable {CONFIG_FILE}", run_dir.display()))?;
    let config: Value = serde_json::from_str(&config_text)
        .map_err(|e| anyhow!("{}/{CONFIG_FILE} is malformed: {e}", run_dir.display()))?;
    let records = metric_records(run_dir)?;
    let (curve, steps, wall_time_s) = curve_steps_and_time(&records);
    ensure!(
        steps >= job.config.total_steps,
        "{} trained {steps} of its {} steps",
        run_dir.display(),
        job.config.total_steps
    );
    let (eval, eval_stochastic) = read_eval(run_dir)?;
    ensure!(
        eval.episodes == job.eval_episodes,
        "{}/{EVAL_FILE} averages {} episodes, the grid asks for {}",
        run_dir.display(),
        eval.episodes,
        job.eval_episodes
    );
    Ok(Summary {
        grid: grid.to_string(),
        run: job.name.clone(),
        task: job.config.task.clone(),
        method: job.config.method.as_str().to_string(),
        variant: job.variant.clone(),
        seed: job.config.seed,
        config,
        eval,
        eval_stochastic,
        curve: subsample(&curve, MAX_CURVE_POINTS),
        steps,
        wall_time_s,
        steps_per_s: if wall_time_s > 0.0 {
            steps as f64 / wall_time_s
        } else {
            0.0
        },
        git_commit: git_commit.to_string(),
        diagnostics: diagnostics_of(&records),
        source: source.to_string(),
    })
}

pub fn summary_path(summaries: &Path, job: &Job) -> PathBuf {
    summaries.join(format!("{}.json", job.name))
}

/// Whether `job` is done: its summary exists and was made with the job's settings. A summary of
/// other settings (the grid changed since) is an error, never silently kept or replaced.
pub fn is_done(summaries: &Path, job: &Job) -> Result<bool> {
    let path = summary_path(summaries, job);
    if !path.exists() {
        return Ok(false);
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let summary: Summary = serde_json::from_str(&text)
        .map_err(|e| anyhow!("summary {} is malformed: {e}", path.display()))?;
    ensure!(
        summary.config == serde_json::to_value(&job.config)?,
        "{} was made with other settings than job {} of the grid; remove it to run the job again",
        path.display(),
        job.name
    );
    Ok(true)
}

pub fn write_summary(path: &Path, summary: &Summary) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    write_atomic(path, &(serde_json::to_string_pretty(summary)? + "\n"))
}

/// Every summary in a folder, sorted by run name.
pub fn read_summaries(dir: &Path) -> Result<Vec<Summary>> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?;
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    paths.iter().map(|p| read_summary(p)).collect()
}

pub fn read_summary(path: &Path) -> Result<Summary> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| anyhow!("summary {} is malformed: {e}", path.display()))
}

/// The commit this binary was built from (`-dirty` when tracked files differed from it then;
/// `unknown` when built outside git): the code that trained, even for a copied binary.
pub fn git_commit() -> String {
    env!("SOFTMANIP_BUILD_COMMIT").to_owned()
}

/// The job of `grid_jobs` a finished run folder belongs to: same name, or else the same settings.
/// Its settings must equal the job's, so an imported number means what the grid says.
pub fn job_of_run<'a>(grid_jobs: &'a [Job], run_dir: &Path) -> Result<&'a Job> {
    let config = RunConfig::load(run_dir).map_err(|e| anyhow!("{e:#}"))?;
    let name = run_dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let job = grid_jobs
        .iter()
        .find(|j| j.name == name)
        .or_else(|| grid_jobs.iter().find(|j| j.config == config));
    let Some(job) = job else {
        bail!(
            "{} ({} {} seed {}) is no job of this grid",
            run_dir.display(),
            config.task,
            config.method.as_str(),
            config.seed
        );
    };
    if job.config != config {
        let (a, b) = (
            serde_json::to_value(&job.config)?,
            serde_json::to_value(&config)?,
        );
        let mut differing = Vec::new();
        diff_keys("", &a, &b, &mut differing);
        bail!(
            "{} differs from grid job {} in {}",
            run_dir.display(),
            job.name,
            differing.join(", ")
        );
    }
    Ok(job)
}

fn diff_keys(prefix: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                diff_keys(
                    &key,
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                    out,
                );
            }
        }
        _ if a != b => out.push(format!("{prefix} ({a} in the grid, {b} in the run)")),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagnostics_keep_four_significant_digits_and_at_most_100_points() {
        assert_eq!(round_significant(0.123456, 4), 0.1235);
        assert_eq!(round_significant(-1234.56, 4), -1235.0);
        assert_eq!(round_significant(6.02214e23, 4), 6.022e23);
        assert_eq!(round_significant(0.0, 4), 0.0);
        let dir = std::env::temp_dir().join(format!("softmanip-diag-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lines: Vec<String> = (1..=250)
            .map(|u| {
                format!(
                    "{{\"global_step\":{},\"charts/action_std\":{},\"losses/explained_variance\":{}}}",
                    u * 2048,
                    1.0 + u as f64 / 3.0,
                    if u % 2 == 0 { "0.5" } else { "null" }
                )
            })
            .collect();
        std::fs::write(dir.join(METRICS_FILE), lines.join("\n")).unwrap();
        let d = read_diagnostics(&dir).unwrap();
        let std = &d["charts/action_std"];
        assert_eq!(std.len(), MAX_DIAGNOSTIC_POINTS);
        assert_eq!(std[0], (2048, 1.333));
        assert_eq!(std[std.len() - 1], (250 * 2048, 84.33));
        // Missing or non-numeric values are left out, metrics never logged are absent.
        assert_eq!(d["losses/explained_variance"].len(), MAX_DIAGNOSTIC_POINTS);
        assert!(d["losses/explained_variance"].iter().all(|p| p.1 == 0.5));
        assert!(!d.contains_key("intrinsic/bonus_to_extrinsic"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
