//! Open-loop periodic gaits and a search for the best one, to see whether a body can do its task.
//!
//! A [`Gait`] drives every actuator with its own sine of one shared period,
//! `a_i + b_i·sin(2π t/T + φ_i)`, clipped to the action bounds; with `b_i` near the bounds' width the
//! sine saturates into a square wave, with `b_i = 0` it is a constant. [`search`] runs a seeded
//! elitist (1+λ) evolution strategy over the gait's parameters: uniform random gaits first, then
//! Gaussian mutations of the best gait so far with a success-rule step size. Every candidate is one
//! full episode from `reset(Some(reset_seed))` scored by its total extrinsic reward, so the search
//! is deterministic for a seed. It also measures two baselines: doing nothing (action 1.0 on every
//! actuator: every driven side's goal length is then its rest length 0.1, the target an actuator
//! has before any action is set) and the best uniform constant action.

use std::f64::consts::PI;

use crate::Environment;
use softmanip_seeds::SplitMix64;

/// The action that leaves every actuator at its rest length: "doing nothing".
pub const REST_ACTION: f64 = 1.0;
/// Shortest and longest period the search tries, in environment steps.
pub const PERIOD_RANGE: (f64, f64) = (4.0, 120.0);
/// Uniform constant actions the constant baseline tries: 0.6, 0.7, ..., 1.6.
const CONSTANT_LEVELS: usize = 11;
/// Offspring per generation of the evolution strategy.
const LAMBDA: usize = 8;
/// Initial, smallest and largest mutation step, in units of each parameter's range.
const SIGMA_START: f64 = 0.25;
const SIGMA_MIN: f64 = 0.01;
const SIGMA_MAX: f64 = 0.5;

/// A periodic open-loop controller: actuator `i` targets
/// `offset[i] + amplitude[i]·sin(2π t/period + phase[i])` at step `t` (0 for the first step),
/// clipped to the action bounds.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gait {
    /// Period in environment steps (one step is 30 substeps of 1e-4 s).
    pub period: f64,
    pub offset: Vec<f64>,
    pub amplitude: Vec<f64>,
    /// Phases in radians, in [0, 2π).
    pub phase: Vec<f64>,
}

impl Gait {
    /// The same action on every one of `n` actuators, at every step.
    pub fn constant(n: usize, value: f64) -> Gait {
        Gait {
            period: PERIOD_RANGE.1,
            offset: vec![value; n],
            amplitude: vec![0.0; n],
            phase: vec![0.0; n],
        }
    }

    pub fn actuators(&self) -> usize {
        self.offset.len()
    }

    /// Writes the clipped action of step `t` into `out` (one entry per actuator).
    pub fn action_into(&self, t: usize, bounds: (f64, f64), out: &mut [f64]) {
        let angle = 2.0 * PI * t as f64 / self.period;
        for (i, o) in out.iter_mut().enumerate() {
            let raw = self.offset[i] + self.amplitude[i] * (angle + self.phase[i]).sin();
            *o = raw.clamp(bounds.0, bounds.1);
        }
    }

    /// The actions of the first `steps` steps.
    pub fn actions(&self, steps: usize, bounds: (f64, f64)) -> Vec<Vec<f64>> {
        (0..steps)
            .map(|t| {
                let mut a = vec![0.0; self.actuators()];
                self.action_into(t, bounds, &mut a);
                a
            })
            .collect()
    }

    /// The gait of a point of the unit cube: `z[0]` the period (log scale over [`PERIOD_RANGE`]),
    /// then per actuator offset (over the bounds), amplitude (0 to the bounds' width) and phase.
    fn decode(z: &[f64], bounds: (f64, f64)) -> Gait {
        let n = (z.len() - 1) / 3;
        let width = bounds.1 - bounds.0;
        let (t_min, t_max) = PERIOD_RANGE;
        Gait {
            period: t_min * (t_max / t_min).powf(z[0]),
            offset: (0..n).map(|i| bounds.0 + z[1 + 3 * i] * width).collect(),
            amplitude: (0..n).map(|i| z[2 + 3 * i] * width).collect(),
            phase: (0..n).map(|i| 2.0 * PI * z[3 + 3 * i]).collect(),
        }
    }
}

/// How one episode under a gait went.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Episode {
    /// Total extrinsic reward.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// Steps played (fewer than the episode length when it terminated).
    pub steps: usize,
    /// The task's success condition ended the episode.
    pub success: bool,
    /// The self-collision test ended the episode (the return carries the −3).
    pub unstable: bool,
}

/// Plays one episode of `gait` from `reset(Some(reset_seed))`, at most `max_steps` steps.
pub fn evaluate<E: Environment + ?Sized>(
    env: &mut E,
    gait: &Gait,
    reset_seed: u64,
    max_steps: usize,
) -> Episode {
    let bounds = env.action_bounds();
    let mut action = vec![0.0; env.action_dim()];
    env.reset(Some(reset_seed));
    let mut episode = Episode {
        episode_return: 0.0,
        steps: 0,
        success: false,
        unstable: false,
    };
    for t in 0..max_steps {
        gait.action_into(t, bounds, &mut action);
        let step = env
            .step(&action)
            .expect("a gait's action has one finite entry per actuator");
        episode.episode_return += step.reward;
        episode.steps += 1;
        episode.success |= step.info.success;
        episode.unstable |= step.info.unstable;
        if step.terminated || step.truncated {
            break;
        }
    }
    episode
}

/// What to search.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchConfig {
    /// Candidate gaits to evaluate (one episode each), besides the baselines.
    pub episodes: usize,
    /// Seed of the search's own random numbers.
    pub seed: u64,
    /// Seed given to every `reset` (decides Catcher's layout).
    pub reset_seed: u64,
    /// Episode length; `None`: the task's (`max_episode_steps`).
    pub max_steps: Option<usize>,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            episodes: 1000,
            seed: 0,
            reset_seed: 0,
            max_steps: None,
        }
    }
}

/// Where a search stands, after each episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Episodes played so far, baselines included.
    pub episodes: usize,
    /// Episodes the whole search plays.
    pub total: usize,
    /// Best candidate return so far (`None` before the first candidate).
    pub best: Option<f64>,
}

/// The outcome of a search.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SearchReport {
    /// Steps per episode (the task's episode length unless shortened).
    pub episode_steps: usize,
    /// Episodes played in all: the candidates plus the constant baselines.
    pub episodes: usize,
    /// Candidate gaits evaluated.
    pub candidates: usize,
    /// Doing nothing: [`REST_ACTION`] on every actuator for the whole episode.
    pub do_nothing: Episode,
    /// The best uniform constant action (0.6, 0.7, ..., 1.6 on every actuator) and its episode.
    pub best_constant_action: f64,
    pub best_constant: Episode,
    /// The first candidate's episode (a uniform random gait).
    pub first_candidate: Episode,
    /// The best gait found among the candidates and the constants, and its episode.
    pub best_gait: Gait,
    pub best: Episode,
    /// (episodes played, return) each time the best candidate return improved.
    pub improvements: Vec<(usize, f64)>,
}

/// Searches a periodic open-loop gait that maximises the episode return on `env`.
/// `progress` is called after every episode. Deterministic for `config`.
// The search loop in one piece (~125 lines): its random draws come in one fixed order, which is
// what keeps a search deterministic for its config.
pub fn search<E: Environment + ?Sized>(
    env: &mut E,
    config: &SearchConfig,
    mut progress: impl FnMut(&Progress),
) -> SearchReport {
    let n = env.action_dim();
    let bounds = env.action_bounds();
    let steps = config.max_steps.unwrap_or(env.max_episode_steps());
    let total = config.episodes + CONSTANT_LEVELS;
    let mut played = 0;
    let mut best_seen: Option<f64> = None;
    let mut tick = |played: &mut usize, best: Option<f64>| {
        *played += 1;
        progress(&Progress {
            episodes: *played,
            total,
            best,
        });
    };

    // Baselines: uniform constant actions; 1.0 (doing nothing) is one of them.
    let mut do_nothing = None;
    let mut best_constant: Option<(f64, Episode)> = None;
    for k in 0..CONSTANT_LEVELS {
        let value = bounds.0 + (bounds.1 - bounds.0) * k as f64 / (CONSTANT_LEVELS - 1) as f64;
        let episode = evaluate(env, &Gait::constant(n, value), config.reset_seed, steps);
        if (value - REST_ACTION).abs() < 1e-12 {
            do_nothing = Some(episode);
        }
        if best_constant.is_none_or(|(_, b)| episode.episode_return > b.episode_return) {
            best_constant = Some((value, episode));
        }
        tick(&mut played, best_seen);
    }
    let do_nothing = do_nothing.unwrap_or_else(|| {
        // Bounds whose grid misses 1.0: measure it on its own (not counted as a candidate).
        evaluate(
            env,
            &Gait::constant(n, REST_ACTION),
            config.reset_seed,
            steps,
        )
    });
    let (best_constant_action, best_constant) = best_constant.expect("at least one level");

    let mut rng = SplitMix64(config.seed);
    let dim = 1 + 3 * n;
    let random_phase = (config.episodes / 10).clamp(LAMBDA.min(config.episodes), 100);
    // The parent starts as the best constant (amplitude 0), so the search never ends below it.
    let mut parent: Vec<f64> = {
        let mut z = vec![0.5; dim];
        for i in 0..n {
            z[1 + 3 * i] = (best_constant_action - bounds.0) / (bounds.1 - bounds.0);
            z[2 + 3 * i] = 0.0;
        }
        z
    };
    let mut parent_return = best_constant.episode_return;
    let mut best_gait = Gait::constant(n, best_constant_action);
    let mut best = best_constant;
    let mut first_candidate = None;
    let mut improvements = Vec::new();
    let mut sigma = SIGMA_START;
    let mut candidate = 0;
    while candidate < config.episodes {
        let mutating = candidate >= random_phase;
        let generation = if mutating {
            LAMBDA.min(config.episodes - candidate)
        } else {
            random_phase - candidate
        };
        let mut successes = 0;
        let mut best_child: Option<(Vec<f64>, f64)> = None;
        for _ in 0..generation {
            let z: Vec<f64> = if mutating {
                mutate(&parent, sigma, &mut rng)
            } else {
                (0..dim).map(|_| rng.uniform()).collect()
            };
            let gait = Gait::decode(&z, bounds);
            let episode = evaluate(env, &gait, config.reset_seed, steps);
            candidate += 1;
            first_candidate.get_or_insert(episode);
            let r = episode.episode_return;
            successes += usize::from(r > parent_return);
            if best_seen.is_none_or(|b| r > b) {
                best_seen = Some(r);
                improvements.push((played + 1, r));
            }
            if r > best.episode_return {
                best = episode;
                best_gait = gait;
            }
            if best_child.as_ref().is_none_or(|(_, b)| r > *b) {
                best_child = Some((z, r));
            }
            tick(&mut played, best_seen);
        }
        // Elitist, accepting ties so that the search drifts across plateaus.
        if let Some((z, r)) = best_child.filter(|(_, r)| *r >= parent_return) {
            parent = z;
            parent_return = r;
        }
        if mutating {
            // The 1/5 success rule; a collapsed step is kicked back up around the parent.
            let rate = successes as f64 / generation as f64;
            sigma = (sigma * ((rate - 0.2) / 0.8).exp()).min(SIGMA_MAX);
            if sigma < SIGMA_MIN {
                sigma = SIGMA_START;
            }
        }
    }
    SearchReport {
        episode_steps: steps,
        episodes: played,
        candidates: candidate,
        do_nothing,
        best_constant_action,
        best_constant,
        first_candidate: first_candidate.unwrap_or(best_constant),
        best_gait,
        best,
        improvements,
    }
}

/// A Gaussian step of every coordinate: period, offsets and amplitudes reflected into [0, 1],
/// phases wrapped.
fn mutate(parent: &[f64], sigma: f64, rng: &mut SplitMix64) -> Vec<f64> {
    parent
        .iter()
        .enumerate()
        .map(|(k, &v)| {
            let x = v + sigma * rng.normal();
            if k > 0 && k % 3 == 0 {
                x.rem_euclid(1.0)
            } else {
                reflect(x)
            }
        })
        .collect()
}

fn reflect(mut x: f64) -> f64 {
    for _ in 0..4 {
        if x < 0.0 {
            x = -x;
        } else if x > 1.0 {
            x = 2.0 - x;
        } else {
            return x;
        }
    }
    x.clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::make;

    fn quick(seed: u64) -> SearchReport {
        let mut env = make("Pusher-v0", "pusher_bot").unwrap();
        let config = SearchConfig {
            episodes: 24,
            seed,
            reset_seed: 0,
            max_steps: Some(100),
        };
        search(&mut env, &config, |_| {})
    }

    #[test]
    fn search_is_deterministic_for_a_seed_and_improves_on_its_first_candidate() {
        let (a, b) = (quick(3), quick(3));
        assert_eq!(a, b, "same seed, same search");
        assert_eq!(a.candidates, 24);
        assert_eq!(a.episodes, 24 + CONSTANT_LEVELS);
        assert!(
            a.best.episode_return > a.first_candidate.episode_return,
            "best {} vs first candidate {}",
            a.best.episode_return,
            a.first_candidate.episode_return
        );
        assert!(a.best.episode_return >= a.best_constant.episode_return);
        assert!(a.best_constant.episode_return >= a.do_nothing.episode_return);
        // The reported gait replays to the reported return.
        let mut env = make("Pusher-v0", "pusher_bot").unwrap();
        let replay = evaluate(&mut env, &a.best_gait, 0, 100);
        assert_eq!(replay.episode_return, a.best.episode_return);
        assert_ne!(quick(4), a, "another seed searches elsewhere");
    }

    #[test]
    fn do_nothing_is_the_rest_action_and_gaits_stay_in_bounds() {
        let mut env = make("Lifter-v0", "lifter_bot").unwrap();
        let bounds = env.action_bounds();
        assert!(bounds.0 < REST_ACTION && REST_ACTION < bounds.1);
        let g = Gait {
            period: 10.0,
            offset: vec![1.5; env.action_dim()],
            amplitude: vec![1.0; env.action_dim()],
            phase: vec![0.0; env.action_dim()],
        };
        for a in g.actions(20, bounds).iter().flatten() {
            assert!((bounds.0..=bounds.1).contains(a));
        }
        // A constant gait is the constant action at every step.
        let still = Gait::constant(env.action_dim(), REST_ACTION);
        assert!(still.actions(5, bounds).iter().flatten().all(|&a| a == 1.0));
        let episode = evaluate(&mut env, &still, 0, 10);
        assert_eq!(episode.steps, 10);
        assert!(!episode.unstable);
    }
}
