//! Our side of the rllte cross-check: the seeded sequence both implementations see, and our
//! modules run over it (bonuses, running std, weights and minibatch orders per rollout).

use serde_json::{json, Value};
use softmanip_intrinsic::net::tensor_to_vec;
use softmanip_intrinsic::{
    Coefficient, Disagreement, E3b, IntrinsicReward, Ngu, PseudoCounts, Rollout, Transition,
    WeightedRnd,
};
use softmanip_seeds::Rng;

use super::{ACTION_DIM, N_ENVS, OBS_DIM, ROLLOUTS, SEED, STEPS, WARMUP_STEPS};

/// The seeded sequence both sides see: a random walk per environment, reset at episode ends.
/// Entry `(r * STEPS + t) * N_ENVS + e` of the flat arrays is environment e at step t of rollout r.
pub(super) struct Sequence {
    pub(super) obs: Vec<f32>,
    pub(super) actions: Vec<f32>,
    pub(super) rewards: Vec<f32>,
    pub(super) dones: Vec<bool>,
    /// The state each step reached (the final state when the episode ended there).
    pub(super) next_obs: Vec<f32>,
    /// The observation after the last step (SB3's `new_obs` when the last rollout ends).
    pub(super) final_obs: Vec<f32>,
    /// The warm-up: WARMUP_STEPS × N_ENVS transitions with random actions.
    pub(super) warmup_obs: Vec<f32>,
    pub(super) warmup_actions: Vec<f32>,
    pub(super) warmup_next_obs: Vec<f32>,
    pub(super) warmup_dones: Vec<bool>,
}

pub(super) struct Walk {
    pub(super) rng: Rng,
    pub(super) obs: Vec<Vec<f32>>,
    pub(super) remaining: Vec<usize>,
    /// Scheduled episode lengths per environment, used before random ones.
    pub(super) scheduled: Vec<Vec<usize>>,
}

impl Walk {
    fn new(seed: u64, scheduled: Vec<Vec<usize>>) -> Self {
        let mut rng = Rng::new(seed);
        let obs = (0..N_ENVS).map(|_| reset_obs(&mut rng)).collect();
        let mut walk = Walk {
            rng,
            obs,
            remaining: vec![0; N_ENVS],
            scheduled,
        };
        for e in 0..N_ENVS {
            walk.remaining[e] = walk.episode_length(e);
        }
        walk
    }

    fn episode_length(&mut self, e: usize) -> usize {
        if self.scheduled[e].is_empty() {
            20 + self.rng.below(51)
        } else {
            self.scheduled[e].remove(0)
        }
    }

    /// One vectorised step: (obs, action, reward, done, next_obs) rows appended.
    fn step(
        &mut self,
        obs: &mut Vec<f32>,
        actions: &mut Vec<f32>,
        rewards: &mut Vec<f32>,
        dones: &mut Vec<bool>,
        next_obs: &mut Vec<f32>,
    ) {
        for e in 0..N_ENVS {
            let a: Vec<f32> = (0..ACTION_DIM)
                .map(|_| 0.8 * self.rng.normal() as f32)
                .collect();
            let next: Vec<f32> = self.obs[e]
                .iter()
                .enumerate()
                .map(|(j, &x)| 0.92 * x + 0.25 * self.rng.normal() as f32 + 0.1 * a[j % ACTION_DIM])
                .collect();
            obs.extend_from_slice(&self.obs[e]);
            actions.extend_from_slice(&a);
            rewards.push(self.rng.normal() as f32);
            next_obs.extend_from_slice(&next);
            self.remaining[e] -= 1;
            let done = self.remaining[e] == 0;
            dones.push(done);
            if done {
                self.obs[e] = reset_obs(&mut self.rng);
                self.remaining[e] = self.episode_length(e);
            } else {
                self.obs[e] = next;
            }
        }
    }
}

pub(super) fn reset_obs(rng: &mut Rng) -> Vec<f32> {
    (0..OBS_DIM).map(|_| 0.5 * rng.normal() as f32).collect()
}

pub(super) fn sequence() -> Sequence {
    let (mut obs, mut actions, mut rewards, mut dones, mut next_obs) =
        (vec![], vec![], vec![], vec![], vec![]);
    // Environment 0's first episodes end exactly at rollout 0's last step (40 + 55 + 65 = 160).
    let mut walk = Walk::new(SEED, vec![vec![40, 55, 65], vec![]]);
    for _ in 0..ROLLOUTS * STEPS {
        walk.step(
            &mut obs,
            &mut actions,
            &mut rewards,
            &mut dones,
            &mut next_obs,
        );
    }
    let final_obs = walk.obs.concat();
    let (mut w_obs, mut w_actions, mut w_rewards, mut w_dones, mut w_next) =
        (vec![], vec![], vec![], vec![], vec![]);
    let mut warm = Walk::new(SEED + 1, vec![vec![], vec![]]);
    for _ in 0..WARMUP_STEPS {
        warm.step(
            &mut w_obs,
            &mut w_actions,
            &mut w_rewards,
            &mut w_dones,
            &mut w_next,
        );
    }
    assert!(
        dones[STEPS * N_ENVS - N_ENVS],
        "env 0 ends an episode at rollout 0's last step"
    );
    Sequence {
        obs,
        actions,
        rewards,
        dones,
        next_obs,
        final_obs,
        warmup_obs: w_obs,
        warmup_actions: w_actions,
        warmup_next_obs: w_next,
        warmup_dones: w_dones,
    }
}

pub(super) enum Module {
    /// Driven through its pub `raw()` + `scale()` (what its `compute` does), so the raw bonus is
    /// read directly.
    PseudoCounts(Box<PseudoCounts>),
    Other(Box<dyn IntrinsicReward>),
}

impl Module {
    fn build(kind: &str) -> Self {
        // The trainer's defaults (softmanip_run::Params), which must be rllte's.
        let p = softmanip_run::Params::default();
        let c = Coefficient::new(1.0, 0.0).unwrap();
        let (d, a, n) = (OBS_DIM, ACTION_DIM, N_ENVS);
        match kind {
            "pseudo-counts" => Module::PseudoCounts(Box::new(
                PseudoCounts::new(d, a, n, c, &p.intrinsic.pseudo_counts, SEED).unwrap(),
            )),
            "rnd" => Module::Other(Box::new(
                WeightedRnd::whole(d, c, &p.intrinsic.rnd, SEED).unwrap(),
            )),
            "e3b" => Module::Other(Box::new(
                E3b::new(d, a, n, c, &p.intrinsic.e3b, SEED).unwrap(),
            )),
            "disagreement" => Module::Other(Box::new(
                Disagreement::new(d, a, c, &p.intrinsic.disagreement, SEED).unwrap(),
            )),
            "ngu" => Module::Other(Box::new(
                Ngu::new(d, a, n, c, &p.intrinsic.ngu, SEED).unwrap(),
            )),
            _ => unreachable!("{kind}"),
        }
    }

    fn dyn_mut(&mut self) -> &mut dyn IntrinsicReward {
        match self {
            Module::PseudoCounts(m) => m.as_mut(),
            Module::Other(m) => m.as_mut(),
        }
    }
}

/// Our bonuses of one rollout: per part (name, raw, scaled, σ), and the total.
pub(super) struct OurRollout {
    pub(super) parts: Vec<(String, Vec<f64>, Vec<f64>, f64)>,
    pub(super) total: Vec<f64>,
}

pub(super) struct OurRun {
    pub(super) rollouts: Vec<OurRollout>,
    /// Tensors (name → shape, offset into the weight file) after each rollout's compute, and
    /// after the last update.
    pub(super) snapshots: Vec<Value>,
    /// Per rollout, the minibatch orders of the update(s), in the order rllte builds its loaders.
    pub(super) orders: Vec<Vec<Vec<usize>>>,
}

pub(super) fn sigma(scale: &Value) -> f64 {
    let var = scale["raw_stats"]["var"][0]
        .as_f64()
        .expect("BonusScale var");
    assert_eq!(
        scale["coefficient"],
        json!({"beta": 1.0, "kappa": 0.0}),
        "the cross-check runs at β = 1, κ = 0"
    );
    // BonusScale's std: √var, as rllte's TorchRunningMeanStd.std.
    var.sqrt()
}

pub(super) fn order_of(rng: &Value, len: usize) -> Vec<usize> {
    let mut rng: Rng = serde_json::from_value(rng.clone()).expect("an exported Rng");
    rng.permutation(len)
}

pub(super) fn to_f64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

pub(super) fn snapshot(module: &mut Module, blob: &mut Vec<f32>) -> Value {
    let mut tensors = Vec::new();
    let state = module.dyn_mut().export(&mut tensors).unwrap();
    let mut index = serde_json::Map::new();
    for (name, t) in &tensors {
        let values = tensor_to_vec(t).unwrap();
        index.insert(
            name.clone(),
            json!({"shape": t.size(), "offset": blob.len()}),
        );
        blob.extend_from_slice(&values);
    }
    json!({"index": index, "state": state})
}

// One sequence (~135 lines): warm-up, then per rollout watch, compute and update in the order the
// trainer calls them, recording what rllte is compared against at each point.
pub(super) fn run_ours(kind: &str, seq: &Sequence, blob: &mut Vec<f32>) -> OurRun {
    let mut module = Module::build(kind);
    let len = STEPS * N_ENVS;
    if module.dyn_mut().wants_warmup() {
        module
            .dyn_mut()
            .warmup(&Rollout {
                obs: &seq.warmup_obs,
                actions: &seq.warmup_actions,
                next_obs: &seq.warmup_next_obs,
                dones: &seq.warmup_dones,
                obs_dim: OBS_DIM,
                action_dim: ACTION_DIM,
                n_envs: N_ENVS,
                len: WARMUP_STEPS * N_ENVS,
            })
            .unwrap();
    }
    let (mut rollouts, mut snapshots, mut orders) = (vec![], vec![], vec![]);
    for r in 0..ROLLOUTS {
        let rows = r * len..(r + 1) * len;
        let obs = &seq.obs[rows.start * OBS_DIM..rows.end * OBS_DIM];
        let next_obs = &seq.next_obs[rows.start * OBS_DIM..rows.end * OBS_DIM];
        let actions = &seq.actions[rows.start * ACTION_DIM..rows.end * ACTION_DIM];
        let rewards = &seq.rewards[rows.clone()];
        let dones = &seq.dones[rows.clone()];
        // As the trainer does: watch after every vectorised step, compute, then update.
        for t in 0..STEPS {
            let (o, a) = (t * N_ENVS * OBS_DIM, t * N_ENVS * ACTION_DIM);
            module
                .dyn_mut()
                .watch(&Transition {
                    obs: &obs[o..o + N_ENVS * OBS_DIM],
                    actions: &actions[a..a + N_ENVS * ACTION_DIM],
                    rewards: &rewards[t * N_ENVS..(t + 1) * N_ENVS],
                    dones: &dones[t * N_ENVS..(t + 1) * N_ENVS],
                    next_obs: &next_obs[o..o + N_ENVS * OBS_DIM],
                })
                .unwrap();
        }
        let rollout = Rollout {
            obs,
            actions,
            next_obs,
            dones,
            obs_dim: OBS_DIM,
            action_dim: ACTION_DIM,
            n_envs: N_ENVS,
            len,
        };
        let (pc_raw, bonus) = match &mut module {
            Module::PseudoCounts(pc) => {
                let raw = pc.raw(&rollout).unwrap();
                let scaled = pc.scale(&raw).unwrap();
                (
                    Some(raw),
                    softmanip_intrinsic::Bonus::single(scaled).unwrap(),
                )
            }
            Module::Other(m) => (None, m.compute(&rollout).unwrap()),
        };
        // After compute and before update: the weights the bonuses were computed with (compute
        // trains nothing), the σ that scaled them and the RNG state the update will draw from.
        let snap = snapshot(&mut module, blob);
        let state = &snap["state"];
        let scaled_part = |name: &str| -> Vec<f64> {
            let part = bonus.parts.iter().find(|(n, _)| n == name);
            to_f64(&part.unwrap_or_else(|| panic!("no part {name}")).1)
        };
        let mut parts = Vec::new();
        let derived = |name: &str, scaled: Vec<f64>, s: f64| {
            let raw = scaled.iter().map(|x| x * s).collect();
            (name.to_string(), raw, scaled, s)
        };
        let order = match kind {
            "pseudo-counts" => {
                let s = sigma(&state["scale"]);
                parts.push((
                    "total".into(),
                    to_f64(&pc_raw.unwrap()),
                    to_f64(&bonus.total),
                    s,
                ));
                vec![order_of(&state["rng"], len)]
            }
            "rnd" => {
                let part = &state["parts"][0];
                parts.push(derived(
                    "total",
                    scaled_part("whole"),
                    sigma(&part["scale"]),
                ));
                vec![order_of(&part["rnd"]["rng"], len)]
            }
            "e3b" | "disagreement" => {
                parts.push(derived(
                    "total",
                    to_f64(&bonus.total),
                    sigma(&state["scale"]),
                ));
                vec![order_of(&state["rng"], len)]
            }
            "ngu" => {
                parts.push(derived(
                    "lifelong",
                    scaled_part("lifelong"),
                    sigma(&state["rnd_scale"]),
                ));
                parts.push(derived(
                    "episodic",
                    scaled_part("episodic"),
                    sigma(&state["episodic"]["scale"]),
                ));
                // rllte's NGU computes (and updates) its RND before its PseudoCounts.
                vec![
                    order_of(&state["rnd"]["rng"], len),
                    order_of(&state["episodic"]["rng"], len),
                ]
            }
            _ => unreachable!(),
        };
        rollouts.push(OurRollout {
            parts,
            total: to_f64(&bonus.total),
        });
        snapshots.push(snap["index"].clone());
        orders.push(order);
        module.dyn_mut().update(&rollout).unwrap();
    }
    snapshots.push(snapshot(&mut module, blob)["index"].clone());
    OurRun {
        rollouts,
        snapshots,
        orders,
    }
}
