//! Where every random number of a run comes from, in one place, so that the in-process trainer, the
//! nodes and the tools derive the same seeds from a run's seed without linking each other.
//!
//! The seed tree of a run seeded `s` (streams are [`derive_seed`] sub-streams of `s`):
//! - 0: the policy's initial weights; 2: PPO's minibatch order and action noise; 3: the random
//!   actions of the observation warm-up (all drawn in `softmanip_ppo::trainer`);
//! - 1: the intrinsic-reward module (its weights and minibatch order);
//! - `1000 + e`, then episode `k`: the reset of environment `e`'s episode `k` ([`reset_seed`]),
//!   which is what the simulator node resets with when it plays environment `e` of a run;
//! - of the evaluation seed, `2_000_000 + k`: evaluation episode `k`'s reset
//!   ([`eval_reset_seed`]), and `3_000_000 + k` its sampled actions when evaluation samples.
//!
//! Two generators: [`Rng`] (xoshiro256**, its state a checkpointable four integers) for the
//! learners, and [`SplitMix64`] for the simulator's Catcher layouts and gait searches.

mod splitmix;
mod xoshiro;

pub use splitmix::SplitMix64;
pub use xoshiro::Rng;

/// One SplitMix64 step: a good 64-bit mixer, also used to derive independent seeds.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed for a named sub-stream, so that e.g. the RND modules and the policy do not share numbers.
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    splitmix64(splitmix64(seed) ^ splitmix64(stream.wrapping_mul(0xD1B5_4A32_D192_ED03)))
}

/// The seed of the reset that starts episode `episode` of environment `env_index` in a run seeded
/// `run_seed`.
pub fn reset_seed(run_seed: u64, env_index: usize, episode: u64) -> u64 {
    derive_seed(derive_seed(run_seed, 1000 + env_index as u64), episode)
}

/// The reset seed of evaluation episode `k` of an evaluation seeded with `seed`.
pub fn eval_reset_seed(seed: u64, k: usize) -> u64 {
    derive_seed(seed, 2_000_000 + k as u64)
}

/// The benchmarks' and digests' random actions: xorshift64*, uniform in [0.6, 1.6) (EvoGym's
/// actuator range), the same on every run of a seed.
#[derive(Debug, Clone)]
pub struct BenchActions(u64);

impl BenchActions {
    pub fn new(seed: u64) -> Self {
        // Odd, so the xorshift state is never zero.
        BenchActions(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn fill(&mut self, out: &mut [f64]) {
        let state = &mut self.0;
        for a in out.iter_mut() {
            *state ^= *state >> 12;
            *state ^= *state << 25;
            *state ^= *state >> 27;
            let r = state.wrapping_mul(0x2545_F491_4F6C_DD1D);
            *a = 0.6 + (r >> 11) as f64 / (1u64 << 53) as f64;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pinned values: a change here changes every run's resets and every recorded digest.
    #[test]
    fn the_seed_tree_is_pinned() {
        assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
        // The simulator's stream is the same mixer over a counter.
        let mut stream = SplitMix64(0);
        assert_eq!(stream.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(stream.next_u64(), splitmix64(0x9E37_79B9_7F4A_7C15));
        let r = reset_seed(3, 1, 7);
        assert_eq!(r, derive_seed(derive_seed(3, 1001), 7));
        assert_ne!(reset_seed(3, 1, 7), reset_seed(3, 2, 7));
        assert_ne!(eval_reset_seed(3, 0), eval_reset_seed(3, 1));
    }
}
