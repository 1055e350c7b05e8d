//! An observation encoder trained by predicting the action from the embeddings of two consecutive
//! observations (RLeXplore's `InverseDynamicsEncoder`, MSE for continuous actions). E3B and
//! PseudoCounts embed states with it, so the embedding keeps what the agent's actions control.

use anyhow::{ensure, Result};
use tch::{Kind, Tensor};

use crate::net::{self, Net, TensorMap};
use crate::rng::Rng;

#[derive(Debug)]
pub struct InverseDynamics {
    encoder: Net,
    head: Net,
}

impl InverseDynamics {
    /// Encoder obs → 256 → ReLU → latent; head (2·latent) → 256 → ReLU → actions.
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        latent_dim: usize,
        lr: f64,
        rng: &mut Rng,
    ) -> Result<Self> {
        Ok(InverseDynamics {
            encoder: Net::relu(&[obs_dim, 256, latent_dim], Some(lr), rng)?,
            head: Net::relu(&[2 * latent_dim, 256, action_dim], Some(lr), rng)?,
        })
    }

    /// Embeddings `[B, latent]` of observations `[B, obs_dim]`, without gradients.
    pub fn embed(&self, obs: &Tensor) -> Tensor {
        tch::no_grad(|| self.encoder.forward(obs))
    }

    /// One Adam step of encoder and head on a minibatch; returns the loss. `weights`, when given,
    /// keeps only the samples whose weight is 1 (RLeXplore's `update_proportion` mask).
    pub fn train_step(
        &mut self,
        obs: &Tensor,
        next_obs: &Tensor,
        actions: &Tensor,
        mask: Option<&Tensor>,
    ) -> Result<f64> {
        let h = self.encoder.forward(obs);
        let next_h = self.encoder.forward(next_obs);
        let predicted = self.head.forward(&Tensor::cat(&[h, next_h], 1));
        let per_sample = (predicted - actions).pow_tensor_scalar(2).mean_dim(
            [1i64].as_slice(),
            false,
            Kind::Float,
        );
        let loss = match mask {
            Some(m) => (&per_sample * m).sum(Kind::Float) / m.sum(Kind::Float).clamp_min(1.0),
            None => per_sample.mean(Kind::Float),
        };
        let value = loss.double_value(&[]);
        ensure!(value.is_finite(), "inverse-dynamics loss is {value}");
        self.encoder.zero_grad();
        self.head.zero_grad();
        loss.backward();
        self.encoder.step();
        self.head.step();
        Ok(value)
    }

    pub fn export(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        self.encoder.export(&format!("{prefix}.encoder"), out);
        self.head.export(&format!("{prefix}.head"), out);
    }

    pub fn import(&mut self, prefix: &str, tensors: &TensorMap) -> Result<()> {
        self.encoder.import(&format!("{prefix}.encoder"), tensors)?;
        self.head.import(&format!("{prefix}.head"), tensors)
    }

    pub fn is_finite(&self) -> bool {
        self.encoder.is_finite() && self.head.is_finite()
    }
}

/// Rows `idx` of a row-major batch as a tensor.
pub(crate) fn rows(values: &[f32], cols: usize, idx: &[usize]) -> Result<Tensor> {
    let mut out = Vec::with_capacity(idx.len() * cols);
    for &i in idx {
        out.extend_from_slice(&values[i * cols..(i + 1) * cols]);
    }
    net::batch_tensor(&out, idx.len(), cols)
}
