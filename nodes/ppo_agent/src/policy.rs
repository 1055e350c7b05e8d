//! The actor-critic of SB3's `MlpPolicy` for a box action space: separate policy and value MLPs with
//! tanh, a Gaussian policy whose log-std is a free, state-independent parameter vector, orthogonal
//! initialisation with gains √2 (hidden), 0.01 (policy head) and 1 (value head).

use anyhow::{ensure, Result};
use softmanip_intrinsic::net::{self, Activation, Mlp, TensorMap};
use softmanip_intrinsic::Rng;
use tch::{nn, Device, Kind, Tensor};

use crate::params::Params;

pub const LOG_2PI: f64 = 1.837_877_066_409_345_5;

#[derive(Debug)]
pub struct ActorCritic {
    store: nn::VarStore,
    policy: Mlp,
    value: Mlp,
    log_std: Tensor,
    pub obs_dim: usize,
    pub action_dim: usize,
}

impl ActorCritic {
    pub fn new(obs_dim: usize, action_dim: usize, params: &Params, rng: &mut Rng) -> Result<Self> {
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
        let log_std = root.var(
            "log_std",
            &[action_dim as i64],
            nn::Init::Const(params.log_std_init),
        );
        Ok(ActorCritic {
            store,
            policy,
            value,
            log_std,
            obs_dim,
            action_dim,
        })
    }

    /// Mean action `[B, A]` of observations `[B, D]`.
    pub fn action_mean(&self, obs: &Tensor) -> Tensor {
        self.policy.forward(obs)
    }

    /// State value `[B]`.
    pub fn value(&self, obs: &Tensor) -> Tensor {
        self.value.forward(obs).squeeze_dim(1)
    }

    pub fn log_std(&self) -> &Tensor {
        &self.log_std
    }

    /// Log-density `[B]` of `actions` under N(mean, exp(log_std)²), summed over action entries.
    pub fn log_prob(&self, mean: &Tensor, actions: &Tensor) -> Tensor {
        gaussian_log_prob(mean, &self.log_std, actions)
    }

    /// Entropy of the (state-independent) policy distribution, the same for every state.
    pub fn entropy(&self) -> Tensor {
        (&self.log_std + 0.5 * (1.0 + LOG_2PI)).sum(Kind::Float)
    }

    pub fn variables(&self) -> TensorMap {
        net::named_variables(&self.store)
    }

    pub fn is_finite(&self) -> bool {
        net::all_finite(&self.variables())
    }
}

pub fn gaussian_log_prob(mean: &Tensor, log_std: &Tensor, actions: &Tensor) -> Tensor {
    let z = (actions - mean) / log_std.exp();
    (z.pow_tensor_scalar(2) * -0.5 - log_std - 0.5 * LOG_2PI).sum_dim_intlist(
        [1i64].as_slice(),
        false,
        Kind::Float,
    )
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
        let ac = ActorCritic::new(3, 2, &params, &mut Rng::new(0)).unwrap();
        let entropy = ac.entropy().double_value(&[]);
        assert!((entropy - 2.0 * 0.5 * (1.0 + LOG_2PI)).abs() < 1e-6);
    }

    #[test]
    fn initial_policy_is_near_zero_mean_and_unit_std() {
        let params = Params::default();
        let ac = ActorCritic::new(8, 4, &params, &mut Rng::new(1)).unwrap();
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
}
