//! Adam over one flat buffer, with a state that can be checkpointed, and gradient-norm clipping.

use anyhow::{anyhow, ensure, Result};
use tch::{Kind, Tensor};

use super::{copy_checked, TensorMap};

/// Adam (Kingma & Ba) exactly as `torch.optim.Adam` computes it, without weight decay.
///
/// The parameters are rebound at construction to views of one flat buffer, and the moments are flat
/// too, so a step is a dozen tensor ops however many layers the network has: for the small MLPs of
/// RL, libtorch's per-op dispatch (µs) costs more than the arithmetic, and a per-tensor Adam with
/// per-tensor gradient clipping was most of PPO's update time. Checkpoints still name the moments
/// per parameter, so the file format does not depend on this layout.
#[derive(Debug)]
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    step: i64,
    names: Vec<String>,
    /// The optimised variables (autograd leaves), whose data are views of `flat`.
    params: Vec<Tensor>,
    /// (offset, length, shape) of each parameter inside the flat buffers.
    layout: Vec<(i64, i64, Vec<i64>)>,
    flat: Tensor,
    first_moment: Tensor,
    second_moment: Tensor,
}

impl Adam {
    pub fn new(params: &TensorMap, lr: f64, eps: f64) -> Self {
        let names: Vec<String> = params.keys().cloned().collect();
        let mut layout = Vec::with_capacity(params.len());
        let mut offset = 0i64;
        for p in params.values() {
            let len = p.numel() as i64;
            layout.push((offset, len, p.size()));
            offset += len;
        }
        let flat = Tensor::zeros([offset], (Kind::Float, tch::Device::Cpu));
        let params: Vec<Tensor> = params
            .values()
            .zip(&layout)
            .map(|(p, (off, len, shape))| {
                let view = flat.narrow(0, *off, *len).view(shape.as_slice());
                tch::no_grad(|| view.shallow_clone().copy_(p));
                // `set_data` on a shallow clone rebinds the variable itself (they share one impl),
                // so the owner's VarStore sees the same values, now stored in `flat`.
                let mut var = p.shallow_clone();
                var.set_data(&view);
                var
            })
            .collect();
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps,
            step: 0,
            names,
            first_moment: flat.zeros_like(),
            second_moment: flat.zeros_like(),
            flat,
            params,
            layout,
        }
    }

    /// Clears the gradients `step` reads (for a loss that spans several optimisers).
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.zero_grad();
        }
    }

    /// The gradient of `loss` with respect to every parameter, as one flat tensor (nothing is
    /// accumulated into the parameters' `.grad`).
    pub fn gradient(&self, loss: &Tensor) -> Tensor {
        let grads = Tensor::run_backward(&[loss], &self.params, false, false);
        self.flatten(grads)
    }

    fn flatten(&self, grads: Vec<Tensor>) -> Tensor {
        let pieces: Vec<Tensor> = grads
            .into_iter()
            .zip(&self.layout)
            .map(|(g, (_, len, _))| {
                if g.defined() {
                    g.reshape([-1])
                } else {
                    Tensor::zeros([*len], (Kind::Float, tch::Device::Cpu))
                }
            })
            .collect();
        Tensor::cat(&pieces, 0)
    }

    /// One step on `loss`: its gradient, clipped to joint L2 norm `max_grad_norm` when given (as
    /// `torch.nn.utils.clip_grad_norm_`). Returns the norm before clipping.
    pub fn backward_step(&mut self, loss: &Tensor, max_grad_norm: Option<f64>) -> f64 {
        let grad = self.gradient(loss);
        let (grad, norm) = match max_grad_norm {
            Some(max) => clip_by_norm(&grad, max),
            None => (grad, f64::NAN),
        };
        self.apply(&grad);
        norm
    }

    /// One step from the gradients accumulated in the parameters' `.grad` by `loss.backward()`.
    pub fn step(&mut self) {
        let grads = self.params.iter().map(|p| p.grad()).collect();
        let grad = self.flatten(grads);
        self.apply(&grad);
    }

    /// The Adam update for a flat gradient laid out like the parameters (see [`Adam::gradient`]).
    pub fn apply(&mut self, g: &Tensor) {
        self.step += 1;
        let bias1 = 1.0 - self.beta1.powi(self.step as i32);
        let bias2_sqrt = (1.0 - self.beta2.powi(self.step as i32)).sqrt();
        tch::no_grad(|| {
            let _ = self
                .first_moment
                .g_mul_scalar_(self.beta1)
                .g_add_(&(g * (1.0 - self.beta1)));
            let _ = self
                .second_moment
                .g_mul_scalar_(self.beta2)
                .g_add_(&(g * g * (1.0 - self.beta2)));
            let denom = self.second_moment.sqrt() / bias2_sqrt + self.eps;
            let _ = self
                .flat
                .g_sub_(&(&self.first_moment / denom * (self.lr / bias1)));
        });
    }

    /// Per-parameter views of a flat buffer, with the parameters' names.
    fn views<'a>(&'a self, flat: &'a Tensor) -> impl Iterator<Item = (&'a str, Tensor)> + 'a {
        self.names
            .iter()
            .zip(&self.layout)
            .map(move |(name, (off, len, shape))| {
                (
                    name.as_str(),
                    flat.narrow(0, *off, *len).view(shape.as_slice()),
                )
            })
    }

    /// Moments and step count, named under `prefix`, for a checkpoint.
    pub fn export(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        for (name, m) in self.views(&self.first_moment) {
            out.push((format!("{prefix}.m.{name}"), m));
        }
        for (name, v) in self.views(&self.second_moment) {
            out.push((format!("{prefix}.v.{name}"), v));
        }
        out.push((format!("{prefix}.step"), Tensor::from_slice(&[self.step])));
    }

    pub fn import(&mut self, prefix: &str, tensors: &TensorMap) -> Result<()> {
        for (name, m) in self.views(&self.first_moment) {
            copy_checked(&m, tensors, &format!("{prefix}.m.{name}"))?;
        }
        for (name, v) in self.views(&self.second_moment) {
            copy_checked(&v, tensors, &format!("{prefix}.v.{name}"))?;
        }
        let key = format!("{prefix}.step");
        let step = tensors
            .get(&key)
            .ok_or_else(|| anyhow!("checkpoint lacks {key}"))?;
        self.step = step.int64_value(&[0]);
        ensure!(
            self.step >= 0,
            "checkpoint has a negative optimiser step count"
        );
        Ok(())
    }
}

/// `grad` scaled so its L2 norm is at most `max_norm`, and the norm before scaling.
pub fn clip_by_norm(grad: &Tensor, max_norm: f64) -> (Tensor, f64) {
    let norm = tch::no_grad(|| grad.norm().double_value(&[]));
    let coef = (max_norm / (norm + 1e-6)).min(1.0);
    if coef < 1.0 {
        (grad * coef, norm)
    } else {
        (grad.shallow_clone(), norm)
    }
}
