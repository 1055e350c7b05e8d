//! Experiment grids: the paper's Table I and Table IV presets or a TOML file, expanded into an
//! ordered list of jobs (one training run each), narrowed, sharded and written as a Slurm script.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::Deserialize;
use softmanip_run::{Method, Params, RunConfig};

/// Which of the paper's tables a grid's numbers are compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PaperTable {
    Table1,
    Table4,
}

/// One parameter setting applied on top of the grid's own (e.g. one (λo, λr) pair of Table IV).
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Part of the run name; empty for a grid without variants.
    pub name: String,
    pub overrides: Vec<String>,
}

/// A grid: every task × method × variant × seed combination is one job.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    pub name: String,
    pub paper: Option<PaperTable>,
    pub tasks: Vec<String>,
    pub methods: Vec<Method>,
    pub seeds: Vec<u64>,
    pub steps: u64,
    pub eval_episodes: usize,
    pub eval_seed: u64,
    /// Per-task body overrides; the rest train the task's hand-designed body.
    pub bodies: BTreeMap<String, String>,
    /// `key=value` parameter overrides of every job.
    pub overrides: Vec<String>,
    pub variants: Vec<Variant>,
}

/// One training run of a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Position in the (narrowed) plan: what `--job K` and Slurm's array index name.
    pub index: usize,
    /// Run folder and summary file name, e.g. `Pusher-ppo-s0`.
    pub name: String,
    pub variant: String,
    pub config: RunConfig,
    pub eval_episodes: usize,
    pub eval_seed: u64,
}

pub const PAPER_TASKS: [&str; 5] = [
    "Pusher-v0",
    "Carrier-v0",
    "Lifter-v0",
    "Catcher-v0",
    "Thrower-v0",
];

/// Table IV's (λo, λr) settings.
pub const TABLE4_LAMBDAS: [(f64, f64); 5] =
    [(0.95, 0.05), (0.9, 0.1), (0.8, 0.2), (0.7, 0.3), (0.6, 0.4)];

fn paper_grid(name: &str, paper: PaperTable, methods: Vec<Method>, variants: Vec<Variant>) -> Grid {
    Grid {
        name: name.to_string(),
        paper: Some(paper),
        tasks: PAPER_TASKS.iter().map(|t| t.to_string()).collect(),
        methods,
        seeds: (0..10).collect(),
        steps: 1_000_000,
        eval_episodes: 10,
        eval_seed: 0,
        bodies: BTreeMap::new(),
        // The defaults are the paper's: β = 1, the advantage integration, each task's own body.
        overrides: Vec::new(),
        variants,
    }
}

/// The bonus scales of grid `beta`, beyond the paper's β = 1 (which Table I's runs are).
pub const BETA_VALUES: [f64; 2] = [0.01, 0.1];

/// The name of a Table IV variant, e.g. `lo0.95-lr0.05`.
pub fn lambda_variant_name(lo: f64, lr: f64) -> String {
    format!("lo{lo}-lr{lr}")
}

impl Grid {
    /// `table1`, `table4`, `beta` or the path of a TOML grid file.
    pub fn load(spec: &str) -> Result<Grid> {
        match spec {
            "table1" => Ok(paper_grid(
                "table1",
                PaperTable::Table1,
                Method::ALL.to_vec(),
                vec![Variant {
                    name: String::new(),
                    overrides: Vec::new(),
                }],
            )),
            "table4" => Ok(paper_grid(
                "table4",
                PaperTable::Table4,
                vec![Method::DecomposedRnd],
                TABLE4_LAMBDAS
                    .iter()
                    .map(|&(lo, lr)| Variant {
                        name: lambda_variant_name(lo, lr),
                        overrides: vec![
                            format!("lambda_object={lo}"),
                            format!("lambda_robot={lr}"),
                        ],
                    })
                    .collect(),
            )),
            // Beyond the paper: does a smaller bonus scale change RND's and decomposed RND's
            // standing against PPO (Table I's runs at β = 1)?
            "beta" => Ok(Grid {
                name: "beta".into(),
                paper: None,
                seeds: (0..5).collect(),
                ..paper_grid(
                    "beta",
                    PaperTable::Table1,
                    vec![Method::Rnd, Method::DecomposedRnd],
                    BETA_VALUES
                        .iter()
                        .map(|&b| Variant {
                            name: format!("beta{b}"),
                            overrides: vec![format!("beta={b}")],
                        })
                        .collect(),
                )
            }),
            path if path.ends_with(".toml") || Path::new(path).is_file() => {
                Grid::from_file(Path::new(path))
            }
            other => bail!("grid {other:?} is neither table1, table4, beta nor a TOML file"),
        }
    }

    pub fn from_file(path: &Path) -> Result<Grid> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read grid file {}", path.display()))?;
        let file: GridFile = toml::from_str(&text)
            .map_err(|e| anyhow!("grid file {}: {}", path.display(), e.message().trim()))?;
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("grid");
        file.into_grid(stem)
            .map_err(|e| anyhow!("grid file {}: {e:#}", path.display()))
    }

    /// Keeps only the given seeds, tasks and methods (each must be in the grid), in grid order.
    pub fn narrow(
        &mut self,
        seeds: Option<&[u64]>,
        tasks: Option<&[String]>,
        methods: Option<&[Method]>,
    ) -> Result<()> {
        fn keep<T: PartialEq + std::fmt::Debug>(
            what: &str,
            grid: &str,
            all: &mut Vec<T>,
            wanted: Option<&[T]>,
        ) -> Result<()> {
            let Some(wanted) = wanted else { return Ok(()) };
            if let Some(missing) = wanted.iter().find(|w| !all.contains(w)) {
                bail!("--{what}: {missing:?} is not in grid {grid} ({all:?})");
            }
            all.retain(|x| wanted.contains(x));
            Ok(())
        }
        keep("seeds", &self.name, &mut self.seeds, seeds)?;
        keep("tasks", &self.name, &mut self.tasks, tasks)?;
        keep("methods", &self.name, &mut self.methods, methods)?;
        Ok(())
    }

    /// Every job, seed-major (all cells get their first seeds before any gets more), then task,
    /// method and variant in grid order.
    pub fn jobs(&self) -> Result<Vec<Job>> {
        let mut jobs = Vec::new();
        let mut checked_bodies = Vec::new();
        for &seed in &self.seeds {
            for task in &self.tasks {
                let body = match self.bodies.get(task) {
                    Some(body) => body.clone(),
                    None => softmanip_sim::paper_body(task)
                        .ok_or_else(|| {
                            anyhow!("task {task:?} has no default body; give it one under [bodies]")
                        })?
                        .to_string(),
                };
                if !checked_bodies.contains(&(task, body.clone())) {
                    softmanip_sim::make(task, &body)
                        .map_err(|e| anyhow!("task {task:?} with body {body:?}: {e}"))?;
                    checked_bodies.push((task, body.clone()));
                }
                for &method in &self.methods {
                    for variant in &self.variants {
                        let overrides: Vec<String> = self
                            .overrides
                            .iter()
                            .chain(&variant.overrides)
                            .cloned()
                            .collect();
                        let params = Params::default().with_overrides(&overrides)?;
                        let short_task = task.strip_suffix("-v0").unwrap_or(task);
                        let name = if variant.name.is_empty() {
                            format!("{short_task}-{}-s{seed}", method.as_str())
                        } else {
                            format!("{short_task}-{}-{}-s{seed}", method.as_str(), variant.name)
                        };
                        jobs.push(Job {
                            index: jobs.len(),
                            name,
                            variant: variant.name.clone(),
                            config: RunConfig {
                                task: task.clone(),
                                body: body.clone(),
                                method,
                                seed,
                                total_steps: self.steps,
                                params,
                            },
                            eval_episodes: self.eval_episodes,
                            eval_seed: self.eval_seed,
                        });
                    }
                }
            }
        }
        Ok(jobs)
    }
}

/// `i/n`: the jobs whose index is i modulo n (0 ≤ i < n). Round-robin keeps shards balanced
/// because neighbouring jobs have similar cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("shard {s:?} is not i/n with 0 <= i < n (e.g. 0/4)");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    pub fn contains(&self, job: &Job) -> bool {
        job.index % self.count == self.index
    }
}

/// Seeds as `0-4`, `0,2,5` or `0-2,7`.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>, String> {
    let mut seeds = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let bad = || format!("seeds {s:?}: {part:?} is not a number or a range a-b");
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u64, u64) = (
                    a.trim().parse().map_err(|_| bad())?,
                    b.trim().parse().map_err(|_| bad())?,
                );
                if a > b {
                    return Err(bad());
                }
                seeds.extend(a..=b);
            }
            None => seeds.push(part.parse().map_err(|_| bad())?),
        }
    }
    if seeds.is_empty() {
        return Err(format!("seeds {s:?} names no seed"));
    }
    seeds.dedup();
    Ok(seeds)
}

/// A grid file as written; see the README's "Experiments" section.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    name: Option<String>,
    paper: Option<PaperTable>,
    tasks: Vec<String>,
    methods: Vec<String>,
    seeds: SeedsSpec,
    #[serde(default = "default_steps")]
    steps: u64,
    #[serde(default = "default_eval_episodes")]
    eval_episodes: usize,
    #[serde(default)]
    eval_seed: u64,
    #[serde(default)]
    bodies: BTreeMap<String, String>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    variants: Vec<VariantFile>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum SeedsSpec {
    List(Vec<u64>),
    Ranges(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VariantFile {
    name: String,
    #[serde(default)]
    set: toml::Table,
}

fn default_steps() -> u64 {
    1_000_000
}

fn default_eval_episodes() -> usize {
    10
}

/// A TOML table of parameters as `key=value` overrides, nested tables as dotted keys.
fn flatten(prefix: &str, table: &toml::Table, out: &mut Vec<String>) {
    for (key, value) in table {
        let key = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match value {
            toml::Value::Table(inner) => flatten(&key, inner, out),
            other => out.push(format!("{key}={other}")),
        }
    }
}

/// Run names become folder and file names.
fn check_name_part(what: &str, name: &str) -> Result<()> {
    ensure!(
        !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c)),
        "{what} {name:?} must be non-empty and use only letters, digits, '.', '_' and '-'"
    );
    Ok(())
}

impl GridFile {
    fn into_grid(self, stem: &str) -> Result<Grid> {
        let name = self.name.unwrap_or_else(|| stem.to_string());
        check_name_part("grid name", &name)?;
        ensure!(!self.tasks.is_empty(), "tasks is empty");
        ensure!(!self.methods.is_empty(), "methods is empty");
        ensure!(self.steps > 0, "steps must be positive");
        ensure!(self.eval_episodes > 0, "eval_episodes must be positive");
        let methods = self
            .methods
            .iter()
            .map(|m| m.parse::<Method>())
            .collect::<Result<Vec<_>>>()?;
        let seeds = match self.seeds {
            SeedsSpec::List(list) => list,
            SeedsSpec::Ranges(s) => parse_seeds(&s).map_err(|e| anyhow!(e))?,
        };
        ensure!(!seeds.is_empty(), "seeds is empty");
        for (what, n) in [
            ("tasks", self.tasks.len()),
            ("methods", methods.len()),
            ("seeds", seeds.len()),
        ] {
            let distinct = match what {
                "tasks" => self
                    .tasks
                    .iter()
                    .collect::<std::collections::BTreeSet<_>>()
                    .len(),
                "methods" => methods
                    .iter()
                    .map(|m| m.as_str())
                    .collect::<std::collections::BTreeSet<_>>()
                    .len(),
                _ => seeds
                    .iter()
                    .collect::<std::collections::BTreeSet<_>>()
                    .len(),
            };
            ensure!(distinct == n, "{what} lists an entry twice");
        }
        let mut overrides = Vec::new();
        flatten("", &self.set, &mut overrides);
        let variants = if self.variants.is_empty() {
            vec![Variant {
                name: String::new(),
                overrides: Vec::new(),
            }]
        } else {
            let mut variants = Vec::new();
            for v in self.variants {
                check_name_part("variant name", &v.name)?;
                ensure!(
                    !variants.iter().any(|o: &Variant| o.name == v.name),
                    "variant {:?} is defined twice",
                    v.name
                );
                let mut overrides = Vec::new();
                flatten("", &v.set, &mut overrides);
                variants.push(Variant {
                    name: v.name,
                    overrides,
                });
            }
            variants
        };
        let grid = Grid {
            name,
            paper: self.paper,
            tasks: self.tasks,
            methods,
            seeds,
            steps: self.steps,
            eval_episodes: self.eval_episodes,
            eval_seed: self.eval_seed,
            bodies: self.bodies,
            overrides,
            variants,
        };
        // Bad parameter names or values fail here, before anything runs.
        grid.jobs()?;
        Ok(grid)
    }
}

/// Quotes a word for a POSIX shell.
pub fn shell_quote(word: &str) -> String {
    if !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-/=,:".contains(c))
    {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// A Slurm array script: array task K runs job K of the plan that `run_args` (the grid and its
/// narrowing flags) selects. One single-threaded training per task.
pub fn slurm_script(grid: &Grid, jobs: usize, run_args: &[String], out: &Path) -> String {
    let mut command = vec![
        "\"${SOFTMANIP_BIN:-softmanip}\"".to_string(),
        "experiment".into(),
        "run".into(),
    ];
    command.extend(run_args.iter().map(|a| shell_quote(a)));
    command.push("--job".into());
    command.push("\"$SLURM_ARRAY_TASK_ID\"".into());
    let log_dir = shell_quote(&out.display().to_string());
    format!(
        "#!/bin/bash\n\
         #SBATCH --job-name=softmanip-{name}\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --output={out}/slurm-%A_%a.log\n\
         # {jobs} jobs of grid {name}; submit from the repository root with `sbatch FILE`.\n\
         # A job already finished (its summary exists) is skipped; an interrupted one resumes.\n\
         # Set SOFTMANIP_BIN to the binary if `softmanip` is not on PATH.\n\
         set -euo pipefail\n\
         mkdir -p {log_dir}\n\
         exec {command}\n",
        name = grid.name,
        last = jobs.saturating_sub(1),
        out = out.display(),
        command = command.join(" "),
    )
}
