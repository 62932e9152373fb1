//! [`NoisyMixed`]: hide any environment's observation among noise dimensions and mix them.
use crate::env::{Env, Step};
use crate::error::{EnvError, Result};
use crate::pendulum::Pendulum;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

/// The paper's number of noise dimensions (§3.1): the noisy-mixed pendulum observes its two
/// state values beside six Gaussian noise values ([`NoisyMixed::pendulum`], [`NoisyMixed::task`]).
pub const PAPER_NOISE_DIMS: usize = 6;

/// The variance of each of the paper's noise dimensions (§3.1).
pub const PAPER_NOISE_VAR: f64 = 10.0;

/// Separates the noise stream of a seeded reset from the inner environment's stream, which is
/// seeded with the same seed.
const NOISE_STREAM: u64 = 0x9e37_79b9_7f4a_7c15;

/// Wraps an [`Env`] with `D`-dimensional observations `o`: appends `k` independent Gaussian
/// noise values `z ~ N(0, variance)`, drawn afresh every step, and observes `X [o; z]`, where
/// `X` is a `(D + k) x (D + k)` matrix with entries uniform in `[-1, 1]`, drawn once at
/// construction. Actions, rewards, flags and [`true_state`](Env::true_state) are the inner
/// environment's (so the true state is there after a terminal step when the inner
/// environment keeps it, as the pendulum does).
///
/// The noisy-mixed pendulum of the predictive-projections paper (§3.1) is
/// [`NoisyMixed::pendulum`]: `k = `[`PAPER_NOISE_DIMS`] (6), variance [`PAPER_NOISE_VAR`] (10).
///
/// `reset(Some(seed))` passes `seed` unchanged to the inner environment, so the hidden
/// trajectory is the one the inner environment alone gives under that seed and the same
/// actions; the noise is reseeded from `seed` on a separate stream.
///
/// ```
/// use pp_envs::{Env, NoisyMixed, Pendulum};
/// let mut env = NoisyMixed::pendulum(3);
/// assert_eq!((env.n_features(), env.n_actions()), (8, 3));
/// let obs = env.reset(Some(1))?;
/// assert_eq!(obs.len(), 8);
/// assert_eq!(env.true_state(), Some(vec![0.0, 0.0]));
///
/// // Any environment can be wrapped:
/// let env = NoisyMixed::new(Pendulum::with_noise(0.0)?, 2, 0.5, 42)?;
/// assert_eq!(env.n_features(), 4);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone)]
pub struct NoisyMixed<E> {
    inner: E,
    n_noise: usize,
    variance: f64,
    noise: Normal<f64>,
    /// Row-major `(D + k) x (D + k)`.
    mixing: Vec<f64>,
    rng: Xoshiro256PlusPlus,
}

impl NoisyMixed<Pendulum> {
    /// The paper's noisy-mixed pendulum: [`Pendulum::new`] with six noise dimensions of
    /// variance 10, mixed by an 8 x 8 matrix drawn from `seed`.
    pub fn pendulum(seed: u64) -> Self {
        Self::new(Pendulum::new(), PAPER_NOISE_DIMS, PAPER_NOISE_VAR, seed).expect("the paper's setting is valid")
    }
}

impl<E: Env> NoisyMixed<E> {
    /// `inner` behind the paper's noise setting (§3.1): six noise dimensions of variance 10,
    /// mixed by a matrix drawn from `seed` (for the [`tasks`](crate::tasks), or any
    /// environment).
    pub fn task(inner: E, seed: u64) -> Self {
        Self::new(inner, PAPER_NOISE_DIMS, PAPER_NOISE_VAR, seed).expect("the paper's setting is valid")
    }

    /// Wraps `inner` with `n_noise` noise dimensions of variance `variance`; the mixing matrix
    /// is drawn from a `Xoshiro256PlusPlus` seeded with `seed`, which then drives the noise
    /// until the first seeded reset. Errors if `variance` is negative or not finite, or if
    /// `n_noise` is too large for the mixing matrix to fit in memory.
    pub fn new(inner: E, n_noise: usize, variance: f64, seed: u64) -> Result<Self> {
        if !(variance.is_finite() && variance >= 0.0) {
            return Err(EnvError::invalid("noise variance", variance, "finite and >= 0"));
        }
        let noise = Normal::new(0.0, variance.sqrt())
            .map_err(|_| EnvError::invalid("noise variance", variance, "finite and >= 0"))?;
        let fits = |w: &usize| w.checked_mul(*w).is_some_and(|n| n <= isize::MAX as usize / 8);
        let width = inner.n_features().checked_add(n_noise).filter(fits).ok_or_else(|| {
            EnvError::invalid(
                "n_noise",
                n_noise,
                "small enough for the (D + k) x (D + k) mixing matrix to fit in memory",
            )
        })?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mixing = (0..width * width).map(|_| rng.random_range(-1.0..=1.0)).collect();
        Ok(Self { inner, n_noise, variance, noise, mixing, rng })
    }

    /// The mixing matrix `X`, row-major, `n_features() x n_features()`.
    pub fn mixing(&self) -> &[f64] {
        &self.mixing
    }

    /// The number of noise dimensions `k`.
    pub fn n_noise(&self) -> usize {
        self.n_noise
    }

    /// The variance of each noise dimension.
    pub fn variance(&self) -> f64 {
        self.variance
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// The wrapped environment, mutably. To start from a chosen state, call for example
    /// `Pendulum::reset_to` on it and pass the observation it returns to [`mix`](Self::mix).
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }

    /// Unwraps the inner environment.
    pub fn into_inner(self) -> E {
        self.inner
    }

    /// `X [obs; z]` with fresh noise `z`. Errors if `obs` does not have the inner width.
    pub fn mix(&mut self, obs: &[f64]) -> Result<Vec<f64>> {
        let expected = self.inner.n_features();
        if obs.len() != expected {
            return Err(EnvError::ObservationWidth { expected, found: obs.len() });
        }
        let mut full = obs.to_vec();
        full.extend((0..self.n_noise).map(|_| self.noise.sample(&mut self.rng)));
        let width = full.len();
        Ok(self.mixing.chunks_exact(width).map(|row| row.iter().zip(&full).map(|(x, v)| x * v).sum()).collect())
    }
}

impl<E: Env> Env for NoisyMixed<E> {
    fn n_actions(&self) -> usize {
        self.inner.n_actions()
    }

    fn n_features(&self) -> usize {
        self.inner.n_features() + self.n_noise
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ NOISE_STREAM);
        }
        let obs = self.inner.reset(seed)?;
        self.mix(&obs)
    }

    fn step(&mut self, action: usize) -> Result<Step> {
        let step = self.inner.step(action)?;
        Ok(Step { obs: self.mix(&step.obs)?, ..step })
    }

    fn true_state(&self) -> Option<Vec<f64>> {
        self.inner.true_state()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_check_env() {
        crate::check_env(&mut NoisyMixed::pendulum(0)).unwrap();
    }

    #[test]
    fn mixing_is_seeded_and_in_range() {
        let a = NoisyMixed::pendulum(5);
        assert_eq!(a.mixing().len(), 64);
        assert!(a.mixing().iter().all(|x| (-1.0..=1.0).contains(x)));
        assert_eq!(a.mixing(), NoisyMixed::pendulum(5).mixing());
        assert_ne!(a.mixing(), NoisyMixed::pendulum(6).mixing());
        assert_eq!((a.n_noise(), a.variance()), (PAPER_NOISE_DIMS, PAPER_NOISE_VAR));
        // The paper's §3.1 setting.
        assert_eq!((PAPER_NOISE_DIMS, PAPER_NOISE_VAR), (6, 10.0));
    }

    #[test]
    fn true_state_after_a_terminal_step() {
        // Without noise the observation is X [theta, theta_dot; 0]: the terminal observation
        // is the mix of the true state the pendulum fell to.
        let mut env = NoisyMixed::new(Pendulum::with_noise(0.0).unwrap(), 1, 0.0, 3).unwrap();
        env.reset(Some(0)).unwrap();
        let step = loop {
            let step = env.step(0).unwrap();
            if step.terminated {
                break step;
            }
        };
        let state = env.true_state().expect("the true state after the terminal step");
        assert!(state[0].abs() > std::f64::consts::FRAC_PI_2, "{state:?}");
        let x = env.mixing().to_vec();
        for (i, &o) in step.obs.iter().enumerate() {
            let expected = x[3 * i] * state[0] + x[3 * i + 1] * state[1];
            assert!((o - expected).abs() < 1e-12, "{o} vs {expected}");
        }
        assert_eq!(env.true_state(), env.inner().true_state());
        assert!(matches!(env.step(0), Err(EnvError::NeedsReset)));
        env.reset(Some(0)).unwrap();
        assert_eq!(env.true_state(), Some(vec![0.0, 0.0]));
    }

    #[test]
    fn without_noise_the_observation_is_the_mixed_inner_one() {
        let mut env = NoisyMixed::new(Pendulum::new(), 1, 0.0, 9).unwrap();
        env.reset(Some(2)).unwrap();
        let step = env.step(2).unwrap();
        let x = env.mixing().to_vec();
        let state = env.true_state().unwrap();
        for (i, &o) in step.obs.iter().enumerate() {
            let expected = x[3 * i] * state[0] + x[3 * i + 1] * state[1];
            assert!((o - expected).abs() < 1e-12, "{o} vs {expected}");
        }
    }

    #[test]
    fn hidden_trajectory_is_the_inner_envs() {
        let mut plain = Pendulum::new();
        let mut noisy = NoisyMixed::pendulum(1);
        plain.reset(Some(4)).unwrap();
        noisy.reset(Some(4)).unwrap();
        for a in [0, 2, 2, 1] {
            let p = plain.step(a).unwrap();
            let n = noisy.step(a).unwrap();
            assert_eq!(noisy.true_state(), Some(p.obs));
            assert_eq!((n.reward, n.terminated, n.truncated), (p.reward, p.terminated, p.truncated));
        }
    }

    #[test]
    fn noise_has_the_requested_variance() {
        let mut env = NoisyMixed::new(Pendulum::new(), 1, 4.0, 0).unwrap();
        // With a zero inner observation, obs[0] = X[0][2] z.
        let n = 4000;
        let mut sum_sq = 0.0;
        for _ in 0..n {
            let obs = env.mix(&[0.0, 0.0]).unwrap();
            sum_sq += obs[0] * obs[0];
        }
        let expected = 4.0 * env.mixing()[2].powi(2);
        let measured = sum_sq / n as f64;
        assert!((measured / expected - 1.0).abs() < 0.1, "{measured} vs {expected}");
    }

    #[test]
    fn rejects_bad_variance_and_width() {
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            let err = NoisyMixed::new(Pendulum::new(), 6, bad, 0).unwrap_err();
            assert!(err.to_string().contains("noise variance"), "{err}");
        }
        let err = NoisyMixed::new(Pendulum::new(), usize::MAX, 1.0, 0).unwrap_err();
        assert!(err.to_string().contains("n_noise"), "{err}");
        let err = NoisyMixed::pendulum(0).mix(&[1.0]).unwrap_err();
        assert!(matches!(err, EnvError::ObservationWidth { expected: 2, found: 1 }));
    }
}
