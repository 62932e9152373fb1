//! Reproducible seeds: SplitMix64's finaliser and the streams derived from it.

/// SplitMix64's finaliser.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Independent, reproducible seeds: SplitMix64 of the experiment seed, the run and a stream.
pub fn sub_seed(seed: u64, run: usize, stream: u64) -> u64 {
    mix64(mix64(mix64(seed) ^ run as u64) ^ stream)
}

/// A uniformly random action for `state`, fixed by `seed` and the state's bits (LSTDQ needs a
/// deterministic function of the state; distinct states get independent actions).
pub fn hashed_random_action(state: &[f64], seed: u64, n_actions: usize) -> usize {
    let h = state.iter().fold(mix64(seed), |h, v| mix64(h ^ v.to_bits()));
    (h % n_actions as u64) as usize
}
