//! Development check for simulator speed work: a bitwise digest of every task's trajectory under
//! fixed random actions (any change in rounding changes it), and single-thread steps per second
//! measured the way `softmanip bench sim` measures them.
//!
//! `cargo run --release -p softmanip-sim --example sim_digest -- [STEPS] [TASK]`

use softmanip_seeds::BenchActions;
use softmanip_sim::{make, Environment, TASK_NAMES};
use std::time::Instant;

/// FNV-1a over the bits of every observation entry and reward.
fn mix(h: &mut u64, v: f64) {
    for byte in v.to_bits().to_le_bytes() {
        *h ^= byte as u64;
        *h = h.wrapping_mul(0x100_0000_01b3);
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let steps: usize = args.get(1).map_or(3000, |s| s.parse().unwrap());
    let only = args.get(2).cloned();
    for task in TASK_NAMES {
        if only.as_deref().is_some_and(|t| t != task) {
            continue;
        }
        let mut env = make(task, "carry_bot").unwrap();
        let mut action = vec![0.0; env.action_dim()];
        let mut actions = BenchActions::new(1);
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for v in env.reset(Some(1)) {
            mix(&mut h, v);
        }
        let start = Instant::now();
        for _ in 0..steps {
            actions.fill(&mut action);
            let out = env.step(&action).unwrap();
            for &v in &out.obs {
                mix(&mut h, v);
            }
            mix(&mut h, out.reward);
            let robot = env.robot_state();
            for p in robot.positions {
                mix(&mut h, p[0]);
                mix(&mut h, p[1]);
            }
            if out.terminated || out.truncated {
                env.reset(None);
            }
        }
        let secs = start.elapsed().as_secs_f64();
        println!(
            "{task:11} digest {h:016x}  ({steps} steps, {:.0} steps/s incl. digest)",
            steps as f64 / secs
        );
    }
}
