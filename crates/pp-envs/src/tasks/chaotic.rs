//! A chaotic map beside a controlled coordinate.
use crate::env::{Env, Step, check_action};
use crate::error::{EnvError, Result};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

/// The push of each action on `y` (before noise).
pub const PUSHES: [f64; 3] = [-0.5, 0.0, 0.5];
/// How much of `y` persists from one step to the next.
pub const Y_DECAY: f64 = 0.8;
/// The standard deviation of the Gaussian noise added to `y` each step.
pub const Y_NOISE: f64 = 0.05;

/// State and observation `[x, y]` with `x' = 1 - 2 x^2` (the Chebyshev map, chaotic on
/// `[-1, 1]`) and `y' = Y_DECAY y + PUSHES[a] + noise` (Gaussian, standard deviation
/// [`Y_NOISE`]). Rewards are 0 and episodes never end (collectors impose a limit). Episodes
/// start with `x` and `y` uniform in `[-1, 1]`.
///
/// `x'` is a deterministic function of `x`, yet under the map's invariant (arcsine) density
/// `x` and `x'` are uncorrelated (`E[x (1 - 2 x^2)] = 0`), so no linear method can tell `x`
/// from noise; `y` is linearly predictable and controlled by the action.
///
/// ```
/// use pp_envs::{Env, tasks::ChaoticMap};
/// let mut env = ChaoticMap::new();
/// let x = env.reset(Some(4))?[0];
/// let step = env.step(0)?;
/// assert_eq!(step.obs[0], 1.0 - 2.0 * x * x);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone)]
pub struct ChaoticMap {
    state: Option<[f64; 2]>,
    rng: Xoshiro256PlusPlus,
}

impl Default for ChaoticMap {
    fn default() -> Self {
        Self::new()
    }
}

impl ChaoticMap {
    /// The task, not yet reset (its random stream seeded with 0).
    pub fn new() -> Self {
        Self { state: None, rng: Xoshiro256PlusPlus::seed_from_u64(0) }
    }
}

impl Env for ChaoticMap {
    fn n_actions(&self) -> usize {
        PUSHES.len()
    }

    fn n_features(&self) -> usize {
        2
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        let state = [self.rng.random_range(-1.0..=1.0), self.rng.random_range(-1.0..=1.0)];
        self.state = Some(state);
        Ok(state.to_vec())
    }

    fn step(&mut self, action: usize) -> Result<Step> {
        check_action(action, PUSHES.len())?;
        let [x, y] = self.state.ok_or(EnvError::NeedsReset)?;
        let noise = Normal::new(0.0, Y_NOISE).expect("a valid constant");
        // For |x| <= 1, x * x <= 1 in floating point too, so x' stays in [-1, 1].
        let next = [1.0 - 2.0 * x * x, Y_DECAY * y + PUSHES[action] + noise.sample(&mut self.rng)];
        self.state = Some(next);
        Ok(Step { obs: next.to_vec(), reward: 0.0, terminated: false, truncated: false })
    }

    /// `[x, y]`, the same as the observation.
    fn true_state(&self) -> Option<Vec<f64>> {
        self.state.map(|s| s.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_check_env() {
        crate::check_env(&mut ChaoticMap::new()).unwrap();
    }

    #[test]
    fn x_stays_in_range_and_is_uncorrelated_with_its_successor() {
        let mut env = ChaoticMap::new();
        let (mut sxy, mut sxx, n) = (0.0, 0.0, 20_000);
        let mut x = env.reset(Some(1)).unwrap()[0];
        for _ in 0..n {
            let next = env.step(1).unwrap().obs[0];
            assert!((-1.0..=1.0).contains(&next));
            sxy += x * next;
            sxx += x * x;
            x = next;
        }
        assert!((sxy / sxx).abs() < 0.05, "{}", sxy / sxx);
    }
}
