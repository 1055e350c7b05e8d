//! The intrinsic-reward node's engine, without ROS (also what `bag rewards` runs): it pairs each
//! environment's states, commands and outcomes by step, feeds complete transitions to the module
//! through `softmanip_intrinsic::feed::RolloutFeed` exactly as the in-process trainer calls it, and
//! returns each finished rollout's bonuses with the λ the module used.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use softmanip_bridge::dds_env::{Incoming, ObsBuilder};
use softmanip_intrinsic::feed::{EnvTransition, FeedItem, RolloutFeed, Rows};
use softmanip_intrinsic::{IntrinsicReward as Module, Rollout, Transition};
use softmanip_msgs::pairing::StepPairs;
use softmanip_msgs::topics::{POLICY_ACTION, ROBOT_COMMAND};
use softmanip_msgs::{Header, IntrinsicReward as IntrinsicRewardMsg, Time};
use softmanip_run::{checkpoint, Method, RunConfig, RunIdentity};
use softmanip_sim::{from_env_action, Environment, ObsLayout};

/// One step's bonus as published: the named parts (decomposed RND's robot and object, before
/// λ) and the total the agent adds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepBonus {
    pub step: u64,
    pub ir: f64,
    pub io: f64,
    pub total: f64,
}

/// What one rollout gave.
pub struct RolloutResult {
    /// Per environment, its bonuses in step order.
    pub bonuses: Vec<Vec<StepBonus>>,
    /// (λr, λo) the module used (0 for a module without those parts).
    pub lambda: (f64, f64),
    pub mean_total: f64,
    pub losses: Vec<(String, f64)>,
}

impl RolloutResult {
    /// The rollout's bonuses as messages, time-major across environments as the agent consumes
    /// them: (environment, message). `stamp` is called as each one is taken, so a paced publisher
    /// stamps each when it goes out.
    pub fn messages<'a>(
        &'a self,
        stamp: impl Fn() -> Time + Copy + 'a,
    ) -> impl Iterator<Item = (usize, IntrinsicRewardMsg)> + 'a {
        let (lambda_robot, lambda_object) = self.lambda;
        let longest = self.bonuses.iter().map(Vec::len).max().unwrap_or(0);
        (0..longest).flat_map(move |t| {
            self.bonuses
                .iter()
                .enumerate()
                .filter_map(move |(e, bonuses)| {
                    let b = bonuses.get(t)?;
                    Some((
                        e,
                        IntrinsicRewardMsg {
                            header: Header::new(stamp(), ""),
                            step: b.step,
                            ir: b.ir,
                            io: b.io,
                            lambda_robot,
                            lambda_object,
                            total: b.total,
                        },
                    ))
                })
        })
    }
}

/// The module and the message plumbing around it, without ROS: also what `bag rewards` runs.
pub struct IntrinsicEngine {
    module: Box<dyn Module>,
    feed: RolloutFeed,
    pub envs: Vec<StepPairs>,
    builder: ObsBuilder,
    bounds: (f64, f64),
    obs_dim: usize,
    action_dim: usize,
    /// The module reads actions (else transitions need none).
    reads_actions: bool,
    /// Actions from `agent/policy_action` (raw samples) rather than from the commands.
    policy_actions: bool,
    pub rollouts: u64,
    /// The run the module belongs to, checked when a checkpoint is restored.
    identity: RunIdentity,
}

impl IntrinsicEngine {
    /// `config.params.n_envs` must be the number of environments. With `policy_actions`, a module
    /// that reads actions waits for the agent's raw samples of each step.
    pub fn new(
        config: &RunConfig,
        template: &softmanip_sim::Env,
        policy_actions: bool,
    ) -> Result<Self> {
        let layout: &ObsLayout = template.obs_layout();
        let action_dim = template.action_dim();
        let module = softmanip_run::build_intrinsic(config, layout, action_dim)?
            .ok_or_else(|| anyhow!("method {} has no intrinsic reward", config.method.as_str()))?;
        let p = &config.params;
        let warmup = if module.wants_warmup() {
            p.intrinsic.obs_warmup_steps
        } else {
            0
        };
        Ok(IntrinsicEngine {
            feed: RolloutFeed::new(p.n_envs, p.n_steps, warmup),
            envs: (0..p.n_envs).map(|_| StepPairs::default()).collect(),
            builder: ObsBuilder::new(layout)?,
            bounds: template.action_bounds(),
            obs_dim: layout.dim,
            action_dim,
            reads_actions: module.uses_actions(),
            policy_actions: policy_actions && module.uses_actions(),
            module,
            rollouts: 0,
            identity: RunIdentity::of(config, layout.dim, action_dim),
        })
    }

    pub fn module(&self) -> &dyn Module {
        self.module.as_ref()
    }

    /// The topic whose message every transition waits for besides the states and outcomes
    /// (`None` for a module that reads no actions).
    pub fn awaited_action_topic(&self) -> Option<&'static str> {
        match (self.reads_actions, self.policy_actions) {
            (false, _) => None,
            (true, true) => Some(POLICY_ACTION.name()),
            (true, false) => Some(ROBOT_COMMAND.name()),
        }
    }

    /// Writes the module's state (networks, optimisers, running statistics, the rollout count
    /// its weight decays with) to the checkpoint folder `dir`, as the trainer writes its own
    /// (`softmanip_run::checkpoint`: a manifest with digests and the run's identity, written
    /// beside the previous checkpoint and swapped in, so a node killed meanwhile loses nothing).
    pub fn save(&self, dir: &Path) -> Result<()> {
        let mut tensors = Vec::new();
        let state = serde_json::json!({
            "method": self.module.name(),
            "rollouts": self.rollouts,
            "module": self.module.export(&mut tensors)?,
        });
        checkpoint::write(
            dir,
            &self.identity,
            &tensors,
            &serde_json::to_string_pretty(&state)?,
        )
    }

    /// Restores what [`IntrinsicEngine::save`] wrote, refusing another run's checkpoint or a
    /// damaged one; `Ok(false)` when `dir` holds no checkpoint.
    pub fn restore(&mut self, dir: &Path) -> Result<bool> {
        let Some(found) = checkpoint::find(dir) else {
            return Ok(false);
        };
        let (tensors, text) = checkpoint::read_verified(&found, &self.identity)?;
        let state: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            anyhow!(
                "{} is malformed: {e}",
                found.join(checkpoint::STATE_FILE).display()
            )
        })?;
        self.module
            .import(&tensors, state["module"].clone())
            .with_context(|| format!("restoring the module from {}", found.display()))?;
        self.rollouts = state["rollouts"].as_u64().unwrap_or(0);
        Ok(true)
    }

    fn weight(&self, part: &str) -> f64 {
        self.module
            .weights()
            .into_iter()
            .find(|(n, _)| n == part)
            .map_or(0.0, |(_, w)| w)
    }

    pub fn lambda(&self) -> (f64, f64) {
        (self.weight("robot"), self.weight("object"))
    }

    /// Changes a part's weight (λ) from the next rollout on.
    pub fn set_weight(&mut self, part: &str, value: f64) -> Result<()> {
        self.module.set_weight(part, value)
    }

    /// Environment `env`'s transition `step`, once what the module reads of it has arrived: the
    /// state it acted on and the state it reached always; its outcome where the source publishes
    /// outcomes (else the states' `episode_end` tells where episodes end, and the reward, which no
    /// module reads, is 0); its action only for a module that reads actions (else zeros).
    fn transition(&self, env: usize, step: u64) -> Option<EnvTransition> {
        let pairs = &self.envs[env];
        let (episode, reward, done) = if pairs.outcomes_heard() {
            let outcome = pairs.outcome_of(step)?;
            let done = outcome.terminated || outcome.truncated;
            (outcome.episode, outcome.reward as f32, Some(done))
        } else {
            (pairs.acting_episode(step)?, 0.0, None)
        };
        let obs = pairs.state(step, episode)?;
        let next = pairs.state(step + 1, episode)?;
        let done = done.unwrap_or_else(|| pairs.ends_episode(step + 1, episode));
        let action: Vec<f32> = if !self.reads_actions {
            vec![0.0; self.action_dim]
        } else if self.policy_actions {
            pairs
                .policy_action_of(step)?
                .iter()
                .map(|&a| a as f32)
                .collect()
        } else {
            pairs
                .command_of(step)?
                .iter()
                .map(|&t| from_env_action(t, self.bounds))
                .collect()
        };
        let mut obs_row = Vec::with_capacity(self.obs_dim);
        self.builder.build_f32_into(obs, &mut obs_row);
        let mut next_row = Vec::with_capacity(self.obs_dim);
        self.builder.build_f32_into(next, &mut next_row);
        Some(EnvTransition {
            obs: obs_row,
            action,
            reward,
            done,
            next_obs: next_row,
        })
    }

    fn rollout<'a>(&self, rows: &'a Rows, n_envs: usize) -> Rollout<'a> {
        Rollout {
            obs: &rows.obs,
            actions: &rows.actions,
            next_obs: &rows.next_obs,
            dones: &rows.dones,
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            n_envs,
            len: rows.len(),
        }
    }

    /// Feeds every complete transition to the module; returns the rollouts that finished.
    pub fn advance(&mut self) -> Result<Vec<RolloutResult>> {
        for env in 0..self.envs.len() {
            loop {
                let step = self.feed.next_index(env);
                let Some(t) = self.transition(env, step) else {
                    break;
                };
                self.feed.push(env, t);
                self.envs[env].forget_before(step + 1);
            }
        }
        let n_envs = self.envs.len();
        let mut done = Vec::new();
        while let Some(item) = self.feed.next_call() {
            match item {
                FeedItem::Warmup(rows) => {
                    let rollout = self.rollout(&rows, 1);
                    self.module.warmup(&rollout)?;
                }
                FeedItem::Step(rows) => self.module.watch(&Transition {
                    obs: &rows.obs,
                    actions: &rows.actions,
                    rewards: &rows.rewards,
                    dones: &rows.dones,
                    next_obs: &rows.next_obs,
                })?,
                FeedItem::Rollout { rows, first_steps } => {
                    let lambda = self.lambda();
                    let rollout = self.rollout(&rows, n_envs);
                    let bonus = self.module.compute(&rollout)?;
                    let losses = self.module.update(&rollout)?;
                    let part =
                        |name: &str| bonus.parts.iter().find(|(n, _)| n == name).map(|(_, v)| v);
                    let (robot, object) = (part("robot"), part("object"));
                    let mut bonuses = vec![Vec::new(); n_envs];
                    for (i, &total) in bonus.total.iter().enumerate() {
                        let (t, e) = (i / n_envs, i % n_envs);
                        bonuses[e].push(StepBonus {
                            step: first_steps[e] + t as u64,
                            ir: robot.map_or(0.0, |v| v[i] as f64),
                            io: object.map_or(0.0, |v| v[i] as f64),
                            total: total as f64,
                        });
                    }
                    let mean_total = bonus.total.iter().map(|&x| x as f64).sum::<f64>()
                        / bonus.total.len().max(1) as f64;
                    self.rollouts += 1;
                    done.push(RolloutResult {
                        bonuses,
                        lambda,
                        mean_total,
                        losses,
                    });
                }
            }
        }
        Ok(done)
    }
}

/// A module that reads actions waits for each step's action: a source without an agent (or an
/// agent that publishes no raw samples) would stall it silently, so this says once, a while after
/// the first state, what it awaits and what to do.
pub struct ActionStall {
    method: Method,
    /// The topic each transition waits for (None: the module reads states only).
    awaited: Option<&'static str>,
    first_state: Option<Instant>,
    command_seen: bool,
    awaited_seen: bool,
    warned: bool,
}

impl ActionStall {
    pub fn new(method: Method, awaited: Option<&'static str>) -> Self {
        ActionStall {
            method,
            awaited,
            first_state: None,
            command_seen: false,
            awaited_seen: false,
            warned: false,
        }
    }

    pub fn saw(&mut self, incoming: &Incoming) {
        match incoming {
            Incoming::Robot(_) => {
                self.first_state.get_or_insert_with(Instant::now);
            }
            Incoming::Command(_) => {
                self.command_seen = true;
                self.awaited_seen |= self.awaited == Some(ROBOT_COMMAND.name());
            }
            Incoming::PolicyAction(_) => {
                self.awaited_seen |= self.awaited == Some(POLICY_ACTION.name());
            }
            _ => {}
        }
    }

    /// The warning, once, when states have come for `patience` without the awaited action.
    pub fn warning(&mut self, patience: Duration) -> Option<String> {
        let topic = self
            .awaited
            .filter(|_| !self.awaited_seen && !self.warned)?;
        if self.first_state.is_none_or(|t| t.elapsed() <= patience) {
            return None;
        }
        self.warned = true;
        Some(action_stall_message(self.method, topic, self.command_seen))
    }
}

/// What a module that reads actions says when states keep coming but its actions do not.
fn action_stall_message(method: Method, topic: &str, command_seen: bool) -> String {
    let method = method.as_str();
    let fix = if topic != POLICY_ACTION.name() {
        "run an agent that publishes them, or use rnd / decomposed-rnd, which read states only"
    } else if command_seen {
        "commands arrive on robot/command; with an agent that does not publish its raw samples, set action_source:=command"
    } else {
        "no agent seems to be running; with one that publishes only robot/command, set action_source:=command"
    };
    format!(
        "{method} learns from actions, so no bonus goes out until each step's action arrives on {topic}; states have come for 5 s without one ({fix})"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use softmanip_msgs::{ActuatorCommand, RobotState};

    #[test]
    fn a_stalled_module_is_warned_about_once_naming_its_topic() {
        let mut stall = ActionStall::new(Method::E3b, Some(POLICY_ACTION.name()));
        assert_eq!(stall.warning(Duration::ZERO), None, "no state yet");
        stall.saw(&Incoming::Robot(RobotState::default()));
        stall.saw(&Incoming::Command(ActuatorCommand::default()));
        let warning = stall
            .warning(Duration::ZERO)
            .expect("states without actions");
        assert!(warning.contains("agent/policy_action"), "{warning}");
        assert!(warning.contains("action_source:=command"), "{warning}");
        assert_eq!(stall.warning(Duration::ZERO), None, "said once");
    }

    #[test]
    fn a_module_whose_actions_arrive_or_that_reads_none_is_not_warned_about() {
        let mut heard = ActionStall::new(Method::E3b, Some(ROBOT_COMMAND.name()));
        heard.saw(&Incoming::Robot(RobotState::default()));
        heard.saw(&Incoming::Command(ActuatorCommand::default()));
        assert_eq!(heard.warning(Duration::ZERO), None);
        let mut states_only = ActionStall::new(Method::Rnd, None);
        states_only.saw(&Incoming::Robot(RobotState::default()));
        assert_eq!(states_only.warning(Duration::ZERO), None);
    }

    #[test]
    fn bonus_messages_go_out_time_major_with_the_rollout_s_lambda() {
        let bonus = |step, total| StepBonus {
            step,
            ir: 0.5,
            io: 0.25,
            total,
        };
        let result = RolloutResult {
            bonuses: vec![vec![bonus(10, 1.0), bonus(11, 2.0)], vec![bonus(4, 3.0)]],
            lambda: (0.1, 0.9),
            mean_total: 2.0,
            losses: Vec::new(),
        };
        let order: Vec<(usize, u64, f64)> = result
            .messages(Time::default)
            .map(|(e, m)| {
                assert_eq!((m.lambda_robot, m.lambda_object), (0.1, 0.9));
                (e, m.step, m.total)
            })
            .collect();
        assert_eq!(order, [(0, 10, 1.0), (1, 4, 3.0), (0, 11, 2.0)]);
    }
}
