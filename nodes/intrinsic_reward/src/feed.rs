//! The trainer's calls into an intrinsic-reward module, rebuilt from per-environment transitions
//! that arrive one environment at a time (from messages, over DDS): the observation warm-up's
//! rollout (in the trainer's round-robin order, each environment until the end of the episode in
//! progress after `obs_warmup_steps` steps), then every vectorised step for `watch`, then each
//! rollout of `n_steps` steps for `compute` and `update`. A module driven by a [`RolloutFeed`]
//! sees exactly what the in-process trainer would have given it, so a remote intrinsic-reward
//! node needs no method-specific code.

use std::collections::VecDeque;

/// One environment's transition: the state it acted on, the action in policy space, the
/// extrinsic reward, whether the episode ended, and the state it reached (the final state when
/// it ended).
#[derive(Debug, Clone, PartialEq)]
pub struct EnvTransition {
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: f32,
    pub done: bool,
    pub next_obs: Vec<f32>,
}

/// Transitions stored as a module's `Rollout` and `Transition` hold them: row-major, time-major
/// with environments interleaved.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rows {
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub dones: Vec<bool>,
    pub next_obs: Vec<f32>,
}

impl Rows {
    fn push(&mut self, t: &EnvTransition) {
        self.obs.extend_from_slice(&t.obs);
        self.actions.extend_from_slice(&t.action);
        self.rewards.push(t.reward);
        self.dones.push(t.done);
        self.next_obs.extend_from_slice(&t.next_obs);
    }

    pub fn len(&self) -> usize {
        self.dones.len()
    }

    pub fn is_empty(&self) -> bool {
        self.dones.is_empty()
    }
}

/// What the trainer would call next.
#[derive(Debug, Clone, PartialEq)]
pub enum FeedItem {
    /// `module.warmup` on these transitions (as one environment: `n_envs` = 1).
    Warmup(Rows),
    /// `module.watch` on one vectorised step (one row per environment).
    Step(Rows),
    /// `module.compute` then `module.update` on a rollout; `first_steps[e]` is the index, among
    /// environment e's transitions (warm-up included), of its first transition in the rollout.
    Rollout { rows: Rows, first_steps: Vec<u64> },
}

/// Turns per-environment transition streams into the trainer's module calls.
pub struct RolloutFeed {
    n_envs: usize,
    n_steps: usize,
    warmup_steps: usize,
    /// Warm-up transitions per environment, until its warm-up ended (`None` once emitted).
    warmup: Option<Vec<(Vec<EnvTransition>, bool)>>,
    queued: Vec<VecDeque<EnvTransition>>,
    /// Transitions pushed per environment (its next transition's index).
    pushed: Vec<u64>,
    /// Index of each environment's next training transition to be stepped.
    stepped: Vec<u64>,
    rollout: Rows,
    rollout_first: Vec<u64>,
    rollout_steps: usize,
}

impl RolloutFeed {
    /// `warmup_steps` = 0 when the module takes no warm-up (or the run has none).
    pub fn new(n_envs: usize, n_steps: usize, warmup_steps: usize) -> Self {
        RolloutFeed {
            n_envs,
            n_steps,
            warmup_steps,
            warmup: (warmup_steps > 0).then(|| vec![(Vec::new(), false); n_envs]),
            queued: vec![VecDeque::new(); n_envs],
            pushed: vec![0; n_envs],
            stepped: vec![0; n_envs],
            rollout: Rows::default(),
            rollout_first: vec![0; n_envs],
            rollout_steps: 0,
        }
    }

    /// The index of environment `env`'s next transition to push.
    pub fn next_index(&self, env: usize) -> u64 {
        self.pushed[env]
    }

    /// Adds environment `env`'s next transition (in its own step order).
    pub fn push(&mut self, env: usize, t: EnvTransition) {
        self.pushed[env] += 1;
        if let Some(warm) = &mut self.warmup {
            let (rows, ended) = &mut warm[env];
            if !*ended {
                // The trainer stops an environment's warm-up at the first episode end on or
                // after its `warmup_steps`-th step.
                *ended = t.done && rows.len() + 1 >= self.warmup_steps;
                rows.push(t);
                self.stepped[env] = self.pushed[env];
                return;
            }
        }
        self.queued[env].push_back(t);
    }

    /// The next call the trainer would make, once its transitions have all arrived.
    pub fn next_call(&mut self) -> Option<FeedItem> {
        if let Some(warm) = &self.warmup {
            if !warm.iter().all(|(_, ended)| *ended) {
                return None;
            }
            let warm = self.warmup.take()?;
            // Round r holds the r-th transition of every environment still warming up.
            let mut rows = Rows::default();
            let longest = warm.iter().map(|(t, _)| t.len()).max().unwrap_or(0);
            for r in 0..longest {
                for (transitions, _) in &warm {
                    if let Some(t) = transitions.get(r) {
                        rows.push(t);
                    }
                }
            }
            return Some(FeedItem::Warmup(rows));
        }
        if self.rollout_steps == self.n_steps {
            self.rollout_steps = 0;
            let rows = std::mem::take(&mut self.rollout);
            return Some(FeedItem::Rollout {
                rows,
                first_steps: self.rollout_first.clone(),
            });
        }
        if self.queued.iter().any(VecDeque::is_empty) {
            return None;
        }
        if self.rollout_steps == 0 {
            self.rollout_first = self.stepped.clone();
        }
        let mut step = Rows::default();
        for (e, queue) in self.queued.iter_mut().enumerate() {
            let t = queue.pop_front()?;
            step.push(&t);
            self.rollout.push(&t);
            self.stepped[e] += 1;
        }
        self.rollout_steps += 1;
        debug_assert_eq!(step.len(), self.n_envs);
        Some(FeedItem::Step(step))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(x: f32, done: bool) -> EnvTransition {
        EnvTransition {
            obs: vec![x],
            action: vec![-x],
            reward: x,
            done,
            next_obs: vec![x + 0.5],
        }
    }

    #[test]
    fn warm_up_runs_each_env_to_its_episode_end_in_round_robin_order() {
        // Warm-up of 2 steps: env 0 ends an episode at its 2nd step, env 1 only at its 3rd.
        let mut feed = RolloutFeed::new(2, 2, 2);
        feed.push(0, t(0.0, false));
        feed.push(0, t(1.0, true));
        feed.push(1, t(10.0, false));
        feed.push(1, t(11.0, false));
        assert_eq!(
            feed.next_call(),
            None,
            "env 1 is still in its warm-up episode"
        );
        feed.push(1, t(12.0, true));
        let Some(FeedItem::Warmup(rows)) = feed.next_call() else {
            panic!("no warm-up")
        };
        assert_eq!(rows.obs, [0.0, 10.0, 1.0, 11.0, 12.0]);
        // Training: one vectorised step per pair, a rollout every 2 steps.
        feed.push(0, t(2.0, false));
        assert_eq!(feed.next_call(), None);
        feed.push(1, t(13.0, false));
        let Some(FeedItem::Step(step)) = feed.next_call() else {
            panic!("no step")
        };
        assert_eq!(step.obs, [2.0, 13.0]);
        assert_eq!(step.actions, [-2.0, -13.0]);
        feed.push(0, t(3.0, true));
        feed.push(1, t(14.0, false));
        assert!(matches!(feed.next_call(), Some(FeedItem::Step(_))));
        let Some(FeedItem::Rollout { rows, first_steps }) = feed.next_call() else {
            panic!("no rollout")
        };
        assert_eq!(rows.obs, [2.0, 13.0, 3.0, 14.0]);
        assert_eq!(rows.dones, [false, false, true, false]);
        assert_eq!(first_steps, [2, 3], "indices among each env's transitions");
        assert_eq!(feed.next_call(), None);
    }

    #[test]
    fn without_warm_up_training_starts_at_the_first_transition() {
        let mut feed = RolloutFeed::new(1, 1, 0);
        feed.push(0, t(0.0, false));
        assert!(matches!(feed.next_call(), Some(FeedItem::Step(_))));
        assert!(matches!(
            feed.next_call(),
            Some(FeedItem::Rollout { ref first_steps, .. }) if first_steps == &[0]
        ));
    }
}
