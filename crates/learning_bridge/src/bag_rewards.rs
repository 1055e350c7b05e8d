//! `softmanip bag rewards`: recomputes the intrinsic rewards of a recorded run offline, with the
//! intrinsic-reward node's own engine (the library's module fed from the recorded states,
//! commands and outcomes), and compares them with the recorded ones.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use anyhow::{anyhow, bail, Result};
use clap::Args;
use softmanip_msgs::{
    ActuatorCommand, IntrinsicReward, MessageKind, ObjectState, RobotState, StepOutcome,
};
use softmanip_recorder::Bag;
use softmanip_run::{Method, Params, RunConfig};

use crate::engine::IntrinsicEngine;
use softmanip_bridge::dds_env::Incoming;
use softmanip_msgs::topics::{self, POLICY_ACTION};

#[derive(Debug, Clone, Args)]
pub struct RewardsArgs {
    /// The bag directory or its .mcap file.
    pub bag: PathBuf,
    #[arg(long, default_value = "Pusher-v0")]
    pub task: String,
    #[arg(long, default_value = "pusher_bot")]
    pub body: String,
    #[arg(long, value_enum, default_value = "decomposed-rnd")]
    pub method: Method,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// TOML hyper-parameters, as given to the nodes.
    #[arg(long)]
    pub params: Option<PathBuf>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// λr and λo (default: the recorded ones of each step, else the parameter file's).
    #[arg(long)]
    pub lambda_robot: Option<f64>,
    #[arg(long)]
    pub lambda_object: Option<f64>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

// Reads the bag, feeds the engine and compares or writes, in one sequence (~115 lines).
pub fn run_bag_rewards(args: RewardsArgs) -> Result<()> {
    let mut params = Params::load(args.params.as_deref(), &args.overrides)?;
    let template = softmanip_sim::make(&args.task, &args.body).map_err(|e| anyhow!("{e}"))?;
    let bag = Bag::open(&args.bag)?;
    let mut namespaces: Vec<String> = Vec::new();
    let mut incoming: Vec<(String, Incoming)> = Vec::new();
    let mut policy_actions = false;
    let mut recorded: HashMap<String, BTreeMap<u64, IntrinsicReward>> = HashMap::new();
    for m in bag.messages() {
        let m = m?;
        let ns = topics::namespace_of(&m.topic).to_owned();
        match MessageKind::from_type_name(&m.type_name) {
            Some(MessageKind::RobotState) => {
                incoming.push((ns, Incoming::Robot(m.decode::<RobotState>()?)))
            }
            Some(MessageKind::ObjectState) => {
                incoming.push((ns, Incoming::Object(m.decode::<ObjectState>()?)))
            }
            // Commands and the agent's raw policy samples share a type; the topic tells them apart.
            Some(MessageKind::ActuatorCommand) if POLICY_ACTION.matches(&m.topic) => {
                policy_actions = true;
                incoming.push((ns, Incoming::PolicyAction(m.decode::<ActuatorCommand>()?)))
            }
            Some(MessageKind::ActuatorCommand) => {
                incoming.push((ns, Incoming::Command(m.decode::<ActuatorCommand>()?)))
            }
            Some(MessageKind::StepOutcome) => {
                if !namespaces.contains(&ns) {
                    namespaces.push(ns.clone());
                }
                incoming.push((ns, Incoming::Outcome(m.decode::<StepOutcome>()?)));
            }
            Some(MessageKind::IntrinsicReward) => {
                let r = m.decode::<IntrinsicReward>()?;
                recorded.entry(ns).or_default().insert(r.step, r);
            }
            _ => {}
        }
    }
    if namespaces.is_empty() {
        bail!(
            "{}: no step/outcome messages, so no transitions to score",
            args.bag.display()
        );
    }
    namespaces.sort();
    let index: HashMap<&str, usize> = namespaces
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i))
        .collect();
    let first = recorded.values().flat_map(|r| r.values()).next().cloned();
    params.intrinsic.lambda_robot = args
        .lambda_robot
        .or(first.as_ref().map(|r| r.lambda_robot))
        .unwrap_or(params.intrinsic.lambda_robot);
    params.intrinsic.lambda_object = args
        .lambda_object
        .or(first.as_ref().map(|r| r.lambda_object))
        .unwrap_or(params.intrinsic.lambda_object);
    params.n_envs = namespaces.len();
    params.validate()?;
    tch::set_num_threads(params.torch_threads as i32);
    let config = RunConfig {
        task: args.task.clone(),
        body: args.body.clone(),
        method: args.method,
        seed: args.seed,
        total_steps: 0,
        params,
    };
    let mut engine = IntrinsicEngine::new(&config, &template, policy_actions)?;
    for (ns, m) in incoming {
        if let Some(&i) = index.get(ns.as_str()) {
            m.store(&mut engine.envs[i]);
        }
    }
    let (mut scored, mut compared) = (0usize, 0usize);
    let mut max_diff = 0f64;
    let mut sum = 0f64;
    for result in engine.advance()? {
        for (e, bonuses) in result.bonuses.iter().enumerate() {
            for b in bonuses {
                sum += b.total;
                scored += 1;
                if let Some(r) = recorded.get(&namespaces[e]).and_then(|r| r.get(&b.step)) {
                    compared += 1;
                    max_diff = max_diff.max((r.total - b.total).abs());
                }
            }
        }
    }
    let rollouts = engine.rollouts;
    let mean = if scored > 0 { sum / scored as f64 } else { 0.0 };
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "rollouts": rollouts, "transitions": scored, "mean_total": mean,
                "compared": compared, "max_abs_diff": max_diff, "namespaces": namespaces,
            })
        );
    } else {
        println!(
            "{rollouts} rollouts of {} steps ({scored} transitions over {:?}): mean bonus {mean:.6}",
            config.params.n_steps, namespaces
        );
        if compared > 0 {
            println!("compared with {compared} recorded rewards: max |difference| {max_diff:.3e}");
        } else {
            println!("the bag has no recorded reward/intrinsic for these steps");
        }
    }
    Ok(())
}
