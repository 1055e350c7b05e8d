//! TensorBoard event files: TensorBoard's own loader (tests/peers/read_tensorboard.py, in the
//! peers' venv) reads back every metric of metrics.jsonl at its global step, the config as text,
//! and, after a resume that lost updates to the checkpoint, each step once.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use serde_json::Value;

use crate::util::{peer_python, root, scratch_dir, softmanip};

fn train(run: &Path, steps: &str, resume: bool) {
    let mut args = vec![
        "train",
        "--task",
        "Pusher-v0",
        "--method",
        "decomposed-rnd",
        "--steps",
        steps,
        "--seed",
        "3",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ];
    for set in [
        "n_steps=64",
        "batch_size=32",
        "n_epochs=1",
        "obs_warmup_steps=16",
        "checkpoint_every=2",
    ] {
        args.extend(["--set", set]);
    }
    if resume {
        args.push("--resume");
    }
    let out = softmanip(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// What TensorBoard shows: scalars per tag as (step, value), texts per tag.
fn tensorboard_view(run: &Path) -> (BTreeMap<String, Vec<(u64, f64)>>, Value) {
    let out = Command::new(peer_python())
        .arg(root().join("tests/peers/read_tensorboard.py"))
        .arg(run)
        .output()
        .expect("run the TensorBoard reader");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let scalars = v["scalars"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(tag, points)| {
            let points = points
                .as_array()
                .unwrap()
                .iter()
                .map(|p| (p[0].as_u64().unwrap(), p[1].as_f64().unwrap()))
                .collect();
            (tag.clone(), points)
        })
        .collect();
    (scalars, v["texts"].clone())
}

/// metrics.jsonl as TensorBoard should show it: each numeric metric at each line's global step,
/// rounded to f32 as event files store scalars.
fn expected(run: &Path) -> BTreeMap<String, Vec<(u64, f64)>> {
    let mut series: BTreeMap<String, Vec<(u64, f64)>> = BTreeMap::new();
    for line in std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
    {
        let v: Value = serde_json::from_str(line).unwrap();
        let step = v["global_step"].as_u64().unwrap();
        for (k, x) in v.as_object().unwrap() {
            if let (true, Some(x)) = (k != "global_step", x.as_f64()) {
                series
                    .entry(k.clone())
                    .or_default()
                    .push((step, x as f32 as f64));
            }
        }
    }
    series
}

fn event_files(run: &Path) -> usize {
    std::fs::read_dir(run)
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            name.to_string_lossy().starts_with("events.out.tfevents.")
        })
        .count()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

#[test]
fn tensorboard_shows_every_metric_of_a_run_and_each_step_once_after_a_resume() {
    let base = scratch_dir("tensorboard");
    let run = base.join("run");
    train(&run, "128", false);
    assert_eq!(event_files(&run), 1);
    let (scalars, texts) = tensorboard_view(&run);
    let want = expected(&run);
    assert!(want.len() > 15, "{:?}", want.keys());
    assert_eq!(want["losses/value_loss"].len(), 2);
    assert_eq!(scalars, want);
    let config = texts["config"][0].as_str().unwrap();
    assert!(config.contains("\"lambda_object\""), "{config}");

    // Updates 3-4 in a second session, then lost, as a kill before their checkpoint would lose
    // them: the checkpoint goes back to update 2 and the next resume trains 3-6.
    let at_update_2 = base.join("checkpoint-at-update-2");
    copy_dir(&run.join("checkpoint"), &at_update_2);
    train(&run, "256", true);
    std::fs::remove_dir_all(run.join("checkpoint")).unwrap();
    copy_dir(&at_update_2, &run.join("checkpoint"));
    train(&run, "384", true);
    assert_eq!(event_files(&run), 3);
    let (scalars, _) = tensorboard_view(&run);
    let want = expected(&run);
    assert_eq!(want["losses/value_loss"].len(), 6);
    // The wall-clock metrics of updates 3-4 differ between the two sessions that trained them:
    // TensorBoard shows the last one's, as metrics.jsonl does.
    assert_eq!(scalars, want);
}
