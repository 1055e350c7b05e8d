//! Running mean and variance, merged batch by batch (Chan et al.'s parallel update), as used for the
//! RND observation and bonus normalisation.

use anyhow::{ensure, Result};
use serde::{Deserialize, Serialize};

/// Per-component running mean and (population) variance.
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
        batch_var.iter_mut().for_each(|v| *v /= n);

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

    /// Standard deviation with the small floor that keeps a constant component from dividing by zero.
    pub fn std(&self, j: usize) -> f64 {
        (self.var[j] + 1e-8).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_match_whole_data_moments() {
        let data: Vec<f64> = (0..300)
            .map(|i| ((i * 37 % 101) as f64).sin() * 3.0 + i as f64 * 0.01)
            .collect();
        let dim = 3;
        let mut rms = RunningMeanStd::new(dim);
        for chunk in data.chunks(dim * 17) {
            rms.update(chunk).unwrap();
        }
        let rows = data.len() / dim;
        for j in 0..dim {
            let col: Vec<f64> = data.iter().skip(j).step_by(dim).copied().collect();
            let mean = col.iter().sum::<f64>() / rows as f64;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / rows as f64;
            // The 1e-4 prior count (mean 0, var 1) shifts the result by about 1e-4 / rows.
            assert!(
                (rms.mean[j] - mean).abs() < 1e-5,
                "{} vs {mean}",
                rms.mean[j]
            );
            assert!((rms.var[j] - var).abs() < 1e-5, "{} vs {var}", rms.var[j]);
        }
        assert!((rms.count - rows as f64 - 1e-4).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_batches() {
        let mut rms = RunningMeanStd::new(2);
        assert!(rms.update(&[1.0, 2.0, 3.0]).is_err());
        assert!(rms.update(&[1.0, f64::NAN]).is_err());
        assert_eq!(rms, RunningMeanStd::new(2));
    }
}
