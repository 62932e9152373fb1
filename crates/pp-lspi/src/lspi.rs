//! Least-squares policy iteration (Lagoudakis & Parr 2003, §5, Fig. 8): LSTDQ of the greedy
//! policy of the last weights, repeated until the weights stop changing.
use crate::basis::Basis;
use crate::error::{LspiError, Result};
use crate::lstdq::{DEFAULT_RIDGE, LstdqParams, LstdqSystem, SolveMethod};
use crate::policy::{GreedyPolicy, check_weights};
use pp_linalg::Transitions;
use serde::{Deserialize, Serialize};
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};

/// The default stopping threshold `epsilon` of [`LspiParams`] on `||w - w'||`.
pub const DEFAULT_EPSILON: f64 = 1e-5;
/// The default maximum number of LSTDQ solves of [`LspiParams`] (L&P use 20).
pub const DEFAULT_MAX_ITERATIONS: usize = 20;

/// The weights policy iteration starts from.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub enum InitialPolicy {
    /// All-zero weights (the default): the first policy evaluated always takes action 0.
    #[default]
    Zero,
    /// Given weights (length `basis.n_basis_functions()`, finite), for example from an
    /// earlier run.
    Weights(Vec<f64>),
}

/// Parameters of [`lspi`](crate::lspi()).
///
/// `gamma` is required; the rest default to L&P's choices: no ridge ([`DEFAULT_RIDGE`]),
/// `epsilon = 1e-5` ([`DEFAULT_EPSILON`]), at most 20 iterations
/// ([`DEFAULT_MAX_ITERATIONS`]), zero initial weights. [`lspi`](crate::lspi()) calls
/// [`check`](Self::check) before any work.
///
/// Serialises as `{"gamma": .., "ridge": .., "epsilon": .., "max_iterations": .., "init": ..}`
/// (fields other than `gamma` may be left out for their defaults); deserialising validates
/// like [`check`](Self::check).
///
/// ```
/// use pp_lspi::LspiParams;
/// let params = LspiParams::new(0.95).ridge(1e-2).max_iterations(30);
/// assert!(params.check().is_ok());
/// assert!(LspiParams::new(0.95).epsilon(0.0).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LspiParamsRepr", into = "LspiParamsRepr")]
pub struct LspiParams {
    gamma: f64,
    ridge: f64,
    epsilon: f64,
    max_iterations: usize,
    init: InitialPolicy,
}

/// The serialised form of [`LspiParams`].
#[derive(Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LspiParamsRepr {
    gamma: f64,
    #[serde(default)]
    ridge: f64,
    #[serde(default = "default_epsilon")]
    epsilon: f64,
    #[serde(default = "default_max_iterations")]
    max_iterations: usize,
    #[serde(default)]
    init: InitialPolicy,
}

fn default_epsilon() -> f64 {
    DEFAULT_EPSILON
}

fn default_max_iterations() -> usize {
    DEFAULT_MAX_ITERATIONS
}

impl TryFrom<LspiParamsRepr> for LspiParams {
    type Error = LspiError;
    fn try_from(r: LspiParamsRepr) -> Result<Self> {
        let params = Self::new(r.gamma).ridge(r.ridge).epsilon(r.epsilon).max_iterations(r.max_iterations).init(r.init);
        params.check()?;
        Ok(params)
    }
}

impl From<LspiParams> for LspiParamsRepr {
    fn from(p: LspiParams) -> Self {
        Self { gamma: p.gamma, ridge: p.ridge, epsilon: p.epsilon, max_iterations: p.max_iterations, init: p.init }
    }
}

impl LspiParams {
    /// Discount `gamma` in `[0, 1)` and the defaults.
    pub fn new(gamma: f64) -> Self {
        Self {
            gamma,
            ridge: DEFAULT_RIDGE,
            epsilon: DEFAULT_EPSILON,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            init: InitialPolicy::Zero,
        }
    }
    /// Sets the discount `gamma`, in `[0, 1)` (required by [`new`](Self::new)).
    #[must_use]
    pub fn gamma(mut self, gamma: f64) -> Self {
        self.gamma = gamma;
        self
    }
    /// Sets the ridge `delta >= 0` of each LSTDQ solve (see the [`lstdq`](mod@crate::lstdq)
    /// module). Default [`DEFAULT_RIDGE`], 0; wide RBF bases need about `1e-2` to stop cycling
    /// between policies.
    #[must_use]
    pub fn ridge(mut self, ridge: f64) -> Self {
        self.ridge = ridge;
        self
    }
    /// Sets the stopping threshold `epsilon > 0`: stop once the Euclidean norm of the weight
    /// change is below it. Default [`DEFAULT_EPSILON`], `1e-5`.
    #[must_use]
    pub fn epsilon(mut self, epsilon: f64) -> Self {
        self.epsilon = epsilon;
        self
    }
    /// Sets the maximum number of LSTDQ solves (at least 1). Default
    /// [`DEFAULT_MAX_ITERATIONS`], 20.
    #[must_use]
    pub fn max_iterations(mut self, max_iterations: usize) -> Self {
        self.max_iterations = max_iterations;
        self
    }
    /// Sets the initial weights. Default [`InitialPolicy::Zero`].
    #[must_use]
    pub fn init(mut self, init: InitialPolicy) -> Self {
        self.init = init;
        self
    }
    /// The parameters of each LSTDQ solve (this discount and ridge).
    pub fn lstdq(&self) -> LstdqParams {
        LstdqParams::new(self.gamma).ridge(self.ridge)
    }
    /// Checks every parameter; initial weights must be finite (their length is checked
    /// against the basis by [`lspi`](crate::lspi())).
    pub fn check(&self) -> Result<()> {
        self.lstdq().check()?;
        if !(self.epsilon > 0.0 && self.epsilon.is_finite()) {
            return Err(LspiError::InvalidEpsilon(self.epsilon));
        }
        if self.max_iterations == 0 {
            return Err(LspiError::ZeroIterations);
        }
        if let InitialPolicy::Weights(w) = &self.init
            && let Some(index) = w.iter().position(|v| !v.is_finite())
        {
            return Err(LspiError::NonFiniteWeight { index });
        }
        Ok(())
    }
}

/// Why policy iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Termination {
    /// `||w - w'|| < epsilon` after `iterations` LSTDQ solves.
    Converged {
        /// LSTDQ solves run.
        iterations: usize,
    },
    /// `max_iterations` solves ran without convergence.
    MaxIterations,
    /// The greedy policy at the samples' next states repeated the one evaluated `period`
    /// iterations before, so the weights would repeat with that period forever (LSTDQ is
    /// deterministic). Stopped after `iterations` solves; a ridge usually breaks the cycle.
    PolicyCycle {
        /// LSTDQ solves run.
        iterations: usize,
        /// Length of the cycle (at least 2).
        period: usize,
    },
}

/// What one iteration (one LSTDQ solve) did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct Iteration {
    /// The weights the solve gave, action block after action block (length
    /// `basis.n_basis_functions()`): the policy evaluated next is their greedy policy.
    pub weights: Vec<f64>,
    /// `||w_new - w_old||` (Euclidean).
    pub weight_change: f64,
    /// How its LSTDQ system was solved.
    pub solve: SolveMethod,
}

/// The outcome of [`lspi`](crate::lspi()).
///
/// Every iteration's weights are kept, so a caller can choose among the policies of a cycle
/// ([`Termination::PolicyCycle`]) or of a run that did not converge: [`policy_at`](Self::policy_at).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct LspiResult<B> {
    /// The greedy policy of the final weights (those of the last iteration).
    pub policy: GreedyPolicy<B>,
    /// Why it stopped.
    pub termination: Termination,
    /// One entry per LSTDQ solve, in order (at least one).
    pub iterations: Vec<Iteration>,
}

impl<B: Basis + Clone> LspiResult<B> {
    /// The greedy policy of the weights of iteration `i` (0-based, `i < iterations.len()`),
    /// or `None` if there is no such iteration. `policy_at(iterations.len() - 1)` is
    /// [`policy`](Self::policy).
    pub fn policy_at(&self, i: usize) -> Option<GreedyPolicy<B>> {
        let weights = self.iterations.get(i)?.weights.clone();
        GreedyPolicy::new(self.policy.basis().clone(), weights).ok()
    }
}

/// Least-squares policy iteration over the samples `data` with features `basis`.
///
/// Starting from `params.init`, each iteration runs LSTDQ for the greedy policy of the current
/// weights and replaces them, until `||w - w'|| < params.epsilon` ([`Termination::Converged`]),
/// the greedy policy at the samples' next states repeats an earlier one
/// ([`Termination::PolicyCycle`]) or `params.max_iterations` solves ran
/// ([`Termination::MaxIterations`]). The features of the samples and the policy-independent
/// part of LSTDQ are computed once; an iteration costs one pass over the next-state features
/// and one `n_basis_functions x n_basis_functions` solve.
///
/// Errors: invalid parameters, a basis whose state width or number of actions differs from the
/// data's, initial weights that do not fit the basis, or an unsolvable system; all are found
/// before the first iteration except the last.
///
/// ## Reference
/// M. G. Lagoudakis and R. Parr, "Least-Squares Policy Iteration", JMLR 4 (2003) 1107-1149.
///
/// ```
/// use pp_lspi::{lspi, LspiParams, RbfBasis, Termination};
/// use pp_linalg::Transitions;
/// // A 1-D corridor on [0, 1]: action 1 moves right, action 0 left; reward 1 near the right end.
/// let mut b = Transitions::builder(1, 2);
/// for i in 0..=20 {
///     let s = i as f64 / 20.0;
///     for a in 0..2 {
///         let s2 = (s + if a == 1 { 0.05 } else { -0.05 }).clamp(0.0, 1.0);
///         b.push(&[s], a, if s2 > 0.9 { 1.0 } else { 0.0 }, &[s2], false).unwrap();
///     }
/// }
/// let data = b.build().unwrap();
/// let basis = RbfBasis::grid(&[vec![0.0, 0.25, 0.5, 0.75, 1.0]], 0.2, 2).unwrap();
/// let result = lspi(&data, basis, &LspiParams::new(0.9).ridge(1e-6))?;
/// assert!(matches!(result.termination, Termination::Converged { .. }));
/// assert_eq!(result.policy.act(&[0.3])?, 1);
/// # Ok::<(), pp_lspi::LspiError>(())
/// ```
pub fn lspi<B: Basis + Sync>(data: &Transitions, basis: B, params: &LspiParams) -> Result<LspiResult<B>> {
    params.check()?;
    let mut weights = match &params.init {
        InitialPolicy::Zero => vec![0.0; basis.n_basis_functions()],
        InitialPolicy::Weights(w) => {
            check_weights(&basis, w)?;
            w.clone()
        }
    };
    let system = LstdqSystem::new(data, &basis)?;
    let lstdq = params.lstdq();
    let mut seen = Vec::with_capacity(params.max_iterations);
    let mut iterations = Vec::with_capacity(params.max_iterations);
    let mut termination = Termination::MaxIterations;
    for it in 1..=params.max_iterations {
        let next_actions = system.greedy_next_actions(&weights);
        let fingerprint = fingerprint(&next_actions);
        // `seen[j]` holds the actions of iteration j + 1, and the same actions give the same
        // weights. If that was the previous iteration, these are the current weights and the
        // solve below converges with change 0; an earlier iteration means a cycle.
        if let Some(j) = seen.iter().rposition(|&f| f == fingerprint).filter(|&j| j + 2 < it) {
            termination = Termination::PolicyCycle { iterations: it - 1, period: it - 1 - j };
            break;
        }
        seen.push(fingerprint);
        let solution = system.solve(&next_actions, &lstdq)?;
        let weight_change = solution.weights.iter().zip(&weights).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        weights = solution.weights;
        iterations.push(Iteration { weights: weights.clone(), weight_change, solve: solution.solve });
        if weight_change < params.epsilon {
            termination = Termination::Converged { iterations: it };
            break;
        }
    }
    Ok(LspiResult { policy: GreedyPolicy::new(basis, weights)?, termination, iterations })
}

/// A 64-bit fingerprint of a policy's actions at the next states (SipHash with fixed keys;
/// a collision is astronomically unlikely and would only stop the iteration early).
fn fingerprint(actions: &[usize]) -> u64 {
    let mut h = DefaultHasher::new();
    actions.hash(&mut h);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::{RbfBasis, TabularBasis};
    use crate::testing::{N, as_table, chain_samples, optimal_q, random_samples};
    use approx::assert_abs_diff_eq;

    fn tabular() -> TabularBasis {
        TabularBasis::new(N, 2).unwrap()
    }

    #[test]
    fn finds_the_optimal_chain_policy() {
        let data = chain_samples(&[0, 1]);
        let result = lspi(&data, tabular(), &LspiParams::new(0.9)).unwrap();
        let Termination::Converged { iterations } = result.termination else { panic!("{:?}", result.termination) };
        assert_eq!(iterations, result.iterations.len());
        assert!(result.iterations.iter().all(|it| it.solve == SolveMethod::Lu));
        let policy: Vec<usize> = (0..N).map(|s| result.policy.act(&[s as f64]).unwrap()).collect();
        assert_eq!(policy, vec![1, 1, 0, 0]);
        // With tabular features and the exact model, LSPI is exact policy iteration: Q*.
        let (got, want) = (as_table(result.policy.weights()), optimal_q(0.9));
        for s in 0..N {
            for a in 0..2 {
                assert_abs_diff_eq!(got[s][a], want[s][a], epsilon = 1e-9);
            }
        }
    }

    #[test]
    fn reports_max_iterations_and_weight_changes() {
        let data = chain_samples(&[0, 1]);
        let result = lspi(&data, tabular(), &LspiParams::new(0.9).max_iterations(1)).unwrap();
        assert_eq!(result.termination, Termination::MaxIterations);
        assert_eq!(result.iterations.len(), 1);
        // From zero weights, the change is the norm of the first weights.
        let norm = result.policy.weights().iter().map(|w| w * w).sum::<f64>().sqrt();
        assert_abs_diff_eq!(result.iterations[0].weight_change, norm, epsilon = 1e-12);
    }

    #[test]
    fn starting_from_the_solution_converges_at_once() {
        let data = chain_samples(&[0, 1]);
        let first = lspi(&data, tabular(), &LspiParams::new(0.9)).unwrap();
        let init = InitialPolicy::Weights(first.policy.weights().to_vec());
        let again = lspi(&data, tabular(), &LspiParams::new(0.9).init(init)).unwrap();
        assert_eq!(again.termination, Termination::Converged { iterations: 1 });
        assert!(again.iterations[0].weight_change < 1e-12);
    }

    #[test]
    fn rejects_invalid_parameters_before_any_work() {
        let data = chain_samples(&[0, 1]);
        let run = |p: LspiParams| lspi(&data, tabular(), &p).unwrap_err();
        assert_eq!(run(LspiParams::new(1.0)), LspiError::InvalidGamma(1.0));
        assert_eq!(run(LspiParams::new(0.9).epsilon(-1.0)), LspiError::InvalidEpsilon(-1.0));
        assert_eq!(run(LspiParams::new(0.9).max_iterations(0)), LspiError::ZeroIterations);
        assert_eq!(run(LspiParams::new(0.9).ridge(-1.0)), LspiError::InvalidRidge(-1.0));
        assert_eq!(
            run(LspiParams::new(0.9).init(InitialPolicy::Weights(vec![0.0; 3]))),
            LspiError::WeightCount { expected: 2 * N, found: 3 }
        );
        let wide = RbfBasis::new(vec![vec![0.0, 0.0]], 1.0, 2).unwrap();
        assert_eq!(lspi(&data, wide, &LspiParams::new(0.9)).unwrap_err(), LspiError::StateWidth { basis: 2, data: 1 });
        assert!(LspiError::InvalidGamma(1.0).to_string().contains("[0, 1)"));
    }

    #[test]
    fn bit_identical_for_any_number_of_threads() {
        let data = random_samples(7000, 21);
        let levels = vec![0.0, 0.25, 0.5, 0.75, 1.0];
        let basis = RbfBasis::grid(&[levels.clone(), levels], 0.25, 3).unwrap();
        let params = LspiParams::new(0.95).ridge(1e-2);
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| lspi(&data, basis.clone(), &params).unwrap())
        };
        let one = run(1);
        let two = run(2);
        assert!(one.iterations.len() > 1);
        assert_eq!(one.termination, two.termination);
        let bits = |r: &LspiResult<RbfBasis>| r.policy.weights().iter().map(|w| w.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&one), bits(&two));
        for (a, b) in one.iterations.iter().zip(&two.iterations) {
            assert_eq!(a.weight_change.to_bits(), b.weight_change.to_bits());
        }
    }

    #[test]
    fn detects_a_policy_cycle() {
        // Narrow RBFs on these samples make LSPI alternate between two policies.
        let data = random_samples(7000, 3);
        let levels = vec![0.0, 0.25, 0.5, 0.75, 1.0];
        let basis = RbfBasis::grid(&[levels.clone(), levels], 0.1, 3).unwrap();
        let result = lspi(&data, basis, &LspiParams::new(0.95).ridge(1e-2)).unwrap();
        let Termination::PolicyCycle { iterations, period } = result.termination else {
            panic!("{:?}", result.termination)
        };
        assert_eq!(period, 2);
        assert_eq!(iterations, result.iterations.len());
        assert!(iterations < 20);
        // Restarted from the final weights, it steps to the other policy and back, then stops.
        let final_weights = result.policy.weights().to_vec();
        let again = lspi(
            &data,
            result.policy.basis().clone(),
            &LspiParams::new(0.95).ridge(1e-2).init(InitialPolicy::Weights(final_weights.clone())),
        )
        .unwrap();
        assert_eq!(again.termination, Termination::PolicyCycle { iterations: 2, period: 2 });
        assert_eq!(again.policy.weights(), &final_weights[..]);
        assert_eq!(again.iterations[0].weight_change, result.iterations[iterations - 1].weight_change);
        // Every iteration's weights are kept: the restart steps back to the other policy of
        // the cycle, the one before last.
        assert_eq!(result.policy_at(iterations - 1).unwrap(), result.policy);
        assert_eq!(again.iterations[0].weights, result.iterations[iterations - 2].weights);
        assert_eq!(again.policy_at(0).unwrap(), result.policy_at(iterations - 2).unwrap());
        assert!(result.policy_at(iterations).is_none());
    }

    #[test]
    fn keeps_every_iterations_weights() {
        let data = chain_samples(&[0, 1]);
        let result = lspi(&data, tabular(), &LspiParams::new(0.9)).unwrap();
        assert!(result.iterations.len() >= 2);
        assert_eq!(result.iterations.last().unwrap().weights, result.policy.weights());
        let mut previous = vec![0.0; 2 * N];
        for (i, it) in result.iterations.iter().enumerate() {
            let change = it.weights.iter().zip(&previous).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            assert_eq!(change, it.weight_change);
            assert_eq!(result.policy_at(i).unwrap().weights(), &it.weights[..]);
            previous.clone_from(&it.weights);
        }
    }

    #[test]
    fn params_json_round_trips_and_validates() {
        let params = LspiParams::new(0.95).ridge(1e-2).max_iterations(7).init(InitialPolicy::Weights(vec![1.0, 2.0]));
        let json = serde_json::to_string(&params).unwrap();
        assert_eq!(serde_json::from_str::<LspiParams>(&json).unwrap(), params);
        // Left-out fields take the defaults.
        assert_eq!(serde_json::from_str::<LspiParams>(r#"{"gamma":0.9}"#).unwrap(), LspiParams::new(0.9));
        let zero = r#"{"gamma":0.9,"init":"Zero"}"#;
        assert_eq!(serde_json::from_str::<LspiParams>(zero).unwrap(), LspiParams::new(0.9));
        for (bad, needle) in [
            (r#"{"gamma":1.5}"#, "gamma = 1.5"),
            (r#"{"gamma":0.9,"epsilon":0}"#, "epsilon = 0"),
            (r#"{"gamma":0.9,"max_iterations":0}"#, "max_iterations"),
            (r#"{"gamma":0.9,"ridge":-1}"#, "ridge"),
            (r#"{"ridge":0.1}"#, "gamma"),
            (r#"{"gamma":0.9,"iters":3}"#, "iters"),
            (r#"{"gamma":0.9,"init":{"Weights":[1,1e999]}}"#, "number out of range"),
            (r#"{"gamma":0.9,"init":"Random"}"#, "Random"),
        ] {
            let err = serde_json::from_str::<LspiParams>(bad).unwrap_err().to_string();
            assert!(err.contains(needle), "{bad}: {err}");
        }
        let nan = LspiParams::new(0.9).init(InitialPolicy::Weights(vec![0.0, f64::NAN]));
        assert_eq!(nan.check(), Err(LspiError::NonFiniteWeight { index: 1 }));
    }
}
