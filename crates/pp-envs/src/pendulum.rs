//! The inverted pendulum on a cart of Lagoudakis and Parr (2003).
//!
//! ## Reference
//!
//! M. G. Lagoudakis and R. Parr, "Least-squares policy iteration", JMLR 4, 2003, §9.2
//! (after Wang, Tanaka and Griffin, 1996); the predictive-projections paper (Sprague, IJCAI
//! 2009) §3.1 uses it unchanged.
use crate::env::{Env, Step, check_action};
use crate::error::{EnvError, Result};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use std::f64::consts::FRAC_PI_2;

/// Gravity `g`, m/s^2.
pub const GRAVITY: f64 = 9.8;
/// Mass of the pendulum `m`, kg.
pub const PENDULUM_MASS: f64 = 2.0;
/// Mass of the cart `M`, kg.
pub const CART_MASS: f64 = 8.0;
/// Length of the pendulum `l`, m.
pub const LENGTH: f64 = 0.5;
/// `alpha = 1 / (m + M)`.
pub const ALPHA: f64 = 1.0 / (PENDULUM_MASS + CART_MASS);
/// The force of actions 0, 1 and 2 (left, none, right), N.
pub const FORCES: [f64; 3] = [-50.0, 0.0, 50.0];
/// The default half-width of the uniform noise added to the force, N.
pub const FORCE_NOISE: f64 = 10.0;
/// The largest force noise amplitude [`Pendulum::with_noise`] accepts, N (far beyond any
/// useful value; the bound keeps the noise's range a finite number).
pub const MAX_FORCE_NOISE: f64 = 1e9;
/// How long each action's force is held, s.
pub const STEP_SECONDS: f64 = 0.1;
/// The discount factor of the task.
pub const DISCOUNT: f64 = 0.95;
/// RK4 sub-steps per 0.1 s step (h = 5 ms; the reference trajectories agree to 3e-8).
const SUBSTEPS: usize = 20;

/// The angular acceleration `theta''` at angle `theta` (rad, 0 upright), angular velocity
/// `theta_dot` (rad/s) and force `force` (N) on the cart:
///
/// ```text
/// theta'' = (g sin(theta) - alpha m l theta'^2 sin(2 theta) / 2 - alpha cos(theta) u)
///           / (4 l / 3 - alpha m l cos^2(theta))
/// ```
pub fn angular_acceleration(theta: f64, theta_dot: f64, force: f64) -> f64 {
    let (sin, cos) = theta.sin_cos();
    let m_l = PENDULUM_MASS * LENGTH;
    let numerator =
        // sin(2 theta) / 2 = sin(theta) cos(theta): one transcendental call, not two.
        GRAVITY * sin - ALPHA * m_l * theta_dot * theta_dot * (sin * cos) - ALPHA * cos * force;
    numerator / (4.0 * LENGTH / 3.0 - ALPHA * m_l * cos * cos)
}

/// The noise-free state `[theta, theta_dot]` after holding `force` for one 0.1 s step from
/// `state` (classical Runge-Kutta, 20 sub-steps). Termination is not applied.
///
/// ```
/// use pp_envs::pendulum::advance;
/// let [theta, theta_dot] = advance([0.1, 0.0], 0.0);
/// assert!((theta - 0.108740617909).abs() < 1e-9 && (theta_dot - 0.177287378470).abs() < 1e-9);
/// ```
pub fn advance(state: [f64; 2], force: f64) -> [f64; 2] {
    let f = |[theta, theta_dot]: [f64; 2]| [theta_dot, angular_acceleration(theta, theta_dot, force)];
    let axpy = |s: [f64; 2], h: f64, k: [f64; 2]| [s[0] + h * k[0], s[1] + h * k[1]];
    let h = STEP_SECONDS / SUBSTEPS as f64;
    let mut s = state;
    for _ in 0..SUBSTEPS {
        let k1 = f(s);
        let k2 = f(axpy(s, h / 2.0, k1));
        let k3 = f(axpy(s, h / 2.0, k2));
        let k4 = f(axpy(s, h, k3));
        s = [0, 1].map(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
    s
}

/// The inverted pendulum: observation `[theta, theta_dot]`, actions 0, 1, 2 = -50, 0, +50 N
/// (plus uniform noise in `[-10, 10]` N), each held for 0.1 s. The episode terminates with
/// reward -1 when `|theta| > pi/2`; every other step gives 0. Episodes start upright and
/// stationary; [`reset_to`](Pendulum::reset_to) starts from any state. Discount:
/// [`DISCOUNT`]. There is no time limit: collectors impose one.
///
/// The force noise comes from the pendulum's own `Xoshiro256PlusPlus`, seeded with 0 at
/// construction and reseeded by `reset(Some(seed))`.
///
/// ```
/// use pp_envs::{Env, Pendulum};
/// let mut env = Pendulum::new();
/// assert_eq!(env.reset(Some(7))?, vec![0.0, 0.0]);
/// let step = env.step(2)?; // push right: the pole falls left
/// assert!(step.obs[0] < 0.0 && !step.terminated);
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Pendulum {
    noise: f64,
    /// The state behind the last observation (kept after a terminal step, for
    /// [`Env::true_state`]); `None` before the first reset.
    state: Option<[f64; 2]>,
    /// The last step terminated: stepping needs a reset first.
    terminated: bool,
    rng: Xoshiro256PlusPlus,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    /// The paper's pendulum, with force noise uniform in `[-10, 10]` N.
    pub fn new() -> Self {
        Self { noise: FORCE_NOISE, state: None, terminated: false, rng: Xoshiro256PlusPlus::seed_from_u64(0) }
    }

    /// A pendulum whose force noise is uniform in `[-amplitude, amplitude]` N (0: noise-free;
    /// the paper's is [`FORCE_NOISE`], 10 N). Errors if `amplitude` is negative, not finite, or
    /// above [`MAX_FORCE_NOISE`].
    pub fn with_noise(amplitude: f64) -> Result<Self> {
        if !(amplitude.is_finite() && (0.0..=MAX_FORCE_NOISE).contains(&amplitude)) {
            return Err(EnvError::invalid("force noise amplitude", amplitude, "finite, >= 0 and at most 1e9 (N)"));
        }
        Ok(Self { noise: amplitude, ..Self::new() })
    }

    /// The half-width of the force noise, N.
    pub fn noise(&self) -> f64 {
        self.noise
    }

    /// Starts an episode from `[theta, theta_dot]` instead of upright, keeping the random
    /// stream, and returns the observation. Errors if a value is not finite. A start beyond
    /// `|theta| > pi/2` is allowed; its first step terminates.
    pub fn reset_to(&mut self, theta: f64, theta_dot: f64) -> Result<Vec<f64>> {
        for (name, value) in [("theta", theta), ("theta_dot", theta_dot)] {
            if !value.is_finite() {
                return Err(EnvError::invalid(name, value, "finite"));
            }
        }
        self.state = Some([theta, theta_dot]);
        self.terminated = false;
        Ok(vec![theta, theta_dot])
    }

    /// The current `[theta, theta_dot]`, or `None` before a reset and after termination.
    pub fn state(&self) -> Option<[f64; 2]> {
        self.state.filter(|_| !self.terminated)
    }
}

impl Env for Pendulum {
    fn n_actions(&self) -> usize {
        FORCES.len()
    }

    fn n_features(&self) -> usize {
        2
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        self.reset_to(0.0, 0.0)
    }

    fn step(&mut self, action: usize) -> Result<Step> {
        check_action(action, FORCES.len())?;
        let state = self.state().ok_or(EnvError::NeedsReset)?;
        let noise = if self.noise > 0.0 { self.rng.random_range(-self.noise..=self.noise) } else { 0.0 };
        let next = advance(state, FORCES[action] + noise);
        let terminated = next[0].abs() > FRAC_PI_2;
        self.state = Some(next);
        self.terminated = terminated;
        Ok(Step { obs: next.to_vec(), reward: if terminated { -1.0 } else { 0.0 }, terminated, truncated: false })
    }

    /// `[theta, theta_dot]`, the same as the observation, also after the terminal step (the
    /// state the pole fell to, until the next reset); `None` before the first reset.
    fn true_state(&self) -> Option<Vec<f64>> {
        self.state.map(|s| s.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn passes_check_env() {
        crate::check_env(&mut Pendulum::new()).unwrap();
        crate::check_env(&mut Pendulum::with_noise(0.0).unwrap()).unwrap();
    }

    #[test]
    fn upright_is_an_equilibrium_without_force() {
        assert_eq!(advance([0.0, 0.0], 0.0), [0.0, 0.0]);
        assert_eq!(angular_acceleration(0.0, 0.0, 0.0), 0.0);
    }

    #[test]
    fn dynamics_are_antisymmetric() {
        let [a, b] = advance([0.3, -1.0], 20.0);
        let [c, d] = advance([-0.3, 1.0], -20.0);
        assert_abs_diff_eq!(a, -c, epsilon = 1e-15);
        assert_abs_diff_eq!(b, -d, epsilon = 1e-15);
    }

    #[test]
    fn positive_force_tips_the_pole_left() {
        assert!(angular_acceleration(0.0, 0.0, 50.0) < 0.0);
    }

    #[test]
    fn terminates_past_vertical_with_reward_minus_one() {
        let mut env = Pendulum::with_noise(0.0).unwrap();
        env.reset_to(1.5, 3.0).unwrap();
        let step = env.step(1).unwrap();
        assert!(step.terminated && !step.truncated && step.obs[0] > FRAC_PI_2);
        assert_eq!(step.reward, -1.0);
        // The fallen state is still the true state; stepping on needs a reset.
        assert_eq!(env.true_state(), Some(step.obs.clone()));
        assert_eq!(env.state(), None);
        assert!(matches!(env.step(1), Err(EnvError::NeedsReset)));
        assert_eq!(env.true_state(), Some(step.obs));
        env.reset(None).unwrap();
        assert_eq!((env.true_state(), env.state()), (Some(vec![0.0, 0.0]), Some([0.0, 0.0])));
    }

    #[test]
    fn ordinary_steps_give_zero_reward() {
        let mut env = Pendulum::new();
        env.reset(Some(1)).unwrap();
        let step = env.step(0).unwrap();
        assert!(!step.terminated);
        assert_eq!(step.reward, 0.0);
        assert_eq!(env.true_state(), Some(step.obs));
    }

    #[test]
    fn step_before_reset_is_an_error() {
        assert!(matches!(Pendulum::new().step(0), Err(EnvError::NeedsReset)));
    }

    #[test]
    fn invalid_action_is_an_error() {
        let mut env = Pendulum::new();
        env.reset(None).unwrap();
        let err = env.step(3).unwrap_err();
        assert!(matches!(err, EnvError::InvalidAction { action: 3, n_actions: 3 }), "{err}");
    }

    #[test]
    fn force_noise_is_bounded_and_seeded() {
        // One step from upright under noise u alone: the force is recovered from the
        // (monotone) displacement, so compare against the noise-free extremes.
        let lo = advance([0.0, 0.0], -10.0)[0];
        let hi = advance([0.0, 0.0], 10.0)[0];
        let mut env = Pendulum::new();
        let mut first = Vec::new();
        for _ in 0..50 {
            env.reset(None).unwrap();
            let theta = env.step(1).unwrap().obs[0];
            assert!((hi..=lo).contains(&theta), "{theta} outside [{hi}, {lo}]");
            first.push(theta);
        }
        env.reset(Some(0)).unwrap();
        assert_eq!(env.step(1).unwrap().obs[0], first[0]);
    }

    #[test]
    fn rejects_bad_noise_and_start() {
        for bad in [-1.0, f64::NAN, f64::INFINITY, 1e308] {
            let err = Pendulum::with_noise(bad).unwrap_err();
            assert!(err.to_string().contains("force noise amplitude"), "{err}");
        }
        let err = Pendulum::new().reset_to(f64::NAN, 0.0).unwrap_err();
        assert!(err.to_string().contains("theta = NaN"), "{err}");
    }
}
