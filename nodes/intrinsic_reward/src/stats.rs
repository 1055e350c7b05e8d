//! Running mean and variance, merged batch by batch (Chan et al.'s parallel update), as rllte-core
//! 1.0.1's `TorchRunningMeanStd` keeps them for observation and bonus normalisation: each batch
//! enters with its unbiased variance (`torch.var`'s default), and the standard deviation is
//! √var with no ε (the prior count 1e-4 with variance 1 keeps it positive).

use anyhow::{ensure, Result};
use serde::{Deserialize, Serialize};

/// Per-component running mean and variance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    /// Starts at a tiny positive count, as in Stable-Baselines3, so the first merge needs no special case.
    pub count: f64,
}

impl RunningMeanStd {
    pub fn new(dim: usize) -> Self {
        RunningMeanStd {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges a batch given row-major as `rows × dim` values.
    pub fn update(&mut self, batch: &[f64]) -> Result<()> {
        let dim = self.dim();
        ensure!(
            dim > 0 && batch.len().is_multiple_of(dim),
            "normaliser of dimension {dim} given a batch of {} values",
            batch.len()
        );
        ensure!(
            batch.iter().all(|x| x.is_finite()),
            "normaliser given a non-finite value"
        );
        let rows = batch.len() / dim;
        if rows == 0 {
            return Ok(());
        }
        let n = rows as f64;
        let mut batch_mean = vec![0.0; dim];
        for row in batch.chunks_exact(dim) {
            for (m, x) in batch_mean.iter_mut().zip(row) {
                *m += x;
            }
        }
        batch_mean.iter_mut().for_each(|m| *m /= n);
        let mut batch_var = vec![0.0; dim];
        for row in batch.chunks_exact(dim) {
            for ((v, x), m) in batch_var.iter_mut().zip(row).zip(&batch_mean) {
                *v += (x - m) * (x - m);
            }
        }
        // Unbiased, as torch.var; torch gives NaN for a single row, where this takes 0 (rllte never
        // merges a single row: its batches are whole rollouts and 128-step warm-up blocks).
        let divisor = if rows > 1 { n - 1.0 } else { 1.0 };
        batch_var.iter_mut().for_each(|v| *v /= divisor);

        let total = self.count + n;
        for j in 0..dim {
            let delta = batch_mean[j] - self.mean[j];
            let m2 = self.var[j] * self.count
                + batch_var[j] * n
                + delta * delta * self.count * n / total;
            self.mean[j] += delta * n / total;
            self.var[j] = m2 / total;
        }
        self.count = total;
        Ok(())
    }

    /// Standard deviation, √var as rllte takes it.
    pub fn std(&self, j: usize) -> f64 {
        self.var[j].sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// rllte's `update_mean_var_count_from_moments`, written out for one component.
    fn merged(mean: f64, var: f64, count: f64, column: &[f64]) -> (f64, f64, f64) {
        let n = column.len() as f64;
        let batch_mean = column.iter().sum::<f64>() / n;
        let batch_var = column.iter().map(|x| (x - batch_mean).powi(2)).sum::<f64>() / (n - 1.0);
        let delta = batch_mean - mean;
        let total = count + n;
        let m2 = var * count + batch_var * n + delta * delta * count * n / total;
        (mean + delta * n / total, m2 / total, total)
    }

    #[test]
    fn batches_merge_with_their_unbiased_variance_as_rllte_merges_them() {
        let data: Vec<f64> = (0..300)
            .map(|i| ((i * 37 % 101) as f64).sin() * 3.0 + i as f64 * 0.01)
            .collect();
        let dim = 3;
        let mut rms = RunningMeanStd::new(dim);
        let chunks: Vec<&[f64]> = data.chunks(dim * 17).collect();
        for chunk in &chunks {
            rms.update(chunk).unwrap();
        }
        for j in 0..dim {
            let (mut mean, mut var, mut count) = (0.0, 1.0, 1e-4);
            for chunk in &chunks {
                let column: Vec<f64> = chunk.iter().skip(j).step_by(dim).copied().collect();
                (mean, var, count) = merged(mean, var, count, &column);
            }
            assert!(
                (rms.mean[j] - mean).abs() < 1e-12,
                "{} vs {mean}",
                rms.mean[j]
            );
            assert!((rms.var[j] - var).abs() < 1e-12, "{} vs {var}", rms.var[j]);
            assert_eq!(rms.std(j), var.sqrt());
            assert_eq!(rms.count, count);
        }
        // One batch: its unbiased variance, up to the 1e-4 prior count (mean 0, var 1).
        let mut one = RunningMeanStd::new(1);
        one.update(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert!((one.mean[0] - 2.5).abs() < 1e-3);
        assert!((one.var[0] - 5.0 / 3.0).abs() < 1e-3, "{}", one.var[0]);
    }

    #[test]
    fn rejects_bad_batches() {
        let mut rms = RunningMeanStd::new(2);
        assert!(rms.update(&[1.0, 2.0, 3.0]).is_err());
        assert!(rms.update(&[1.0, f64::NAN]).is_err());
        assert_eq!(rms, RunningMeanStd::new(2));
    }
}
