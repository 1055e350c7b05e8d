//! The `train` and `eval` subcommands: argument structs for the root binary and their entry points.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use softmanip_sim::Environment;

use crate::checkpoint::load_policy;
use crate::eval::{evaluate, ActionChoice, EvalResult};
use crate::trainer::{RunSummary, Trainer};
use softmanip_run::Params;
use softmanip_run::{Method, RunConfig, METRICS_FILE};

/// `softmanip train`: PPO with an optional intrinsic reward, in process.
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// Task name, e.g. Pusher-v0 (required for a new run).
    #[arg(long)]
    pub task: Option<String>,
    /// Robot body: a shipped body name (e.g. carry_bot) or a body file [default: the task's
    /// hand-designed body, as the paper trains: pusher_bot, carrier_bot, lifter_bot, catcher_bot,
    /// thrower_bot].
    #[arg(long)]
    pub body: Option<String>,
    /// Exploration method (required for a new run): ppo, gsde, rnd, decomposed-rnd (the paper's),
    /// e3b, pseudo-counts, disagreement, ngu.
    #[arg(long, value_enum)]
    pub method: Option<Method>,
    /// Total environment steps, over all environments [default: 1000000]. With --resume, raises the target.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of every random number in the run [default: 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Weight λo of the object-state bonus (decomposed-rnd) [default: 0.9].
    #[arg(long)]
    pub lambda_object: Option<f64>,
    /// Weight λr of the robot-state bonus (decomposed-rnd) [default: 0.1].
    #[arg(long)]
    pub lambda_robot: Option<f64>,
    /// Environments stepped in parallel [default: 1].
    #[arg(long)]
    pub envs: Option<usize>,
    /// TOML file of hyper-parameters (any field of the parameter struct; the rest keep defaults).
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// Override one hyper-parameter, e.g. --set beta=0.1 --set rnd.learning_rate=1e-4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Run folder: config.json, metrics.jsonl, learning_curve.png, checkpoint/.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from its checkpoint, exactly as if it had not stopped.
    #[arg(long)]
    pub resume: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `softmanip eval`: evaluation of a trained run on the extrinsic reward.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// Run folder written by `train`.
    #[arg(long)]
    pub run: PathBuf,
    /// Episodes to average over.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// Seed of the evaluation resets.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Sample actions as in training (SB3's `deterministic=False`) instead of taking the mean.
    #[arg(long)]
    pub stochastic: bool,
    /// Print {"mean_return": .., "std_return": .., "episodes": ..} instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also draw evaluation episode 0 into this animated GIF (drawn by the `softmanip` binary).
    #[arg(long, value_name = "FILE.gif")]
    pub render: Option<PathBuf>,
}

fn params_from_args(args: &TrainArgs) -> Result<Params> {
    let mut params = Params::load(args.params.as_deref(), &args.overrides)?;
    if let Some(v) = args.lambda_object {
        params.intrinsic.lambda_object = v;
    }
    if let Some(v) = args.lambda_robot {
        params.intrinsic.lambda_robot = v;
    }
    if let Some(v) = args.envs {
        params.n_envs = v;
    }
    params.validate()?;
    Ok(params)
}

fn make_envs(task: &str, body: &str, n: usize) -> Result<Vec<softmanip_sim::Env>> {
    let env = softmanip_sim::make(task, body).map_err(|e| anyhow!("{e}"))?;
    Ok(vec![env; n])
}

/// The run's settings: from the arguments for a new run, from the run folder with `--resume`
/// (where any setting given must agree with the saved one).
fn run_config(args: &TrainArgs) -> Result<RunConfig> {
    if !args.resume {
        let missing = |flag: &str| anyhow!("{flag} is required for a new run");
        let task = args.task.clone().ok_or_else(|| missing("--task"))?;
        let body = match &args.body {
            Some(body) => body.clone(),
            None => softmanip_sim::paper_body(&task)
                .ok_or_else(|| anyhow!("task {task:?} has no default body; pass --body"))?
                .to_string(),
        };
        return Ok(RunConfig {
            task,
            body,
            method: args.method.ok_or_else(|| missing("--method"))?,
            seed: args.seed.unwrap_or(0),
            total_steps: args.steps.unwrap_or(1_000_000),
            params: params_from_args(args)?,
        });
    }
    let mut config = RunConfig::load(&args.out)?;
    let out = args.out.display();
    let differs = |flag: &str, here: &dyn std::fmt::Display, run: &dyn std::fmt::Display| {
        anyhow!("{flag} is {here} here, {run} in the run being resumed ({out})")
    };
    if let Some(task) = args.task.as_ref().filter(|t| **t != config.task) {
        bail!(differs("--task", task, &config.task));
    }
    if let Some(body) = args.body.as_ref().filter(|b| **b != config.body) {
        bail!(differs("--body", body, &config.body));
    }
    if let Some(method) = args.method.filter(|m| *m != config.method) {
        bail!(differs(
            "--method",
            &method.as_str(),
            &config.method.as_str()
        ));
    }
    if let Some(seed) = args.seed.filter(|s| *s != config.seed) {
        bail!(differs("--seed", &seed, &config.seed));
    }
    let given_params = args.params.is_some()
        || !args.overrides.is_empty()
        || args.lambda_object.is_some()
        || args.lambda_robot.is_some()
        || args.envs.is_some();
    if given_params {
        let given = params_from_args(args)?;
        if given != config.params {
            bail!(
                "the hyper-parameters differ from the run being resumed ({out}): {}",
                param_differences(&given, &config.params)?.join("; ")
            );
        }
    }
    if let Some(steps) = args.steps {
        config.total_steps = steps;
    }
    Ok(config)
}

/// `beta is 0.5 here, 1 in the run` for every hyper-parameter (by its `--set` key, sorted) whose
/// value in `given` is not the one in `saved`.
fn param_differences(given: &Params, saved: &Params) -> Result<Vec<String>> {
    let mut given_keys = BTreeMap::new();
    flatten("", &serde_json::to_value(given)?, &mut given_keys);
    let mut saved_keys = BTreeMap::new();
    flatten("", &serde_json::to_value(saved)?, &mut saved_keys);
    let missing = serde_json::Value::Null;
    let mut keys: Vec<&String> = given_keys.keys().chain(saved_keys.keys()).collect();
    keys.sort();
    keys.dedup();
    Ok(keys
        .into_iter()
        .filter_map(|key| {
            let here = given_keys.get(key).unwrap_or(&missing);
            let run = saved_keys.get(key).unwrap_or(&missing);
            (here != run)
                .then(|| format!("{key} is {} here, {} in the run", plain(here), plain(run)))
        })
        .collect())
}

/// Tables become dotted keys, as `--set rnd.learning_rate=...` names them.
fn flatten(prefix: &str, value: &serde_json::Value, out: &mut BTreeMap<String, serde_json::Value>) {
    match value {
        serde_json::Value::Object(fields) => {
            for (name, field) in fields {
                let key = if prefix.is_empty() {
                    name.clone()
                } else {
                    format!("{prefix}.{name}")
                };
                flatten(&key, field, out);
            }
        }
        other => {
            out.insert(prefix.to_owned(), other.clone());
        }
    }
}

/// A value as a user writes it: `1` rather than `1.0`, strings without quotes.
fn plain(value: &serde_json::Value) -> String {
    match value {
        serde_json::Value::Null => "unset".to_owned(),
        serde_json::Value::String(text) => text.clone(),
        serde_json::Value::Number(n) => match (n.as_u64(), n.as_i64(), n.as_f64()) {
            (Some(u), _, _) => u.to_string(),
            (None, Some(i), _) => i.to_string(),
            (None, None, Some(f)) => f.to_string(),
            (None, None, None) => n.to_string(),
        },
        serde_json::Value::Array(items) => format!(
            "[{}]",
            items.iter().map(plain).collect::<Vec<_>>().join(", ")
        ),
        other => other.to_string(),
    }
}

/// Trains (or resumes) a run and prints where its outputs are.
pub fn run_train(args: TrainArgs) -> Result<RunSummary> {
    let config = run_config(&args)?;
    tch::manual_seed(config.seed as i64);
    let envs = make_envs(&config.task, &config.body, config.params.n_envs)?;
    let out = args.out.as_path();
    let mut trainer = if args.resume {
        Trainer::resume(config, out, envs)?
    } else {
        Trainer::new(config, out, envs)?
    };
    let summary = trainer.run(None, !args.quiet)?;
    let recent = summary
        .recent_return
        .map_or("no finished episode".to_string(), |r| {
            format!("recent training return {r:.3}")
        });
    println!(
        "trained {} steps in {} updates ({} episodes, {recent}); metrics in {}",
        summary.global_step,
        summary.updates,
        summary.episodes,
        out.join(METRICS_FILE).display()
    );
    Ok(summary)
}

/// Evaluates a run's policy on its own task and body.
pub fn evaluate_run(
    run: &Path,
    episodes: usize,
    seed: u64,
    choice: ActionChoice,
) -> Result<EvalResult> {
    let config = RunConfig::load(run)?;
    let mut env = softmanip_sim::make(&config.task, &config.body).map_err(|e| anyhow!("{e}"))?;
    let model = load_policy(run, &config, env.obs_layout().dim, env.action_dim())
        .with_context(|| format!("loading the policy of {}", run.display()))?;
    evaluate(&model, &mut env, episodes, seed, choice)
}

/// `eval`: prints mean ± std of the deterministic episode return.
pub fn run_eval(args: EvalArgs) -> Result<EvalResult> {
    tch::set_num_threads(1);
    let choice = if args.stochastic {
        ActionChoice::Stochastic
    } else {
        ActionChoice::Deterministic
    };
    let result = evaluate_run(&args.run, args.episodes, args.seed, choice)?;
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "mean_return": result.mean_return,
                "std_return": result.std_return,
                "episodes": result.episodes,
            })
        );
    } else {
        println!(
            "mean return {:.3} ± {:.3} over {} episodes ({} actions, extrinsic reward)",
            result.mean_return,
            result.std_return,
            result.episodes,
            if args.stochastic {
                "sampled"
            } else {
                "deterministic"
            }
        );
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 22: a resumed run given other hyper-parameters said "the hyper-parameters differs
    /// from the run being resumed", without saying which.
    #[test]
    fn resuming_names_every_differing_setting_with_both_values() {
        let out = std::env::temp_dir().join(format!("softmanip-resume-{}", std::process::id()));
        std::fs::create_dir_all(&out).unwrap();
        let saved = RunConfig {
            task: "Pusher-v0".into(),
            body: "pusher_bot".into(),
            method: Method::Ppo,
            seed: 0,
            total_steps: 1000,
            params: Params::default(),
        };
        std::fs::write(
            out.join(softmanip_run::CONFIG_FILE),
            serde_json::to_string(&saved).unwrap(),
        )
        .unwrap();
        let args = |extra: &[&str]| {
            let mut argv = vec!["train", "--resume", "--out", out.to_str().unwrap()];
            argv.extend(extra);
            #[derive(clap::Parser)]
            struct Cli {
                #[command(flatten)]
                train: TrainArgs,
            }
            <Cli as clap::Parser>::parse_from(argv).train
        };
        let message = |extra: &[&str]| run_config(&args(extra)).unwrap_err().to_string();
        let dir = out.display();
        assert_eq!(
            message(&[
                "--set",
                "beta=0.5",
                "--set",
                "policy_hidden=[32]",
                "--lambda-object",
                "0.8"
            ]),
            format!(
                "the hyper-parameters differ from the run being resumed ({dir}): beta is 0.5 here, \
                 1 in the run; lambda_object is 0.8 here, 0.9 in the run; policy_hidden is [32] \
                 here, [64, 64] in the run"
            )
        );
        assert_eq!(
            message(&["--task", "Carrier-v0"]),
            format!("--task is Carrier-v0 here, Pusher-v0 in the run being resumed ({dir})")
        );
        assert_eq!(
            message(&["--method", "decomposed-rnd"]),
            format!("--method is decomposed-rnd here, ppo in the run being resumed ({dir})")
        );
        // The same settings given again resume.
        assert!(run_config(&args(&["--set", "beta=1", "--seed", "0"])).is_ok());
        std::fs::remove_dir_all(&out).unwrap();
    }
}
