//! An observation encoder trained by predicting the action from the embeddings of two consecutive
//! observations (RLeXplore's `InverseDynamicsEncoder`, MSE for continuous actions). E3B and
//! PseudoCounts embed states with it, so the embedding keeps what the agent's actions control.

use anyhow::{ensure, Result};
use tch::{Kind, Tensor};

use crate::net::{self, Net, TensorMap, WeightInit};
use softmanip_seeds::Rng;

#[derive(Debug)]
pub struct InverseDynamics {
    encoder: Net,
    head: Net,
}

impl InverseDynamics {
    /// Encoder obs → 256 → ReLU → latent; head (2·latent) → 256 → ReLU → actions, both started
    /// as `init` says (rllte: orthogonal by default, PyTorch's default inside NGU).
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        latent_dim: usize,
        lr: f64,
        init: WeightInit,
        rng: &mut Rng,
    ) -> Result<Self> {
        Ok(InverseDynamics {
            encoder: Net::relu_with_init(&[obs_dim, 256, latent_dim], init, Some(lr), rng)?,
            head: Net::relu_with_init(&[2 * latent_dim, 256, action_dim], init, Some(lr), rng)?,
        })
    }

    /// Embeddings `[B, latent]` of observations `[B, obs_dim]`, without gradients.
    pub fn embed(&self, obs: &Tensor) -> Tensor {
        tch::no_grad(|| self.encoder.forward(obs))
    }

    /// One Adam step of encoder and head on a minibatch; returns the loss ([`action_loss`]).
    /// `mask`, when given, keeps only the samples whose entry is 1 (RLeXplore's
    /// `update_proportion` mask).
    pub fn train_step(
        &mut self,
        obs: &Tensor,
        next_obs: &Tensor,
        actions: &Tensor,
        mask: Option<&Tensor>,
        reduction: ActionLoss,
    ) -> Result<f64> {
        let h = self.encoder.forward(obs);
        let next_h = self.encoder.forward(next_obs);
        let predicted = self.head.forward(&Tensor::cat(&[h, next_h], 1));
        let loss = action_loss(&predicted, actions, mask, reduction);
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

/// How one sample's squared errors over the action dimensions are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionLoss {
    /// Their mean.
    MeanOverActions,
    /// Their sum: rllte's `(MSELoss(reduction="none")(pred, a) * mask[:, None]).sum() /
    /// max(mask.sum(), 1)`, the per-sample mask expanded over the action dimensions.
    SumOverActions,
}

/// The masked inverse-dynamics loss of predicted actions `[B, A]`: per sample the squared errors
/// reduced over the A action dimensions, then Σ mask·per_sample / max(Σ mask, 1) with a mask, the
/// plain mean over samples without one.
pub fn action_loss(
    predicted: &Tensor,
    actions: &Tensor,
    mask: Option<&Tensor>,
    reduction: ActionLoss,
) -> Tensor {
    let squared = (predicted - actions).pow_tensor_scalar(2);
    let dims = [1i64];
    let per_sample = match reduction {
        ActionLoss::MeanOverActions => squared.mean_dim(dims.as_slice(), false, Kind::Float),
        ActionLoss::SumOverActions => squared.sum_dim_intlist(dims.as_slice(), false, Kind::Float),
    };
    match mask {
        Some(m) => (&per_sample * m).sum(Kind::Float) / m.sum(Kind::Float).clamp_min(1.0),
        None => per_sample.mean(Kind::Float),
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
