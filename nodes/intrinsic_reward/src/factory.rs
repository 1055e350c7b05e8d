//! The one place a method's name becomes a module: [`IntrinsicParams`] (every setting of the
//! bonus, which the run's hyper-parameters flatten in) and [`build_module`], used alike by the
//! in-process trainer and the intrinsic-reward node, so both compute the same bonuses.

use anyhow::{ensure, Result};
use serde::{Deserialize, Serialize};

use crate::{
    Coefficient, Disagreement, DisagreementConfig, E3b, E3bConfig, IntrinsicReward, Ngu, NguConfig,
    PseudoCounts, PseudoCountsConfig, RndConfig, WeightedRnd,
};

/// The six methods of the paper's Table I that add an intrinsic reward.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IntrinsicMethod {
    Rnd,
    DecomposedRnd,
    E3b,
    PseudoCounts,
    Disagreement,
    Ngu,
}

/// Every setting of the intrinsic bonus. The run's hyper-parameters (`softmanip_run::Params`)
/// hold it flattened, so a parameter file names these keys at its top level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IntrinsicParams {
    /// Scale β of the intrinsic bonus (RLeXplore's default 1.0). Every module divides its raw bonus
    /// by the running std of raw bonuses, so at β = 1 the bonus is of order 1 per step.
    pub beta: f64,
    /// Decay κ of the bonus weight: step t of rollout k gets β·(1 − κ)^k (RLeXplore's default 0).
    pub kappa: f64,
    /// Random-action steps per environment that warm up the observation statistics of modules that
    /// normalise observations (RND, decomposed RND, disagreement, NGU) before training; RLeXplore
    /// uses 20 × 128 = 2560. They are not training steps; their seeds derive from the run's.
    pub obs_warmup_steps: usize,
    /// Weight λr of the robot-state RND bonus in decomposed RND (paper eq. (3)).
    pub lambda_robot: f64,
    /// Weight λo of the object-state RND bonus in decomposed RND.
    pub lambda_object: f64,
    /// RND network and predictor-training settings (used by both `rnd` and `decomposed-rnd`).
    pub rnd: RndConfig,
    /// E3B's encoder and covariance settings (`e3b`).
    pub e3b: E3bConfig,
    /// Pseudo-counts' encoder and kernel settings (`pseudo-counts`).
    pub pseudo_counts: PseudoCountsConfig,
    /// Disagreement's ensemble settings (`disagreement`).
    pub disagreement: DisagreementConfig,
    /// NGU's lifelong RND and episodic pseudo-counts (`ngu`).
    pub ngu: NguConfig,
}

impl Default for IntrinsicParams {
    fn default() -> Self {
        IntrinsicParams {
            beta: 1.0,
            kappa: 0.0,
            obs_warmup_steps: 2560,
            lambda_robot: 0.1,
            lambda_object: 0.9,
            rnd: RndConfig::default(),
            e3b: E3bConfig::default(),
            pseudo_counts: PseudoCountsConfig::default(),
            disagreement: DisagreementConfig::default(),
            ngu: NguConfig::default(),
        }
    }
}

impl IntrinsicParams {
    /// Checks every field against a range that keeps the numbers representable.
    pub fn validate(&self) -> Result<()> {
        let bounded = [
            ("beta", self.beta, 1e6),
            ("lambda_robot", self.lambda_robot, 1.0),
            ("lambda_object", self.lambda_object, 1.0),
        ];
        for (name, v, max) in bounded {
            ensure!(
                v.is_finite() && (0.0..=max).contains(&v),
                "{name} must lie in [0, {max}], got {v}"
            );
        }
        ensure!(
            (0.0..1.0).contains(&self.kappa),
            "kappa must lie in [0, 1), got {}",
            self.kappa
        );
        ensure!(
            self.obs_warmup_steps <= 10_000_000,
            "obs_warmup_steps must be at most 10000000, got {}",
            self.obs_warmup_steps
        );
        self.rnd.validate()?;
        self.e3b.validate()?;
        self.pseudo_counts.validate()?;
        self.disagreement.validate()?;
        self.ngu.validate()
    }
}

/// What a module is built for: the observation's size and its robot and object parts, the
/// action's size and the number of environments stepped together.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModuleShape {
    pub obs_dim: usize,
    pub robot_indices: Vec<usize>,
    pub object_indices: Vec<usize>,
    pub action_dim: usize,
    pub n_envs: usize,
}

/// The module of `method`, seeded with `seed` (a run derives it as its stream 1, see
/// `softmanip_seeds`).
pub fn build_module(
    method: IntrinsicMethod,
    p: &IntrinsicParams,
    shape: &ModuleShape,
    seed: u64,
) -> Result<Box<dyn IntrinsicReward>> {
    let coefficient = Coefficient::new(p.beta, p.kappa)?;
    let (obs_dim, action_dim, n_envs) = (shape.obs_dim, shape.action_dim, shape.n_envs);
    Ok(match method {
        IntrinsicMethod::Rnd => Box::new(WeightedRnd::whole(obs_dim, coefficient, &p.rnd, seed)?),
        IntrinsicMethod::DecomposedRnd => Box::new(WeightedRnd::decomposed(
            (shape.robot_indices.clone(), p.lambda_robot),
            (shape.object_indices.clone(), p.lambda_object),
            coefficient,
            &p.rnd,
            seed,
        )?),
        IntrinsicMethod::E3b => Box::new(E3b::new(
            obs_dim,
            action_dim,
            n_envs,
            coefficient,
            &p.e3b,
            seed,
        )?),
        IntrinsicMethod::PseudoCounts => Box::new(PseudoCounts::new(
            obs_dim,
            action_dim,
            n_envs,
            coefficient,
            &p.pseudo_counts,
            seed,
        )?),
        IntrinsicMethod::Disagreement => Box::new(Disagreement::new(
            obs_dim,
            action_dim,
            coefficient,
            &p.disagreement,
            seed,
        )?),
        IntrinsicMethod::Ngu => Box::new(Ngu::new(
            obs_dim,
            action_dim,
            n_envs,
            coefficient,
            &p.ngu,
            seed,
        )?),
    })
}
