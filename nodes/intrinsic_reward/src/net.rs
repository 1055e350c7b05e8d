//! The tch building blocks both learners share: orthogonally initialised MLPs, Adam with a state that
//! can be checkpointed, gradient-norm clipping, and named-tensor checkpoint I/O.
//!
//! Adam is written out here rather than taken from `tch::nn::Optimizer` because the latter keeps its
//! moment estimates inside libtorch with no way to read them back, and exact `--resume` needs them.

mod adam;
mod checkpoint;

use std::collections::BTreeMap;

use anyhow::{anyhow, ensure, Result};
use tch::{nn, Kind, Tensor};

use softmanip_seeds::Rng;

pub use adam::{clip_by_norm, Adam};
pub use checkpoint::{
    all_finite, copy_checked, export_variables, import_variables, load_tensors, save_tensors,
};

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

    /// One Adam step on `loss` (a scalar built from this network's outputs); a frozen network
    /// does not move.
    pub fn minimise(&mut self, loss: &Tensor) {
        if let Some(adam) = &mut self.adam {
            adam.backward_step(loss, None);
        }
    }

    /// With [`Net::step`], for a loss that spans several networks: clear, `loss.backward()`, step each.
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
    fn clip_by_norm_scales_to_the_limit() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let a = vs.root().var("a", &[1], nn::Init::Const(0.0));
        let b = vs.root().var("b", &[1], nn::Init::Const(0.0));
        let adam = Adam::new(&named_variables(&vs), 0.1, 1e-8);
        let loss = (&a * 3.0 + &b * 4.0).sum(Kind::Float);
        let grad = adam.gradient(&loss);
        assert_eq!(tensor_to_vec(&grad).unwrap(), vec![3.0, 4.0]);
        let (clipped, norm) = clip_by_norm(&grad, 0.5);
        assert!((norm - 5.0).abs() < 1e-6);
        let g = tensor_to_vec(&clipped).unwrap();
        assert!(
            (g[0] - 0.3).abs() < 1e-5 && (g[1] - 0.4).abs() < 1e-5,
            "{g:?}"
        );
        let (unclipped, _) = clip_by_norm(&grad, 10.0);
        assert_eq!(tensor_to_vec(&unclipped).unwrap(), vec![3.0, 4.0]);
    }

    #[test]
    fn both_step_paths_agree_and_parameters_live_in_the_flat_buffer() {
        // Two identical stores, one stepped from `.grad`, one from `backward_step`.
        let make = || {
            let vs = nn::VarStore::new(tch::Device::Cpu);
            let w = vs.root().var("w", &[2, 3], nn::Init::Const(0.5));
            let b = vs.root().var("b", &[2], nn::Init::Const(-1.0));
            let adam = Adam::new(&named_variables(&vs), 0.01, 1e-8);
            (vs, w, b, adam)
        };
        let (vs1, w1, b1, mut adam1) = make();
        let (vs2, w2, b2, mut adam2) = make();
        let x = Tensor::from_slice(&[1.0f32, -2.0, 0.5]).view([1, 3]);
        for _ in 0..3 {
            let loss1 = x.linear(&w1, Some(&b1)).tanh().sum(Kind::Float);
            adam1.zero_grad();
            loss1.backward();
            adam1.step();
            let loss2 = x.linear(&w2, Some(&b2)).tanh().sum(Kind::Float);
            adam2.backward_step(&loss2, None);
        }
        for (name, t) in named_variables(&vs1) {
            let other = &named_variables(&vs2)[&name];
            assert_eq!(tensor_to_vec(&t).unwrap(), tensor_to_vec(other).unwrap());
        }
        // The store's variables moved (they are views of Adam's buffer) and the checkpoint
        // names the moments per parameter.
        assert_ne!(tensor_to_vec(&b2).unwrap(), vec![-1.0, -1.0]);
        let mut out = Vec::new();
        adam2.export("adam", &mut out);
        let names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            ["adam.m.b", "adam.m.w", "adam.v.b", "adam.v.w", "adam.step"]
        );
        assert_eq!(out[1].1.size(), [2, 3]);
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
