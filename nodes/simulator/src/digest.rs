//! A bitwise fingerprint of a rollout: FNV-1a over the bits of every observation entry, reward,
//! point position and point velocity, under the benchmark's fixed random actions. Any change in
//! rounding anywhere in the simulator changes it, so speed work can prove it changed nothing
//! (the pinned values in the tests), and `examples/sim_digest.rs` prints it beside a speed.

use softmanip_seeds::BenchActions;

use crate::{make, Environment, SimError};

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x100_0000_01b3;

/// FNV-1a over the little-endian bytes of `f64`s.
pub struct Digest(u64);

impl Default for Digest {
    fn default() -> Self {
        Digest(FNV_OFFSET)
    }
}

impl Digest {
    pub fn add(&mut self, v: f64) {
        for byte in v.to_bits().to_le_bytes() {
            self.0 ^= byte as u64;
            self.0 = self.0.wrapping_mul(FNV_PRIME);
        }
    }

    pub fn value(&self) -> u64 {
        self.0
    }
}

/// The digest of `steps` steps of `task` with `body` from reset seed 1, resetting (unseeded) at
/// each episode's end, with `BenchActions::new(1)`'s actions.
pub fn rollout_digest(task: &str, body: &str, steps: usize) -> Result<u64, SimError> {
    let mut env = make(task, body)?;
    let mut action = vec![0.0; env.action_dim()];
    let mut actions = BenchActions::new(1);
    let (mut pos, mut vel) = (Vec::new(), Vec::new());
    let mut digest = Digest::default();
    for v in env.reset(Some(1)) {
        digest.add(v);
    }
    for _ in 0..steps {
        actions.fill(&mut action);
        let out = env.step(&action)?;
        out.obs.iter().for_each(|&v| digest.add(v));
        digest.add(out.reward);
        env.sim().save_state(&mut pos, &mut vel);
        for p in pos.iter().chain(&vel) {
            digest.add(p[0]);
            digest.add(p[1]);
        }
        if out.terminated || out.truncated {
            env.reset(None);
        }
    }
    Ok(digest.value())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{paper_body, TASK_NAMES};

    /// Pinned at commit 152234d, whose simulator trained every committed Table I run (checked
    /// by building this digest there). Speed work must leave every bit as it is: a failure here
    /// means a change of rounding, so the grid's cells would mix two simulators. Only a
    /// deliberate change of the physics may re-pin these, with the results rerun.
    const PINNED: [(&str, u64); 5] = [
        ("Pusher-v0", 0xc7cb_0f08_1f9b_c148),
        ("Carrier-v0", 0xe5ea_ea8c_4589_d340),
        ("Lifter-v0", 0x3afc_b186_256e_4bcc),
        ("Catcher-v0", 0x749b_1ebc_cb6a_2c25),
        ("Thrower-v0", 0x86a1_826e_2326_e477),
    ];

    #[test]
    fn every_task_s_rollout_is_bit_identical_to_the_pinned_digest() {
        assert_eq!(PINNED.map(|(t, _)| t), TASK_NAMES);
        for (task, pinned) in PINNED {
            let body = paper_body(task).unwrap();
            let digest = rollout_digest(task, body, 1000).unwrap();
            assert_eq!(
                digest, pinned,
                "{task} with {body}: digest {digest:016x}, pinned {pinned:016x}"
            );
        }
    }

    #[test]
    fn the_digest_sees_a_one_ulp_change() {
        let (mut a, mut b) = (Digest::default(), Digest::default());
        a.add(0.1);
        b.add(f64::from_bits(0.1f64.to_bits() + 1));
        assert_ne!(a.value(), b.value());
    }
}
