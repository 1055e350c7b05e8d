//! Development check for simulator speed work: each task's rollout digest (`softmanip_sim::digest`;
//! any change in rounding changes it) and the steps per second of that rollout on one thread,
//! digest included.
//!
//! `cargo run --release -p softmanip-sim --example sim_digest -- [STEPS] [TASK] [BODY]`
//! (BODY defaults to each task's paper body, the one the pinned digests in the tests use).

use softmanip_sim::digest::rollout_digest;
use softmanip_sim::{paper_body, TASK_NAMES};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let steps: usize = args
        .get(1)
        .map_or(3000, |s| s.parse().expect("STEPS: a number"));
    let only = args.get(2).cloned();
    for task in TASK_NAMES {
        if only.as_deref().is_some_and(|t| t != task) {
            continue;
        }
        let body = args.get(3).cloned().unwrap_or_else(|| {
            paper_body(task)
                .expect("every task has a paper body")
                .into()
        });
        let start = Instant::now();
        let digest = rollout_digest(task, &body, steps).expect("the rollout runs");
        let secs = start.elapsed().as_secs_f64();
        println!(
            "{task:11} {body:12} digest {digest:016x}  ({steps} steps, {:.0} steps/s incl. digest)",
            steps as f64 / secs
        );
    }
}
