//! A cart whose velocity is set by the action at every step and whose position integrates it.
use crate::env::{Env, Step, check_action};
use crate::error::{EnvError, Result};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

/// The velocity each action sets (before noise), m/s.
pub const VELOCITIES: [f64; 3] = [-1.0, 0.0, 1.0];
/// The standard deviation of the Gaussian noise added to the set velocity, m/s.
pub const VELOCITY_NOISE: f64 = 0.1;
/// Seconds per step.
pub const DT: f64 = 0.1;
/// The episode terminates with reward -1 once `|x|` exceeds this, m.
pub const X_LIMIT: f64 = 1.0;

/// The velocity-set-by-action cart: state and observation `[x, v]`; action `a` sets
/// `v' = VELOCITIES[a] + noise` (Gaussian, standard deviation [`VELOCITY_NOISE`]) and the
/// position integrates it, `x' = x + DT v'`. The episode terminates with reward -1 once
/// `|x| > X_LIMIT`; other steps give 0. Episodes start at `x` uniform in `[-0.5, 0.5]`, `v = 0`.
///
/// The velocity has no memory of its own (the next velocity does not depend on the current
/// one), so methods that look for slowly changing directions, such as TICA, miss it, while
/// it is exactly what the action controls.
///
/// ```
/// use pp_envs::{Env, tasks::VelocityCart};
/// let mut env = VelocityCart::new();
/// let x0 = env.reset(Some(2))?[0];
/// let step = env.step(2)?;
/// assert!((step.obs[0] - (x0 + 0.1 * step.obs[1])).abs() < 1e-12 && step.obs[1] > 0.5);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone)]
pub struct VelocityCart {
    state: Option<[f64; 2]>,
    rng: Xoshiro256PlusPlus,
}

impl Default for VelocityCart {
    fn default() -> Self {
        Self::new()
    }
}

impl VelocityCart {
    /// A cart, not yet reset (its random stream seeded with 0).
    pub fn new() -> Self {
        Self { state: None, rng: Xoshiro256PlusPlus::seed_from_u64(0) }
    }
}

impl Env for VelocityCart {
    fn n_actions(&self) -> usize {
        VELOCITIES.len()
    }

    fn n_features(&self) -> usize {
        2
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        let state = [self.rng.random_range(-0.5..=0.5), 0.0];
        self.state = Some(state);
        Ok(state.to_vec())
    }

    fn step(&mut self, action: usize) -> Result<Step> {
        check_action(action, VELOCITIES.len())?;
        let [x, _] = self.state.ok_or(EnvError::NeedsReset)?;
        let noise = Normal::new(0.0, VELOCITY_NOISE).expect("a valid constant");
        let v = VELOCITIES[action] + noise.sample(&mut self.rng);
        let next = [x + DT * v, v];
        let terminated = next[0].abs() > X_LIMIT;
        self.state = if terminated { None } else { Some(next) };
        Ok(Step { obs: next.to_vec(), reward: if terminated { -1.0 } else { 0.0 }, terminated, truncated: false })
    }

    /// `[x, v]`, the same as the observation; `None` after termination.
    fn true_state(&self) -> Option<Vec<f64>> {
        self.state.map(|s| s.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_check_env() {
        crate::check_env(&mut VelocityCart::new()).unwrap();
    }

    #[test]
    fn leaving_the_track_terminates() {
        let mut env = VelocityCart::new();
        env.reset(Some(0)).unwrap();
        let mut steps = 0;
        loop {
            steps += 1;
            let step = env.step(2).unwrap();
            if step.terminated {
                assert_eq!(step.reward, -1.0);
                assert!(step.obs[0] > X_LIMIT);
                break;
            }
            assert!(steps < 100);
        }
        assert!(env.true_state().is_none() && matches!(env.step(0), Err(EnvError::NeedsReset)));
    }
}
