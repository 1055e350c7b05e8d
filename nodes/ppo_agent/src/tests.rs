//! Trainer tests on the toy push-block environment: determinism, exact resume, the NaN guard, bad
//! checkpoints, and that PPO actually learns.

use std::path::{Path, PathBuf};

use serde_json::Value;
use softmanip_intrinsic::{IntrinsicParams, RndConfig};
use softmanip_sim::{Environment, ObsLayout, SimError, StepOutcome};

use crate::checkpoint::load_policy;
use crate::eval::{evaluate, ActionChoice};
use crate::toy::PushBlock;
use crate::trainer::Trainer;
use softmanip_run::Params;
use softmanip_run::{Method, RunConfig, METRICS_FILE};

fn temp_run(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("softmanip-ppo-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn small_params(n_envs: usize) -> Params {
    Params {
        n_steps: 64,
        batch_size: 32,
        n_epochs: 2,
        n_envs,
        env_threads: 2,
        plot_every: 2,
        intrinsic: IntrinsicParams {
            obs_warmup_steps: 100,
            rnd: RndConfig {
                hidden_size: 32,
                latent_dim: 16,
                batch_size: 64,
                ..RndConfig::default()
            },
            ..IntrinsicParams::default()
        },
        ..Params::default()
    }
}

fn without_warm_up(mut params: Params) -> Params {
    params.intrinsic.obs_warmup_steps = 0;
    params
}

fn config(method: Method, params: Params, updates: u64) -> RunConfig {
    RunConfig {
        task: "toy".into(),
        body: "toy".into(),
        method,
        seed: 3,
        total_steps: updates * (params.n_steps * params.n_envs) as u64,
        params,
    }
}

fn envs(n: usize) -> Vec<PushBlock> {
    vec![PushBlock::new(50); n]
}

/// Metrics lines with the wall-clock entries removed.
fn metrics_without_timing(run: &Path) -> Vec<Value> {
    softmanip_run::metrics_without_timing(run).unwrap()
}

fn parameters(trainer: &Trainer<impl Environment + Clone + Send>) -> Vec<(String, Vec<f32>)> {
    trainer
        .model()
        .variables()
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                softmanip_intrinsic::net::tensor_to_vec(v).unwrap(),
            )
        })
        .collect()
}

#[test]
fn same_seed_gives_identical_metrics_and_weights() {
    let (a, b) = (temp_run("det-a"), temp_run("det-b"));
    let cfg = config(Method::DecomposedRnd, small_params(2), 3);
    let mut ta = Trainer::new(cfg.clone(), &a, envs(2)).unwrap();
    let mut tb = Trainer::new(cfg, &b, envs(2)).unwrap();
    ta.run(None, false).unwrap();
    tb.run(None, false).unwrap();
    let (ma, mb) = (metrics_without_timing(&a), metrics_without_timing(&b));
    assert_eq!(ma.len(), 3);
    assert_eq!(ma, mb);
    assert_eq!(parameters(&ta), parameters(&tb));
    let line = &ma[2];
    for key in [
        "global_step",
        "charts/episodic_return",
        "losses/value_loss",
        "losses/policy_loss",
        "losses/approx_kl",
        "losses/clipfrac",
        "losses/explained_variance",
        "intrinsic/robot",
        "intrinsic/object",
        "intrinsic/total",
    ] {
        assert!(line.get(key).is_some(), "metrics lack {key}: {line}");
    }
    assert_eq!(line["global_step"], 3 * 64 * 2);
    assert!(a.join(softmanip_run::CURVE_FILE).exists());
    // A different seed gives a different run.
    let c = temp_run("det-c");
    let mut other = config(Method::DecomposedRnd, small_params(2), 3);
    other.seed = 4;
    Trainer::new(other, &c, envs(2))
        .unwrap()
        .run(None, false)
        .unwrap();
    assert_ne!(metrics_without_timing(&c), ma);
    for d in [a, b, c] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn the_worker_layout_does_not_change_a_run() {
    // Three environments stepped on 1, 2 or 3 threads: the same metrics and weights.
    let mut runs = Vec::new();
    for threads in [1, 2, 3] {
        let dir = temp_run(&format!("layout-{threads}"));
        let params = Params {
            env_threads: threads,
            ..small_params(3)
        };
        let mut trainer =
            Trainer::new(config(Method::DecomposedRnd, params, 2), &dir, envs(3)).unwrap();
        trainer.run(None, false).unwrap();
        runs.push((metrics_without_timing(&dir), parameters(&trainer)));
        std::fs::remove_dir_all(dir).unwrap();
    }
    assert_eq!(runs[0].0.len(), 2);
    assert!(runs.iter().all(|r| *r == runs[0]));
}

#[test]
fn resume_continues_exactly_as_an_uninterrupted_run() {
    for method in Method::ALL {
        let (full, split) = (
            temp_run(&format!("full-{}", method.as_str())),
            temp_run(&format!("split-{}", method.as_str())),
        );
        let cfg = config(method, small_params(2), 4);
        let mut whole = Trainer::new(cfg.clone(), &full, envs(2)).unwrap();
        whole.run(None, false).unwrap();

        let mut first = Trainer::new(cfg.clone(), &split, envs(2)).unwrap();
        first.run(Some(2), false).unwrap();
        // Simulate a crash after a metrics line was written but before its checkpoint.
        let extra = std::fs::read_to_string(split.join(METRICS_FILE)).unwrap();
        std::fs::write(
            split.join(METRICS_FILE),
            format!("{extra}{{\"global_step\": 999}}\n"),
        )
        .unwrap();
        drop(first);
        let mut resumed =
            Trainer::resume(RunConfig::load(&split).unwrap(), &split, envs(2)).unwrap();
        assert_eq!(resumed.updates(), 2);
        let summary = resumed.run(None, false).unwrap();
        assert_eq!(summary.updates, 4);
        assert_eq!(
            metrics_without_timing(&full),
            metrics_without_timing(&split),
            "{method:?}"
        );
        assert_eq!(parameters(&whole), parameters(&resumed));
        std::fs::remove_dir_all(full).unwrap();
        std::fs::remove_dir_all(split).unwrap();
    }
}

/// Wraps the toy environment and returns a NaN reward from its `nan_at`-th step on.
#[derive(Clone)]
struct NanAfter {
    inner: PushBlock,
    steps: usize,
    nan_at: usize,
}

impl Environment for NanAfter {
    fn obs_layout(&self) -> &ObsLayout {
        self.inner.obs_layout()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn action_bounds(&self) -> (f64, f64) {
        self.inner.action_bounds()
    }
    fn max_episode_steps(&self) -> usize {
        self.inner.max_episode_steps()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        self.inner.reset(seed)
    }
    fn step(&mut self, action: &[f64]) -> Result<StepOutcome, SimError> {
        self.steps += 1;
        let mut out = self.inner.step(action)?;
        if self.steps >= self.nan_at {
            out.reward = f64::NAN;
        }
        Ok(out)
    }
}

#[test]
fn nan_guard_stops_with_a_message_and_keeps_the_last_good_checkpoint() {
    let run = temp_run("nan");
    let cfg = config(Method::Rnd, without_warm_up(small_params(1)), 5);
    let env = NanAfter {
        inner: PushBlock::new(50),
        steps: 0,
        nan_at: 100,
    };
    let mut trainer = Trainer::new(cfg.clone(), &run, vec![env]).unwrap();
    let err = format!("{:#}", trainer.run(None, false).unwrap_err());
    assert!(err.contains("non-finite reward"), "{err}");
    assert!(err.contains("global step 99"), "{err}");
    assert!(err.contains("last good checkpoint"), "{err}");
    // The checkpoint of update 1 survives and holds a usable policy.
    let model = load_policy(&run, &cfg, 4, 2).unwrap();
    assert!(model.is_finite());
    assert_eq!(
        std::fs::read_to_string(run.join(METRICS_FILE))
            .unwrap()
            .lines()
            .count(),
        1
    );
    std::fs::remove_dir_all(run).unwrap();
}

#[test]
fn bad_runs_and_checkpoints_are_clear_errors() {
    let run = temp_run("bad");
    let cfg = config(Method::Ppo, small_params(1), 2);
    let missing = Trainer::resume(cfg.clone(), &run, envs(1))
        .err()
        .unwrap()
        .to_string();
    assert!(missing.contains("not a run folder"), "{missing}");
    Trainer::new(cfg.clone(), &run, envs(1))
        .unwrap()
        .run(Some(1), false)
        .unwrap();
    let again = Trainer::new(cfg.clone(), &run, envs(1))
        .err()
        .unwrap()
        .to_string();
    assert!(again.contains("already holds a run"), "{again}");
    let mut different = cfg.clone();
    different.seed = 9;
    assert!(Trainer::resume(different, &run, envs(1)).is_err());
    let tensors = run.join("checkpoint").join("tensors.ot");
    std::fs::write(&tensors, b"garbage").unwrap();
    let corrupt = format!(
        "{:#}",
        Trainer::resume(cfg.clone(), &run, envs(1)).err().unwrap()
    );
    assert!(corrupt.contains("corrupt"), "{corrupt}");
    std::fs::write(run.join("checkpoint").join("state.json"), b"{").unwrap();
    let corrupt = format!(
        "{:#}",
        Trainer::resume(cfg.clone(), &run, envs(1)).err().unwrap()
    );
    assert!(corrupt.contains("corrupt"), "{corrupt}");
    assert!("gdse"
        .parse::<Method>()
        .unwrap_err()
        .to_string()
        .contains("unknown method"));
    std::fs::remove_dir_all(run).unwrap();
}

#[test]
fn ppo_learns_to_push_the_block_to_the_goal() {
    let run = temp_run("learn");
    let params = Params {
        n_steps: 512,
        n_envs: 1,
        plot_every: 100,
        ..Params::default()
    };
    let cfg = RunConfig {
        total_steps: 12 * 512,
        ..config(Method::Ppo, params, 1)
    };
    let mut trainer = Trainer::new(cfg, &run, envs(1)).unwrap();
    let mut env = PushBlock::new(50);
    let before = evaluate(trainer.model(), &mut env, 5, 0, ActionChoice::Deterministic).unwrap();
    trainer.run(None, false).unwrap();
    let after = evaluate(trainer.model(), &mut env, 5, 0, ActionChoice::Deterministic).unwrap();
    assert_eq!(
        after,
        evaluate(trainer.model(), &mut env, 5, 0, ActionChoice::Deterministic).unwrap(),
        "evaluation is deterministic"
    );
    // Success (block at the goal) is worth 1.5 of progress plus the +1 bonus.
    assert!(
        before.mean_return < 0.5,
        "untrained policy already scores {}",
        before.mean_return
    );
    assert!(
        after.mean_return > 2.0,
        "after training: {after:?} (before {before:?})"
    );
    std::fs::remove_dir_all(run).unwrap();
}

#[test]
fn every_method_is_deterministic_for_a_seed() {
    for method in Method::ALL {
        let (a, b) = (
            temp_run(&format!("every-a-{}", method.as_str())),
            temp_run(&format!("every-b-{}", method.as_str())),
        );
        let cfg = config(method, small_params(2), 2);
        let mut ta = Trainer::new(cfg.clone(), &a, envs(2)).unwrap();
        let mut tb = Trainer::new(cfg, &b, envs(2)).unwrap();
        ta.run(None, false).unwrap();
        tb.run(None, false).unwrap();
        let metrics = metrics_without_timing(&a);
        assert_eq!(metrics, metrics_without_timing(&b), "{method:?}");
        assert_eq!(parameters(&ta), parameters(&tb), "{method:?}");
        let total = metrics[1]["intrinsic/total"].as_f64().unwrap();
        if method.has_intrinsic() {
            assert!(total > 0.0, "{method:?} gave no bonus: {}", metrics[1]);
        } else {
            assert_eq!(total, 0.0);
        }
        std::fs::remove_dir_all(a).unwrap();
        std::fs::remove_dir_all(b).unwrap();
    }
}

#[test]
fn a_zero_bonus_trains_exactly_like_plain_ppo_in_both_integrations() {
    use softmanip_run::IntrinsicIntegration;
    let plain = temp_run("zero-ppo");
    let cfg = config(Method::Ppo, small_params(1), 2);
    let mut ppo = Trainer::new(cfg, &plain, envs(1)).unwrap();
    ppo.run(None, false).unwrap();
    let keep_ppo_keys = |run: &Path| -> Vec<Value> {
        metrics_without_timing(run)
            .into_iter()
            .map(|mut v| {
                v.as_object_mut()
                    .unwrap()
                    .retain(|k, _| !k.starts_with("intrinsic/"));
                v
            })
            .collect()
    };
    for mode in [
        IntrinsicIntegration::Advantage,
        IntrinsicIntegration::Reward,
    ] {
        let run = temp_run(&format!("zero-{}", mode.as_str()));
        let mut params = Params {
            intrinsic_integration: mode,
            ..without_warm_up(small_params(1))
        };
        params.intrinsic.beta = 0.0;
        let mut zero =
            Trainer::new(config(Method::DecomposedRnd, params, 2), &run, envs(1)).unwrap();
        zero.run(None, false).unwrap();
        assert_eq!(keep_ppo_keys(&run), keep_ppo_keys(&plain), "{mode:?}");
        assert_eq!(parameters(&zero), parameters(&ppo), "{mode:?}");
        std::fs::remove_dir_all(run).unwrap();
    }
    std::fs::remove_dir_all(plain).unwrap();
}

/// The toy environment with a constant observation, so gSDE's noise zᵀE depends on E only.
#[derive(Clone)]
struct ConstantObs(PushBlock);

impl Environment for ConstantObs {
    fn obs_layout(&self) -> &ObsLayout {
        self.0.obs_layout()
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn action_bounds(&self) -> (f64, f64) {
        self.0.action_bounds()
    }
    fn max_episode_steps(&self) -> usize {
        self.0.max_episode_steps()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        self.0.reset(seed);
        vec![0.25; 4]
    }
    fn step(&mut self, action: &[f64]) -> Result<StepOutcome, SimError> {
        let mut out = self.0.step(action)?;
        out.obs = vec![0.25; 4];
        Ok(out)
    }
}

#[test]
fn gsde_noise_matrix_is_constant_within_a_rollout_and_redrawn_across_rollouts() {
    let run = temp_run("gsde");
    let params = Params {
        n_epochs: 1,
        learning_rate: 1e-12,
        ..small_params(1)
    };
    let env = ConstantObs(PushBlock::new(50));
    let mut trainer = Trainer::new(config(Method::Gsde, params, 2), &run, vec![env]).unwrap();
    trainer.run(Some(1), false).unwrap();
    let first = trainer.rollout_actions().to_vec();
    // Same state, same matrix: every step of the rollout took the same action.
    for row in first.chunks_exact(2) {
        assert_eq!(row, &first[..2]);
    }
    trainer.run(Some(1), false).unwrap();
    let second = trainer.rollout_actions().to_vec();
    for row in second.chunks_exact(2) {
        assert_eq!(row, &second[..2]);
    }
    assert_ne!(first[..2], second[..2], "a new rollout draws a new matrix");
    std::fs::remove_dir_all(run).unwrap();
}

#[test]
fn damaged_or_foreign_checkpoints_are_refused_naming_the_file() {
    let run = temp_run("digest");
    let cfg = config(Method::DecomposedRnd, small_params(1), 2);
    Trainer::new(cfg.clone(), &run, envs(1))
        .unwrap()
        .run(Some(1), false)
        .unwrap();
    let tensors = run.join("checkpoint").join("tensors.ot");
    let intact = std::fs::read(&tensors).unwrap();
    // One flipped byte deep inside the tensor data: still a loadable file, but not this one.
    let mut flipped = intact.clone();
    let at = flipped.len() * 3 / 4;
    flipped[at] ^= 0x10;
    std::fs::write(&tensors, &flipped).unwrap();
    let err = format!("{:#}", load_policy(&run, &cfg, 4, 2).unwrap_err());
    assert!(
        err.contains("tensors.ot") && err.contains("corrupt"),
        "{err}"
    );
    let err = format!(
        "{:#}",
        Trainer::resume(cfg.clone(), &run, envs(1)).err().unwrap()
    );
    assert!(
        err.contains("tensors.ot") && err.contains("corrupt"),
        "{err}"
    );
    std::fs::write(&tensors, &intact).unwrap();
    assert!(load_policy(&run, &cfg, 4, 2).is_ok());

    // Another run's checkpoint (different seed, same shapes) copied in is refused.
    let other = temp_run("digest-other");
    let other_cfg = RunConfig {
        seed: 11,
        ..cfg.clone()
    };
    Trainer::new(other_cfg, &other, envs(1))
        .unwrap()
        .run(Some(1), false)
        .unwrap();
    std::fs::remove_dir_all(run.join("checkpoint")).unwrap();
    std::fs::create_dir(run.join("checkpoint")).unwrap();
    for f in ["tensors.ot", "state.json", "manifest.json"] {
        std::fs::copy(
            other.join("checkpoint").join(f),
            run.join("checkpoint").join(f),
        )
        .unwrap();
    }
    let err = format!(
        "{:#}",
        Trainer::resume(cfg.clone(), &run, envs(1)).err().unwrap()
    );
    assert!(
        err.contains("manifest.json") && err.contains("another run"),
        "{err}"
    );
    // The same checkpoint asked for with other observation sizes is refused too.
    assert!(load_policy(&other, &cfg, 5, 2).is_err());
    // Without its manifest (as an earlier softmanip wrote checkpoints) it is refused by name.
    std::fs::remove_file(run.join("checkpoint/manifest.json")).unwrap();
    let err = format!("{:#}", load_policy(&run, &cfg, 4, 2).unwrap_err());
    assert!(
        err.contains("no manifest.json") && err.contains("an earlier softmanip"),
        "{err}"
    );
    for d in [run, other] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn a_run_that_died_before_its_first_checkpoint_starts_afresh() {
    let run = temp_run("stuck");
    let cfg = config(Method::Ppo, small_params(1), 2);
    // What a crash during the first update leaves: config and empty metrics, no checkpoint.
    drop(Trainer::new(cfg.clone(), &run, envs(1)).unwrap());
    let err = format!(
        "{:#}",
        Trainer::resume(cfg.clone(), &run, envs(1)).err().unwrap()
    );
    assert!(err.contains("without --resume"), "{err}");
    let mut fresh = Trainer::new(cfg.clone(), &run, envs(1)).unwrap();
    fresh.run(None, false).unwrap();
    assert_eq!(fresh.updates(), 2);
    // Once it has a checkpoint, a fresh start is refused.
    assert!(Trainer::new(cfg, &run, envs(1)).is_err());
    std::fs::remove_dir_all(run).unwrap();
}

#[test]
fn resume_by_restarting_drops_the_interrupted_episode() {
    use crate::checkpoint::ResumeEpisodes;
    let run = temp_run("restart");
    let cfg = config(Method::Ppo, small_params(1), 3);
    Trainer::new(cfg.clone(), &run, envs(1))
        .unwrap()
        .run(Some(1), false)
        .unwrap();
    // 64 steps into 50-step episodes: the second episode is 14 steps in at the checkpoint.
    let mut resumed = Trainer::resume(cfg.clone(), &run, envs(1)).unwrap();
    resumed.run(None, false).unwrap();
    let replayed = metrics_without_timing(&run);
    std::fs::remove_dir_all(&run).unwrap();
    Trainer::new(cfg.clone(), &run, envs(1))
        .unwrap()
        .run(Some(1), false)
        .unwrap();
    let mut restarted =
        Trainer::resume_with_episodes(cfg, &run, envs(1), ResumeEpisodes::Restart).unwrap();
    restarted.run(None, false).unwrap();
    let restarted_metrics = metrics_without_timing(&run);
    assert_eq!(restarted_metrics[0], replayed[0]);
    assert_ne!(restarted_metrics[1], replayed[1]);
    assert_eq!(restarted_metrics.len(), 3);
    std::fs::remove_dir_all(run).unwrap();
}
