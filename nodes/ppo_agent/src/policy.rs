//! The actor-critic of SB3's `MlpPolicy` for a box action space: separate policy and value MLPs with
//! tanh, orthogonal initialisation with gains √2 (hidden), 0.01 (policy head) and 1 (value head), and
//! one of two Gaussian exploration schemes:
//! - the default: a free, state-independent log-std vector;
//! - gSDE (SB3's `use_sde=True`, Raffin et al. 2022): the noise is `z(s)ᵀ E`, linear in the policy's
//!   last hidden features z(s) (detached), with the matrix E ~ N(0, exp(log_std)²) drawn once per
//!   rollout per environment; so actions are N(μ(s), σ(s)²) with σⱼ(s)² = Σᵢ zᵢ(s)² exp(log_stdᵢⱼ)² + ε.
//!
//! All parameters live in one flat f32 buffer and the forward and backward passes are plain Rust
//! ([`crate::mlp`]); libtorch only carries the weights in and out of checkpoints, under the same
//! names and shapes as a `tch::nn::VarStore` of this network would use.

use anyhow::{anyhow, ensure, Result};
use softmanip_intrinsic::net::{self, TensorMap};
use softmanip_seeds::Rng;
use tch::Tensor;

use crate::mlp::{self, Activations, Dense, FlatAdam};
use softmanip_run::Params;

pub const LOG_2PI: f64 = 1.837_877_066_409_345_5;
/// SB3's `StateDependentNoiseDistribution.epsilon`, added to σ² so it never reaches 0.
pub const SDE_EPSILON: f64 = 1e-6;

/// One named tensor of the flat parameter buffer.
#[derive(Debug, Clone)]
struct Slot {
    name: String,
    offset: usize,
    shape: Vec<i64>,
}

impl Slot {
    fn len(&self) -> usize {
        self.shape.iter().product::<i64>() as usize
    }
}

#[derive(Debug, Clone)]
pub struct ActorCritic {
    params: Vec<f32>,
    slots: Vec<Slot>,
    policy: Vec<Dense>,
    value: Vec<Dense>,
    /// Offset of log_std: `[A]` for the plain Gaussian, `[features, A]` row-major for gSDE.
    log_std: usize,
    log_std_len: usize,
    features: usize,
    sde: bool,
    pub obs_dim: usize,
    pub action_dim: usize,
}

/// A forward pass over a minibatch with what its backward pass needs.
#[derive(Debug)]
pub struct Evaluation {
    pub batch: usize,
    /// Log-density `[B]` of the actions.
    pub log_prob: Vec<f32>,
    /// Entropy: one value (plain Gaussian) or `[B]` (gSDE).
    pub entropy: Vec<f32>,
    /// State values `[B]`.
    pub values: Vec<f32>,
    policy: Activations,
    value: Activations,
    /// (a − μ)/σ, `[B, A]`.
    standardised: Vec<f32>,
    /// σ: `[A]` (plain) or `[B, A]` (gSDE).
    sigma: Vec<f32>,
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
        ensure!(
            params
                .policy_hidden
                .iter()
                .chain(&params.value_hidden)
                .all(|&h| h > 0),
            "hidden layer sizes must be positive, got policy {:?}, value {:?}",
            params.policy_hidden,
            params.value_hidden
        );
        let mut model = ActorCritic {
            params: Vec::new(),
            slots: Vec::new(),
            policy: Vec::new(),
            value: Vec::new(),
            log_std: 0,
            log_std_len: 0,
            features: *params.policy_hidden.last().unwrap_or(&obs_dim),
            sde,
            obs_dim,
            action_dim,
        };
        let hidden_gain = 2f64.sqrt();
        let mut policy_sizes = vec![obs_dim];
        policy_sizes.extend(&params.policy_hidden);
        policy_sizes.push(action_dim);
        let mut value_sizes = vec![obs_dim];
        value_sizes.extend(&params.value_hidden);
        value_sizes.push(1);
        // Drawn in the order a VarStore-built network drew them: policy layers, then value layers.
        model.policy = model.add_mlp("policy", &policy_sizes, hidden_gain, 0.01, rng)?;
        model.value = model.add_mlp("value", &value_sizes, hidden_gain, 1.0, rng)?;
        let shape = if sde {
            vec![model.features as i64, action_dim as i64]
        } else {
            vec![action_dim as i64]
        };
        model.log_std = model.add_slot("log_std", shape);
        model.log_std_len = model.params.len() - model.log_std;
        model.params[model.log_std..].fill(params.log_std_init as f32);
        Ok(model)
    }

    fn add_slot(&mut self, name: &str, shape: Vec<i64>) -> usize {
        let offset = self.params.len();
        let slot = Slot {
            name: name.to_owned(),
            offset,
            shape,
        };
        self.params.resize(offset + slot.len(), 0.0);
        self.slots.push(slot);
        offset
    }

    fn add_mlp(
        &mut self,
        prefix: &str,
        sizes: &[usize],
        hidden_gain: f64,
        output_gain: f64,
        rng: &mut Rng,
    ) -> Result<Vec<Dense>> {
        let mut layers = Vec::with_capacity(sizes.len() - 1);
        for (i, pair) in sizes.windows(2).enumerate() {
            let (inputs, outputs) = (pair[0], pair[1]);
            let gain = if i + 2 == sizes.len() {
                output_gain
            } else {
                hidden_gain
            };
            let weight = self.add_slot(
                &format!("{prefix}.layer{i}.weight"),
                vec![outputs as i64, inputs as i64],
            );
            let bias = self.add_slot(&format!("{prefix}.layer{i}.bias"), vec![outputs as i64]);
            let init = net::tensor_to_vec(&net::orthogonal(outputs, inputs, gain, rng))?;
            self.params[weight..weight + outputs * inputs].copy_from_slice(&init);
            layers.push(Dense {
                weight,
                bias,
                inputs,
                outputs,
            });
        }
        Ok(layers)
    }

    /// Whether exploration is gSDE.
    pub fn sde(&self) -> bool {
        self.sde
    }

    /// Every parameter, in one buffer; gradients are laid out the same way.
    pub fn parameters(&self) -> &[f32] {
        &self.params
    }

    pub fn parameter_count(&self) -> usize {
        self.params.len()
    }

    /// One Adam step of the parameters along `grad`.
    pub fn apply(&mut self, adam: &mut FlatAdam, grad: &[f32]) {
        adam.step(&mut self.params, grad);
    }

    pub fn log_std(&self) -> &[f32] {
        &self.params[self.log_std..self.log_std + self.log_std_len]
    }

    /// Mean actions `[B, A]` of observations `[B, D]`.
    pub fn action_mean(&self, obs: &[f32], batch: usize) -> Vec<f32> {
        self.policy_pass(obs, batch)
            .layers
            .pop()
            .expect("an output")
    }

    /// The policy network's forward pass: mean actions (`output()`) and gSDE's features
    /// (`last_hidden()`).
    pub fn policy_pass(&self, obs: &[f32], batch: usize) -> Activations {
        mlp::forward(&self.params, &self.policy, obs, batch)
    }

    /// State values `[B]`.
    pub fn value(&self, obs: &[f32], batch: usize) -> Vec<f32> {
        mlp::forward(&self.params, &self.value, obs, batch)
            .layers
            .pop()
            .expect("an output")
    }

    /// gSDE's σ `[B, A]` = sqrt(z² · exp(log_std)² + ε) for features z `[B, F]`.
    pub fn sde_std(&self, features: &[f32], batch: usize) -> Vec<f32> {
        let (f, a) = (self.features, self.action_dim);
        let var: Vec<f32> = self.log_std().iter().map(|l| (l.exp()).powi(2)).collect();
        let mut sigma = vec![0f32; batch * a];
        for b in 0..batch {
            let z = &features[b * f..(b + 1) * f];
            for j in 0..a {
                let s: f32 = (0..f).map(|i| z[i] * z[i] * var[i * a + j]).sum();
                sigma[b * a + j] = (s + SDE_EPSILON as f32).sqrt();
            }
        }
        sigma
    }

    /// Log-densities, entropy and values for `actions` at `obs` under the current parameters, with
    /// the activations [`ActorCritic::backward`] needs.
    pub fn evaluate(&self, obs: &[f32], actions: &[f32], batch: usize) -> Evaluation {
        let a = self.action_dim;
        let policy = self.policy_pass(obs, batch);
        let value = mlp::forward(&self.params, &self.value, obs, batch);
        let sigma = if self.sde {
            self.sde_std(policy.last_hidden(), batch)
        } else {
            self.log_std().iter().map(|l| l.exp()).collect()
        };
        let log_sigma: Vec<f32> = if self.sde {
            sigma.iter().map(|s| s.ln()).collect()
        } else {
            self.log_std().to_vec()
        };
        let per_sample = |b: usize, j: usize| if self.sde { b * a + j } else { j };
        let mean = policy.output();
        let mut standardised = vec![0f32; batch * a];
        let mut log_prob = vec![0f32; batch];
        for b in 0..batch {
            let mut sum = 0f32;
            for j in 0..a {
                let k = b * a + j;
                let u = (actions[k] - mean[k]) / sigma[per_sample(b, j)];
                standardised[k] = u;
                sum += -0.5 * u * u - log_sigma[per_sample(b, j)] - 0.5 * LOG_2PI as f32;
            }
            log_prob[b] = sum;
        }
        let entropy_of = |row: &[f32]| row.iter().map(|l| l + 0.5 * (1.0 + LOG_2PI as f32)).sum();
        let entropy = if self.sde {
            log_sigma.chunks_exact(a).map(entropy_of).collect()
        } else {
            vec![entropy_of(&log_sigma)]
        };
        Evaluation {
            batch,
            log_prob,
            entropy,
            values: value.output().to_vec(),
            policy,
            value,
            standardised,
            sigma,
        }
    }

    /// Adds to `grad` the gradient of a loss whose derivatives with respect to the evaluation's
    /// log-densities, entropy (one value or `[B]`, as evaluated) and values are given. As in SB3,
    /// gSDE's σ does not pass gradients into the policy's features.
    pub fn backward(
        &self,
        ev: &Evaluation,
        d_log_prob: &[f32],
        d_entropy: &[f32],
        d_value: &[f32],
        grad: &mut [f32],
    ) {
        let (batch, a) = (ev.batch, self.action_dim);
        let mut d_mean = vec![0f32; batch * a];
        // dL/d log σ, per sample for gSDE, summed over the batch otherwise.
        let mut d_log_sigma = vec![0f32; if self.sde { batch * a } else { a }];
        for b in 0..batch {
            for j in 0..a {
                let k = b * a + j;
                let s = if self.sde { k } else { j };
                let u = ev.standardised[k];
                d_mean[k] = d_log_prob[b] * u / ev.sigma[s];
                d_log_sigma[s] += d_log_prob[b] * (u * u - 1.0);
                if self.sde {
                    d_log_sigma[s] += d_entropy[b];
                }
            }
        }
        let d_log_std = &mut grad[self.log_std..self.log_std + self.log_std_len];
        if self.sde {
            // log σ_bj = ½ ln(Σ_i z_bi² e^{2ℓ_ij} + ε)  ⇒  ∂/∂ℓ_ij = z_bi² e^{2ℓ_ij} / σ_bj².
            let f = self.features;
            let z = ev.policy.last_hidden();
            let var: Vec<f32> = self.params[self.log_std..self.log_std + self.log_std_len]
                .iter()
                .map(|l| (l.exp()).powi(2))
                .collect();
            for b in 0..batch {
                for i in 0..f {
                    let z2 = z[b * f + i] * z[b * f + i];
                    for j in 0..a {
                        let k = b * a + j;
                        d_log_std[i * a + j] +=
                            d_log_sigma[k] * z2 * var[i * a + j] / (ev.sigma[k] * ev.sigma[k]);
                    }
                }
            }
        } else {
            for (g, d) in d_log_std.iter_mut().zip(&d_log_sigma) {
                *g += d + d_entropy[0];
            }
        }
        mlp::backward(&self.params, &self.policy, &ev.policy, d_mean, grad);
        mlp::backward(&self.params, &self.value, &ev.value, d_value.to_vec(), grad);
    }

    /// Draws gSDE's exploration matrices, one `[F, A]` row-major matrix per environment, with
    /// entries N(0, exp(log_std)²).
    pub fn sample_exploration(&self, n_envs: usize, rng: &mut Rng) -> Vec<Vec<f32>> {
        let std: Vec<f32> = self.log_std().iter().map(|l| l.exp()).collect();
        (0..n_envs)
            .map(|_| std.iter().map(|s| s * rng.normal() as f32).collect())
            .collect()
    }

    /// The parameters as named tensors (copies), for checkpoints.
    pub fn variables(&self) -> TensorMap {
        self.tensors_of(&self.params)
    }

    fn tensors_of(&self, flat: &[f32]) -> TensorMap {
        self.slots
            .iter()
            .map(|s| {
                let values = &flat[s.offset..s.offset + s.len()];
                (
                    s.name.clone(),
                    Tensor::from_slice(values).view(s.shape.as_slice()),
                )
            })
            .collect()
    }

    /// Reads `prefix.<name>` for every parameter from `tensors`, requiring the same shapes.
    pub fn load_variables(&mut self, prefix: &str, tensors: &TensorMap) -> Result<()> {
        let slots = self.slots.clone();
        load_flat(&slots, &mut self.params, prefix, tensors)
    }

    /// Adam's moments under `prefix.m.<name>` / `prefix.v.<name>` and its step count.
    pub fn export_adam(&self, adam: &FlatAdam, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        for (kind, flat) in [("m", &adam.first_moment), ("v", &adam.second_moment)] {
            for (name, t) in self.tensors_of(flat) {
                out.push((format!("{prefix}.{kind}.{name}"), t));
            }
        }
        out.push((format!("{prefix}.step"), Tensor::from_slice(&[adam.step])));
    }

    pub fn import_adam(
        &self,
        adam: &mut FlatAdam,
        prefix: &str,
        tensors: &TensorMap,
    ) -> Result<()> {
        load_flat(
            &self.slots,
            &mut adam.first_moment,
            &format!("{prefix}.m"),
            tensors,
        )?;
        load_flat(
            &self.slots,
            &mut adam.second_moment,
            &format!("{prefix}.v"),
            tensors,
        )?;
        let key = format!("{prefix}.step");
        let step = tensors
            .get(&key)
            .ok_or_else(|| anyhow!("checkpoint lacks {key}"))?;
        adam.step = step.int64_value(&[0]);
        ensure!(
            adam.step >= 0,
            "checkpoint has a negative optimiser step count"
        );
        Ok(())
    }

    pub fn is_finite(&self) -> bool {
        self.params.iter().all(|p| p.is_finite())
    }
}

fn load_flat(slots: &[Slot], flat: &mut [f32], prefix: &str, tensors: &TensorMap) -> Result<()> {
    for s in slots {
        let key = format!("{prefix}.{}", s.name);
        let t = tensors
            .get(&key)
            .ok_or_else(|| anyhow!("checkpoint lacks tensor {key}"))?;
        ensure!(
            t.size() == s.shape,
            "checkpoint tensor {key} has shape {:?}, expected {:?}",
            t.size(),
            s.shape
        );
        let values = net::tensor_to_vec(t)?;
        flat[s.offset..s.offset + s.len()].copy_from_slice(&values);
    }
    Ok(())
}

#[cfg(test)]
mod tests;
