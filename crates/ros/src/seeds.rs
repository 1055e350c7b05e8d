//! The reset-seed rule of `softmanip train`, for nodes that must not link the learning crates
//! (the simulator node resets its environment exactly as the trainer would).
//!
//! A copy of `softmanip_intrinsic::rng::derive_seed` and `softmanip_ppo::trainer::reset_seed`:
//! both are pure functions of integers; a test in `softmanip-agent-node` checks that these agree with the originals.

/// One SplitMix64 step.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed for sub-stream `stream` of `seed`.
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    splitmix64(splitmix64(seed) ^ splitmix64(stream.wrapping_mul(0xD1B5_4A32_D192_ED03)))
}

/// The seed of the reset that starts episode `episode` of environment `env_index` in a run
/// seeded `run_seed`.
pub fn reset_seed(run_seed: u64, env_index: usize, episode: u64) -> u64 {
    derive_seed(derive_seed(run_seed, 1000 + env_index as u64), episode)
}
