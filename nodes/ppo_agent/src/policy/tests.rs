//! Tests of the actor-critic: its Gaussian log-densities and entropy, initialisation, checkpoint
//! tensors, and the backward pass against libtorch's autograd for both exploration schemes.

use super::*;
use tch::Kind;

fn obs_batch() -> Vec<f32> {
    vec![0.3, -0.7, 1.1, 0.0, 0.5, -0.2]
}

#[test]
fn log_prob_and_entropy_match_the_gaussian_formulas() {
    let params = Params {
        log_std_init: 0.5f64.ln(),
        ..Params::default()
    };
    let ac = ActorCritic::new(3, 2, &params, false, &mut Rng::new(0)).unwrap();
    let obs = obs_batch();
    let mean = ac.action_mean(&obs, 2);
    let actions = [mean[0] + 1.0, mean[1] - 0.5, mean[2], mean[3] + 0.25];
    let ev = ac.evaluate(&obs, &actions, 2);
    // N(x; μ, 0.5²) = -½((x−μ)/0.5)² − ln 0.5 − ½ ln 2π per entry.
    let entry = |d: f64| -0.5 * (d / 0.5).powi(2) - 0.5f64.ln() - 0.5 * LOG_2PI;
    let want = [entry(1.0) + entry(-0.5), entry(0.0) + entry(0.25)];
    for (b, want) in want.iter().enumerate() {
        assert!((ev.log_prob[b] as f64 - want).abs() < 1e-5, "{b}");
    }
    let want_entropy = 2.0 * (0.5f64.ln() + 0.5 * (1.0 + LOG_2PI));
    assert_eq!(ev.entropy.len(), 1);
    assert!((ev.entropy[0] as f64 - want_entropy).abs() < 1e-5);
}

#[test]
fn initial_policy_is_near_zero_mean_and_unit_std() {
    let params = Params::default();
    let ac = ActorCritic::new(8, 4, &params, false, &mut Rng::new(1)).unwrap();
    let obs = vec![1.0f32; 5 * 8];
    let mean = ac.action_mean(&obs, 5);
    assert_eq!(mean.len(), 20);
    // Head gain 0.01 keeps the initial mean actions small.
    assert!(mean.iter().all(|m| m.abs() < 0.1));
    assert_eq!(ac.value(&obs, 5).len(), 5);
    assert_eq!(ac.log_std(), [0.0; 4]);
    let names: Vec<String> = ac.variables().into_keys().collect();
    assert!(
        names.contains(&"policy.layer2.weight".to_string())
            && names.contains(&"log_std".to_string())
    );
    assert_eq!(ac.variables()["policy.layer0.weight"].size(), [64, 8]);
}

#[test]
fn weights_round_trip_through_checkpoint_tensors() {
    let params = Params::default();
    let a = ActorCritic::new(3, 2, &params, true, &mut Rng::new(5)).unwrap();
    let mut b = ActorCritic::new(3, 2, &params, true, &mut Rng::new(6)).unwrap();
    assert_ne!(a.parameters(), b.parameters());
    let exported: TensorMap = a
        .variables()
        .into_iter()
        .map(|(k, v)| (format!("model.{k}"), v))
        .collect();
    b.load_variables("model", &exported).unwrap();
    assert_eq!(a.parameters(), b.parameters());
    let mut wrong: TensorMap = exported
        .iter()
        .map(|(k, v)| (k.clone(), v.shallow_clone()))
        .collect();
    wrong.insert(
        "model.log_std".into(),
        Tensor::zeros([2], (Kind::Float, tch::Device::Cpu)),
    );
    let err = b.load_variables("model", &wrong).unwrap_err().to_string();
    assert!(
        err.contains("model.log_std") && err.contains("shape"),
        "{err}"
    );
}

/// The network rebuilt in libtorch from [`ActorCritic::variables`], with autograd: the
/// reference for [`ActorCritic::backward`]. Returns Σ c₁·log π + Σ c₂·H + Σ c₃·V and the
/// leaf tensors by name.
fn torch_objective(
    ac: &ActorCritic,
    obs: &[f32],
    actions: &[f32],
    batch: i64,
    c: (&[f32], &[f32], &[f32]),
) -> (Tensor, TensorMap) {
    let vars: TensorMap = ac
        .variables()
        .into_iter()
        .map(|(k, v)| (k, v.set_requires_grad(true)))
        .collect();
    let mlp = |prefix: &str, x: &Tensor, layers: usize| {
        let mut h = x.shallow_clone();
        let mut features = h.shallow_clone();
        for i in 0..layers {
            let w = &vars[&format!("{prefix}.layer{i}.weight")];
            let b = &vars[&format!("{prefix}.layer{i}.bias")];
            if i + 1 == layers {
                features = h.shallow_clone();
            }
            h = h.linear(w, Some(b));
            if i + 1 < layers {
                h = h.tanh();
            }
        }
        (h, features)
    };
    let x = Tensor::from_slice(obs).view([batch, -1]);
    let (mean, features) = mlp("policy", &x, 3);
    let (value, _) = mlp("value", &x, 3);
    let log_std = &vars["log_std"];
    let log_sigma = if ac.sde() {
        (features
            .detach()
            .pow_tensor_scalar(2)
            .matmul(&log_std.exp().pow_tensor_scalar(2))
            + SDE_EPSILON)
            .sqrt()
            .log()
    } else {
        log_std.shallow_clone()
    };
    let a = Tensor::from_slice(actions).view([batch, -1]);
    let z = (a - &mean) / log_sigma.exp();
    let log_prob = (z.pow_tensor_scalar(2) * -0.5 - &log_sigma - 0.5 * LOG_2PI).sum_dim_intlist(
        [-1i64].as_slice(),
        false,
        Kind::Float,
    );
    let entropy = (&log_sigma + 0.5 * (1.0 + LOG_2PI)).sum_dim_intlist(
        [-1i64].as_slice(),
        false,
        Kind::Float,
    );
    let objective = (log_prob * Tensor::from_slice(c.0)).sum(Kind::Float)
        + (entropy * Tensor::from_slice(c.1)).sum(Kind::Float)
        + (value.squeeze_dim(1) * Tensor::from_slice(c.2)).sum(Kind::Float);
    (objective, vars)
}

#[test]
fn backward_matches_libtorch_autograd_for_both_exploration_schemes() {
    for sde in [false, true] {
        let params = Params {
            log_std_init: -0.3,
            ..Params::default()
        };
        let ac = ActorCritic::new(3, 2, &params, sde, &mut Rng::new(7)).unwrap();
        let obs = obs_batch();
        let actions = [0.4f32, -0.9, 1.3, 0.2];
        let ev = ac.evaluate(&obs, &actions, 2);
        let c_log_prob = [0.7f32, -1.1];
        let c_entropy: Vec<f32> = if sde { vec![0.3, -0.6] } else { vec![0.45] };
        let c_value = [-0.8f32, 1.9];
        let mut grad = vec![0f32; ac.parameter_count()];
        ac.backward(&ev, &c_log_prob, &c_entropy, &c_value, &mut grad);
        let (objective, vars) =
            torch_objective(&ac, &obs, &actions, 2, (&c_log_prob, &c_entropy, &c_value));
        let ours: f64 = (0..2)
            .map(|b| (c_log_prob[b] * ev.log_prob[b] + c_value[b] * ev.values[b]) as f64)
            .sum::<f64>()
            + c_entropy
                .iter()
                .zip(&ev.entropy)
                .map(|(c, e)| (c * e) as f64)
                .sum::<f64>();
        assert!(
            (objective.double_value(&[]) - ours).abs() < 1e-4,
            "sde={sde}"
        );
        objective.backward();
        for slot in &ac.slots {
            let want = net::tensor_to_vec(&vars[&slot.name].grad()).unwrap();
            let got = &grad[slot.offset..slot.offset + slot.len()];
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (g - w).abs() < 1e-4 * (1.0 + w.abs()),
                    "sde={sde} {}[{i}]: {g} vs {w}",
                    slot.name
                );
            }
        }
    }
}

#[test]
fn gsde_log_prob_equals_a_numerically_evaluated_gaussian() {
    let params = Params {
        log_std_init: -0.5,
        ..Params::default()
    };
    let mut rng = Rng::new(4);
    let ac = ActorCritic::new(3, 2, &params, true, &mut rng).unwrap();
    assert_eq!(ac.log_std().len(), 64 * 2);
    let obs = obs_batch();
    let pass = ac.policy_pass(&obs, 2);
    let (mu, z) = (pass.output(), pass.last_hidden());
    let matrix = &ac.sample_exploration(1, &mut rng)[0];
    let std_entries: Vec<f64> = ac.log_std().iter().map(|&l| (l as f64).exp()).collect();
    // Actions drawn the gSDE way: mean + zᵀE.
    let mut actions = vec![0f32; 4];
    for b in 0..2 {
        for j in 0..2 {
            let noise: f32 = (0..64).map(|i| z[b * 64 + i] * matrix[i * 2 + j]).sum();
            actions[b * 2 + j] = mu[b * 2 + j] + noise;
        }
    }
    let ev = ac.evaluate(&obs, &actions, 2);
    for b in 0..2 {
        let mut want = 0.0f64;
        let mut want_entropy = 0.0f64;
        for j in 0..2 {
            let var: f64 = (0..64)
                .map(|i| (z[b * 64 + i] as f64).powi(2) * std_entries[i * 2 + j].powi(2))
                .sum::<f64>()
                + SDE_EPSILON;
            let x = (actions[b * 2 + j] - mu[b * 2 + j]) as f64;
            // Density evaluated directly, then its log.
            let density = (-x * x / (2.0 * var)).exp() / (2.0 * std::f64::consts::PI * var).sqrt();
            want += density.ln();
            want_entropy += 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * var).ln();
        }
        assert!(
            (ev.log_prob[b] as f64 - want).abs() < 1e-4,
            "{} vs {want}",
            ev.log_prob[b]
        );
        assert!((ev.entropy[b] as f64 - want_entropy).abs() < 1e-4);
    }
}
