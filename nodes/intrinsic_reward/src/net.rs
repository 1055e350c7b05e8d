//! The tch building blocks both learners share: orthogonally initialised MLPs, Adam with a state that
//! can be checkpointed, gradient-norm clipping, and named-tensor checkpoint I/O.
//!
//! Adam is written out here rather than taken from `tch::nn::Optimizer` because the latter keeps its
//! moment estimates inside libtorch with no way to read them back, and exact `--resume` needs them.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};
use tch::{nn, Kind, Tensor};

use crate::rng::Rng;

/// Tensors by name, sorted so that every walk over them (Adam, norms, files) has one fixed order.
pub type TensorMap = BTreeMap<String, Tensor>;

/// A row-major `rows × cols` f32 batch as a tensor.
pub fn batch_tensor(values: &[f32], rows: usize, cols: usize) -> Result<Tensor> {
    ensure!(
        values.len() == rows * cols,
        "batch of {} values is not {rows} × {cols}",
        values.len()
    );
    Ok(Tensor::from_slice(values).view([rows as i64, cols as i64]))
}

/// Row indices (e.g. a shuffled minibatch) as the i64 tensor `index_select` takes.
pub fn index_tensor(rows: &[usize]) -> Tensor {
    Tensor::from_slice(&rows.iter().map(|&i| i as i64).collect::<Vec<_>>())
}

/// All entries of a tensor, flattened, as f32.
pub fn tensor_to_vec(t: &Tensor) -> Result<Vec<f32>> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).reshape([-1]))
        .map_err(|e| anyhow!("reading a tensor back: {e}"))
}

/// An orthogonal `rows × cols` matrix times `gain`, drawn from `rng` the way PyTorch's
/// `orthogonal_` does: QR of a Gaussian matrix with the signs fixed by R's diagonal.
pub fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut Rng) -> Tensor {
    let (tall, wide) = (rows.max(cols), rows.min(cols));
    let gauss: Vec<f64> = (0..tall * wide).map(|_| rng.normal()).collect();
    let a = Tensor::from_slice(&gauss).view([tall as i64, wide as i64]);
    let (q, r) = Tensor::linalg_qr(&a, "reduced");
    let signs = r.diagonal(0, 0, 1).sign();
    let q = q * signs.unsqueeze(0);
    let q = if rows < cols { q.transpose(0, 1) } else { q };
    (q * gain).to_kind(Kind::Float).contiguous()
}

/// Non-linearity between hidden layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Tanh,
    Relu,
}

/// A fully connected network: linear layers with `activation` between them and none after the last.
#[derive(Debug)]
pub struct Mlp {
    layers: Vec<(Tensor, Tensor)>,
    activation: Activation,
}

impl Mlp {
    /// `sizes` = [input, hidden.., output]. Hidden layers get orthogonal weights with `hidden_gain`,
    /// the output layer with `output_gain`; biases start at zero.
    pub fn new(
        path: &nn::Path,
        sizes: &[usize],
        activation: Activation,
        hidden_gain: f64,
        output_gain: f64,
        rng: &mut Rng,
    ) -> Result<Self> {
        ensure!(sizes.len() >= 2, "an MLP needs an input and an output size");
        ensure!(
            sizes.iter().all(|&s| s > 0),
            "MLP layer sizes must be positive, got {sizes:?}"
        );
        let mut layers = Vec::with_capacity(sizes.len() - 1);
        for (i, pair) in sizes.windows(2).enumerate() {
            let (inp, out) = (pair[0], pair[1]);
            let gain = if i + 2 == sizes.len() {
                output_gain
            } else {
                hidden_gain
            };
            let layer = path / format!("layer{i}");
            let mut w = layer.var("weight", &[out as i64, inp as i64], nn::Init::Const(0.0));
            let b = layer.var("bias", &[out as i64], nn::Init::Const(0.0));
            let init = orthogonal(out, inp, gain, rng);
            tch::no_grad(|| w.copy_(&init));
            layers.push((w, b));
        }
        Ok(Mlp { layers, activation })
    }

    /// The output and the activations of the last hidden layer (the input of the output layer),
    /// which gSDE's exploration noise is a linear function of.
    pub fn forward_with_features(&self, x: &Tensor) -> (Tensor, Tensor) {
        let (last, hidden) = self.layers.split_last().expect("an MLP has layers");
        let mut h = x.shallow_clone();
        for (w, b) in hidden {
            h = self.activate(h.linear(w, Some(b)));
        }
        (h.linear(&last.0, Some(&last.1)), h)
    }

    fn activate(&self, h: Tensor) -> Tensor {
        match self.activation {
            Activation::Tanh => h.tanh(),
            Activation::Relu => h.relu(),
        }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let last = self.layers.len() - 1;
        let mut h = x.shallow_clone();
        for (i, (w, b)) in self.layers.iter().enumerate() {
            h = h.linear(w, Some(b));
            if i < last {
                h = match self.activation {
                    Activation::Tanh => h.tanh(),
                    Activation::Relu => h.relu(),
                };
            }
        }
        h
    }
}

/// How a [`Net`]'s layers start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeightInit {
    /// Orthogonal weights with gain √2 and zero biases (RLeXplore's `layer_init`).
    Orthogonal,
    /// PyTorch's `nn.Linear` default: weights and biases uniform in ±1/√fan_in.
    TorchDefault,
}

/// An MLP with its own variable store and, unless frozen, its own Adam: the unit every intrinsic
/// module is built from (RND's target and predictor, E3B's encoder, the forward models).
#[derive(Debug)]
pub struct Net {
    store: nn::VarStore,
    mlp: Mlp,
    adam: Option<Adam>,
}

impl Net {
    /// RLeXplore's encoder shape for vector observations: orthogonal (gain √2) linear layers with
    /// ReLU between them, zero biases. `lr = None` freezes the network (a random target).
    pub fn relu(sizes: &[usize], lr: Option<f64>, rng: &mut Rng) -> Result<Self> {
        Self::relu_with_init(sizes, WeightInit::Orthogonal, lr, rng)
    }

    pub fn relu_with_init(
        sizes: &[usize],
        init: WeightInit,
        lr: Option<f64>,
        rng: &mut Rng,
    ) -> Result<Self> {
        let gain = 2f64.sqrt();
        let mut store = nn::VarStore::new(tch::Device::Cpu);
        let mlp = Mlp::new(&store.root(), sizes, Activation::Relu, gain, gain, rng)?;
        if init == WeightInit::TorchDefault {
            for (w, b) in &mlp.layers {
                let bound = 1.0 / (w.size()[1] as f64).sqrt();
                for t in [w, b] {
                    let n = t.numel();
                    let values: Vec<f32> = (0..n)
                        .map(|_| ((2.0 * rng.uniform() - 1.0) * bound) as f32)
                        .collect();
                    let init = Tensor::from_slice(&values).view(t.size().as_slice());
                    tch::no_grad(|| t.shallow_clone().copy_(&init));
                }
            }
        }
        let adam = match lr {
            Some(lr) => Some(Adam::new(&named_variables(&store), lr, 1e-8)),
            None => {
                store.freeze();
                None
            }
        };
        Ok(Net { store, mlp, adam })
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.mlp.forward(x)
    }

    /// One Adam step on `loss` (a scalar built from this network's outputs).
    pub fn zero_grad(&mut self) {
        if let Some(adam) = &mut self.adam {
            adam.zero_grad();
        }
    }

    pub fn step(&mut self) {
        if let Some(adam) = &mut self.adam {
            adam.step();
        }
    }

    pub fn export(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        export_variables(&named_variables(&self.store), prefix, out);
        if let Some(adam) = &self.adam {
            adam.export(&format!("{prefix}.adam"), out);
        }
    }

    pub fn import(&mut self, prefix: &str, tensors: &TensorMap) -> Result<()> {
        import_variables(&named_variables(&self.store), prefix, tensors)?;
        if let Some(adam) = &mut self.adam {
            adam.import(&format!("{prefix}.adam"), tensors)?;
        }
        Ok(())
    }

    pub fn is_finite(&self) -> bool {
        all_finite(&named_variables(&self.store))
    }

    /// Shapes of the weight matrices, input to output, e.g. for checking an architecture.
    pub fn weight_shapes(&self) -> Vec<Vec<i64>> {
        self.mlp.layers.iter().map(|(w, _)| w.size()).collect()
    }
}

/// The variables of a store, sorted by name.
pub fn named_variables(vs: &nn::VarStore) -> TensorMap {
    vs.variables().into_iter().collect()
}

/// Adam (Kingma & Ba) exactly as `torch.optim.Adam` computes it, without weight decay.
#[derive(Debug)]
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    step: i64,
    params: Vec<(String, Tensor)>,
    first_moment: Vec<Tensor>,
    second_moment: Vec<Tensor>,
}

impl Adam {
    pub fn new(params: &TensorMap, lr: f64, eps: f64) -> Self {
        let params: Vec<(String, Tensor)> = params
            .iter()
            .map(|(k, v)| (k.clone(), v.shallow_clone()))
            .collect();
        let zeros = || {
            params
                .iter()
                .map(|(_, p)| p.zeros_like().detach())
                .collect::<Vec<_>>()
        };
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps,
            step: 0,
            first_moment: zeros(),
            second_moment: zeros(),
            params,
        }
    }

    pub fn zero_grad(&mut self) {
        for (_, p) in &mut self.params {
            p.zero_grad();
        }
    }

    /// Scales all gradients so their joint L2 norm is at most `max_norm` (as
    /// `torch.nn.utils.clip_grad_norm_`) and returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        tch::no_grad(|| {
            let squares: Vec<Tensor> = self
                .params
                .iter()
                .filter_map(|(_, p)| {
                    let g = p.grad();
                    g.defined().then(|| g.pow_tensor_scalar(2).sum(Kind::Float))
                })
                .collect();
            if squares.is_empty() {
                return 0.0;
            }
            let total = Tensor::stack(&squares, 0)
                .sum(Kind::Float)
                .sqrt()
                .double_value(&[]);
            let coef = (max_norm / (total + 1e-6)).min(1.0);
            if coef < 1.0 {
                for (_, p) in &self.params {
                    let mut g = p.grad();
                    if g.defined() {
                        let _ = g.g_mul_scalar_(coef);
                    }
                }
            }
            total
        })
    }

    /// One update from the current gradients.
    pub fn step(&mut self) {
        self.step += 1;
        let bias1 = 1.0 - self.beta1.powi(self.step as i32);
        let bias2_sqrt = (1.0 - self.beta2.powi(self.step as i32)).sqrt();
        tch::no_grad(|| {
            for (((_, p), m), v) in self
                .params
                .iter_mut()
                .zip(&mut self.first_moment)
                .zip(&mut self.second_moment)
            {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m
                    .g_mul_scalar_(self.beta1)
                    .g_add_(&(&g * (1.0 - self.beta1)));
                let _ = v
                    .g_mul_scalar_(self.beta2)
                    .g_add_(&(&g * &g * (1.0 - self.beta2)));
                let denom = v.sqrt() / bias2_sqrt + self.eps;
                let _ = p.g_sub_(&(&*m / denom * (self.lr / bias1)));
            }
        });
    }

    /// Moments and step count, named under `prefix`, for a checkpoint.
    pub fn export(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) {
        for (((name, _), m), v) in self
            .params
            .iter()
            .zip(&self.first_moment)
            .zip(&self.second_moment)
        {
            out.push((format!("{prefix}.m.{name}"), m.shallow_clone()));
            out.push((format!("{prefix}.v.{name}"), v.shallow_clone()));
        }
        out.push((format!("{prefix}.step"), Tensor::from_slice(&[self.step])));
    }

    pub fn import(&mut self, prefix: &str, tensors: &TensorMap) -> Result<()> {
        for (((name, _), m), v) in self
            .params
            .iter()
            .zip(&mut self.first_moment)
            .zip(&mut self.second_moment)
        {
            copy_checked(m, tensors, &format!("{prefix}.m.{name}"))?;
            copy_checked(v, tensors, &format!("{prefix}.v.{name}"))?;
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

/// Copies the checkpoint tensor `key` into `dst`, requiring the same shape.
pub fn copy_checked(dst: &Tensor, tensors: &TensorMap, key: &str) -> Result<()> {
    let src = tensors
        .get(key)
        .ok_or_else(|| anyhow!("checkpoint lacks tensor {key}"))?;
    ensure!(
        src.size() == dst.size(),
        "checkpoint tensor {key} has shape {:?}, expected {:?}",
        src.size(),
        dst.size()
    );
    tch::no_grad(|| {
        let mut d = dst.shallow_clone();
        d.copy_(&src.to_kind(dst.kind()));
    });
    Ok(())
}

/// Puts every variable of `vars` under `prefix` into `out`.
pub fn export_variables(vars: &TensorMap, prefix: &str, out: &mut Vec<(String, Tensor)>) {
    for (name, t) in vars {
        out.push((format!("{prefix}.{name}"), t.shallow_clone()));
    }
}

/// Restores every variable of `vars` from `prefix.name` in `tensors`.
pub fn import_variables(vars: &TensorMap, prefix: &str, tensors: &TensorMap) -> Result<()> {
    for (name, t) in vars {
        copy_checked(t, tensors, &format!("{prefix}.{name}"))?;
    }
    Ok(())
}

/// True when every variable is finite (the NaN guard's check after an update).
pub fn all_finite(vars: &TensorMap) -> bool {
    tch::no_grad(|| {
        vars.values()
            .all(|t| t.isfinite().all().int64_value(&[]) != 0)
    })
}

pub fn save_tensors(path: &Path, tensors: &[(String, Tensor)]) -> Result<()> {
    Tensor::save_multi(tensors, path)
        .with_context(|| format!("writing tensors to {}", path.display()))
}

pub fn load_tensors(path: &Path) -> Result<TensorMap> {
    if !path.exists() {
        bail!("checkpoint file {} does not exist", path.display());
    }
    let list = Tensor::load_multi(path).map_err(|e| {
        anyhow!(
            "checkpoint file {} cannot be read (corrupt?): {e}",
            path.display()
        )
    })?;
    Ok(list.into_iter().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_rows_or_columns_are_orthonormal_times_gain() {
        let mut rng = Rng::new(3);
        for (rows, cols) in [(5, 3), (3, 5), (4, 4)] {
            let w = orthogonal(rows, cols, 2.0, &mut rng).to_kind(Kind::Double);
            let gram = if rows >= cols {
                w.transpose(0, 1).matmul(&w)
            } else {
                w.matmul(&w.transpose(0, 1))
            };
            let k = rows.min(cols) as i64;
            let err = (gram - Tensor::eye(k, (Kind::Double, tch::Device::Cpu)) * 4.0)
                .abs()
                .max()
                .double_value(&[]);
            assert!(err < 1e-5, "{rows}x{cols}: {err}");
        }
    }

    #[test]
    fn adam_matches_hand_computed_first_steps() {
        // For Adam the first step moves each parameter by lr·sign(g) (up to eps), whatever |g| is.
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let p = vs.root().var("p", &[2], nn::Init::Const(1.0));
        let mut adam = Adam::new(&named_variables(&vs), 0.1, 1e-8);
        let loss = (&p * Tensor::from_slice(&[3.0f32, -0.5])).sum(Kind::Float);
        adam.zero_grad();
        loss.backward();
        adam.step();
        let after = tensor_to_vec(&p).unwrap();
        assert!(
            (after[0] - 0.9).abs() < 1e-6 && (after[1] - 1.1).abs() < 1e-6,
            "{after:?}"
        );

        // Second step, gradient g2 = 2·p (loss p²): m = 0.9·m1 + 0.1·g2, v = 0.999·v1 + 0.001·g2².
        let g1 = [3.0f64, -0.5];
        let g2 = [2.0 * after[0] as f64, 2.0 * after[1] as f64];
        let loss = (&p * &p).sum(Kind::Float);
        adam.zero_grad();
        loss.backward();
        adam.step();
        let got = tensor_to_vec(&p).unwrap();
        for j in 0..2 {
            let m = 0.9 * 0.1 * g1[j] + 0.1 * g2[j];
            let v = 0.999 * 0.001 * g1[j] * g1[j] + 0.001 * g2[j] * g2[j];
            let m_hat = m / (1.0 - 0.9f64.powi(2));
            let denom = v.sqrt() / (1.0 - 0.999f64.powi(2)).sqrt() + 1e-8;
            let want = after[j] as f64 - 0.1 * m_hat / denom;
            assert!(
                (got[j] as f64 - want).abs() < 1e-5,
                "{j}: {} vs {want}",
                got[j]
            );
        }
    }

    #[test]
    fn clip_grad_norm_scales_to_the_limit() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let a = vs.root().var("a", &[1], nn::Init::Const(0.0));
        let b = vs.root().var("b", &[1], nn::Init::Const(0.0));
        let mut adam = Adam::new(&named_variables(&vs), 0.1, 1e-8);
        let loss = (&a * 3.0 + &b * 4.0).sum(Kind::Float);
        adam.zero_grad();
        loss.backward();
        let norm = adam.clip_grad_norm(0.5);
        assert!((norm - 5.0).abs() < 1e-6);
        let ga = a.grad().double_value(&[0]);
        let gb = b.grad().double_value(&[0]);
        assert!(
            (ga - 0.3).abs() < 1e-5 && (gb - 0.4).abs() < 1e-5,
            "{ga} {gb}"
        );
    }

    #[test]
    fn missing_and_corrupt_checkpoints_are_errors() {
        let dir = std::env::temp_dir().join(format!("softmanip-net-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = load_tensors(&dir.join("none.ot")).unwrap_err().to_string();
        assert!(missing.contains("does not exist"), "{missing}");
        let corrupt = dir.join("corrupt.ot");
        std::fs::write(&corrupt, b"not a tensor archive").unwrap();
        let err = load_tensors(&corrupt).unwrap_err().to_string();
        assert!(err.contains("cannot be read"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
