//! [`Distractor`]: append a perfectly predictable, uncontrolled, reward-irrelevant oscillator to
//! any environment's observation.
use crate::env::{Env, Step};
use crate::error::{EnvError, Result};
use crate::noisy::NoisyMixed;
use crate::pendulum::Pendulum;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use std::f64::consts::TAU;

/// Separates the phase stream of a seeded reset from the inner environment's stream, which is
/// seeded with the same seed.
const PHASE_STREAM: u64 = 0xd1b5_4a32_d192_ed03;

/// The distractor of docs/extensions.md: amplitude 5 in each coordinate.
pub const DEFAULT_DISTRACTOR_AMPLITUDE: f64 = 5.0;
/// The distractor's default rate: 0.3 radians per step.
pub const DEFAULT_DISTRACTOR_RATE: f64 = 0.3;

/// Wraps an [`Env`] with `D`-dimensional observations `o` and observes `[o; x]`, where
/// `x = amplitude (cos phi_t, sin phi_t)` is an oscillator that turns by the fixed angle `rate`
/// every step (`x_{t+1}` is `x_t` rotated by `rate`), whatever the action: perfectly
/// predictable, uncontrolled, and irrelevant to the reward. The phase `phi_0` is uniform in
/// `[0, 2 pi)` at every reset. Actions, rewards, flags and [`true_state`](Env::true_state) are
/// the inner environment's; [`oscillator`](Self::oscillator) gives `x`.
///
/// Wrapped in [`NoisyMixed`] the oscillator is mixed in with the noise: this is the task where
/// the predictive-projection objective prefers the distractor to the pendulum
/// ([`Distractor::noisy_pendulum`]; docs/extensions.md).
///
/// `reset(Some(seed))` passes `seed` unchanged to the inner environment (so the hidden
/// trajectory is the inner environment's under that seed) and draws the phase from `seed` on a
/// separate stream.
///
/// ```
/// use pp_envs::{Distractor, Env, Pendulum};
/// let mut env = Distractor::new(Pendulum::new(), 5.0, 0.3)?;
/// assert_eq!(env.n_features(), 4);
/// let obs = env.reset(Some(1))?;
/// assert_eq!(env.true_state(), Some(vec![0.0, 0.0]));
/// let x = env.oscillator();
/// assert!((x[0].hypot(x[1]) - 5.0).abs() < 1e-12 && obs[2..] == x[..]);
/// // The noisy-mixed pendulum with the distractor mixed in: 2 + 2 + 6 dimensions.
/// let env = Distractor::noisy_pendulum(5.0, 0.3, 7)?;
/// assert_eq!(env.n_features(), 10);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Distractor<E> {
    inner: E,
    amplitude: f64,
    rate: f64,
    phase: f64,
    rng: Xoshiro256PlusPlus,
}

impl Distractor<Pendulum> {
    /// The noisy-mixed pendulum of the paper (§3.1: six noise dimensions of variance 10) with
    /// the distractor inside the mix: `NoisyMixed::task(Distractor::new(Pendulum::new(),
    /// amplitude, rate)?, seed)`, a 10 x 10 mixing matrix drawn from `seed`.
    ///
    /// Errors as [`Distractor::new`].
    pub fn noisy_pendulum(amplitude: f64, rate: f64, seed: u64) -> Result<NoisyMixed<Self>> {
        Ok(NoisyMixed::task(Self::new(Pendulum::new(), amplitude, rate)?, seed))
    }
}

impl<E: Env> Distractor<E> {
    /// Wraps `inner` with an oscillator of `amplitude` (finite, `>= 0`) in each coordinate,
    /// turning by `rate` radians (finite) per step. The phase of the first reset without a
    /// seed is drawn from a generator seeded with 0.
    ///
    /// Errors: [`EnvError::InvalidParameter`] for an amplitude or rate that is not finite, or a
    /// negative amplitude.
    pub fn new(inner: E, amplitude: f64, rate: f64) -> Result<Self> {
        if !(amplitude.is_finite() && amplitude >= 0.0) {
            return Err(EnvError::invalid("distractor amplitude", amplitude, "finite and >= 0"));
        }
        if !rate.is_finite() {
            return Err(EnvError::invalid("distractor rate", rate, "finite (radians per step)"));
        }
        Ok(Self { inner, amplitude, rate, phase: 0.0, rng: Xoshiro256PlusPlus::seed_from_u64(0) })
    }

    /// The oscillator's amplitude.
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// The angle the oscillator turns by each step, in radians.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// The oscillator's current position `amplitude (cos phi, sin phi)`: the last two entries
    /// of the latest observation.
    pub fn oscillator(&self) -> [f64; 2] {
        [self.amplitude * self.phase.cos(), self.amplitude * self.phase.sin()]
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// Unwraps the inner environment.
    pub fn into_inner(self) -> E {
        self.inner
    }

    fn observe(&self, mut obs: Vec<f64>) -> Vec<f64> {
        obs.extend(self.oscillator());
        obs
    }
}

impl<E: Env> Env for Distractor<E> {
    fn n_actions(&self) -> usize {
        self.inner.n_actions()
    }

    fn n_features(&self) -> usize {
        self.inner.n_features() + 2
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ PHASE_STREAM);
        }
        self.phase = self.rng.random_range(0.0..TAU);
        let obs = self.inner.reset(seed)?;
        Ok(self.observe(obs))
    }

    fn step(&mut self, action: usize) -> Result<Step> {
        let step = self.inner.step(action)?;
        // The phase stays in [0, 2 pi) so that cos and sin keep full precision.
        self.phase = (self.phase + self.rate).rem_euclid(TAU);
        Ok(Step { obs: self.observe(step.obs), ..step })
    }

    fn true_state(&self) -> Option<Vec<f64>> {
        self.inner.true_state()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_check_env_alone_and_mixed() {
        crate::check_env(&mut Distractor::new(Pendulum::new(), 5.0, 0.3).unwrap()).unwrap();
        crate::check_env(&mut Distractor::noisy_pendulum(5.0, 0.3, 2).unwrap()).unwrap();
    }

    #[test]
    fn the_oscillator_turns_by_the_rate_whatever_the_action() {
        let (amp, rate) = (5.0, 0.3);
        let mut env = Distractor::new(Pendulum::new(), amp, rate).unwrap();
        let mut x = env.reset(Some(3)).unwrap()[2..].to_vec();
        for a in [0, 2, 1, 2, 0, 0, 1] {
            let step = env.step(a).unwrap();
            let y = &step.obs[2..];
            let rotated = [rate.cos() * x[0] - rate.sin() * x[1], rate.sin() * x[0] + rate.cos() * x[1]];
            assert!((y[0] - rotated[0]).abs() < 1e-12 && (y[1] - rotated[1]).abs() < 1e-12, "{y:?} vs {rotated:?}");
            assert!((y[0].hypot(y[1]) - amp).abs() < 1e-12);
            assert_eq!(y, env.oscillator());
            x = y.to_vec();
            if step.terminated {
                break;
            }
        }
    }

    #[test]
    fn the_hidden_trajectory_and_rewards_are_the_inner_envs() {
        let mut plain = Pendulum::new();
        let mut env = Distractor::new(Pendulum::new(), 2.0, 0.7).unwrap();
        assert_eq!(&env.reset(Some(4)).unwrap()[..2], &plain.reset(Some(4)).unwrap()[..]);
        for a in [0, 2, 2, 1, 0] {
            let (p, d) = (plain.step(a).unwrap(), env.step(a).unwrap());
            assert_eq!(&d.obs[..2], &p.obs[..]);
            assert_eq!(env.true_state(), Some(p.obs));
            assert_eq!((d.reward, d.terminated, d.truncated), (p.reward, p.terminated, p.truncated));
        }
    }

    #[test]
    fn the_phase_is_seeded_and_varies_between_resets() {
        let mut a = Distractor::new(Pendulum::new(), 5.0, 0.3).unwrap();
        let mut b = Distractor::new(Pendulum::new(), 5.0, 0.3).unwrap();
        assert_eq!(a.reset(Some(9)).unwrap(), b.reset(Some(9)).unwrap());
        let first = a.oscillator();
        assert_ne!(a.reset(None).unwrap()[2..], first[..]);
        assert_ne!(b.reset(Some(10)).unwrap()[2..], first[..]);
        // Mixed: the same seed gives the same observations.
        let mut m1 = Distractor::noisy_pendulum(5.0, 0.3, 1).unwrap();
        let mut m2 = Distractor::noisy_pendulum(5.0, 0.3, 1).unwrap();
        assert_eq!(m1.reset(Some(5)).unwrap(), m2.reset(Some(5)).unwrap());
        assert_eq!(m1.step(2).unwrap().obs, m2.step(2).unwrap().obs);
        assert_eq!(m1.inner().oscillator(), m2.inner().oscillator());
    }

    #[test]
    fn rejects_bad_amplitude_and_rate() {
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let err = Distractor::new(Pendulum::new(), bad, 0.3).unwrap_err();
            assert!(err.to_string().contains("distractor amplitude"), "{err}");
        }
        for bad in [f64::NAN, f64::NEG_INFINITY] {
            let err = Distractor::new(Pendulum::new(), 5.0, bad).unwrap_err();
            assert!(err.to_string().contains("distractor rate"), "{err}");
        }
        // Amplitude 0: a constant zero pair, still a valid environment.
        let mut env = Distractor::new(Pendulum::new(), 0.0, 0.3).unwrap();
        assert_eq!(&env.reset(Some(1)).unwrap()[2..], &[0.0, 0.0]);
    }
}
