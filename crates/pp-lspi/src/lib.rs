//! Least-squares policy iteration (LSPI) with radial basis functions: the last step of the
//! predictive-projections pipeline, where a policy is learned in the projected state space.
//!
//! The steps, each in a module named after it:
//!
//! * [`basis`]: features `phi(s, a)`, one block per action: [`RbfBasis`] (on a grid or on the
//!   paper's [`random_cover`] of the training points) and [`TabularBasis`];
//! * [`pvf`]: [`ProtoValueBasis`], proto-value functions (Mahadevan & Maggioni 2007): the
//!   smallest eigenvectors of a neighbour graph's Laplacian on the training states, extended
//!   to new states by the Nystrom method;
//! * [`lstdq`](mod@lstdq): the weights of a fixed policy's action-value function from samples, with an
//!   explicit treatment of singular systems (a ridge, then minimum-norm least squares);
//! * [`policy`]: the [`GreedyPolicy`] of a weight vector;
//! * [`lspi`](mod@lspi): policy iteration, [`lspi()`], reporting why it stopped;
//! * [`trees`] and [`fqi`](mod@fqi): a second batch learner for tasks a linear basis does not
//!   reach: fitted Q iteration with extremely randomized trees (Ernst et al. 2005), [`fqi()`],
//!   whose [`ForestPolicy`] acts behind the same [`Policy`] trait as the [`GreedyPolicy`].
//!
//! Samples are [`pp_linalg::Transitions`]; terminal transitions (the MDP ended) have no
//! next-state value. Results are bit-identical for any number of rayon threads.
//!
//! # Example
//!
//! L&P's 4-state chain walk (§9.1): actions left and right succeed with probability 0.9,
//! reward 1 for arriving in the two middle states. The samples below are the exact model
//! (9 successes and 1 failure per state-action pair), and LSPI finds the optimal policy
//! "right, right, left, left".
//!
//! ```
//! use pp_lspi::{lspi, LspiParams, TabularBasis, Termination};
//! use pp_linalg::Transitions;
//!
//! let step = |s: i64, dir: i64| (s + dir).clamp(0, 3);
//! let mut samples = Transitions::builder(1, 2);
//! for s in 0..4 {
//!     for a in 0..2 {
//!         let dir = if a == 1 { 1 } else { -1 };
//!         for copy in 0..10 {
//!             let s2 = if copy < 9 { step(s, dir) } else { step(s, -dir) };
//!             let r = if s2 == 1 || s2 == 2 { 1.0 } else { 0.0 };
//!             samples.push(&[s as f64], a, r, &[s2 as f64], false).unwrap();
//!         }
//!     }
//! }
//! let data = samples.build().unwrap();
//! let result = lspi(&data, TabularBasis::new(4, 2).unwrap(), &LspiParams::new(0.9)).unwrap();
//! assert!(matches!(result.termination, Termination::Converged { .. }));
//! let policy: Vec<usize> = (0..4).map(|s| result.policy.act(&[s as f64]).unwrap()).collect();
//! assert_eq!(policy, vec![1, 1, 0, 0]);
//! println!("{:?} after {} iterations", result.termination, result.iterations.len());
//! ```
//!
//! # Reference
//! M. G. Lagoudakis and R. Parr, "Least-Squares Policy Iteration", Journal of Machine Learning
//! Research 4 (2003) 1107-1149.

pub mod basis;
pub mod error;
pub mod fqi;
pub mod lspi;
pub mod lstdq;
pub mod policy;
pub mod pvf;
#[cfg(test)]
mod testing;
pub mod trees;

pub use basis::{Basis, RbfBasis, TabularBasis, random_cover};
pub use error::{LspiError, Result};
pub use fqi::{
    DEFAULT_MAX_SWEEPS, DEFAULT_REBUILDS, DEFAULT_TOLERANCE, ForestPolicy, FqiParams, FqiResult, FqiStage, fqi,
};
pub use lspi::{
    DEFAULT_EPSILON, DEFAULT_MAX_ITERATIONS, InitialPolicy, Iteration, LspiParams, LspiResult, Termination, lspi,
};
pub use lstdq::{DEFAULT_RIDGE, LstdqParams, LstdqSolution, PIVOT_TOLERANCE, SolveMethod, lstdq};
pub use policy::{GreedyPolicy, Policy};
pub use pvf::{
    DEFAULT_PVF_EIGENVECTORS, DEFAULT_PVF_NEIGHBOURS, DEFAULT_PVF_SAMPLES, DEFAULT_PVF_SEED, MIN_PVF_MU,
    ProtoValueBasis, ProtoValueParams,
};
pub use trees::{DEFAULT_MIN_LEAF, DEFAULT_TREES, ExtraTreesParams, Forest, Tree};
