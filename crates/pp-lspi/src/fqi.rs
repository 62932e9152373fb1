//! Fitted Q iteration with extremely randomized trees (Ernst, Geurts & Wehenkel 2005): a batch
//! learner for tasks where a linear basis does not reach, behind the same policy interface as
//! LSPI's ([`Policy`]).
//!
//! One forest per action regresses `Q(s, a)` on the samples that took `a`. The iteration
//! alternates two steps, [`FqiParams::rebuilds`] times:
//!
//! 1. **build**: grow each action's forest ([`Forest::fit`]) on the current targets `y_i`
//!    (at first the rewards `r_i`);
//! 2. **sweep**: keep the trees' structure and repeat the backup
//!    `y_i = r_i + gamma max_a Q(s'_i, a)` (no next-state term for a terminal sample), each
//!    leaf's value the mean of its samples' targets ([`Forest::refit`]), until the targets
//!    change by at most [`FqiParams::tolerance`] times their largest magnitude or
//!    [`FqiParams::max_sweeps`] sweeps ran.
//!
//! With the structure fixed, a sweep is an average of targets, a contraction (Ernst et al.'s
//! §4.3 and Gordon's averagers), so each stage converges; rebuilding lets the cuts follow the
//! values found. A sweep costs `O(n trees actions)` lookups: the leaves of every sample and
//! next state are computed once per build.
//!
//! Sums over trees run in tree order and rayon only splits independent work, so the result is
//! the same for any number of threads.
//!
//! ```
//! use pp_lspi::{FqiParams, Policy, fqi};
//! use pp_linalg::Transitions;
//!
//! // L&P's 4-state chain walk (the crate's example), as a continuous state 0..3.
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
//! let result = fqi(&samples.build()?, &FqiParams::new(0.9).min_leaf(1))?;
//! let policy: Vec<usize> = (0..4).map(|s| result.policy.act(&[s as f64]).unwrap()).collect();
//! assert_eq!(policy, vec![1, 1, 0, 0]);
//! # Ok::<(), pp_lspi::LspiError>(())
//! ```
//!
//! # Reference
//! D. Ernst, P. Geurts and L. Wehenkel, "Tree-Based Batch Mode Reinforcement Learning",
//! Journal of Machine Learning Research 6 (2005) 503-556.
use crate::error::{LspiError, Result};
use crate::policy::Policy;
use crate::trees::{DEFAULT_MIN_LEAF, DEFAULT_TREES, ExtraTreesParams, Forest, LeafIndex, check_input, tree_seed};
use pp_linalg::Transitions;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Borrow;

/// The default number of builds of [`FqiParams`].
pub const DEFAULT_REBUILDS: usize = 4;
/// The default most sweeps per build of [`FqiParams`].
pub const DEFAULT_MAX_SWEEPS: usize = 2000;
/// The default relative tolerance of a sweep of [`FqiParams`].
pub const DEFAULT_TOLERANCE: f64 = 1e-4;

/// Settings of [`fqi`](crate::fqi()): the discount (required), the forests' size and the
/// schedule of builds and sweeps.
///
/// ```
/// use pp_lspi::FqiParams;
/// assert!(FqiParams::new(0.99).trees(50).seed(3).check().is_ok());
/// assert!(FqiParams::new(1.0).check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FqiParams {
    /// The discount `gamma`, in `[0, 1)`.
    pub gamma: f64,
    /// Trees per action (default [`DEFAULT_TREES`]).
    pub trees: usize,
    /// The fewest samples a leaf holds (default [`DEFAULT_MIN_LEAF`]).
    pub min_leaf: usize,
    /// How often the forests are grown anew on the current targets (default
    /// [`DEFAULT_REBUILDS`]; at least 1).
    pub rebuilds: usize,
    /// The most sweeps after each build (default [`DEFAULT_MAX_SWEEPS`]).
    pub max_sweeps: usize,
    /// A build's sweeps stop once no target moved by more than this times the largest
    /// target magnitude (at least 1) (default [`DEFAULT_TOLERANCE`]).
    pub tolerance: f64,
    /// The seed of the trees' randomness (default 0).
    pub seed: u64,
}

impl FqiParams {
    /// The defaults with discount `gamma`.
    pub fn new(gamma: f64) -> Self {
        Self {
            gamma,
            trees: DEFAULT_TREES,
            min_leaf: DEFAULT_MIN_LEAF,
            rebuilds: DEFAULT_REBUILDS,
            max_sweeps: DEFAULT_MAX_SWEEPS,
            tolerance: DEFAULT_TOLERANCE,
            seed: 0,
        }
    }

    /// Sets the trees per action.
    pub fn trees(mut self, trees: usize) -> Self {
        self.trees = trees;
        self
    }

    /// Sets the smallest leaf.
    pub fn min_leaf(mut self, min_leaf: usize) -> Self {
        self.min_leaf = min_leaf;
        self
    }

    /// Sets the number of builds.
    pub fn rebuilds(mut self, rebuilds: usize) -> Self {
        self.rebuilds = rebuilds;
        self
    }

    /// Sets the most sweeps per build.
    pub fn max_sweeps(mut self, max_sweeps: usize) -> Self {
        self.max_sweeps = max_sweeps;
        self
    }

    /// Sets the sweeps' relative tolerance.
    pub fn tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }

    /// Sets the seed.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Checks every setting.
    pub fn check(&self) -> Result<()> {
        if !(self.gamma.is_finite() && (0.0..1.0).contains(&self.gamma)) {
            return Err(LspiError::InvalidGamma(self.gamma));
        }
        if self.rebuilds == 0 {
            return Err(LspiError::ZeroCount("rebuilds"));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(LspiError::InvalidTolerance(self.tolerance));
        }
        self.forest(1, 0).check()
    }

    fn forest(&self, width: usize, seed: u64) -> ExtraTreesParams {
        ExtraTreesParams { trees: self.trees, min_leaf: self.min_leaf, seed, ..ExtraTreesParams::new(width) }
    }
}

/// What one build and its sweeps did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FqiStage {
    /// Sweeps run after the build.
    pub sweeps: usize,
    /// The largest change of a target in the last sweep.
    pub change: f64,
    /// Whether the sweeps met the tolerance (else they stopped at `max_sweeps`).
    pub converged: bool,
    /// Leaves per tree, averaged over every action's trees.
    pub mean_leaves: f64,
}

/// The outcome of [`fqi`](crate::fqi()): the greedy policy of the last action values and
/// what each build did.
#[derive(Debug, Clone, PartialEq)]
pub struct FqiResult {
    /// The greedy policy of the forests.
    pub policy: ForestPolicy,
    /// One entry per build.
    pub stages: Vec<FqiStage>,
}

/// `pi(s) = argmax_a Q_a(s)`, each `Q_a` a [`Forest`]; ties go to the lowest action index.
///
/// Serialises as `{"forests": [..]}` (one per action); deserialising checks that every forest
/// takes the same width.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ForestPolicyRepr")]
pub struct ForestPolicy {
    forests: Vec<Forest>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ForestPolicyRepr {
    forests: Vec<Forest>,
}

impl TryFrom<ForestPolicyRepr> for ForestPolicy {
    type Error = String;
    fn try_from(r: ForestPolicyRepr) -> std::result::Result<Self, String> {
        Self::new(r.forests).map_err(|e| e.to_string())
    }
}

impl ForestPolicy {
    /// The greedy policy of one forest per action (at least one, all of the same width).
    pub fn new(forests: Vec<Forest>) -> Result<Self> {
        let Some(first) = forests.first() else {
            return Err(LspiError::ZeroCount("the forests of a policy (one per action)"));
        };
        if let Some(f) = forests.iter().find(|f| f.width() != first.width()) {
            return Err(LspiError::StateWidth { basis: first.width(), data: f.width() });
        }
        Ok(Self { forests })
    }

    /// Reads a policy saved as JSON (the [`Serialize`] form), checking every tree.
    pub fn from_json(json: &str) -> Result<Self> {
        serde_json::from_str(json).map_err(|e| LspiError::Json(e.to_string()))
    }

    /// The forests, one per action.
    pub fn forests(&self) -> &[Forest] {
        &self.forests
    }

    /// One policy whose forest for each action holds the trees of every policy's forest for
    /// it, in order: its `Q_a` is the mean over all those trees, which for policies of equal
    /// tree counts is the mean of their `Q_a`. FQI's solves on growing data differ by the
    /// noise of their trees and samples; their joined values average it out.
    ///
    /// Takes the policies or references to them (no copy is made before the join's own).
    ///
    /// Errors: no policy, or policies of other widths or action counts than the first.
    pub fn join<P: Borrow<ForestPolicy>>(policies: &[P]) -> Result<Self> {
        let Some(first) = policies.first().map(Borrow::borrow) else {
            return Err(LspiError::ZeroCount("the number of policies to join"));
        };
        for (index, p) in policies.iter().map(Borrow::borrow).enumerate().skip(1) {
            let mismatch =
                |unit, expected, found| LspiError::JoinMismatch { what: "policy", index, unit, expected, found };
            if p.n_actions() != first.n_actions() {
                return Err(mismatch("actions", first.n_actions(), p.n_actions()));
            }
            if p.n_features() != first.n_features() {
                return Err(mismatch("state values", first.n_features(), p.n_features()));
            }
        }
        let forests = (0..first.n_actions())
            .map(|a| Forest::join(policies.iter().map(|p| &p.borrow().forests[a])))
            .collect::<Result<Vec<_>>>()?;
        Self::new(forests)
    }

    /// `Q(state, a)` for every action `a`.
    pub fn q_values(&self, state: &[f64]) -> Result<Vec<f64>> {
        check_input(state, self.n_features())?;
        Ok(self.forests.iter().map(|f| f.predict_unchecked(state)).collect())
    }
}

impl Policy for ForestPolicy {
    fn n_features(&self) -> usize {
        self.forests[0].width()
    }

    fn n_actions(&self) -> usize {
        self.forests.len()
    }

    fn act(&self, state: &[f64]) -> Result<usize> {
        Ok(argmax(&self.q_values(state)?))
    }
}

/// The lowest index of the largest value (a NaN never wins).
fn argmax(q: &[f64]) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for (a, &v) in q.iter().enumerate() {
        if v > best.1 {
            best = (a, v);
        }
    }
    best.0
}

/// Fitted Q iteration on `data` (see the [module docs](self)).
///
/// Errors: invalid settings; no sample; an action never taken in `data` (its forest would
/// have no sample: collect with every action, or drop the action from the task); non-finite
/// rewards (the states were checked when `data` was built).
pub fn fqi(data: &Transitions, params: &FqiParams) -> Result<FqiResult> {
    params.check()?;
    let (n, w, m) = (data.len(), data.n_features(), data.n_actions());
    if n == 0 {
        return Err(LspiError::NoPoints);
    }
    let parts = data.partitions();
    if let Some(a) = parts.iter().position(Vec::is_empty) {
        return Err(LspiError::UnseenAction { action: a, n_actions: m });
    }
    if let Some(row) = data.rewards().iter().position(|r| !r.is_finite()) {
        return Err(LspiError::NonFiniteTarget { row });
    }
    let rows = |mat: faer::MatRef<'_, f64>, which: &[usize]| -> Vec<f64> {
        which.iter().flat_map(|&i| (0..w).map(move |j| mat[(i, j)])).collect()
    };
    let all: Vec<usize> = (0..n).collect();
    let states: Vec<Vec<f64>> = parts.iter().map(|p| rows(data.states(), p)).collect();
    let next = rows(data.next_states(), &all);
    let rewards = data.rewards();
    let live: Vec<f64> = data.terminal().iter().map(|&t| if t { 0.0 } else { params.gamma }).collect();
    let mut y: Vec<f64> = rewards.to_vec();
    let mut forests: Vec<Forest> = Vec::with_capacity(m);
    let mut stages = Vec::with_capacity(params.rebuilds);
    for stage in 0..params.rebuilds {
        let mut train_leaves: Vec<LeafIndex> = Vec::with_capacity(m);
        forests.clear();
        for (a, part) in parts.iter().enumerate() {
            let ya: Vec<f64> = part.iter().map(|&i| y[i]).collect();
            let seed = tree_seed(params.seed, stage * m + a);
            let (forest, leaves) = Forest::fit(&states[a], &ya, &params.forest(w, seed))?;
            forests.push(forest);
            train_leaves.push(leaves);
        }
        let next_leaves: Vec<LeafIndex> = forests.iter().map(|f| f.leaves_of(&next)).collect();
        let mean_leaves = forests.iter().flat_map(|f| f.trees().iter().map(|t| t.n_leaves() as f64)).sum::<f64>()
            / (m * params.trees) as f64;
        let mut summary = FqiStage { sweeps: 0, change: 0.0, converged: false, mean_leaves };
        while summary.sweeps < params.max_sweeps {
            for ((forest, leaves), part) in forests.iter_mut().zip(&train_leaves).zip(&parts) {
                let ya: Vec<f64> = part.iter().map(|&i| y[i]).collect();
                forest.refit(leaves, &ya);
            }
            let y_new = backup(&forests, &next_leaves, rewards, &live);
            let change = y_new.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let scale = y_new.iter().map(|v| v.abs()).fold(1.0, f64::max);
            y = y_new;
            summary.sweeps += 1;
            summary.change = change;
            if !change.is_finite() {
                return Err(LspiError::SolveFailed("fitted Q iteration's targets diverged"));
            }
            if change <= params.tolerance * scale {
                summary.converged = true;
                break;
            }
        }
        // The leaf values of the last targets.
        for ((forest, leaves), part) in forests.iter_mut().zip(&train_leaves).zip(&parts) {
            let ya: Vec<f64> = part.iter().map(|&i| y[i]).collect();
            forest.refit(leaves, &ya);
        }
        stages.push(summary);
    }
    Ok(FqiResult { policy: ForestPolicy::new(forests)?, stages })
}

/// Samples per chunk of the parallel backup.
const CHUNK: usize = 4096;

/// `r_i + live_i max_a Q_a(s'_i)` with `Q_a(s'_i)` the mean of tree `t`'s leaf value at
/// `next_leaves[a][t][i]`, summed in tree order.
fn backup(forests: &[Forest], next_leaves: &[LeafIndex], rewards: &[f64], live: &[f64]) -> Vec<f64> {
    let n = rewards.len();
    let mut out = vec![0.0; n];
    out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, chunk)| {
        let start = c * CHUNK;
        let mut best = vec![f64::NEG_INFINITY; chunk.len()];
        let mut q = vec![0.0; chunk.len()];
        for (forest, leaves) in forests.iter().zip(next_leaves) {
            q.iter_mut().for_each(|v| *v = 0.0);
            for (tree, of) in forest.trees().iter().zip(leaves) {
                let values = tree.values();
                for (k, v) in q.iter_mut().enumerate() {
                    *v += values[of[start + k] as usize];
                }
            }
            let inv = 1.0 / forest.trees().len() as f64;
            for (b, v) in best.iter_mut().zip(&q) {
                *b = b.max(v * inv);
            }
        }
        for (k, o) in chunk.iter_mut().enumerate() {
            *o = rewards[start + k] + live[start + k] * best[k];
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing;

    #[test]
    fn chain_walk_values_and_policy() {
        let data = testing::chain_samples(&[0, 1]);
        let result = fqi(&data, &FqiParams::new(0.9).min_leaf(1).tolerance(1e-10)).unwrap();
        assert!(result.stages.iter().all(|s| s.converged));
        let exact = testing::optimal_q(0.9);
        for (s, want) in exact.iter().enumerate() {
            let q = result.policy.q_values(&[s as f64]).unwrap();
            // Leaves of one state each: the exact optimal values, up to the tolerance.
            assert!(q.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "Q({s}) = {q:?} vs {want:?}");
        }
        let policy: Vec<usize> = (0..4).map(|s| result.policy.act(&[s as f64]).unwrap()).collect();
        assert_eq!(policy, vec![1, 1, 0, 0]);
    }

    #[test]
    fn joined_policies_average_their_values() {
        let data = testing::chain_samples(&[0, 1]);
        let solve = |seed| fqi(&data, &FqiParams::new(0.9).trees(3).seed(seed)).unwrap().policy;
        let (p, q) = (solve(1), solve(2));
        let joined = ForestPolicy::join(&[p.clone(), q.clone()]).unwrap();
        assert_eq!(joined.forests()[0].trees().len(), 6);
        for s in 0..4 {
            let x = [s as f64];
            let (a, b, j) = (p.q_values(&x).unwrap(), q.q_values(&x).unwrap(), joined.q_values(&x).unwrap());
            for k in 0..2 {
                approx::assert_relative_eq!(j[k], (a[k] + b[k]) / 2.0, epsilon = 1e-12);
            }
        }
        assert_eq!(ForestPolicy::join(std::slice::from_ref(&p)).unwrap(), p);
        assert!(matches!(ForestPolicy::join::<ForestPolicy>(&[]), Err(LspiError::ZeroCount(_))));
        let three = ForestPolicy::new(vec![p.forests()[0].clone(); 3]).unwrap();
        assert!(matches!(
            ForestPolicy::join(&[p.clone(), three]),
            Err(LspiError::JoinMismatch { index: 1, expected: 2, found: 3, .. })
        ));
        let (plane, _) = Forest::fit(&[0.0, 0.0, 1.0, 1.0], &[0.0, 1.0], &ExtraTreesParams::new(2)).unwrap();
        let wide = ForestPolicy::new(vec![plane; 2]).unwrap();
        assert!(matches!(
            ForestPolicy::join(&[p, wide]),
            Err(LspiError::JoinMismatch { index: 1, expected: 1, found: 2, .. })
        ));
    }

    #[test]
    fn a_corridor_with_a_terminal_goal() {
        // States 0..=20 on a line, actions left/right by one; reaching 20 ends the episode
        // with reward 0, every other step costs 1. From everywhere the answer is right.
        let mut b = Transitions::builder(1, 2);
        for s in 0..20 {
            for a in 0..2 {
                let s2 = if a == 1 { s + 1 } else { (s as i64 - 1).max(0) as usize };
                let done = s2 == 20;
                b.push(&[s as f64 / 20.0], a, if done { 0.0 } else { -1.0 }, &[s2 as f64 / 20.0], done).unwrap();
            }
        }
        let result = fqi(&b.build().unwrap(), &FqiParams::new(0.95).min_leaf(1).trees(10)).unwrap();
        for s in 0..20 {
            assert_eq!(result.policy.act(&[s as f64 / 20.0]).unwrap(), 1, "state {s}");
        }
        // Q(19, right) = 0 (the terminal step), Q(18, right) = -1.
        let q = result.policy.q_values(&[19.0 / 20.0]).unwrap();
        assert!(q[1].abs() < 1e-3);
    }

    #[test]
    fn deterministic_and_independent_of_threads() {
        let data = testing::random_samples(500, 4);
        let params = FqiParams::new(0.9).trees(8).seed(5);
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let a = one.install(|| fqi(&data, &params)).unwrap();
        let b = fqi(&data, &params).unwrap();
        assert_eq!(a, b);
        let c = fqi(&data, &params.seed(6)).unwrap();
        assert_ne!(a.policy, c.policy);
        let json = serde_json::to_string(&a.policy).unwrap();
        assert_eq!(ForestPolicy::from_json(&json).unwrap(), a.policy);
    }

    #[test]
    fn bad_input_is_an_error() {
        let data = testing::chain_samples(&[0, 1]);
        assert_eq!(fqi(&data, &FqiParams::new(1.0)).unwrap_err(), LspiError::InvalidGamma(1.0));
        assert_eq!(fqi(&data, &FqiParams::new(0.9).rebuilds(0)).unwrap_err(), LspiError::ZeroCount("rebuilds"));
        assert_eq!(fqi(&data, &FqiParams::new(0.9).trees(0)).unwrap_err(), LspiError::ZeroCount("trees"));
        assert_eq!(fqi(&data, &FqiParams::new(0.9).tolerance(0.0)).unwrap_err(), LspiError::InvalidTolerance(0.0));
        let only_left = testing::chain_samples(&[0]);
        assert_eq!(
            fqi(&only_left, &FqiParams::new(0.9)).unwrap_err(),
            LspiError::UnseenAction { action: 1, n_actions: 2 }
        );
        let result = fqi(&data, &FqiParams::new(0.9)).unwrap();
        assert_eq!(result.policy.act(&[0.0, 1.0]), Err(LspiError::StateLength { expected: 1, found: 2 }));
        assert_eq!(result.policy.act(&[f64::NAN]), Err(LspiError::NonFiniteState { index: 0 }));
        assert!(ForestPolicy::from_json("{\"forests\": []}").is_err());
    }
}
