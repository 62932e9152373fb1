//! The [`Env`] trait (Gymnasium's semantics) and [`check_env`], which tests any implementation.
use crate::error::{EnvError, Result};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What one [`Env::step`] returns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// The observation after the action, `n_features()` values.
    pub obs: Vec<f64>,
    /// The reward of the transition.
    pub reward: f64,
    /// The MDP ended (a terminal state: it has no next-state value). `step` must not be called
    /// again before `reset`.
    pub terminated: bool,
    /// The environment cut the episode short (a time limit outside the MDP); the last state
    /// is not terminal.
    pub truncated: bool,
}

/// An episodic environment with discrete actions and real-valued observations.
///
/// The semantics are Gymnasium's: [`reset`](Env::reset) starts an episode and returns its first
/// observation; [`step`](Env::step) applies an action and returns the next observation, the
/// reward and whether the episode `terminated` (the MDP ended) or was `truncated` (a time
/// limit). Both return a [`Result`] so that a real robot can report failed I/O.
///
/// An implementation should be reproducible: after `reset(Some(seed))` the same action sequence
/// must give the same steps. [`check_env`] tests this and the observation shapes.
///
/// ```
/// use pp_envs::{Env, EnvError, Step};
///
/// /// Walk on 0..=4 from 2; reaching 4 ends the episode with reward 1.
/// struct Corridor { pos: Option<i32> }
///
/// impl Env for Corridor {
///     fn n_actions(&self) -> usize { 2 }
///     fn n_features(&self) -> usize { 1 }
///     fn reset(&mut self, _seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
///         self.pos = Some(2);
///         Ok(vec![2.0])
///     }
///     fn step(&mut self, action: usize) -> Result<Step, EnvError> {
///         let pos = self.pos.as_mut().ok_or(EnvError::NeedsReset)?;
///         match action {
///             0 => *pos = (*pos - 1).max(0),
///             1 => *pos += 1,
///             _ => return Err(EnvError::InvalidAction { action, n_actions: 2 }),
///         }
///         let obs = vec![f64::from(*pos)];
///         let terminated = *pos == 4;
///         if terminated { self.pos = None; }
///         Ok(Step { obs, reward: if terminated { 1.0 } else { 0.0 }, terminated, truncated: false })
///     }
/// }
///
/// pp_envs::check_env(&mut Corridor { pos: None }).unwrap();
/// ```
pub trait Env {
    /// Number of discrete actions; actions are ids `0..n_actions()`.
    fn n_actions(&self) -> usize;
    /// Number of values in every observation.
    fn n_features(&self) -> usize;
    /// Starts an episode and returns its first observation. `Some(seed)` first reseeds the
    /// environment's own random number generator; `None` continues its stream.
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>>;
    /// Applies `action`. Errors: [`EnvError::InvalidAction`] for an id `>= n_actions()`,
    /// [`EnvError::NeedsReset`] before the first `reset` or after termination, and device
    /// errors for real hardware.
    fn step(&mut self, action: usize) -> Result<Step>;
    /// The hidden state behind the last observation, where the environment knows it (a
    /// simulator does, a robot does not). For experiments and plots only; learners must not
    /// use it. `None` by default.
    ///
    /// It should answer after a terminal step too, with the state behind that step's
    /// observation (the state the episode ended in), until the next `reset`: a caller that
    /// records `(state, next state)` pairs needs the last one. The pendulum, [`NoisyMixed`]
    /// and [`Distractor`] (through the environment they wrap) and the simulated robot do.
    ///
    /// [`NoisyMixed`]: crate::NoisyMixed
    /// [`Distractor`]: crate::Distractor
    fn true_state(&self) -> Option<Vec<f64>> {
        None
    }
}

impl<E: Env + ?Sized> Env for &mut E {
    fn n_actions(&self) -> usize {
        (**self).n_actions()
    }
    fn n_features(&self) -> usize {
        (**self).n_features()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: usize) -> Result<Step> {
        (**self).step(action)
    }
    fn true_state(&self) -> Option<Vec<f64>> {
        (**self).true_state()
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn n_actions(&self) -> usize {
        (**self).n_actions()
    }
    fn n_features(&self) -> usize {
        (**self).n_features()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        (**self).reset(seed)
    }
    fn step(&mut self, action: usize) -> Result<Step> {
        (**self).step(action)
    }
    fn true_state(&self) -> Option<Vec<f64>> {
        (**self).true_state()
    }
}

/// A property that [`check_env`] found broken.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CheckError {
    /// The environment returned an error where it should have worked.
    #[error("the environment failed during {during}: {source}")]
    Env {
        /// What the check was doing.
        during: &'static str,
        /// The environment's error.
        source: EnvError,
    },
    /// `n_actions()` or `n_features()` is zero.
    #[error("{what}() is 0; an environment needs at least one action and one observation value")]
    Empty {
        /// `"n_actions"` or `"n_features"`.
        what: &'static str,
    },
    /// An observation does not have `n_features()` values.
    #[error("{during} returned {found} values but n_features() is {expected}")]
    ObservationWidth {
        /// Which call returned it.
        during: String,
        /// `n_features()`.
        expected: usize,
        /// The observation's length.
        found: usize,
    },
    /// An observation, reward or true state is NaN or infinite.
    #[error("{during} returned a non-finite {what} ({value}); observations, rewards and states must be finite")]
    NonFinite {
        /// Which call returned it.
        during: String,
        /// `"observation"`, `"reward"` or `"true state"`.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The same seed and actions gave different results.
    #[error(
        "reset(Some({seed})) followed by the same actions is not reproducible: {what} differs at step {step} ({first:?} then {second:?}); derive all randomness from the seed given to reset"
    )]
    NotReproducible {
        /// The seed used.
        seed: u64,
        /// The step (0 is the reset observation).
        step: usize,
        /// What differs.
        what: &'static str,
        /// The first run's value.
        first: String,
        /// The second run's value.
        second: String,
    },
    /// An action id `>= n_actions()` was accepted.
    #[error(
        "step({action}) succeeded but n_actions() is {action}; invalid actions must return EnvError::InvalidAction"
    )]
    InvalidActionAccepted {
        /// The invalid action id, `n_actions()`.
        action: usize,
    },
}

/// How many steps [`check_env`] takes per rollout.
const CHECK_STEPS: usize = 30;
/// The seeds [`check_env`] uses.
const CHECK_SEEDS: [u64; 2] = [0, 12345];

/// One rollout: reset observation, then each step's result and true state.
#[derive(Debug, PartialEq)]
struct Rollout {
    reset: Vec<f64>,
    reset_state: Option<Vec<f64>>,
    steps: Vec<(Step, Option<Vec<f64>>)>,
}

fn check_values<E: Env + ?Sized>(
    env: &E,
    during: impl Fn() -> String,
    obs: &[f64],
) -> std::result::Result<(), CheckError> {
    if obs.len() != env.n_features() {
        return Err(CheckError::ObservationWidth { during: during(), expected: env.n_features(), found: obs.len() });
    }
    let state = env.true_state();
    let values = obs.iter().map(|&v| ("observation", v));
    let states = state.iter().flatten().map(|&v| ("true state", v));
    match values.chain(states).find(|(_, v)| !v.is_finite()) {
        Some((what, value)) => Err(CheckError::NonFinite { during: during(), what, value }),
        None => Ok(()),
    }
}

/// Resets with `seed` and steps through actions `0, 1, ..., n_actions - 1, 0, ...` until the
/// episode ends or [`CHECK_STEPS`] steps, checking every value on the way.
fn rollout<E: Env + ?Sized>(env: &mut E, seed: u64) -> std::result::Result<Rollout, CheckError> {
    let reset = env.reset(Some(seed)).map_err(|source| CheckError::Env { during: "reset", source })?;
    check_values(env, || format!("reset(Some({seed}))"), &reset)?;
    let reset_state = env.true_state();
    let mut steps = Vec::new();
    for i in 0..CHECK_STEPS {
        let action = i % env.n_actions();
        let step = env.step(action).map_err(|source| CheckError::Env { during: "step", source })?;
        let during = || format!("step {} (action {action}) after reset(Some({seed}))", i + 1);
        check_values(env, during, &step.obs)?;
        if !step.reward.is_finite() {
            return Err(CheckError::NonFinite { during: during(), what: "reward", value: step.reward });
        }
        let done = step.terminated || step.truncated;
        steps.push((step, env.true_state()));
        if done {
            break;
        }
    }
    Ok(Rollout { reset, reset_state, steps })
}

fn compare(seed: u64, a: &Rollout, b: &Rollout) -> std::result::Result<(), CheckError> {
    let differ = |step, what, first: &dyn std::fmt::Debug, second: &dyn std::fmt::Debug| {
        Err(CheckError::NotReproducible {
            seed,
            step,
            what,
            first: format!("{first:?}"),
            second: format!("{second:?}"),
        })
    };
    if a.reset != b.reset {
        return differ(0, "the reset observation", &a.reset, &b.reset);
    }
    if a.reset_state != b.reset_state {
        return differ(0, "the true state", &a.reset_state, &b.reset_state);
    }
    for (i, ((sa, ta), (sb, tb))) in a.steps.iter().zip(&b.steps).enumerate() {
        if sa != sb {
            return differ(i + 1, "the step result", sa, sb);
        }
        if ta != tb {
            return differ(i + 1, "the true state", ta, tb);
        }
    }
    if a.steps.len() != b.steps.len() {
        return differ(a.steps.len().min(b.steps.len()), "the episode length", &a.steps.len(), &b.steps.len());
    }
    Ok(())
}

/// Tests the properties every [`Env`] must have, the way Gymnasium's `check_env` does, and
/// says which one is broken.
///
/// It checks that `n_actions()` and `n_features()` are positive; that `reset(Some(seed))`
/// followed by a fixed action sequence (up to 30 steps) gives the same observations, rewards,
/// flags and true states every time, for two seeds; that every observation has `n_features()`
/// finite values and every reward is finite; that `reset(None)` works after a seeded reset;
/// and that the action `n_actions()` is rejected with an error. Different seeds may give
/// different results. The environment is left reset.
///
/// Call it in the tests of your own environment:
///
/// ```
/// let mut env = pp_envs::Pendulum::new();
/// pp_envs::check_env(&mut env).unwrap();
/// ```
pub fn check_env<E: Env + ?Sized>(env: &mut E) -> std::result::Result<(), CheckError> {
    for (what, n) in [("n_actions", env.n_actions()), ("n_features", env.n_features())] {
        if n == 0 {
            return Err(CheckError::Empty { what });
        }
    }
    for seed in CHECK_SEEDS {
        let first = rollout(env, seed)?;
        let second = rollout(env, seed)?;
        compare(seed, &first, &second)?;
    }
    let obs = env.reset(None).map_err(|source| CheckError::Env { during: "reset(None)", source })?;
    check_values(env, || "reset(None)".to_owned(), &obs)?;
    let action = env.n_actions();
    if env.step(action).is_ok() {
        return Err(CheckError::InvalidActionAccepted { action });
    }
    env.reset(Some(CHECK_SEEDS[0])).map_err(|source| CheckError::Env { during: "reset", source })?;
    Ok(())
}

/// Builds the error for an action id out of range (for implementors).
pub(crate) fn check_action(action: usize, n_actions: usize) -> Result<()> {
    if action < n_actions { Ok(()) } else { Err(EnvError::InvalidAction { action, n_actions }) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A configurable toy: counts steps, optionally breaking one property.
    #[derive(Default)]
    struct Toy {
        t: Option<u64>,
        calls: u64,
        wide: bool,
        nan: bool,
        drifts: bool,
        lax: bool,
    }

    impl Env for Toy {
        fn n_actions(&self) -> usize {
            2
        }
        fn n_features(&self) -> usize {
            1
        }
        fn reset(&mut self, _seed: Option<u64>) -> Result<Vec<f64>> {
            self.t = Some(0);
            Ok(vec![0.0])
        }
        fn step(&mut self, action: usize) -> Result<Step> {
            if !self.lax {
                check_action(action, 2)?;
            }
            let t = self.t.as_mut().ok_or(EnvError::NeedsReset)?;
            *t += 1;
            self.calls += 1;
            let mut obs = vec![*t as f64 + if self.drifts { self.calls as f64 } else { 0.0 }];
            if self.wide {
                obs.push(0.0);
            }
            if self.nan && *t == 3 {
                obs[0] = f64::NAN;
            }
            Ok(Step { obs, reward: 0.0, terminated: false, truncated: *t == 10 })
        }
    }

    #[test]
    fn accepts_a_correct_env() {
        check_env(&mut Toy::default()).unwrap();
    }

    #[test]
    fn reports_wrong_width() {
        let err = check_env(&mut Toy { wide: true, ..Toy::default() }).unwrap_err();
        assert!(matches!(err, CheckError::ObservationWidth { expected: 1, found: 2, .. }), "{err}");
    }

    #[test]
    fn reports_non_finite_observation() {
        let err = check_env(&mut Toy { nan: true, ..Toy::default() }).unwrap_err();
        assert!(matches!(err, CheckError::NonFinite { what: "observation", .. }), "{err}");
        assert!(err.to_string().contains("step 3"), "{err}");
    }

    #[test]
    fn reports_irreproducible_steps() {
        let err = check_env(&mut Toy { drifts: true, ..Toy::default() }).unwrap_err();
        assert!(matches!(err, CheckError::NotReproducible { seed: 0, step: 1, .. }), "{err}");
    }

    #[test]
    fn reports_accepted_invalid_action() {
        let err = check_env(&mut Toy { lax: true, ..Toy::default() }).unwrap_err();
        assert!(matches!(err, CheckError::InvalidActionAccepted { action: 2 }), "{err}");
    }

    #[test]
    fn works_through_box_dyn() {
        let mut env: Box<dyn Env> = Box::new(Toy::default());
        check_env(&mut env).unwrap();
        check_env(env.as_mut()).unwrap();
    }
}
