//! LSTDQ: the weights of the linear action-value function of a fixed policy, from samples
//! (Lagoudakis & Parr 2003, §5, Fig. 5).
//!
//! For samples `(s, a, r, s', terminal)` and a policy `pi`,
//!
//! ```text
//! A = sum_i phi(s_i, a_i) (phi(s_i, a_i) - gamma phi(s'_i, pi(s'_i)))^T + delta I
//! b = sum_i phi(s_i, a_i) r_i
//! w = A^-1 b
//! ```
//!
//! where the next-state term is dropped for a terminal transition, and `delta >= 0` is the
//! ridge of [`LstdqParams`].
//!
//! # Singular and ill-conditioned systems
//!
//! `A` is singular when a feature is never active in the samples (an action never taken, an
//! RBF far from every state), and near-singular when wide RBFs overlap strongly. The treatment
//! is explicit and reported in [`LstdqSolution::solve`]:
//!
//! 1. the ridge `delta I` is added (default `delta = 0`, plain LSTDQ as L&P define it; `A` is
//!    a sum over samples, so the same `delta` matters less the more samples there are);
//! 2. `A` is factored by LU with partial pivoting. If the smallest pivot is at most
//!    [`PIVOT_TOLERANCE`] times the largest, or the solution is not finite, the system is
//!    treated as singular and
//! 3. solved instead in the least-squares sense, with the minimum-norm solution
//!    `w = V S^+ U^T b` of the SVD `A = U S V^T`, where singular values at most
//!    [`PIVOT_TOLERANCE`] times the largest count as zero ([`SolveMethod::MinNormLeastSquares`]
//!    gives the rank used). Weights of features the samples never excite come out 0.
//!
//! If even that is not finite the call fails with [`LspiError::SolveFailed`]; a NaN is never
//! returned.
//!
//! # Cost and determinism
//!
//! `phi(s, a)` is non-zero only in block `a` and `phi(s', pi(s'))` only in block `pi(s')`, so
//! each sample updates one `k x k` block of `A` (`k` features per block); samples are grouped
//! by block and each group is one matrix product. The policy-independent part
//! `sum phi phi^T` and `b` are computed once per set of samples (see [`lspi`](crate::lspi())),
//! so an LSPI iteration only computes `sum phi phi'^T` and a solve. The features of every
//! state and next state are kept: `16 n k` bytes.
//!
//! Sums run in parallel (rayon) over chunks of a fixed number of samples and the chunk sums are
//! added in chunk order, and the factorisations run sequentially, so the weights are
//! bit-identical for any number of threads.
use crate::basis::Basis;
use crate::error::{LspiError, Result};
use crate::policy::greedy_action;
use faer::reborrow::ReborrowMut;
use faer::{Accum, Mat, MatMut, MatRef};
use pp_linalg::{Lu, Svd, Transitions, matmul};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Samples per chunk of the parallel sums. Fixed, so that results do not depend on the number
/// of threads.
const CHUNK: usize = 2048;

/// Relative threshold below which an LU pivot or a singular value counts as zero (see the
/// [module docs](self)).
pub const PIVOT_TOLERANCE: f64 = 1e-12;

/// The default ridge `delta` of [`LstdqParams`] and [`LspiParams`](crate::LspiParams): 0,
/// plain LSTDQ as Lagoudakis & Parr define it.
pub const DEFAULT_RIDGE: f64 = 0.0;

/// Parameters of one LSTDQ solve: the discount `gamma` (required) and the ridge `delta`
/// (default [`DEFAULT_RIDGE`]). [`lstdq`](crate::lstdq()) checks them before any work.
///
/// Deserialising validates like [`check`](Self::check).
///
/// ```
/// use pp_lspi::LstdqParams;
/// let params = LstdqParams::new(0.95).ridge(1e-2);
/// assert!(params.check().is_ok());
/// assert!(LstdqParams::new(1.0).check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LstdqParamsRepr", into = "LstdqParamsRepr")]
pub struct LstdqParams {
    gamma: f64,
    ridge: f64,
}

/// The serialised form of [`LstdqParams`].
#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LstdqParamsRepr {
    gamma: f64,
    #[serde(default)]
    ridge: f64,
}

impl TryFrom<LstdqParamsRepr> for LstdqParams {
    type Error = LspiError;
    fn try_from(r: LstdqParamsRepr) -> Result<Self> {
        let params = Self::new(r.gamma).ridge(r.ridge);
        params.check()?;
        Ok(params)
    }
}

impl From<LstdqParams> for LstdqParamsRepr {
    fn from(p: LstdqParams) -> Self {
        Self { gamma: p.gamma, ridge: p.ridge }
    }
}

impl LstdqParams {
    /// Discount `gamma` in `[0, 1)` and the default ridge.
    pub fn new(gamma: f64) -> Self {
        Self { gamma, ridge: DEFAULT_RIDGE }
    }

    /// Sets the discount `gamma`, in `[0, 1)` (required by [`new`](Self::new)).
    #[must_use]
    pub fn gamma(mut self, gamma: f64) -> Self {
        self.gamma = gamma;
        self
    }

    /// Sets the ridge `delta >= 0` added to the diagonal of `A` (default [`DEFAULT_RIDGE`],
    /// 0; see the [module docs](self)).
    #[must_use]
    pub fn ridge(mut self, ridge: f64) -> Self {
        self.ridge = ridge;
        self
    }

    /// Checks `0 <= gamma < 1` and that the ridge is finite and `>= 0`.
    pub fn check(&self) -> Result<()> {
        if !(0.0..1.0).contains(&self.gamma) {
            return Err(LspiError::InvalidGamma(self.gamma));
        }
        if !(self.ridge >= 0.0 && self.ridge.is_finite()) {
            return Err(LspiError::InvalidRidge(self.ridge));
        }
        Ok(())
    }
}

/// How an LSTDQ system was solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SolveMethod {
    /// LU with partial pivoting: the system was regular.
    Lu,
    /// The system was singular or ill-conditioned: minimum-norm least squares by SVD, using
    /// `rank` singular values.
    MinNormLeastSquares {
        /// Number of singular values kept.
        rank: usize,
    },
}

/// The weights found by LSTDQ and how the system was solved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LstdqSolution {
    /// Weights, action block after action block (length `basis.n_basis_functions()`).
    pub weights: Vec<f64>,
    /// Whether the system was regular or needed the least-squares fallback.
    pub solve: SolveMethod,
}

/// LSTDQ for the policy `policy` over `data` with features `basis`.
///
/// `policy` maps a next state to an action id below `data.n_actions()`; it is not asked at
/// terminal next states. To evaluate several policies on the same samples, [`lspi`](crate::lspi())
/// reuses the policy-independent part; this function computes it every call.
///
/// ```
/// use pp_lspi::{lstdq, LstdqParams, TabularBasis};
/// use pp_linalg::Transitions;
/// // One state, one action, reward 1 forever: Q = 1 / (1 - gamma).
/// let mut b = Transitions::builder(1, 1);
/// b.push(&[0.0], 0, 1.0, &[0.0], false).unwrap();
/// let data = b.build().unwrap();
/// let basis = TabularBasis::new(1, 1).unwrap();
/// let solution = lstdq(&data, &basis, |_| 0, &LstdqParams::new(0.9)).unwrap();
/// assert!((solution.weights[0] - 10.0).abs() < 1e-12);
/// ```
pub fn lstdq<B, P>(data: &Transitions, basis: &B, policy: P, params: &LstdqParams) -> Result<LstdqSolution>
where
    B: Basis + Sync + ?Sized,
    P: Fn(&[f64]) -> usize + Sync,
{
    params.check()?;
    check_compatible(data, basis)?;
    let next = data.next_states();
    let n_actions = data.n_actions();
    let next_actions = (0..data.len())
        .into_par_iter()
        .map_init(
            || vec![0.0; data.n_features()],
            |row, i| {
                if data.terminal()[i] {
                    return Ok(0);
                }
                copy_row(next, i, row);
                match policy(row) {
                    action if action < n_actions => Ok(action),
                    action => Err(LspiError::PolicyAction { row: i, action, n_actions }),
                }
            },
        )
        .collect::<Result<Vec<usize>>>()?;
    LstdqSystem::new(data, basis)?.solve(&next_actions, params)
}

/// Checks that `basis` fits `data` (state width and number of actions).
pub(crate) fn check_compatible<B: Basis + ?Sized>(data: &Transitions, basis: &B) -> Result<()> {
    if basis.n_features() != data.n_features() {
        return Err(LspiError::StateWidth { basis: basis.n_features(), data: data.n_features() });
    }
    if basis.n_actions() != data.n_actions() {
        return Err(LspiError::ActionCount { basis: basis.n_actions(), data: data.n_actions() });
    }
    Ok(())
}

/// The policy-independent part of LSTDQ over one set of samples: the feature blocks of every
/// state and next state, `C = sum phi(s, a) phi(s, a)^T` and `b`.
pub(crate) struct LstdqSystem<'a> {
    data: &'a Transitions,
    /// Features per action block.
    k: usize,
    /// Row-major `n x k` blocks `psi(s_i)`.
    psi: Vec<f64>,
    /// Row-major `n x k` blocks `psi(s'_i)` (zero rows for terminal samples).
    psi_next: Vec<f64>,
    c: Mat<f64>,
    b: Mat<f64>,
}

impl<'a> LstdqSystem<'a> {
    pub(crate) fn new<B: Basis + Sync + ?Sized>(data: &'a Transitions, basis: &B) -> Result<Self> {
        check_compatible(data, basis)?;
        let k = basis.block_len();
        let nf = basis.n_basis_functions();
        let psi = blocks(basis, data.states(), None);
        let psi_next = blocks(basis, data.next_states(), Some(data.terminal()));
        let actions = data.actions();
        let c = sum_over_chunks(data.len(), nf, nf, |range, out| {
            add_cross_blocks(out, range, k, &psi, &psi, |i| Some((actions[i], actions[i])))
        });
        let b = sum_over_chunks(data.len(), nf, 1, |range, mut out| {
            for i in range {
                let (offset, r) = (actions[i] * k, data.rewards()[i]);
                for (j, x) in psi[i * k..(i + 1) * k].iter().enumerate() {
                    out[(offset + j, 0)] += x * r;
                }
            }
        });
        Ok(Self { data, k, psi, psi_next, c, b })
    }

    /// The greedy actions of `weights` at every next state (0 at terminal ones).
    pub(crate) fn greedy_next_actions(&self, weights: &[f64]) -> Vec<usize> {
        let terminal = self.data.terminal();
        self.psi_next
            .par_chunks_exact(self.k)
            .enumerate()
            .map(|(i, psi)| if terminal[i] { 0 } else { greedy_action(psi, weights) })
            .collect()
    }

    /// LSTDQ for the policy that takes `next_actions[i]` at next state `i`.
    pub(crate) fn solve(&self, next_actions: &[usize], params: &LstdqParams) -> Result<LstdqSolution> {
        let (data, k, nf) = (self.data, self.k, self.c.nrows());
        let (actions, terminal) = (data.actions(), data.terminal());
        let d = sum_over_chunks(data.len(), nf, nf, |range, out| {
            add_cross_blocks(out, range, k, &self.psi, &self.psi_next, |i| {
                (!terminal[i]).then(|| (actions[i], next_actions[i]))
            })
        });
        let a = Mat::from_fn(nf, nf, |i, j| {
            self.c[(i, j)] - params.gamma * d[(i, j)] + if i == j { params.ridge } else { 0.0 }
        });
        solve_system(a.as_ref(), self.b.as_ref())
    }
}

/// Copies row `i` of `m` into `out`.
fn copy_row(m: MatRef<'_, f64>, i: usize, out: &mut [f64]) {
    for (j, o) in out.iter_mut().enumerate() {
        *o = m[(i, j)];
    }
}

/// Row-major `n x k` feature blocks of the rows of `states`; rows flagged in `skip` stay zero.
fn blocks<B: Basis + Sync + ?Sized>(basis: &B, states: MatRef<'_, f64>, skip: Option<&[bool]>) -> Vec<f64> {
    let k = basis.block_len();
    let mut out = vec![0.0; states.nrows() * k];
    out.par_chunks_exact_mut(k).enumerate().for_each_init(
        || vec![0.0; states.ncols()],
        |row, (i, psi)| {
            if !skip.is_some_and(|s| s[i]) {
                copy_row(states, i, row);
                basis.block(row, psi);
            }
        },
    );
    out
}

/// `sum_c f(chunk c)` over the fixed chunks of `0..n`, each started from a zero `rows x cols`
/// matrix. Chunks are computed in parallel and added in chunk order, so the result does not
/// depend on the number of threads; only a few chunk sums are held at a time.
fn sum_over_chunks<F>(n: usize, rows: usize, cols: usize, f: F) -> Mat<f64>
where
    F: Fn(Range<usize>, MatMut<'_, f64>) + Sync,
{
    let n_chunks = n.div_ceil(CHUNK);
    let in_flight = 2 * rayon::current_num_threads().max(1);
    let mut total = Mat::zeros(rows, cols);
    for first in (0..n_chunks).step_by(in_flight) {
        let partials: Vec<Mat<f64>> = (first..(first + in_flight).min(n_chunks))
            .into_par_iter()
            .map(|c| {
                let mut part = Mat::zeros(rows, cols);
                f(c * CHUNK..((c + 1) * CHUNK).min(n), part.as_mut());
                part
            })
            .collect();
        for part in &partials {
            total += part;
        }
    }
    total
}

/// For the samples `i` in `range` with `pair(i) = Some((p, q))`, adds `left_i right_i^T` to the
/// `k x k` block `(p, q)` of `out`, where `left_i`, `right_i` are the rows `i` of the row-major
/// `n x k` blocks. Samples are grouped by block and each group is one matrix product.
fn add_cross_blocks(
    mut out: MatMut<'_, f64>,
    range: Range<usize>,
    k: usize,
    left: &[f64],
    right: &[f64],
    pair: impl Fn(usize) -> Option<(usize, usize)>,
) {
    let n_actions = out.nrows() / k;
    let mut groups = vec![Vec::new(); n_actions * n_actions];
    for i in range {
        if let Some((p, q)) = pair(i) {
            groups[p * n_actions + q].push(i);
        }
    }
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for (g, rows) in groups.iter().enumerate().filter(|(_, rows)| !rows.is_empty()) {
        x.clear();
        y.clear();
        for &i in rows {
            x.extend_from_slice(&left[i * k..(i + 1) * k]);
            y.extend_from_slice(&right[i * k..(i + 1) * k]);
        }
        let x = MatRef::from_row_major_slice(&x, rows.len(), k);
        let y = MatRef::from_row_major_slice(&y, rows.len(), k);
        let (p, q) = (g / n_actions, g % n_actions);
        matmul(out.rb_mut().submatrix_mut(p * k, q * k, k, k), Accum::Add, x.transpose(), y, 1.0);
    }
}

/// Solves `a w = b` as the [module docs](self) describe: LU, or minimum-norm least squares
/// when `a` is (numerically) singular.
fn solve_system(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Result<LstdqSolution> {
    if let Some(weights) = solve_lu(a, b) {
        return Ok(LstdqSolution { weights, solve: SolveMethod::Lu });
    }
    let (weights, rank) = solve_min_norm(a, b)?;
    Ok(LstdqSolution { weights, solve: SolveMethod::MinNormLeastSquares { rank } })
}

/// LU with partial pivoting (sequential); `None` if a pivot is relatively tiny or the solution
/// is not finite.
fn solve_lu(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Option<Vec<f64>> {
    let n = a.nrows();
    let lu = Lu::new(a);
    let pivots = lu.pivots().into_iter().map(f64::abs);
    let largest = pivots.clone().fold(0.0, f64::max);
    if !pivots.into_iter().all(|v| v > PIVOT_TOLERANCE * largest) {
        return None;
    }
    let x = lu.solve(b);
    let x: Vec<f64> = (0..n).map(|i| x[(i, 0)]).collect();
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Minimum-norm least-squares solution by SVD (sequential) and the rank used.
fn solve_min_norm(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Result<(Vec<f64>, usize)> {
    let n = a.nrows();
    let Svd { s, u, v } = Svd::new(a).ok_or(LspiError::SolveFailed("the SVD did not converge"))?;
    let largest = (0..n).map(|i| s[i]).fold(0.0, f64::max);
    let mut w = vec![0.0f64; n];
    let mut rank = 0;
    for c in (0..n).filter(|&c| s[c] > PIVOT_TOLERANCE * largest) {
        rank += 1;
        let coeff = (0..n).map(|i| u[(i, c)] * b[(i, 0)]).sum::<f64>() / s[c];
        for (i, wi) in w.iter_mut().enumerate() {
            *wi += coeff * v[(i, c)];
        }
    }
    if w.iter().all(|x| x.is_finite()) {
        Ok((w, rank))
    } else {
        Err(LspiError::SolveFailed("the least-squares solution is not finite"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::{RbfBasis, TabularBasis};
    use crate::testing::{N, as_table, chain_samples, exact_q, random_samples};
    use approx::assert_abs_diff_eq;
    use faer::linalg::solvers::Solve;

    fn tabular() -> TabularBasis {
        TabularBasis::new(N, 2).unwrap()
    }

    #[test]
    fn matches_exact_q_of_fixed_policies() {
        let data = chain_samples(&[0, 1]);
        for pi in [[0; N], [1; N], [1, 0, 1, 0], [1, 1, 0, 0]] {
            let sol = lstdq(&data, &tabular(), |s| pi[s[0] as usize], &LstdqParams::new(0.9)).unwrap();
            assert_eq!(sol.solve, SolveMethod::Lu);
            let (got, want) = (as_table(&sol.weights), exact_q(pi, 0.9));
            for s in 0..N {
                for a in 0..2 {
                    assert_abs_diff_eq!(got[s][a], want[s][a], epsilon = 1e-9);
                }
            }
        }
    }

    #[test]
    fn terminal_transitions_drop_the_next_state_term() {
        let basis = TabularBasis::new(1, 1).unwrap();
        let params = LstdqParams::new(0.9);
        let one = |terminal| {
            let mut b = Transitions::builder(1, 1);
            b.push(&[0.0], 0, 1.0, &[0.0], terminal).unwrap();
            lstdq(&b.build().unwrap(), &basis, |_| 0, &params).unwrap().weights[0]
        };
        assert_abs_diff_eq!(one(true), 1.0, epsilon = 1e-12);
        assert_abs_diff_eq!(one(false), 10.0, epsilon = 1e-12);
        // Half the samples end with reward 1, half continue with reward 0:
        // Q = 0.5 * 1 + 0.5 * gamma * Q.
        let mut b = Transitions::builder(1, 1);
        b.push(&[0.0], 0, 1.0, &[0.0], true).unwrap();
        b.push(&[0.0], 0, 0.0, &[0.0], false).unwrap();
        let w = lstdq(&b.build().unwrap(), &basis, |_| 0, &params).unwrap().weights[0];
        assert_abs_diff_eq!(w, 0.5 / (1.0 - 0.45), epsilon = 1e-12);
    }

    #[test]
    fn policy_is_not_asked_at_terminal_states() {
        let mut b = Transitions::builder(1, 2);
        b.push(&[0.0], 0, 1.0, &[f64::MAX], true).unwrap();
        let data = b.build().unwrap();
        let basis = TabularBasis::new(1, 2).unwrap();
        let sol = lstdq(&data, &basis, |_| unreachable!(), &LstdqParams::new(0.5)).unwrap();
        assert_eq!(sol.weights[0], 1.0);
    }

    #[test]
    fn unvisited_features_fall_back_to_min_norm_least_squares() {
        // Action 1 never occurs and the policy never picks it: its block of A is zero.
        let data = chain_samples(&[0]);
        let sol = lstdq(&data, &tabular(), |_| 0, &LstdqParams::new(0.9)).unwrap();
        assert_eq!(sol.solve, SolveMethod::MinNormLeastSquares { rank: N });
        assert!(sol.weights.iter().all(|w| w.is_finite()));
        assert_eq!(&sol.weights[N..], &[0.0; N]);
        let want = exact_q([0; N], 0.9);
        for (w, q) in sol.weights.iter().zip(&want) {
            assert_abs_diff_eq!(*w, q[0], epsilon = 1e-9);
        }
        // A ridge makes the system regular; the unvisited weights are still 0.
        let sol = lstdq(&data, &tabular(), |_| 0, &LstdqParams::new(0.9).ridge(1e-3)).unwrap();
        assert_eq!(sol.solve, SolveMethod::Lu);
        assert_eq!(&sol.weights[N..], &[0.0; N]);
        assert_abs_diff_eq!(sol.weights[0], want[0][0], epsilon = 1e-2); // biased by the ridge
    }

    #[test]
    fn zero_system_gives_zero_weights() {
        // Every state is outside the tabular range: no feature is ever active.
        let mut b = Transitions::builder(1, 1);
        b.push(&[7.0], 0, 1.0, &[7.0], false).unwrap();
        let sol = lstdq(&b.build().unwrap(), &TabularBasis::new(2, 1).unwrap(), |_| 0, &LstdqParams::new(0.9)).unwrap();
        assert_eq!(sol, LstdqSolution { weights: vec![0.0; 2], solve: SolveMethod::MinNormLeastSquares { rank: 0 } });
    }

    #[test]
    fn rejects_mismatched_basis_and_bad_policy() {
        let data = chain_samples(&[0, 1]);
        let params = LstdqParams::new(0.9);
        let wide = RbfBasis::new(vec![vec![0.0, 0.0]], 1.0, 2).unwrap();
        assert_eq!(lstdq(&data, &wide, |_| 0, &params).unwrap_err(), LspiError::StateWidth { basis: 2, data: 1 });
        let three = TabularBasis::new(N, 3).unwrap();
        assert_eq!(lstdq(&data, &three, |_| 0, &params).unwrap_err(), LspiError::ActionCount { basis: 3, data: 2 });
        let err = lstdq(&data, &tabular(), |_| 2, &params).unwrap_err();
        assert!(matches!(err, LspiError::PolicyAction { action: 2, n_actions: 2, .. }));
        assert_eq!(lstdq(&data, &tabular(), |_| 0, &LstdqParams::new(-0.1)), Err(LspiError::InvalidGamma(-0.1)));
        let bad_ridge = LstdqParams::new(0.5).ridge(f64::NAN);
        assert!(matches!(lstdq(&data, &tabular(), |_| 0, &bad_ridge), Err(LspiError::InvalidRidge(_))));
    }

    #[test]
    fn params_json_round_trips_and_validates() {
        let params = LstdqParams::new(0.9).ridge(1e-3);
        let json = serde_json::to_string(&params).unwrap();
        assert_eq!(json, r#"{"gamma":0.9,"ridge":0.001}"#);
        assert_eq!(serde_json::from_str::<LstdqParams>(&json).unwrap(), params);
        assert_eq!(serde_json::from_str::<LstdqParams>(r#"{"gamma":0.5}"#).unwrap(), LstdqParams::new(0.5));
        for bad in [r#"{"gamma":1.0}"#, r#"{"gamma":0.5,"ridge":-1}"#, r#"{"ridge":0}"#, r#"{"gamma":0.5,"x":0}"#] {
            assert!(serde_json::from_str::<LstdqParams>(bad).is_err(), "{bad}");
        }
        let err = serde_json::from_str::<LstdqParams>(r#"{"gamma":-0.5}"#).unwrap_err().to_string();
        assert!(err.contains("gamma = -0.5"), "{err}");
    }

    #[test]
    fn bit_identical_for_any_number_of_threads() {
        let data = random_samples(3 * CHUNK + 100, 5);
        let levels = vec![0.0, 0.33, 0.67, 1.0];
        let basis = RbfBasis::grid(&[levels.clone(), levels], 0.3, 3).unwrap();
        let params = LstdqParams::new(0.95);
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| lstdq(&data, &basis, |s| if s[0] < s[1] { 2 } else { 0 }, &params).unwrap())
        };
        let one = run(1);
        assert_eq!(one.solve, SolveMethod::Lu);
        for threads in [2, 3] {
            let bits = |s: &LstdqSolution| s.weights.iter().map(|w| w.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&run(threads)), bits(&one), "{threads} threads");
        }
    }

    #[test]
    fn block_accumulation_matches_dense_sum() {
        let data = random_samples(500, 9);
        let basis = RbfBasis::grid(&[vec![0.2, 0.8], vec![0.5]], 0.4, 3).unwrap();
        let pi = |s: &[f64]| usize::from(s[0] > 0.5);
        let params = LstdqParams::new(0.8);
        let sol = lstdq(&data, &basis, pi, &params).unwrap();
        // The textbook form: dense phi vectors and outer products.
        let nf = basis.n_basis_functions();
        let (mut a, mut b) = (Mat::<f64>::zeros(nf, nf), Mat::<f64>::zeros(nf, 1));
        for i in 0..data.len() {
            let s = [data.states()[(i, 0)], data.states()[(i, 1)]];
            let s2 = [data.next_states()[(i, 0)], data.next_states()[(i, 1)]];
            let phi = basis.features(&s, data.actions()[i]).unwrap();
            let next = if data.terminal()[i] { vec![0.0; nf] } else { basis.features(&s2, pi(&s2)).unwrap() };
            for p in 0..nf {
                b[(p, 0)] += phi[p] * data.rewards()[i];
                for q in 0..nf {
                    a[(p, q)] += phi[p] * (phi[q] - 0.8 * next[q]);
                }
            }
        }
        let w = a.partial_piv_lu().solve(&b);
        for p in 0..nf {
            assert_abs_diff_eq!(sol.weights[p], w[(p, 0)], epsilon = 1e-8 * (1.0 + w[(p, 0)].abs()));
        }
    }
}
