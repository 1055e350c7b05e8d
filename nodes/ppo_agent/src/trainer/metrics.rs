//! The metrics line each update writes to metrics.jsonl (and TensorBoard): CleanRL's names
//! (`charts/episodic_return`, `losses/value_loss`, ...) plus the intrinsic module's, in one place.

use super::*;
use crate::ppo::UpdateStats;
use softmanip_intrinsic::Bonus;

/// What one update measured, for its metrics line.
pub(super) struct UpdateRecord<'a> {
    pub finished: &'a [FinishedEpisode],
    pub stats: &'a UpdateStats,
    pub returns: &'a [f32],
    pub bonus: Option<&'a Bonus>,
    pub bonus_per_step: &'a [f32],
    pub intrinsic_losses: Vec<(String, f64)>,
    pub weights: Vec<(String, f64)>,
    pub timing: Timing,
}

impl<E: Environment + Clone + Send> Trainer<E> {
    /// The update's metrics line; called after `updates` counts the update and the curve has not
    /// yet seen its episodes.
    pub(super) fn metrics_line(&mut self, record: UpdateRecord<'_>) -> Map<String, Value> {
        let UpdateRecord {
            finished,
            stats,
            returns,
            bonus,
            bonus_per_step,
            intrinsic_losses,
            weights,
            timing,
        } = record;
        let buffer = &self.buffer;
        let mut m = Map::new();
        let f = |x: f64| Value::from(x);
        m.insert("global_step".into(), Value::from(self.global_step));
        m.insert("update".into(), Value::from(self.updates));
        if !finished.is_empty() {
            let n = finished.len() as f64;
            let ret = finished.iter().map(|(r, _)| r).sum::<f64>() / n;
            let len = finished.iter().map(|(_, l)| *l as f64).sum::<f64>() / n;
            m.insert("charts/episodic_return".into(), f(ret));
            m.insert("charts/episodic_length".into(), f(len));
            self.curve.push((self.global_step, ret));
        }
        m.insert("charts/episodes".into(), Value::from(finished.len()));
        if let Some(r) = self.recent_return() {
            m.insert("charts/recent_return".into(), f(r));
        }
        let ext_mean =
            buffer.extrinsic.iter().map(|&x| x as f64).sum::<f64>() / buffer.len() as f64;
        m.insert("charts/extrinsic_reward".into(), f(ext_mean));
        let log_std = self.model.log_std();
        let std_mean =
            log_std.iter().map(|l| (*l as f64).exp()).sum::<f64>() / log_std.len() as f64;
        m.insert("charts/action_std".into(), f(std_mean));
        m.insert("losses/value_loss".into(), f(stats.value_loss));
        m.insert("losses/policy_loss".into(), f(stats.policy_loss));
        m.insert("losses/entropy".into(), f(-stats.entropy_loss));
        m.insert("losses/approx_kl".into(), f(stats.approx_kl));
        m.insert("losses/clipfrac".into(), f(stats.clip_fraction));
        m.insert("losses/grad_norm".into(), f(stats.grad_norm));
        // Undefined (constant returns, e.g. a one-step rollout): left out rather than logged as null.
        let explained = explained_variance(&buffer.values, returns);
        if explained.is_finite() {
            m.insert("losses/explained_variance".into(), f(explained));
        }
        match bonus {
            Some(b) => {
                for (name, value) in &b.components {
                    m.insert(format!("intrinsic/{name}"), f(*value));
                }
            }
            None => {
                m.insert("intrinsic/total".into(), f(0.0));
            }
        }
        for (name, value) in intrinsic_losses {
            m.insert(format!("intrinsic/{name}"), f(value));
        }
        for (name, value) in weights {
            m.insert(format!("intrinsic/lambda_{name}"), f(value));
        }
        // How loud the bonus is against the task's reward: mean |bonus| / mean |extrinsic|.
        let mean_abs =
            |v: &[f32]| v.iter().map(|x| x.abs() as f64).sum::<f64>() / v.len().max(1) as f64;
        let extrinsic = mean_abs(&buffer.extrinsic);
        m.insert(
            "intrinsic/bonus_to_extrinsic".into(),
            f(if extrinsic > 0.0 {
                mean_abs(bonus_per_step) / extrinsic
            } else {
                0.0
            }),
        );
        m.insert("time/sim_s".into(), f(timing.sim));
        m.insert("time/policy_s".into(), f(timing.policy));
        m.insert("time/ppo_s".into(), f(timing.ppo));
        m.insert("time/intrinsic_s".into(), f(timing.intrinsic));
        m
    }
}
