//! The paper's data protocol for the robot: a policy (the paper: uniformly random) runs for a
//! fixed number of steps; after each collision the robot turns 180 degrees in place and goes
//! on, so the data set is one long trajectory, not a set of episodes from random starts.
//!
//! [`collect_steps`](crate::collect_steps) resets the environment on termination instead,
//! which would teleport the robot; [`collect_with_recovery`] calls [`Recover::recover`].
use super::Recover;
use crate::collect::PolicyRng;
use crate::error::{EnvError, Result};
use pp_linalg::Transitions;
use rand::{Rng, SeedableRng};

/// What [`collect_with_recovery`] returns: the transitions and, for each one, what the
/// `record` callback returned at its state and at its next state.
#[derive(Debug, Clone)]
pub struct Recorded<T> {
    /// The samples `(s, a, r, s', terminal)`; a collision is terminal.
    pub transitions: Transitions,
    /// `record(env)` when the environment showed each transition's `s`.
    pub states: Vec<T>,
    /// `record(env)` when the environment showed each transition's `s'`.
    pub next_states: Vec<T>,
    /// How many transitions ended in a collision (and a recovery).
    pub collisions: usize,
}

/// Collects exactly `n_steps` transitions under `policy` from one `reset` (seeded from
/// `seed`), calling [`Recover::recover`] after every terminal step and carrying on from the
/// observation it returns; a truncated step (a time limit of the environment) resets it.
/// `record` is called once after every observation the transitions use (for a simulator, to keep
/// the true pose and lighting for analysis; for a robot, `|_| ()`).
///
/// Seeding as in [`collect_steps`](crate::collect_steps): the policy's generator is seeded
/// with `seed` and the environment's first reset with a seed drawn from it.
///
/// Errors: `n_steps = 0`, any error of the environment, observations that do not form a valid
/// batch.
///
/// ```
/// use pp_envs::{Env, uniform_random};
/// use pp_envs::create::{SimCreate, collect_with_recovery};
/// let mut robot = SimCreate::new();
/// let data = collect_with_recovery(&mut robot, 300, 1, uniform_random(3)?, |r| r.pose().unwrap())?;
/// assert_eq!((data.transitions.len(), data.states.len()), (300, 300));
/// assert!(data.collisions > 0);
/// // The robot is never teleported: each state is where the last one ended.
/// for i in 1..300 {
///     assert_eq!((data.states[i].x, data.states[i].y), (data.next_states[i - 1].x, data.next_states[i - 1].y));
/// }
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
pub fn collect_with_recovery<E, P, T, F>(
    env: &mut E,
    n_steps: usize,
    seed: u64,
    mut policy: P,
    mut record: F,
) -> Result<Recorded<T>>
where
    E: Recover + ?Sized,
    P: FnMut(&[f64], &mut PolicyRng) -> usize,
    F: FnMut(&E) -> T,
    T: Clone,
{
    if n_steps == 0 {
        return Err(EnvError::invalid("n_steps", n_steps, "at least 1"));
    }
    let mut rng = PolicyRng::seed_from_u64(seed);
    let env_seed = rng.next_u64();
    let mut batch = Transitions::builder(env.n_features(), env.n_actions());
    let (mut states, mut next_states) = (Vec::with_capacity(n_steps), Vec::with_capacity(n_steps));
    let mut collisions = 0;
    let mut obs = env.reset(Some(env_seed))?;
    let mut here = record(env);
    while batch.len() < n_steps {
        let action = policy(&obs, &mut rng);
        let step = env.step(action)?;
        let there = record(env);
        batch.push(&obs, action, step.reward, &step.obs, step.terminated)?;
        states.push(here);
        if step.terminated {
            collisions += 1;
            next_states.push(there);
            obs = env.recover()?;
            here = record(env);
        } else if step.truncated {
            next_states.push(there);
            obs = env.reset(None)?;
            here = record(env);
        } else {
            next_states.push(there.clone());
            here = there;
            obs = step.obs;
        }
    }
    Ok(Recorded { transitions: batch.build()?, states, next_states, collisions })
}
