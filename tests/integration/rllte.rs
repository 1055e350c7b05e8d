//! Issue 17, a cross-check against rllte itself: our intrinsic-reward modules and rllte-core 1.0.1's
//! (the released wheel of the toolkit the paper used; scripts/setup-rllte.sh installs it with the
//! torch of .venv-torch) are fed the same seeded observation/action/done sequence, 3 rollouts of
//! 160 steps × 2 environments with episode ends inside (and one at a rollout's last step), with the
//! same network weights, and their raw bonuses, running std and scaled bonuses must agree step by
//! step.
//!
//! What is compared, per module (PseudoCounts, RND, E3B, Disagreement, NGU) and rollout:
//! - the raw bonus of every transition: PseudoCounts' through its pub `raw()`; for the others the
//!   trait returns only scaled bonuses, so raw = scaled · σ with σ read from the module's exported
//!   `BonusScale` (weight β(1 − κ)^k = 1 at β = 1, κ = 0, where rllte's earlier `global_step`
//!   increment changes nothing);
//! - σ, the running std of raw bonuses that divides them, and the scaled bonus (for NGU both parts
//!   and the combined clamp(1 + lifelong, 1, 5) · episodic);
//! - one update: rllte's weights after its update of the rollout against ours, with the same
//!   minibatch order (rllte's `DataLoader(shuffle=True)` replaced by the permutation our module's
//!   seeded RNG will draw, read from its exported state), starting from the same weights and Adam
//!   moments. Weights and Adam state are loaded into rllte at every rollout start, so differences
//!   of the training step never accumulate into later bonuses.
//!
//! Two modes (tests/peers/rllte_crosscheck.py says exactly what each changes on rllte's side):
//! - `aligned`: rllte's arithmetic untouched (its unbiased running variances and √var, RND's
//!   statistics and training on the rollout's observations, its 128-step warm-up blocks: what ours
//!   compute), fed samples with our done/next-observation conventions. Everything must agree to
//!   [`RTOL`].
//! - `callback`: rllte as the paper's stack ran it, samples built exactly as RLeXplore's SB3
//!   callback builds them. Deviations are measured and printed, not asserted, except where no known
//!   difference reaches: PseudoCounts' raw bonuses, and the bonuses that read neither the samples'
//!   done flags nor their next observations (PseudoCounts, Disagreement, NGU's episodic part).
//!
//! Negative controls prove the comparison can fail: rllte's PseudoCounts with its distance mean
//! moved after every step instead of once per rollout, and rllte drawing its own minibatch order,
//! must each be reported as a mismatch.
//!
//! The warm-up of the normalising modules (RND, Disagreement, NGU): rllte's constructor steps its
//! environment 2,560 times with random actions; the fake environment returns the 2,560 × 2 warm-up
//! observations our module's `warmup` got, so rllte's own `init_normalization` computes the
//! statistics (in 20 batches of 128 steps, as ours does).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::process::Command;

use serde_json::{json, Value};

use crate::util::{root, scratch_dir, venv_python};

mod ours;
use ours::{run_ours, sequence, to_f64, OurRun};

const OBS_DIM: usize = 7;
const ACTION_DIM: usize = 2;
const N_ENVS: usize = 2;
/// Steps per rollout and environment: 320 transitions, two minibatches of rllte's 256 (one short).
const STEPS: usize = 160;
const ROLLOUTS: usize = 3;
/// rllte's `init_normalization`: 20 × 128 random-action steps.
const WARMUP_STEPS: usize = 2560;
const SEED: u64 = 17;

/// Relative tolerance of one bonus (f32 against f32 with different summation orders, f64 against
/// f32 statistics and E3B's f64 against f32 Sherman–Morrison updates).
const RTOL: f64 = 1e-4;
/// Absolute floor, relative to the largest value of the compared vector: a bonus that is tiny
/// next to the rollout's others (E3B late in an episode) carries f32 cancellation error.
const ATOL_OF_MAX: f64 = 1e-6;
/// One update: rllte's weights after it may differ from ours by this share of the largest step
/// the update took (Adam's first steps are ±lr wherever the gradient is not tiny).
const UPDATE_TOL_OF_STEP: f64 = 1e-2;

const MODULES: [&str; 5] = ["pseudo-counts", "rnd", "e3b", "disagreement", "ngu"];

fn rllte_python() -> PathBuf {
    venv_python(
        "SOFTMANIP_RLLTE_PYTHON",
        ".venv-rllte",
        "scripts/setup-rllte.sh",
    )
}

/// Largest absolute and relative deviation, and whether every element is within tolerance.
#[derive(Debug, Clone, Copy, Default)]
struct Deviation {
    abs: f64,
    rel: f64,
    ok: bool,
}

fn compare(ours: &[f64], theirs: &[f64]) -> Deviation {
    assert_eq!(ours.len(), theirs.len(), "bonus vectors differ in length");
    let scale = ours.iter().fold(0f64, |m, x| m.max(x.abs()));
    let mut d = Deviation {
        ok: true,
        ..Deviation::default()
    };
    for (&a, &b) in ours.iter().zip(theirs) {
        let diff = (a - b).abs();
        let mag = a.abs().max(b.abs());
        d.abs = d.abs.max(diff);
        if diff > 0.0 {
            d.rel = d
                .rel
                .max(if mag > 0.0 { diff / mag } else { f64::INFINITY });
        }
        // NaN fails too.
        if diff.is_nan() || diff > RTOL * mag + ATOL_OF_MAX * scale {
            d.ok = false;
        }
    }
    d
}

/// Which transitions of the run end an episode (`done`) and which start one (the first step, and
/// every step after a done): the steps where the SB3 callback's conventions differ from ours.
#[derive(Clone, Copy, PartialEq)]
enum Place {
    End,
    Start,
    Elsewhere,
}

fn places(dones: &[bool]) -> Vec<Place> {
    (0..dones.len())
        .map(|i| {
            if dones[i] {
                Place::End
            } else if i < N_ENVS || dones[i - N_ENVS] {
                Place::Start
            } else {
                Place::Elsewhere
            }
        })
        .collect()
}

/// The largest relative deviation among the transitions at each place (End, Start, Elsewhere).
fn split(ours: &[f64], theirs: &[f64], at: &[Place]) -> [f64; 3] {
    let mut out = [0f64; 3];
    for ((&a, &b), &p) in ours.iter().zip(theirs).zip(at) {
        let k = match p {
            Place::End => 0,
            Place::Start => 1,
            Place::Elsewhere => 2,
        };
        let mag = a.abs().max(b.abs());
        if a != b {
            out[k] = out[k].max((a - b).abs() / mag);
        }
    }
    out
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array of numbers")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

/// One case's verdict: the rows of the printed table and whether it agreed.
struct Verdict {
    rows: Vec<String>,
    bonuses_agree: bool,
    updates_agree: bool,
    /// Per part: (raw bonuses agree, raw, σ and scaled bonuses agree), over all rollouts.
    parts: BTreeMap<String, (bool, bool)>,
}

/// `request` is the case as this test asked for it (its expectations come from there, never from
/// what the Python side says it ran); `case` is rllte's result.
fn judge(request: &Value, case: &Value, ours: &OurRun, at: &[Place]) -> Verdict {
    let mut v = Verdict {
        rows: vec![],
        bonuses_agree: true,
        updates_agree: true,
        parts: BTreeMap::new(),
    };
    let label = format!(
        "{:<13} {:<8} {:<16}",
        request["module"].as_str().unwrap(),
        request["mode"].as_str().unwrap(),
        request["sabotage"].as_str().unwrap_or("-")
    );
    for (r, (mine, theirs)) in ours
        .rollouts
        .iter()
        .zip(case["rollouts"].as_array().unwrap())
        .enumerate()
    {
        for (name, raw, scaled, s) in &mine.parts {
            let part = &theirs["parts"][name];
            let d_raw = compare(raw, &floats(&part["raw"]));
            let d_scaled = compare(scaled, &floats(&part["scaled"]));
            let d_std = compare(&[*s], &[part["std"].as_f64().unwrap()]);
            let entry = v.parts.entry(name.clone()).or_insert((true, true));
            entry.0 &= d_raw.ok;
            entry.1 &= d_raw.ok && d_scaled.ok && d_std.ok;
            v.bonuses_agree &= d_raw.ok && d_scaled.ok && d_std.ok;
            v.rows.push(format!(
                "{label} r{r} {name:<9} raw {:9.2e} {:9.2e}  σ {:9.2e}  scaled {:9.2e} {:9.2e}{}",
                d_raw.abs,
                d_raw.rel,
                d_std.rel,
                d_scaled.abs,
                d_scaled.rel,
                if d_raw.ok && d_scaled.ok && d_std.ok {
                    ""
                } else {
                    "  MISMATCH"
                }
            ));
            if request["mode"] != "aligned" {
                let len = STEPS * N_ENVS;
                let [end, start, elsewhere] =
                    split(raw, &floats(&part["raw"]), &at[r * len..(r + 1) * len]);
                v.rows.push(format!(
                    "{label} r{r} {name:<9} raw, max rel at episode ends {end:9.2e}, at starts \
                     {start:9.2e}, elsewhere {elsewhere:9.2e}"
                ));
            }
        }
        if mine.parts.len() > 1 {
            let d_total = compare(&mine.total, &floats(&theirs["total"]));
            v.bonuses_agree &= d_total.ok;
            v.rows.push(format!(
                "{label} r{r} total     scaled {:9.2e} {:9.2e}{}",
                d_total.abs,
                d_total.rel,
                if d_total.ok { "" } else { "  MISMATCH" }
            ));
        }
        let u = &theirs["update"];
        let (dev, step) = (
            u["max_abs"].as_f64().unwrap(),
            u["max_step"].as_f64().unwrap(),
        );
        let ok = step > 0.0 && dev <= UPDATE_TOL_OF_STEP * step;
        v.updates_agree &= ok;
        v.rows.push(format!(
            "{label} r{r} update    max |Δw| {dev:9.2e} of a step of {step:9.2e} (worst {}){}",
            u["worst"].as_str().unwrap_or("-"),
            if ok { "" } else { "  MISMATCH" }
        ));
    }
    v
}

// One test for the five modules (~200 lines): one rllte process computes them all from the same
// sequence and weights, and the comparisons read module by module.
#[test]
fn our_intrinsic_rewards_compute_what_rllte_1_0_1_computes() {
    let python = rllte_python();
    let dir = scratch_dir("rllte-crosscheck");
    let seq = sequence();
    let mut blob = Vec::new();
    let runs: BTreeMap<&str, OurRun> = MODULES
        .iter()
        .map(|&kind| (kind, run_ours(kind, &seq, &mut blob)))
        .collect();

    let weights = dir.join("weights.f32");
    let mut file = std::fs::File::create(&weights).unwrap();
    for x in &blob {
        file.write_all(&x.to_le_bytes()).unwrap();
    }
    drop(file);
    let mut cases = vec![];
    for kind in MODULES {
        for mode in ["aligned", "callback"] {
            cases.push(json!({"module": kind, "mode": mode}));
        }
    }
    // Negative controls: each must be found to disagree.
    let controls = [
        ("pseudo-counts", "pc-mean-per-step"),
        ("ngu", "pc-mean-per-step"),
        ("pseudo-counts", "own-shuffle"),
    ];
    for (kind, sabotage) in controls {
        cases.push(json!({"module": kind, "mode": "aligned", "sabotage": sabotage}));
    }
    let modules: serde_json::Map<String, Value> = runs
        .iter()
        .map(|(kind, run)| {
            (
                kind.to_string(),
                json!({"snapshots": run.snapshots, "orders": run.orders}),
            )
        })
        .collect();
    let f64s = |v: &[f32]| to_f64(v);
    let input = json!({
        "obs_dim": OBS_DIM,
        "action_dim": ACTION_DIM,
        "n_envs": N_ENVS,
        "steps": STEPS,
        "rollouts": ROLLOUTS,
        "warmup_steps": WARMUP_STEPS,
        "warmup_next_obs": f64s(&seq.warmup_next_obs),
        "sequence": {
            "obs": f64s(&seq.obs),
            "actions": f64s(&seq.actions),
            "rewards": f64s(&seq.rewards),
            "dones": seq.dones,
            "next_obs": f64s(&seq.next_obs),
            "final_obs": f64s(&seq.final_obs),
        },
        "weights_file": weights,
        "modules": modules,
        "cases": &cases,
    });
    let input_path = dir.join("input.json");
    std::fs::write(&input_path, serde_json::to_vec(&input).unwrap()).unwrap();
    let output_path = dir.join("output.json");
    let out = Command::new(&python)
        .arg(root().join("tests/peers/rllte_crosscheck.py"))
        .arg(&input_path)
        .arg(&output_path)
        .current_dir(root())
        .output()
        .expect("run rllte_crosscheck.py");
    assert!(
        out.status.success(),
        "rllte_crosscheck.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let output: Value = serde_json::from_slice(&std::fs::read(&output_path).unwrap()).unwrap();
    // Our side too, for a look at a failure (tests/peers/rllte_crosscheck.py's output beside it).
    let ours: serde_json::Map<String, Value> = runs
        .iter()
        .map(|(kind, run)| {
            let rollouts: Vec<Value> = run
                .rollouts
                .iter()
                .map(|r| {
                    let parts: serde_json::Map<String, Value> = r
                        .parts
                        .iter()
                        .map(|(n, raw, scaled, s)| {
                            (n.clone(), json!({"raw": raw, "scaled": scaled, "std": s}))
                        })
                        .collect();
                    json!({"parts": parts, "total": r.total})
                })
                .collect();
            (kind.to_string(), Value::from(rollouts))
        })
        .collect();
    std::fs::write(dir.join("ours.json"), serde_json::to_vec(&ours).unwrap()).unwrap();
    assert_eq!(output["versions"]["rllte-core"], "1.0.1");
    println!(
        "rllte cross-check: {} ({})",
        output["versions"], output["rllte_file"]
    );
    println!(
        "module        mode     sabotage         rollout part  max abs / max rel deviation of raw, σ (rel), scaled"
    );
    let at = places(&seq.dones);
    let mut failures = vec![];
    let results = output["cases"].as_array().unwrap();
    assert_eq!(
        results.len(),
        cases.len(),
        "rllte_crosscheck.py ran other cases"
    );
    for (request, case) in cases.iter().zip(results) {
        let kind = request["module"].as_str().unwrap();
        let mode = request["mode"].as_str().unwrap();
        let sabotage = request["sabotage"].as_str();
        assert_eq!(
            (&case["module"], &case["mode"]),
            (&request["module"], &request["mode"]),
            "rllte_crosscheck.py answered another case"
        );
        // rllte's warm-up stepped the fake environment 2,560 times per normalising part.
        let warm: Vec<u64> = case["warmup_steps_taken"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect();
        let expected = match kind {
            "rnd" | "disagreement" => vec![WARMUP_STEPS as u64],
            "ngu" => vec![WARMUP_STEPS as u64; 2],
            _ => vec![],
        };
        assert_eq!(warm, expected, "{kind}: rllte's warm-up steps");
        let verdict = judge(request, case, &runs[kind], &at);
        for row in &verdict.rows {
            println!("{row}");
        }
        let all = verdict.bonuses_agree && verdict.updates_agree;
        let part = |name: &str| verdict.parts[name];
        match (mode, sabotage) {
            ("aligned", None) if !all => failures.push(format!("{kind} ({mode}) disagrees")),
            // PseudoCounts' bonus reads only `watch`'s observations and done flags, which the SB3
            // callback passes as we do; its raw bonus depends on no running variance.
            ("callback", None) if kind == "pseudo-counts" && !part("total").0 => failures.push(
                format!("{kind}: raw bonuses disagree under the SB3 callback"),
            ),
            // The callback's samples change no bonus that reads neither the samples' done flags
            // nor their next observations.
            ("callback", None) => {
                for (k, p) in [
                    ("pseudo-counts", "total"),
                    ("disagreement", "total"),
                    ("ngu", "episodic"),
                ] {
                    if kind == k && !part(p).1 {
                        failures.push(format!(
                            "{kind} {p}: bonuses disagree with the SB3 callback's samples"
                        ));
                    }
                }
            }
            (_, Some(s)) if all => failures.push(format!(
                "{kind} with sabotage {s}: the cross-check did not notice"
            )),
            _ => {}
        }
        // rllte's distance mean is 0 until the first rollout ends: rollout 1's raw bonus is just
        // under 1/c = 1000 wherever the episode's memory is not empty, and 0 where it is.
        if kind == "pseudo-counts" && sabotage.is_none() {
            let raw = floats(&case["rollouts"][0]["parts"]["total"]["raw"]);
            let wrong: Vec<(usize, f64)> = raw
                .iter()
                .zip(&at)
                .enumerate()
                .filter(|(_, (&b, &p))| {
                    if p == Place::Start {
                        b != 0.0
                    } else {
                        !(b > 900.0 && b <= 1000.0)
                    }
                })
                .map(|(i, (&b, _))| (i, b))
                .collect();
            if let Some((i, b)) = wrong.first() {
                failures.push(format!(
                    "{kind} ({mode}): {} of rllte's first-rollout bonuses are not ~1/c (0 at \
                     episode starts), the first: transition {i}, {b}",
                    wrong.len()
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
