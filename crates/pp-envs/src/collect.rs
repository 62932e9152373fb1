//! Running policies in an [`Env`]: sample collection into [`Transitions`] and evaluation.
//!
//! A policy is any closure `FnMut(&[f64], &mut PolicyRng) -> usize` from an observation to
//! an action; the generator lets it act randomly (see [`uniform_random`]), a greedy policy
//! ignores it. Every function here takes one `seed` and is reproducible from it: the
//! environment is reset with a seed drawn from it for the first episode and with `None`
//! afterwards, and the policy's generator continues the same stream.
use crate::env::Env;
use crate::error::{EnvError, Result};
use pp_linalg::Transitions;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// The random number generator handed to policies.
pub type PolicyRng = Xoshiro256PlusPlus;

/// The policy that picks each of `n_actions` actions with equal probability. Errors if
/// `n_actions` is 0.
///
/// ```
/// use pp_envs::{Pendulum, collect::{collect_episodes, uniform_random}};
/// let data = collect_episodes(&mut Pendulum::new(), 10, 100, 0, uniform_random(3)?)?;
/// assert!(data.partitions().iter().all(|p| !p.is_empty()));
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
pub fn uniform_random(n_actions: usize) -> Result<impl FnMut(&[f64], &mut PolicyRng) -> usize + Clone> {
    check_counts(&[("n_actions", n_actions)])?;
    Ok(move |_: &[f64], rng: &mut PolicyRng| rng.random_range(0..n_actions))
}

/// The outcome of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Steps taken.
    pub steps: usize,
    /// Sum of the rewards (undiscounted).
    pub total_reward: f64,
    /// Whether the MDP ended (rather than the step limit or the environment's truncation).
    pub terminated: bool,
}

/// The outcomes of [`evaluate_policy`], one per episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// The episodes in the order they ran.
    pub episodes: Vec<Episode>,
}

impl EpisodeStats {
    /// Mean number of steps per episode (NaN for no episodes).
    pub fn mean_steps(&self) -> f64 {
        self.mean(|e| e.steps as f64)
    }
    /// Mean undiscounted return per episode (NaN for no episodes).
    pub fn mean_return(&self) -> f64 {
        self.mean(|e| e.total_reward)
    }
    /// Number of episodes that terminated (for the pendulum: fell) before the step limit.
    pub fn n_terminated(&self) -> usize {
        self.episodes.iter().filter(|e| e.terminated).count()
    }
    fn mean(&self, f: impl Fn(&Episode) -> f64) -> f64 {
        self.episodes.iter().map(f).sum::<f64>() / self.episodes.len() as f64
    }
}

fn check_counts(counts: &[(&'static str, usize)]) -> Result<()> {
    match counts.iter().copied().find(|&(_, n)| n == 0) {
        Some((name, n)) => Err(EnvError::invalid(name, n, "at least 1")),
        None => Ok(()),
    }
}

/// Runs one episode of at most `max_steps` steps from `obs`, calling `on_step(s, a, r, s',
/// terminated)` for each transition.
fn run_episode<E, P, F>(
    env: &mut E,
    mut obs: Vec<f64>,
    max_steps: usize,
    rng: &mut PolicyRng,
    policy: &mut P,
    mut on_step: F,
) -> Result<Episode>
where
    E: Env + ?Sized,
    P: FnMut(&[f64], &mut PolicyRng) -> usize,
    F: FnMut(&[f64], usize, f64, &[f64], bool) -> Result<()>,
{
    let mut episode = Episode { steps: 0, total_reward: 0.0, terminated: false };
    while episode.steps < max_steps {
        let action = policy(&obs, rng);
        let step = env.step(action)?;
        on_step(&obs, action, step.reward, &step.obs, step.terminated)?;
        episode.steps += 1;
        episode.total_reward += step.reward;
        episode.terminated = step.terminated;
        if step.terminated || step.truncated {
            break;
        }
        obs = step.obs;
    }
    Ok(episode)
}

/// The policy's generator and the environment's first seed, both from `seed`.
fn streams(seed: u64) -> (PolicyRng, u64) {
    let mut rng = PolicyRng::seed_from_u64(seed);
    let env_seed = rng.next_u64();
    (rng, env_seed)
}

/// Collects `n_episodes` episodes of at most `max_steps` steps each, every one starting from
/// `env.reset`, under `policy`. Each transition's terminal flag is the step's `terminated`
/// (the MDP ended); an episode cut by `max_steps` or by `truncated` is not terminal.
/// Reproducible from `seed` (see the [module docs](self)).
///
/// Errors: a zero count, any error of the environment, and observations that do not form a
/// valid batch (wrong width, non-finite values).
///
/// ```
/// use pp_envs::{Env, NoisyMixed, collect::{collect_episodes, uniform_random}};
/// let mut env = NoisyMixed::pendulum(0);
/// let policy = uniform_random(env.n_actions())?;
/// let data = collect_episodes(&mut env, 20, 100, 1, policy)?;
/// assert_eq!((data.n_features(), data.n_actions()), (8, 3));
/// assert_eq!(data.terminal().iter().filter(|&&t| t).count(), 20); // a random policy falls
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
pub fn collect_episodes<E, P>(
    env: &mut E,
    n_episodes: usize,
    max_steps: usize,
    seed: u64,
    mut policy: P,
) -> Result<Transitions>
where
    E: Env + ?Sized,
    P: FnMut(&[f64], &mut PolicyRng) -> usize,
{
    check_counts(&[("n_episodes", n_episodes), ("max_steps", max_steps)])?;
    let (mut rng, env_seed) = streams(seed);
    let mut batch = Transitions::builder(env.n_features(), env.n_actions());
    for episode in 0..n_episodes {
        let obs = env.reset((episode == 0).then_some(env_seed))?;
        run_episode(env, obs, max_steps, &mut rng, &mut policy, |s, a, r, s2, t| Ok(batch.push(s, a, r, s2, t)?))?;
    }
    Ok(batch.build()?)
}

/// Collects exactly `n_steps` transitions under `policy`, calling `env.reset` at the start and
/// whenever an episode terminates or is truncated (for environments that go on after a
/// failure, such as a robot that turns away from the wall it hit). Terminal flags as in
/// [`collect_episodes`]; reproducible from `seed`.
pub fn collect_steps<E, P>(env: &mut E, n_steps: usize, seed: u64, mut policy: P) -> Result<Transitions>
where
    E: Env + ?Sized,
    P: FnMut(&[f64], &mut PolicyRng) -> usize,
{
    check_counts(&[("n_steps", n_steps)])?;
    let (mut rng, env_seed) = streams(seed);
    let mut batch = Transitions::builder(env.n_features(), env.n_actions());
    let mut seed = Some(env_seed);
    while batch.len() < n_steps {
        let obs = env.reset(seed.take())?;
        let left = n_steps - batch.len();
        run_episode(env, obs, left, &mut rng, &mut policy, |s, a, r, s2, t| Ok(batch.push(s, a, r, s2, t)?))?;
    }
    Ok(batch.build()?)
}

/// Runs `n_episodes` episodes of at most `max_steps` steps under `policy` and reports each
/// one's length, return and whether it terminated. Reproducible from `seed`.
///
/// ```
/// use pp_envs::{Pendulum, collect::evaluate_policy};
/// // Doing nothing keeps the noise-free pendulum upright forever.
/// let mut env = Pendulum::with_noise(0.0)?;
/// let stats = evaluate_policy(&mut env, 3, 500, 0, |_, _| 1)?;
/// assert_eq!((stats.mean_steps(), stats.n_terminated()), (500.0, 0));
/// # Ok::<(), pp_envs::EnvError>(())
/// ```
pub fn evaluate_policy<E, P>(
    env: &mut E,
    n_episodes: usize,
    max_steps: usize,
    seed: u64,
    mut policy: P,
) -> Result<EpisodeStats>
where
    E: Env + ?Sized,
    P: FnMut(&[f64], &mut PolicyRng) -> usize,
{
    check_counts(&[("n_episodes", n_episodes), ("max_steps", max_steps)])?;
    let (mut rng, env_seed) = streams(seed);
    let episodes = (0..n_episodes)
        .map(|episode| {
            let obs = env.reset((episode == 0).then_some(env_seed))?;
            run_episode(env, obs, max_steps, &mut rng, &mut policy, |_, _, _, _, _| Ok(()))
        })
        .collect::<Result<_>>()?;
    Ok(EpisodeStats { episodes })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Pendulum;

    #[test]
    fn episodes_end_at_termination_or_limit() {
        let mut env = Pendulum::new();
        let data = collect_episodes(&mut env, 30, 5, 0, uniform_random(3).unwrap()).unwrap();
        let stats = evaluate_policy(&mut env, 30, 5, 0, uniform_random(3).unwrap()).unwrap();
        assert_eq!(data.len(), stats.episodes.iter().map(|e| e.steps).sum::<usize>());
        assert!(stats.episodes.iter().all(|e| e.steps == 5 || e.terminated));
        assert_eq!(data.terminal().iter().filter(|&&t| t).count(), stats.n_terminated());
        assert_eq!(stats.mean_return(), -(stats.n_terminated() as f64) / 30.0);
    }

    #[test]
    fn transitions_chain_within_an_episode() {
        let data = collect_episodes(&mut Pendulum::new(), 3, 100, 4, uniform_random(3).unwrap()).unwrap();
        let (s, s2) = (data.states(), data.next_states());
        for i in 1..data.len() {
            if data.terminal()[i - 1] {
                assert_eq!((s[(i, 0)], s[(i, 1)]), (0.0, 0.0));
            } else {
                assert_eq!((s[(i, 0)], s[(i, 1)]), (s2[(i - 1, 0)], s2[(i - 1, 1)]));
            }
        }
        assert!(data.terminal()[data.len() - 1]);
    }

    #[test]
    fn same_seed_same_data_different_seed_different_data() {
        let run = |seed| collect_episodes(&mut Pendulum::new(), 5, 100, seed, uniform_random(3).unwrap()).unwrap();
        let (a, b, c) = (run(1), run(1), run(2));
        assert_eq!(a.actions(), b.actions());
        assert_eq!(a.states(), b.states());
        assert_ne!(a.actions(), c.actions());
    }

    #[test]
    fn collect_steps_gives_exactly_n_steps() {
        let data = collect_steps(&mut Pendulum::new(), 137, 0, uniform_random(3).unwrap()).unwrap();
        assert_eq!(data.len(), 137);
        assert!(data.terminal().iter().filter(|&&t| t).count() > 5);
    }

    #[test]
    fn uniform_random_uses_every_action() {
        let mut policy = uniform_random(3).unwrap();
        let mut rng = PolicyRng::seed_from_u64(0);
        let mut counts = [0; 3];
        (0..3000).for_each(|_| counts[policy(&[], &mut rng)] += 1);
        assert!(counts.iter().all(|&c| (900..1100).contains(&c)), "{counts:?}");
    }

    #[test]
    fn invalid_arguments_and_actions_are_errors() {
        let mut env = Pendulum::new();
        let err = collect_episodes(&mut env, 0, 10, 0, uniform_random(3).unwrap()).unwrap_err();
        assert!(err.to_string().contains("n_episodes = 0"), "{err}");
        let err = evaluate_policy(&mut env, 1, 0, 0, uniform_random(3).unwrap()).unwrap_err();
        assert!(err.to_string().contains("max_steps = 0"), "{err}");
        assert!(matches!(
            collect_steps(&mut env, 0, 0, uniform_random(3).unwrap()),
            Err(EnvError::InvalidParameter { .. })
        ));
        let err = collect_episodes(&mut env, 1, 10, 0, |_, _| 7).unwrap_err();
        assert!(matches!(err, EnvError::InvalidAction { action: 7, n_actions: 3 }));
        let err = uniform_random(0).err().unwrap();
        assert!(err.to_string().contains("n_actions = 0 is invalid"), "{err}");
    }
}
