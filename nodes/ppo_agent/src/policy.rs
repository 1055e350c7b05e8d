//! The actor-critic of SB3's `MlpPolicy` for a box action space: separate policy and value MLPs with
//! tanh, orthogonal initialisation with gains √2 (hidden), 0.01 (policy head) and 1 (value head), and
//! one of two Gaussian exploration schemes:
//! - the default: a free, state-independent log-std vector;
//! - gSDE (SB3's `use_sde=True`, Raffin et al. 2022): the noise is `z(s)ᵀ E`, linear in the policy's
//!   last hidden features z(s) (detached), with the matrix E ~ N(0, exp(log_std)²) drawn once per
//!   rollout per environment; so actions are N(μ(s), σ(s)²) with σⱼ(s)² = Σᵢ zᵢ(s)² exp(log_stdᵢⱼ)² + ε.

use anyhow::{ensure, Result};
use softmanip_intrinsic::net::{self, Activation, Mlp, TensorMap};
use softmanip_intrinsic::Rng;
use tch::{nn, Device, Kind, Tensor};

use crate::params::Params;

pub const LOG_2PI: f64 = 1.837_877_066_409_345_5;
/// SB3's `StateDependentNoiseDistribution.epsilon`, added to σ² so it never reaches 0.
pub const SDE_EPSILON: f64 = 1e-6;

#[derive(Debug)]
pub struct ActorCritic {
    store: nn::VarStore,
    policy: Mlp,
    value: Mlp,
    /// `[A]` for the plain Gaussian, `[features, A]` for gSDE.
    log_std: Tensor,
    sde: bool,
    pub obs_dim: usize,
    pub action_dim: usize,
}

impl ActorCritic {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        params: &Params,
        sde: bool,
        rng: &mut Rng,
    ) -> Result<Self> {
        ensure!(
            obs_dim > 0 && action_dim > 0,
            "observation and action sizes must be positive"
        );
        let store = nn::VarStore::new(Device::Cpu);
        let root = store.root();
        let hidden_gain = 2f64.sqrt();
        let mut policy_sizes = vec![obs_dim];
        policy_sizes.extend(&params.policy_hidden);
        policy_sizes.push(action_dim);
        let mut value_sizes = vec![obs_dim];
        value_sizes.extend(&params.value_hidden);
        value_sizes.push(1);
        let policy = Mlp::new(
            &(&root / "policy"),
            &policy_sizes,
            Activation::Tanh,
            hidden_gain,
            0.01,
            rng,
        )?;
        let value = Mlp::new(
            &(&root / "value"),
            &value_sizes,
            Activation::Tanh,
            hidden_gain,
            1.0,
            rng,
        )?;
        let shape = if sde {
            let features = *params.policy_hidden.last().unwrap_or(&obs_dim);
            vec![features as i64, action_dim as i64]
        } else {
            vec![action_dim as i64]
        };
        let log_std = root.var("log_std", &shape, nn::Init::Const(params.log_std_init));
        Ok(ActorCritic {
            store,
            policy,
            value,
            log_std,
            sde,
            obs_dim,
            action_dim,
        })
    }

    /// Whether exploration is gSDE.
    pub fn sde(&self) -> bool {
        self.sde
    }

    /// Mean action `[B, A]` of observations `[B, D]`.
    pub fn action_mean(&self, obs: &Tensor) -> Tensor {
        self.policy.forward(obs)
    }

    /// Mean action `[B, A]` and the policy's last hidden features `[B, F]`.
    pub fn mean_and_features(&self, obs: &Tensor) -> (Tensor, Tensor) {
        self.policy.forward_with_features(obs)
    }

    /// State value `[B]`.
    pub fn value(&self, obs: &Tensor) -> Tensor {
        self.value.forward(obs).squeeze_dim(1)
    }

    pub fn log_std(&self) -> &Tensor {
        &self.log_std
    }

    /// σ of the action distribution: `[A]` (plain) or `[B, A]` from features `[B, F]` (gSDE).
    pub fn action_std(&self, features: &Tensor) -> Tensor {
        if self.sde {
            sde_std(&features.detach(), &self.log_std)
        } else {
            self.log_std.exp()
        }
    }

    /// Log-density `[B]` of `actions` and entropy (`[B]` for gSDE, a scalar otherwise) under the
    /// current policy at `obs`: what the PPO loss needs.
    pub fn evaluate(&self, obs: &Tensor, actions: &Tensor) -> (Tensor, Tensor) {
        let (mean, features) = self.mean_and_features(obs);
        if self.sde {
            let std = self.action_std(&features);
            let log_std = std.log();
            (
                gaussian_log_prob(&mean, &log_std, actions),
                gaussian_entropy(&log_std),
            )
        } else {
            (
                gaussian_log_prob(&mean, &self.log_std, actions),
                gaussian_entropy(&self.log_std),
            )
        }
    }

    /// Draws gSDE's exploration matrices, one `[F, A]` row-major matrix per environment, with
    /// entries N(0, exp(log_std)²).
    pub fn sample_exploration(&self, n_envs: usize, rng: &mut Rng) -> Result<Vec<Vec<f32>>> {
        let std = net::tensor_to_vec(&self.log_std.exp())?;
        Ok((0..n_envs)
            .map(|_| std.iter().map(|s| s * rng.normal() as f32).collect())
            .collect())
    }

    pub fn variables(&self) -> TensorMap {
        net::named_variables(&self.store)
    }

    pub fn is_finite(&self) -> bool {
        net::all_finite(&self.variables())
    }
}

/// gSDE's σ `[B, A]` = sqrt(z² · exp(log_std)² + ε) for features z `[B, F]`, log_std `[F, A]`.
pub fn sde_std(features: &Tensor, log_std: &Tensor) -> Tensor {
    (features
        .pow_tensor_scalar(2)
        .matmul(&log_std.exp().pow_tensor_scalar(2))
        + SDE_EPSILON)
        .sqrt()
}

/// Log-density `[B]` of `actions` under N(mean, exp(log_std)²), summed over action entries;
/// `log_std` is `[A]` or `[B, A]`.
pub fn gaussian_log_prob(mean: &Tensor, log_std: &Tensor, actions: &Tensor) -> Tensor {
    let z = (actions - mean) / log_std.exp();
    let per_entry = z.pow_tensor_scalar(2) * -0.5 - log_std - 0.5 * LOG_2PI;
    per_entry.sum_dim_intlist([-1i64].as_slice(), false, Kind::Float)
}

/// Entropy of N(·, exp(log_std)²) summed over action entries: a scalar for `[A]`, `[B]` for `[B, A]`.
pub fn gaussian_entropy(log_std: &Tensor) -> Tensor {
    (log_std + 0.5 * (1.0 + LOG_2PI)).sum_dim_intlist([-1i64].as_slice(), false, Kind::Float)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_prob_and_entropy_match_the_gaussian_formulas() {
        let log_std = Tensor::from_slice(&[0.0f32, 0.5f32.ln()]);
        let mean = Tensor::from_slice(&[1.0f32, -1.0]).view([1, 2]);
        let actions = Tensor::from_slice(&[2.0f32, -1.5]).view([1, 2]);
        let got = gaussian_log_prob(&mean, &log_std, &actions).double_value(&[0]);
        // N(2; 1, 1): -0.5 - 0.5 ln 2π;  N(-1.5; -1, 0.5²): -0.5·1 - ln 0.5 - 0.5 ln 2π.
        let want = (-0.5 - 0.5 * LOG_2PI) + (-0.5 - 0.5f64.ln() - 0.5 * LOG_2PI);
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");

        let params = Params::default();
        let ac = ActorCritic::new(3, 2, &params, false, &mut Rng::new(0)).unwrap();
        let obs = Tensor::ones([1, 3], (Kind::Float, Device::Cpu));
        let (_, entropy) = ac.evaluate(&obs, &Tensor::zeros([1, 2], (Kind::Float, Device::Cpu)));
        assert!((entropy.double_value(&[]) - 2.0 * 0.5 * (1.0 + LOG_2PI)).abs() < 1e-6);
    }

    #[test]
    fn initial_policy_is_near_zero_mean_and_unit_std() {
        let params = Params::default();
        let ac = ActorCritic::new(8, 4, &params, false, &mut Rng::new(1)).unwrap();
        let obs = Tensor::ones([5, 8], (Kind::Float, Device::Cpu));
        let mean = ac.action_mean(&obs);
        assert_eq!(mean.size(), [5, 4]);
        // Head gain 0.01 keeps the initial mean actions small.
        assert!(mean.abs().max().double_value(&[]) < 0.1);
        assert_eq!(ac.value(&obs).size(), [5]);
        assert_eq!(net::tensor_to_vec(ac.log_std()).unwrap(), vec![0.0; 4]);
        let names: Vec<String> = ac.variables().into_keys().collect();
        assert!(
            names.contains(&"policy.layer2.weight".to_string())
                && names.contains(&"log_std".to_string())
        );
    }

    #[test]
    fn gsde_log_prob_equals_a_numerically_evaluated_gaussian() {
        let params = Params {
            log_std_init: -0.5,
            ..Params::default()
        };
        let mut rng = Rng::new(4);
        let ac = ActorCritic::new(3, 2, &params, true, &mut rng).unwrap();
        assert_eq!(ac.log_std().size(), [64, 2]);
        let obs = Tensor::from_slice(&[0.3f32, -0.7, 1.1, 0.0, 0.5, -0.2]).view([2, 3]);
        let (mean, features) = ac.mean_and_features(&obs);
        let matrix = &ac.sample_exploration(1, &mut rng).unwrap()[0];
        let z = net::tensor_to_vec(&features).unwrap();
        let mu = net::tensor_to_vec(&mean).unwrap();
        let std_entries: Vec<f64> = net::tensor_to_vec(&ac.log_std().exp())
            .unwrap()
            .iter()
            .map(|&s| s as f64)
            .collect();
        // Actions drawn the gSDE way: mean + zᵀE.
        let mut actions = vec![0f32; 4];
        for b in 0..2 {
            for j in 0..2 {
                let noise: f32 = (0..64).map(|i| z[b * 64 + i] * matrix[i * 2 + j]).sum();
                actions[b * 2 + j] = mu[b * 2 + j] + noise;
            }
        }
        let (log_prob, entropy) = ac.evaluate(&obs, &Tensor::from_slice(&actions).view([2, 2]));
        for b in 0..2 {
            let mut want = 0.0f64;
            let mut want_entropy = 0.0f64;
            for j in 0..2 {
                let var: f64 = (0..64)
                    .map(|i| (z[b * 64 + i] as f64).powi(2) * std_entries[i * 2 + j].powi(2))
                    .sum::<f64>()
                    + SDE_EPSILON;
                let x = (actions[b * 2 + j] - mu[b * 2 + j]) as f64;
                // Density evaluated directly, then its log.
                let density =
                    (-x * x / (2.0 * var)).exp() / (2.0 * std::f64::consts::PI * var).sqrt();
                want += density.ln();
                want_entropy += 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * var).ln();
            }
            let got = log_prob.double_value(&[b as i64]);
            assert!((got - want).abs() < 1e-4, "{got} vs {want}");
            assert!((entropy.double_value(&[b as i64]) - want_entropy).abs() < 1e-4);
        }
    }
}
