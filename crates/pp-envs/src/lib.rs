//! Environments for predictive projections: the [`Env`] trait, a checker for it, sample
//! collection, and the paper's environments.
//!
//! * [`env`](mod@env): the [`Env`] trait (Gymnasium's `reset`/`step` semantics, fallible so that a
//!   real robot can implement it) and [`check_env`], which tests any implementation;
//! * [`collect`]: running a policy (a closure from observation to action) to collect
//!   [`Transitions`](pp_linalg::Transitions) or to evaluate it;
//! * [`pendulum`]: the inverted pendulum of Lagoudakis and Parr (2003);
//! * [`noisy`]: [`NoisyMixed`], which hides any environment's observation among Gaussian noise
//!   dimensions behind a random linear mixing (the paper's noisy-mixed pendulum);
//! * [`distractor`]: [`Distractor`], which appends a predictable, uncontrolled oscillator that
//!   has nothing to do with the reward (the task of docs/extensions.md);
//! * [`tasks`]: CartPole-v1, the velocity-set-by-action cart and a chaotic map beside a
//!   controlled coordinate, for comparing predictive projections with linear methods;
//! * [`create`]: the paper's robot with a camera: the simulated [`SimCreate`], the image
//!   pipeline, the robot's data protocol, and the real iRobot Create over the Open Interface.
//!
//! Everything random is seeded and uses the portable `Xoshiro256PlusPlus`.
//!
//! ```
//! use pp_envs::{Env, NoisyMixed, Pendulum, check_env, collect_episodes, evaluate_policy, uniform_random};
//!
//! // The paper's training set: 500 random-action trials from upright, at most 100 steps each.
//! let mut env = Pendulum::new();
//! let policy = uniform_random(env.n_actions())?;
//! let data = collect_episodes(&mut env, 500, 100, 0, policy)?;
//! assert!((4000..5000).contains(&data.len()));
//!
//! // The same with the state hidden in 8 mixed noisy dimensions.
//! let mut noisy = NoisyMixed::pendulum(0);
//! check_env(&mut noisy).expect("a well-behaved Env");
//! let data = collect_episodes(&mut noisy, 500, 100, 0, uniform_random(3)?)?;
//! assert_eq!(data.n_features(), 8);
//!
//! // Evaluate a hand-made policy: move the cart under the pole (+50 N when it leans or
//! // swings to positive theta); the paper counts a pendulum balanced for 3000 steps.
//! let stats = evaluate_policy(&mut env, 10, 3000, 1, |obs, _| if obs[0] + 0.2 * obs[1] > 0.0 { 2 } else { 0 })?;
//! assert_eq!((stats.mean_steps(), stats.n_terminated()), (3000.0, 0));
//! # Ok::<(), pp_envs::EnvError>(())
//! ```

pub mod collect;
pub mod create;
pub mod distractor;
pub mod env;
pub mod error;
pub mod noisy;
pub mod pendulum;
pub mod tasks;

pub use collect::{Episode, EpisodeStats, PolicyRng, collect_episodes, collect_steps, evaluate_policy, uniform_random};
pub use create::SimCreate;
pub use distractor::{DEFAULT_DISTRACTOR_AMPLITUDE, DEFAULT_DISTRACTOR_RATE, Distractor};
pub use env::{CheckError, Env, Step, check_env};
pub use error::{EnvError, Result};
pub use noisy::{NoisyMixed, PAPER_NOISE_DIMS, PAPER_NOISE_VAR};
pub use pendulum::Pendulum;
