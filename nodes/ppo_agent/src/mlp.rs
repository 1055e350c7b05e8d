//! The actor-critic's tanh MLPs, forward and backward, written out over flat f32 slices.
//!
//! Why not libtorch: at PPO's sizes (64 hidden units, minibatches of 64, batch 1 at rollout time)
//! libtorch's per-op dispatch and autograd bookkeeping cost several times the arithmetic (measured
//! in issue 9: 45 % of a training run inside libtorch, almost none of it in GEMM kernels). Here a
//! layer is one `sgemm` (matrixmultiply, which picks AVX/FMA kernels at run time) plus a loop, and
//! the backward pass is the textbook one, checked against libtorch's autograd in the tests.

/// Where one linear layer's weight `[out, in]` (row-major, as PyTorch stores it) and bias `[out]`
/// live in the flat parameter buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dense {
    pub weight: usize,
    pub bias: usize,
    pub inputs: usize,
    pub outputs: usize,
}

impl Dense {
    pub fn parameters(&self) -> usize {
        self.outputs * (self.inputs + 1)
    }
}

/// `c[m×n] = a[m×k] · b[k×n] (+ c when accumulate)`, each operand given by its row and column
/// strides, so transposes cost nothing.
#[allow(clippy::too_many_arguments)]
fn gemm(
    (m, k, n): (usize, usize, usize),
    a: &[f32],
    (rsa, csa): (usize, usize),
    b: &[f32],
    (rsb, csb): (usize, usize),
    c: &mut [f32],
    rsc: usize,
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    debug_assert!(a.len() > (m - 1) * rsa + (k.max(1) - 1) * csa);
    debug_assert!(b.len() > (k.max(1) - 1) * rsb + (n - 1) * csb);
    debug_assert!(c.len() >= (m - 1) * rsc + n);
    // SAFETY: the asserted lengths cover every element the strides address.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            if accumulate { 1.0 } else { 0.0 },
            c.as_mut_ptr(),
            rsc as isize,
            1,
        );
    }
}

/// Activations of one forward pass: `[input, hidden.., output]`, each `[batch, width]` row-major
/// (hidden ones after tanh), kept for the backward pass.
#[derive(Debug, Default, Clone)]
pub struct Activations {
    pub batch: usize,
    pub layers: Vec<Vec<f32>>,
}

impl Activations {
    pub fn output(&self) -> &[f32] {
        self.layers.last().expect("a forward pass has an output")
    }

    /// The last hidden layer: the features gSDE's noise is linear in.
    pub fn last_hidden(&self) -> &[f32] {
        &self.layers[self.layers.len() - 2]
    }
}

/// tanh for activations, branch-free so that a loop over a layer vectorises (libm's `tanhf` is a
/// scalar call and was a fifth of a whole training run). Below |x| = 0.25 the odd Taylor series to
/// x⁹ (truncation below 1e-8 relative); above, (e²ˣ − 1)/(e²ˣ + 1) with the exponential below;
/// beyond ±9, where f32 tanh is ±1, clamped. Worst relative error over [−12, 12]: 1.9e-7, about
/// 1.5 ulp (the test allows 4e-7); NaN stays NaN.
#[inline]
pub fn tanh(x: f32) -> f32 {
    let x = x.clamp(-9.0, 9.0);
    let e = exp_reduced(2.0 * x);
    let ratio = (e - 1.0) / (e + 1.0);
    let x2 = x * x;
    let series = x
        * (1.0
            + x2 * (-1.0 / 3.0 + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0 + x2 * (62.0 / 2835.0)))));
    if x.abs() < 0.25 {
        series
    } else {
        ratio
    }
}

/// eʸ for |y| ≤ 18: y = n·ln 2 + r with |r| ≤ ln 2 / 2 (ln 2 split in two so n·ln 2 is exact),
/// eʳ by its Taylor polynomial to r⁷ (truncation below 6e-9 relative), times 2ⁿ built from bits.
#[inline]
fn exp_reduced(y: f32) -> f32 {
    const LN2_HI: f32 = 0.693_145_75; // ln 2 rounded to 16 significant bits: n·LN2_HI is exact
    const LN2_LO: f32 = 1.428_606_8e-6; // ln 2 − LN2_HI
                                        // Adding and removing 1.5·2²³ rounds to the nearest integer in f32 arithmetic.
    const ROUND: f32 = 12_582_912.0;
    let n = (y * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = (y - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    p * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// Σ a·b with eight partial sums, so the loop vectorises.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut partial = [0f32; 8];
    let (a_chunks, b_chunks) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = a_chunks
        .remainder()
        .iter()
        .zip(b_chunks.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in a_chunks.zip(b_chunks) {
        for k in 0..8 {
            partial[k] += x[k] * y[k];
        }
    }
    partial.iter().sum::<f32>() + tail
}

/// Forward pass of `x` (`[batch, layers[0].inputs]`): linear layers with tanh between them and
/// none after the last.
pub fn forward(params: &[f32], layers: &[Dense], x: &[f32], batch: usize) -> Activations {
    let mut acts = Activations {
        batch,
        layers: Vec::with_capacity(layers.len() + 1),
    };
    acts.layers.push(x.to_vec());
    for (i, layer) in layers.iter().enumerate() {
        let (inp, out) = (layer.inputs, layer.outputs);
        let bias = &params[layer.bias..layer.bias + out];
        let mut y: Vec<f32> = Vec::with_capacity(batch * out);
        for _ in 0..batch {
            y.extend_from_slice(bias);
        }
        let input = acts.layers.last().expect("input pushed");
        let weight = &params[layer.weight..layer.weight + out * inp];
        if batch == 1 {
            // One observation (a rollout step): dot products, without sgemm's packing.
            for (y, row) in y.iter_mut().zip(weight.chunks_exact(inp)) {
                *y += dot(row, input);
            }
        } else {
            // y[b, j] += Σ_k x[b, k] · W[j, k]: W read transposed through its strides.
            gemm(
                (batch, inp, out),
                input,
                (inp, 1),
                weight,
                (1, inp),
                &mut y,
                out,
                true,
            );
        }
        if i + 1 < layers.len() {
            y.iter_mut().for_each(|v| *v = tanh(*v));
        }
        acts.layers.push(y);
    }
    acts
}

/// Backward pass: adds dLoss/dθ to `grad` (laid out like the parameters) for the upstream
/// gradient `d_output` (`[batch, last.outputs]`). The input's gradient is not needed and not
/// computed.
pub fn backward(
    params: &[f32],
    layers: &[Dense],
    acts: &Activations,
    mut d_output: Vec<f32>,
    grad: &mut [f32],
) {
    let batch = acts.batch;
    for (i, layer) in layers.iter().enumerate().rev() {
        let (inp, out) = (layer.inputs, layer.outputs);
        let input = &acts.layers[i];
        // dW[j, k] += Σ_b dY[b, j] · x[b, k];  db[j] += Σ_b dY[b, j].
        gemm(
            (out, batch, inp),
            &d_output,
            (1, out),
            input,
            (inp, 1),
            &mut grad[layer.weight..layer.weight + out * inp],
            inp,
            true,
        );
        let db = &mut grad[layer.bias..layer.bias + out];
        for row in d_output.chunks_exact(out) {
            for (g, d) in db.iter_mut().zip(row) {
                *g += d;
            }
        }
        if i == 0 {
            break;
        }
        // dX = dY · W, then through the tanh that produced X: d(pre) = dX · (1 − X²).
        let mut d_input = vec![0f32; batch * inp];
        gemm(
            (batch, out, inp),
            &d_output,
            (out, 1),
            &params[layer.weight..layer.weight + out * inp],
            (inp, 1),
            &mut d_input,
            inp,
            false,
        );
        for (d, h) in d_input.iter_mut().zip(input) {
            *d *= 1.0 - h * h;
        }
        d_output = d_input;
    }
}

/// Adam (Kingma & Ba) as `torch.optim.Adam` computes it, without weight decay, over one flat
/// parameter buffer. (The intrinsic-reward networks, still on libtorch, use the tensor version in
/// `softmanip_intrinsic::net::Adam`; both checkpoint moments under the same names.)
#[derive(Debug, Clone)]
pub struct FlatAdam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub step: i64,
    pub first_moment: Vec<f32>,
    pub second_moment: Vec<f32>,
}

impl FlatAdam {
    pub fn new(parameters: usize, lr: f64, eps: f64) -> Self {
        FlatAdam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps,
            step: 0,
            first_moment: vec![0.0; parameters],
            second_moment: vec![0.0; parameters],
        }
    }

    /// One update of `params` from `grad`.
    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) {
        assert_eq!(
            params.len(),
            grad.len(),
            "gradient laid out like the parameters"
        );
        self.step += 1;
        let bias1 = 1.0 - self.beta1.powi(self.step as i32);
        let bias2_sqrt = (1.0 - self.beta2.powi(self.step as i32)).sqrt();
        let (b1, b2) = (self.beta1 as f32, self.beta2 as f32);
        let (one_minus_b1, one_minus_b2) = ((1.0 - self.beta1) as f32, (1.0 - self.beta2) as f32);
        let (bias2_sqrt, eps, step_size) =
            (bias2_sqrt as f32, self.eps as f32, (self.lr / bias1) as f32);
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grad)
            .zip(&mut self.first_moment)
            .zip(&mut self.second_moment)
        {
            *m = *m * b1 + g * one_minus_b1;
            *v = *v * b2 + g * g * one_minus_b2;
            let denom = v.sqrt() / bias2_sqrt + eps;
            *p -= *m / denom * step_size;
        }
    }
}

/// Scales `grad` in place so its L2 norm is at most `max_norm` (as
/// `torch.nn.utils.clip_grad_norm_`, whose 1e-6 it keeps) and returns the norm before scaling.
pub fn clip_grad_norm(grad: &mut [f32], max_norm: f64) -> f64 {
    let norm = grad
        .iter()
        .map(|&g| g as f64 * g as f64)
        .sum::<f64>()
        .sqrt();
    let coef = (max_norm / (norm + 1e-6)).min(1.0);
    if coef < 1.0 {
        let coef = coef as f32;
        grad.iter_mut().for_each(|g| *g *= coef);
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Kind, Tensor};

    /// A 3 → 4 → tanh → 2 network with fixed, irregular weights.
    fn small_net() -> (Vec<f32>, Vec<Dense>) {
        let layers = vec![
            Dense {
                weight: 0,
                bias: 12,
                inputs: 3,
                outputs: 4,
            },
            Dense {
                weight: 16,
                bias: 24,
                inputs: 4,
                outputs: 2,
            },
        ];
        let params: Vec<f32> = (0..26)
            .map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.13)
            .collect();
        (params, layers)
    }

    #[test]
    fn forward_and_backward_match_libtorch_autograd() {
        let (params, layers) = small_net();
        let x = [0.5f32, -1.0, 0.25, 2.0, 0.0, -0.75];
        let acts = forward(&params, &layers, &x, 2);
        // The same network in libtorch, differentiated by autograd.
        let t = |r: std::ops::Range<usize>, shape: &[i64]| {
            Tensor::from_slice(&params[r])
                .view(shape)
                .set_requires_grad(true)
        };
        let (w0, b0) = (t(0..12, &[4, 3]), t(12..16, &[4]));
        let (w1, b1) = (t(16..24, &[2, 4]), t(24..26, &[2]));
        let xt = Tensor::from_slice(&x).view([2, 3]);
        let y = xt.linear(&w0, Some(&b0)).tanh().linear(&w1, Some(&b1));
        let y_vec = Vec::<f32>::try_from(y.reshape([-1])).unwrap();
        for (a, b) in acts.output().iter().zip(&y_vec) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        // One row alone (the rollout's dot-product path) gives that row of the batch.
        for row in 0..2 {
            let single = forward(&params, &layers, &x[row * 3..(row + 1) * 3], 1);
            for (a, b) in single.output().iter().zip(&acts.output()[row * 2..]) {
                assert!((a - b).abs() < 1e-6, "row {row}: {a} vs {b}");
            }
        }
        // Loss Σ c ⊙ y with irregular c: upstream gradient c.
        let c = [1.0f32, -2.0, 0.5, 3.0];
        let loss = (&y * Tensor::from_slice(&c).view([2, 2])).sum(Kind::Float);
        loss.backward();
        let mut grad = vec![0f32; 26];
        backward(&params, &layers, &acts, c.to_vec(), &mut grad);
        let mut want = Vec::new();
        for p in [&w0, &b0, &w1, &b1] {
            want.extend(Vec::<f32>::try_from(p.grad().reshape([-1])).unwrap());
        }
        for (i, (a, b)) in grad.iter().zip(&want).enumerate() {
            assert!((a - b).abs() < 1e-5, "parameter {i}: {a} vs {b}");
        }
    }

    #[test]
    fn tanh_is_within_4e_7_relative_of_the_exact_value_everywhere() {
        let mut worst = 0f64;
        let mut x = -12.0f32;
        while x <= 12.0 {
            let exact = (x as f64).tanh();
            let got = tanh(x) as f64;
            let err = (got - exact).abs() / exact.abs().max(1e-30);
            worst = worst.max(err);
            assert!(err < 4e-7, "tanh({x}) = {got}, exact {exact}");
            x += 1.0e-5 * (1.0 + x.abs());
        }
        assert!(worst > 0.0);
        for x in [
            0.0f32,
            1e-30,
            -1e-20,
            0.25,
            -0.25,
            9.0,
            100.0,
            -100.0,
            f32::INFINITY,
        ] {
            let exact = (x as f64).tanh();
            assert!((tanh(x) as f64 - exact).abs() <= 4e-7 * exact.abs(), "{x}");
        }
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(tanh(-0.7), -tanh(0.7));
    }

    #[test]
    fn adam_first_step_moves_by_lr_times_sign() {
        let mut params = vec![1.0f32, 1.0];
        let mut adam = FlatAdam::new(2, 0.1, 1e-8);
        adam.step(&mut params, &[3.0, -0.5]);
        assert!((params[0] - 0.9).abs() < 1e-6 && (params[1] - 1.1).abs() < 1e-6);
        // Second step against the closed form.
        let g2 = [2.0 * params[0], 2.0 * params[1]];
        let before = params.clone();
        adam.step(&mut params, &g2);
        for j in 0..2 {
            let g1 = [3.0f64, -0.5][j];
            let m = 0.9 * 0.1 * g1 + 0.1 * g2[j] as f64;
            let v = 0.999 * 0.001 * g1 * g1 + 0.001 * (g2[j] as f64).powi(2);
            let step = 0.1 * (m / 0.19) / (v.sqrt() / (1.0 - 0.999f64.powi(2)).sqrt() + 1e-8);
            assert!((params[j] as f64 - (before[j] as f64 - step)).abs() < 1e-5);
        }
    }

    #[test]
    fn clipping_scales_to_the_limit_and_reports_the_norm() {
        let mut g = vec![3.0f32, 4.0];
        assert!((clip_grad_norm(&mut g, 0.5) - 5.0).abs() < 1e-9);
        assert!((g[0] - 0.3).abs() < 1e-6 && (g[1] - 0.4).abs() < 1e-6);
        let mut small = vec![0.1f32, 0.0];
        clip_grad_norm(&mut small, 0.5);
        assert_eq!(small, vec![0.1, 0.0]);
    }
}
