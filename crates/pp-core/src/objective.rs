//! The predictive-projections objective (paper Eq. 1 and 6, multi-action) and its gradient.
//!
//! For a projection `A` (`d x D`) and each action partition, `z_i = A s_i`, `w_i = A s'_i`:
//!
//! ```text
//! f(A) = (1 / ||A||_F^2) sum_partitions sum_i mu_i,   mu_i = sum_{j != i} p_ij |w_i - w_j|^2
//! df/dA = (sum_partitions Gz^T S + Gw^T S') / F - 2 U A / F^2
//! ```
//!
//! where `Gz`, `Gw` are the per-row gradients from the kernels ([`Method`]). The states are
//! used as given: whiten them first (the [`fit`](crate::fit()) does) if they are not already.
//!
//! ```
//! use pp_core::{ObjectiveParams, PpObjective};
//! use pp_linalg::{Mat, Transitions};
//! let s = Mat::from_fn(6, 3, |i, j| ((i * 5 + j * 3) % 7) as f64);
//! let s2 = Mat::from_fn(6, 3, |i, j| ((i * 2 + j) % 5) as f64);
//! let data = Transitions::new(s, vec![0, 0, 0, 1, 1, 1], vec![0.0; 6], s2, vec![false; 6], 2).unwrap();
//! let objective = PpObjective::new(&data, &ObjectiveParams::default().mass(1.0)).unwrap();
//! let a = Mat::from_fn(2, 3, |i, j| if i == j { 1.0 } else { 0.0 });
//! let e = objective.evaluate(a.as_ref()).unwrap();
//! assert!(e.value.is_finite() && e.gradient.nrows() == 2 && e.gradient.ncols() == 3);
//! ```
use crate::error::{CoreError, Result};
use crate::kernel::{self, Projected};
use crate::minimize::Objective;
use faer::{Accum, Mat, MatRef};
use pp_linalg::{Transitions, matmul};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How the neighbour sums are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Chooses per partition and evaluation, from its size `n`, the dimension `d` and the
    /// current scale of `A`: exact when `mass = 1` or the partition fits in one block
    /// (64 points); for `d <= 3` and at least 4096 points
    /// the fast kernel, which is the truncated one except inside clusters of points dense at
    /// the kernel's scale (there it sums on a grid); the truncated kernel otherwise. While `A`
    /// is small (the start of a fit) a large partition is one dense cluster; once `A` has
    /// grown most points are sparse and the truncated kernel drops most pairs.
    /// [`Evaluation`] says what was used.
    #[default]
    Auto,
    /// Every pair, whatever `mass` says.
    Exact,
    /// Truncated to `mass` (with `mass = 1` this is the exact objective).
    Truncated,
    /// The fast kernel (`d <= 3`): truncated to `mass`, with the pairs inside
    /// dense clusters summed on a grid at the objective's tolerance (`d > 3`: truncated).
    Fast,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "exact" => Ok(Self::Exact),
            "truncated" => Ok(Self::Truncated),
            "fast" => Ok(Self::Fast),
            other => Err(format!("unknown method '{other}': use auto, exact, truncated or fast")),
        }
    }
}

/// One evaluation of the objective.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// `f(A)`.
    pub value: f64,
    /// `df/dA`, `d x D`.
    pub gradient: Mat<f64>,
    /// Ordered pairs that entered the sums, over all partitions.
    pub pairs: usize,
    /// How many partitions were evaluated with the truncated kernel.
    pub truncated_partitions: usize,
    /// How many partitions summed some of their pairs on the fast kernel's grid (those pairs
    /// are counted in `pairs`).
    pub fast_partitions: usize,
    /// The normalised reward error `sum_i nu_i / (2 n var(r))`, `nu_i = sum_j p_ij (r_i - r_j)^2`
    /// (about 1 where the neighbours say nothing about the reward, 0 where they predict it
    /// exactly), unweighted; `value` includes it times the reward weight. 0 when the reward
    /// term is off ([`ObjectiveParams::reward_weight`]).
    pub reward_error: f64,
}

/// Settings of the objective: the truncation mass, how the neighbour sums are evaluated and
/// the fast kernel's tolerance. Build with [`Default`] and the consuming setters; checked by
/// [`PpObjective::new`] and by the fit before any work.
///
/// ```
/// use pp_core::{Method, ObjectiveParams};
/// let exact = ObjectiveParams::default().mass(1.0).method(Method::Exact);
/// assert!(exact.check().is_ok());
/// assert!(ObjectiveParams::default().mass(1.5).check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct ObjectiveParams {
    #[serde(default = "default_mass")]
    mass: f64,
    #[serde(default)]
    method: Method,
    #[serde(default = "default_tolerance")]
    tolerance: f64,
    #[serde(default)]
    reward_weight: f64,
}
crate::checked_serde!(ObjectiveParams);

fn default_mass() -> f64 {
    ObjectiveParams::DEFAULT_MASS
}
fn default_tolerance() -> f64 {
    ObjectiveParams::DEFAULT_TOLERANCE
}

impl Default for ObjectiveParams {
    fn default() -> Self {
        Self {
            mass: ObjectiveParams::DEFAULT_MASS,
            method: Method::Auto,
            tolerance: ObjectiveParams::DEFAULT_TOLERANCE,
            reward_weight: 0.0,
        }
    }
}

impl ObjectiveParams {
    /// The fraction of each row's probability mass the sums keep by default (the paper's 99.9%).
    pub const DEFAULT_MASS: f64 = 0.999;
    /// The fast kernel's default tolerance: the relative error of the gradient it aims for.
    pub const DEFAULT_TOLERANCE: f64 = 1e-4;
    /// The weight of the reward term that turning it on gives (`pp fit --rewards` without
    /// `--reward-weight`; [`FitParams::reward_weight`](crate::FitParams::reward_weight) is what
    /// sets it): the normalised reward error (about 1 where the neighbours say nothing about
    /// the reward, 0 where they predict it exactly) times 100 is added to the state term
    /// (docs/extensions.md, "Reward-aware predictive projections", measures the choice).
    pub const DEFAULT_REWARD_WEIGHT: f64 = 100.0;

    /// The fraction of each row's probability mass the sums keep, in (0, 1]; 1 is the exact
    /// objective. Default [`DEFAULT_MASS`](Self::DEFAULT_MASS) (the paper's 99.9%).
    #[must_use]
    pub fn mass(mut self, mass: f64) -> Self {
        self.mass = mass;
        self
    }
    /// How the neighbour sums are evaluated. Default [`Method::Auto`].
    #[must_use]
    pub fn method(mut self, method: Method) -> Self {
        self.method = method;
        self
    }
    /// The fast kernel's tolerance, in (0, 0.1]: the relative error of the gradient it aims
    /// for; its grid spacing grows as `tol^(1/6)`. Default [`DEFAULT_TOLERANCE`](Self::DEFAULT_TOLERANCE).
    #[must_use]
    pub fn tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }
    /// The weight `lambda >= 0` of the reward term: the objective becomes
    /// `U / ||A||_F^2 + lambda sum_i nu_i / (2 n var(r))`, where `nu_i = sum_j p_ij (r_i - r_j)^2`
    /// is the expected squared error of predicting sample `i`'s reward (from
    /// [`Transitions::rewards`]) by its soft neighbours, with the same weights `p_ij` as the
    /// next state (docs/extensions.md). Default 0: the paper's objective, computed exactly as
    /// without the term. [`DEFAULT_REWARD_WEIGHT`](Self::DEFAULT_REWARD_WEIGHT) is the documented weight to turn it on
    /// with. With a positive weight the fast kernel's grid is not used ([`Method::Auto`] sums
    /// those partitions with the truncated kernel; [`Method::Fast`] is an error).
    #[must_use]
    pub fn reward_weight(mut self, reward_weight: f64) -> Self {
        self.reward_weight = reward_weight;
        self
    }
    /// The reward term's weight.
    pub(crate) fn weight(&self) -> f64 {
        self.reward_weight
    }
    /// Whether the reward term is on (a positive weight).
    pub(crate) fn rewards_on(&self) -> bool {
        self.reward_weight > 0.0
    }
    /// Checks every setting.
    ///
    /// Errors: [`CoreError::InvalidMass`] for a mass outside (0, 1],
    /// [`CoreError::InvalidTolerance`] for a tolerance outside (0, 0.1],
    /// [`CoreError::InvalidParameter`] for a reward weight that is negative or not finite, or
    /// positive together with [`Method::Fast`] (the grid has no reward channel).
    pub fn check(&self) -> Result<()> {
        if !(self.mass > 0.0 && self.mass <= 1.0) {
            return Err(CoreError::InvalidMass(self.mass));
        }
        if !(self.tolerance > 0.0 && self.tolerance <= 0.1) {
            return Err(CoreError::InvalidTolerance(self.tolerance));
        }
        if !(self.reward_weight.is_finite() && self.reward_weight >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "reward_weight",
                value: self.reward_weight.to_string(),
                expected: "finite and >= 0 (0 turns the reward term off)",
            });
        }
        if self.reward_weight > 0.0 && self.method == Method::Fast {
            return Err(CoreError::InvalidParameter {
                name: "method",
                value: "fast".into(),
                expected: "auto, exact or truncated with a reward term (the fast kernel's grid has no reward channel)",
            });
        }
        Ok(())
    }
}

/// The objective over a batch of transitions, partitioned by action.
#[derive(Debug, Clone)]
pub struct PpObjective<'a> {
    data: &'a Transitions,
    parts: Vec<Vec<usize>>,
    mass: f64,
    method: Method,
    tolerance: f64,
    /// `lambda` and the normaliser `2 n var(r)` of the reward term, when it is on.
    reward: Option<(f64, f64)>,
}

impl<'a> PpObjective<'a> {
    /// Prepares the objective on `data` with the settings `params` (checked first).
    ///
    /// Errors: invalid settings ([`ObjectiveParams::check`]), an action that occurs
    /// exactly once (it has no neighbour to predict from), or a positive reward weight on
    /// rewards that are all equal ([`CoreError::ConstantRewards`]: nothing to predict). Actions
    /// that never occur are ignored.
    pub fn new(data: &'a Transitions, params: &ObjectiveParams) -> Result<Self> {
        params.check()?;
        let parts: Vec<Vec<usize>> = data.partitions().into_iter().filter(|p| !p.is_empty()).collect();
        if let Some(p) = parts.iter().find(|p| p.len() < 2) {
            return Err(CoreError::PartitionTooSmall { action: data.actions()[p[0]], n: p.len() });
        }
        let reward = if params.reward_weight > 0.0 {
            let r = data.rewards();
            let n = r.len() as f64;
            let mean = r.iter().sum::<f64>() / n;
            let var = r.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
            if var <= 0.0 {
                return Err(CoreError::ConstantRewards { value: mean });
            }
            Some((params.reward_weight, 2.0 * n * var))
        } else {
            None
        };
        Ok(Self { data, parts, mass: params.mass, method: params.method, tolerance: params.tolerance, reward })
    }

    /// The truncation mass.
    pub fn mass(&self) -> f64 {
        self.mass
    }
    /// The state width `D`.
    pub fn n_features(&self) -> usize {
        self.data.n_features()
    }

    fn check(&self, a: MatRef<'_, f64>) -> Result<f64> {
        let n_features = self.data.n_features();
        if a.ncols() != n_features || a.nrows() == 0 || a.nrows() > n_features {
            return Err(CoreError::MatrixShape {
                rows: a.nrows().clamp(1, n_features),
                cols: n_features,
                found_rows: a.nrows(),
                found_cols: a.ncols(),
            });
        }
        let norm2: f64 = (0..a.nrows()).flat_map(|i| (0..n_features).map(move |j| a[(i, j)] * a[(i, j)])).sum();
        if !(norm2.is_finite() && norm2 > 0.0) {
            return Err(CoreError::DegenerateMatrix { norm: norm2.sqrt() });
        }
        Ok(norm2)
    }

    /// Evaluates one partition with the kernel the method chooses; says which.
    fn sums(&self, p: &Projected) -> (Kernel, kernel::Sums) {
        let fast = match self.method {
            Method::Fast => true,
            // The grid has no reward channel.
            Method::Auto => self.mass < 1.0 && p.len() >= kernel::MIN_CLUSTER && self.reward.is_none(),
            _ => false,
        };
        if fast && let Some(s) = kernel::fast(p, self.mass, self.tolerance) {
            return (if s.grid_points > 0 { Kernel::Fast } else { Kernel::Truncated }, s);
        }
        // One block of points: the truncated kernel would keep every pair anyway.
        if self.method == Method::Exact || self.mass >= 1.0 || p.len() <= kernel::BLOCK {
            (Kernel::Exact, kernel::exact(p))
        } else {
            (Kernel::Truncated, kernel::truncated(p, self.mass))
        }
    }

    /// Evaluates `f(A)` and `df/dA` for `A` of shape `d x D` (`1 <= d <= D`).
    ///
    /// Errors: a wrong shape, or an `A` that is zero or not finite.
    pub fn evaluate(&self, a: MatRef<'_, f64>) -> Result<Evaluation> {
        let f = self.check(a)?;
        let d = a.nrows();
        let n = self.data.len();
        // Project everything once (n x d), sequentially so the sums never depend on threads.
        let mut z_all = Mat::<f64>::zeros(n, d);
        let mut w_all = Mat::<f64>::zeros(n, d);
        matmul(z_all.as_mut(), Accum::Replace, self.data.states(), a.transpose(), 1.0);
        matmul(w_all.as_mut(), Accum::Replace, self.data.next_states(), a.transpose(), 1.0);
        let mut gz_all = Mat::<f64>::zeros(n, d);
        let mut gw_all = Mat::<f64>::zeros(n, d);
        // The partitions run side by side (each kernel's result does not depend on the threads
        // it gets) and are added in order.
        let results: Vec<(Kernel, kernel::Sums)> = self
            .parts
            .par_iter()
            .map(|part| {
                // Gather the partition's rows straight into the kernel's coordinate-major layout.
                let gather = |all: &Mat<f64>| -> Vec<f64> {
                    (0..d).flat_map(|c| part.iter().map(move |&i| all[(i, c)])).collect()
                };
                let p = Projected::new(part.len(), d, gather(&z_all), gather(&w_all));
                let p = match self.reward {
                    // gamma = lambda F / (2 n var(r)): the kernel's z gradient is then that of
                    // U + gamma V, which divided by F is the gradient of both terms.
                    Some((lambda, norm)) => {
                        p.with_rewards(part.iter().map(|&i| self.data.rewards()[i]).collect(), lambda * f / norm)
                    }
                    None => p,
                };
                self.sums(&p)
            })
            .collect();
        let (mut u, mut v, mut pairs, mut truncated_partitions, mut fast_partitions) = (0.0, 0.0, 0, 0, 0);
        for (part, (kind, sums)) in self.parts.iter().zip(results) {
            match kind {
                Kernel::Truncated => truncated_partitions += 1,
                Kernel::Fast => fast_partitions += 1,
                Kernel::Exact => {}
            }
            u += sums.u;
            v += sums.v;
            pairs += sums.pairs;
            for (r, &i) in part.iter().enumerate() {
                for c in 0..d {
                    gz_all[(i, c)] = sums.gz[r * d + c];
                    gw_all[(i, c)] = sums.gw[r * d + c];
                }
            }
        }
        // dU/dA = Gz^T S + Gw^T S'.
        let mut grad = Mat::<f64>::zeros(d, self.data.n_features());
        matmul(grad.as_mut(), Accum::Replace, gz_all.transpose(), self.data.states(), 1.0);
        matmul(grad.as_mut(), Accum::Add, gw_all.transpose(), self.data.next_states(), 1.0);
        let gradient = Mat::from_fn(d, self.data.n_features(), |i, j| grad[(i, j)] / f - 2.0 * u * a[(i, j)] / (f * f));
        let (value, reward_error) = match self.reward {
            Some((lambda, norm)) => (u / f + lambda * (v / norm), v / norm),
            None => (u / f, 0.0),
        };
        Ok(Evaluation { value, gradient, pairs, truncated_partitions, fast_partitions, reward_error })
    }

    /// The objective as a function of the `d * D` entries of `A` (row-major), for
    /// [`minimize`](crate::minimize::minimize) or any other optimiser.
    pub fn flat(&self, d: usize) -> FlatObjective<'_, 'a> {
        FlatObjective { objective: self, d, last: None }
    }
}

/// The kernel a partition was evaluated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kernel {
    Exact,
    Truncated,
    Fast,
}

/// [`PpObjective`] over a flat, row-major `A`; see [`PpObjective::flat`].
///
/// An `A` the objective rejects (zero or non-finite) evaluates to `+inf` with a zero gradient,
/// which line searches treat as a step too far.
#[derive(Debug)]
pub struct FlatObjective<'o, 'a> {
    objective: &'o PpObjective<'a>,
    d: usize,
    last: Option<Evaluation>,
}

impl FlatObjective<'_, '_> {
    /// The most recent evaluation (its pair counts and kernel choices).
    pub fn last(&self) -> Option<&Evaluation> {
        self.last.as_ref()
    }
}

impl Objective for FlatObjective<'_, '_> {
    fn n_params(&self) -> usize {
        self.d * self.objective.n_features()
    }
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        let n_features = self.objective.n_features();
        let a = pp_linalg::from_row_major(self.d, n_features, x);
        match self.objective.evaluate(a.as_ref()) {
            Ok(e) => {
                for i in 0..self.d {
                    for j in 0..n_features {
                        grad[i * n_features + j] = e.gradient[(i, j)];
                    }
                }
                let v = e.value;
                self.last = Some(e);
                v
            }
            Err(_) => {
                grad.iter_mut().for_each(|g| *g = 0.0);
                f64::INFINITY
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};

    fn random_data(parts: &[usize], dim: usize, seed: u64) -> Transitions {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let n: usize = parts.iter().sum();
        let actions: Vec<usize> = parts.iter().enumerate().flat_map(|(a, &m)| std::iter::repeat_n(a, m)).collect();
        let s = Mat::from_fn(n, dim, |_, _| rng.random_range(-1.0..1.0));
        let s2 = Mat::from_fn(n, dim, |i, j| s[(i, j)] * 0.9 + rng.random_range(-0.3..0.3));
        Transitions::new(s, actions, vec![0.0; n], s2, vec![false; n], parts.len()).unwrap()
    }

    /// `data` with rewards that depend on the states: a step (as the pendulum's -1 on
    /// falling) plus a smooth part.
    fn with_rewards(data: &Transitions, step: f64) -> Transitions {
        let s = data.states();
        let r: Vec<f64> = (0..data.len())
            .map(|i| if s[(i, 0)] > 0.3 { -1.0 } else { 0.0 } + step * (2.0 * s[(i, s.ncols() - 1)]).sin())
            .collect();
        Transitions::new(
            s.to_owned(),
            data.actions().to_vec(),
            r,
            data.next_states().to_owned(),
            data.terminal().to_vec(),
            data.n_actions(),
        )
        .unwrap()
    }

    fn max_rel_fd_error(obj: &PpObjective<'_>, a: &Mat<f64>) -> f64 {
        let e = obj.evaluate(a.as_ref()).unwrap();
        let scale = e.gradient.col_iter().flat_map(|c| c.iter().copied()).fold(0.0f64, |m, v| m.max(v.abs()));
        let mut worst: f64 = 0.0;
        for i in 0..a.nrows() {
            for j in 0..a.ncols() {
                let h = 1e-5 * a[(i, j)].abs().max(1e-2);
                let mut ap = a.clone();
                let mut am = a.clone();
                ap[(i, j)] += h;
                am[(i, j)] -= h;
                let fp = obj.evaluate(ap.as_ref()).unwrap().value;
                let fm = obj.evaluate(am.as_ref()).unwrap().value;
                let fd = (fp - fm) / (2.0 * h);
                worst = worst.max((fd - e.gradient[(i, j)]).abs() / scale.max(1e-12));
            }
        }
        worst
    }

    proptest! {
        // Seeded and without a regressions file, as the minimiser's properties are, so that
        // every run checks the same cases.
        #![proptest_config(ProptestConfig {
            cases: 48,
            rng_seed: proptest::test_runner::RngSeed::Fixed(2009),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        #[test]
        fn gradient_matches_central_differences(
            dim in 1usize..=10,
            dfrac in 0.0f64..1.0,
            parts in proptest::collection::vec(2usize..=40, 1..=4),
            seed in any::<u64>(),
        ) {
            let d = 1 + ((dfrac * dim as f64) as usize).min(dim - 1);
            let data = random_data(&parts, dim, seed);
            let obj = PpObjective::new(&data, &ObjectiveParams::default().mass(1.0)).unwrap();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x9e37);
            let a = Mat::from_fn(d, dim, |_, _| rng.random_range(-1.5..1.5));
            let err = max_rel_fd_error(&obj, &a);
            prop_assert!(err <= 1e-6, "relative gradient error {err} (D={dim}, d={d}, parts={parts:?})");
        }

        #[test]
        fn reward_gradient_matches_central_differences(
            dim in 1usize..=8,
            dfrac in 0.0f64..1.0,
            parts in proptest::collection::vec(2usize..=40, 1..=3),
            log_weight in -1.0f64..3.0,
            smooth in 0.0f64..1.0,
            seed in any::<u64>(),
        ) {
            let d = 1 + ((dfrac * dim as f64) as usize).min(dim - 1);
            let data = with_rewards(&random_data(&parts, dim, seed), smooth);
            let params = ObjectiveParams::default().mass(1.0).reward_weight(10f64.powf(log_weight));
            let Ok(obj) = PpObjective::new(&data, &params) else {
                // Every reward equal (a tiny draw): rejected, as tested below.
                return Ok(());
            };
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x9e37);
            let a = Mat::from_fn(d, dim, |_, _| rng.random_range(-1.5..1.5));
            let err = max_rel_fd_error(&obj, &a);
            prop_assert!(err <= 1e-6, "relative gradient error {err} (D={dim}, d={d}, parts={parts:?})");
        }
    }

    #[test]
    fn the_reward_term_is_the_normalised_expected_reward_error() {
        // Against a direct double loop over the pairs, in the exact and truncated kernels.
        let data = with_rewards(&random_data(&[40, 90], 4, 8), 0.5);
        let a = Mat::from_fn(2, 4, |i, j| if i == j { 2.0 } else { 0.3 });
        let r = data.rewards();
        let n = r.len() as f64;
        let mean = r.iter().sum::<f64>() / n;
        let var = r.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let z = matmul_ref(&data, &a);
        let mut expected = 0.0;
        for part in data.partitions() {
            for &i in &part {
                let k: Vec<(f64, usize)> = part
                    .iter()
                    .filter(|&&j| j != i)
                    .map(|&j| ((-(0..2).map(|c| (z[(i, c)] - z[(j, c)]).powi(2)).sum::<f64>()).exp(), j))
                    .collect();
                let total: f64 = k.iter().map(|(w, _)| w).sum();
                expected += k.iter().map(|(w, j)| w / total * (r[i] - r[*j]).powi(2)).sum::<f64>();
            }
        }
        expected /= 2.0 * n * var;
        let plain =
            PpObjective::new(&data, &ObjectiveParams::default().mass(1.0)).unwrap().evaluate(a.as_ref()).unwrap();
        assert_eq!(plain.reward_error, 0.0);
        for method in [Method::Exact, Method::Truncated] {
            let params = ObjectiveParams::default().mass(1.0).method(method).reward_weight(7.0);
            let e = PpObjective::new(&data, &params).unwrap().evaluate(a.as_ref()).unwrap();
            assert!((e.reward_error - expected).abs() <= 1e-12 * expected, "{} vs {expected}", e.reward_error);
            assert!((e.value - (plain.value + 7.0 * expected)).abs() <= 1e-12 * e.value);
        }
    }

    fn matmul_ref(data: &Transitions, a: &Mat<f64>) -> Mat<f64> {
        let s = data.states();
        Mat::from_fn(s.nrows(), a.nrows(), |i, c| (0..s.ncols()).map(|j| s[(i, j)] * a[(c, j)]).sum())
    }

    fn bits(e: &Evaluation) -> (u64, Vec<u64>) {
        (
            e.value.to_bits(),
            e.gradient.col_iter().flat_map(|c| c.iter().map(|v| v.to_bits()).collect::<Vec<_>>()).collect(),
        )
    }

    #[test]
    fn reward_weight_zero_is_the_plain_objective_bit_for_bit() {
        // Large partitions, so that Auto takes the fast kernel's grid at the small scale and the
        // truncated kernel at the large one; rewards that vary.
        let data = with_rewards(&random_data(&[4500, 4200], 4, 21), 0.3);
        for scale in [0.5, 30.0] {
            let a = Mat::from_fn(2, 4, |i, j| if i == j { scale } else { 0.1 * scale });
            for method in [Method::Auto, Method::Exact, Method::Truncated, Method::Fast] {
                let plain = ObjectiveParams::default().method(method);
                let e0 = PpObjective::new(&data, &plain).unwrap().evaluate(a.as_ref()).unwrap();
                let e1 = PpObjective::new(&data, &plain.reward_weight(0.0)).unwrap().evaluate(a.as_ref()).unwrap();
                assert_eq!(bits(&e0), bits(&e1), "{method:?} at scale {scale}");
                assert_eq!((e0.pairs, e0.fast_partitions), (e1.pairs, e1.fast_partitions));
            }
        }
    }

    #[test]
    fn the_kernels_with_rewards_at_gamma_zero_give_the_plain_bits() {
        // The reward path of the block engine with weight 0 on the pairs: the same operations
        // on the state term, so the same bits.
        let data = with_rewards(&random_data(&[700, 300], 3, 4), 0.2);
        let a = Mat::from_fn(2, 3, |i, j| if i == j { 8.0 } else { 0.5 });
        let z = matmul_ref(&data, &a);
        let mut w = Mat::<f64>::zeros(data.len(), 2);
        let s2 = data.next_states();
        for i in 0..data.len() {
            for c in 0..2 {
                w[(i, c)] = (0..3).map(|j| s2[(i, j)] * a[(c, j)]).sum();
            }
        }
        let gather = |m: &Mat<f64>| (0..2).flat_map(|c| (0..m.nrows()).map(move |i| m[(i, c)])).collect::<Vec<_>>();
        let p = Projected::new(data.len(), 2, gather(&z), gather(&w));
        let pr = p.clone().with_rewards(data.rewards().to_vec(), 0.0);
        for (x, y) in
            [(kernel::exact(&p), kernel::exact(&pr)), (kernel::truncated(&p, 0.999), kernel::truncated(&pr, 0.999))]
        {
            assert_eq!((x.u.to_bits(), &x.gz, &x.gw, x.pairs), (y.u.to_bits(), &y.gz, &y.gw, y.pairs));
            assert!(y.v > 0.0 && x.v == 0.0);
        }
    }

    #[test]
    fn rewards_are_bit_identical_for_one_and_two_threads() {
        let data = with_rewards(&random_data(&[700, 650, 720], 8, 3), 0.4);
        let a = Mat::from_fn(2, 8, |i, j| if i == j { 3.0 } else { 0.1 * (i + j) as f64 });
        let run = |threads: usize, method: Method| {
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
                let params = ObjectiveParams::default()
                    .mass(0.999)
                    .method(method)
                    .reward_weight(ObjectiveParams::DEFAULT_REWARD_WEIGHT);
                bits(&PpObjective::new(&data, &params).unwrap().evaluate(a.as_ref()).unwrap())
            })
        };
        for method in [Method::Auto, Method::Exact, Method::Truncated] {
            assert_eq!(run(1, method), run(2, method), "{method:?}");
            assert_eq!(run(1, method), run(3, method), "{method:?}");
        }
    }

    #[test]
    fn rejects_bad_reward_settings() {
        let data = with_rewards(&random_data(&[5, 4], 3, 1), 0.0);
        for w in [-1.0, f64::NAN, f64::INFINITY] {
            let params = ObjectiveParams::default().reward_weight(w);
            assert!(matches!(
                PpObjective::new(&data, &params),
                Err(CoreError::InvalidParameter { name: "reward_weight", .. })
            ));
        }
        let fast = ObjectiveParams::default().method(Method::Fast).reward_weight(1.0);
        let err = PpObjective::new(&data, &fast).unwrap_err();
        assert!(err.to_string().contains("no reward channel"), "{err}");
        // Constant rewards: nothing to predict (fine with the term off).
        let flat = random_data(&[5, 4], 3, 1);
        let params = ObjectiveParams::default().reward_weight(1.0);
        assert!(matches!(PpObjective::new(&flat, &params), Err(CoreError::ConstantRewards { value: 0.0 })));
        assert!(PpObjective::new(&flat, &params.reward_weight(0.0)).is_ok());
    }

    #[test]
    fn rejects_bad_inputs() {
        let data = random_data(&[5, 1], 3, 1);
        assert!(matches!(
            PpObjective::new(&data, &ObjectiveParams::default().mass(1.0)),
            Err(CoreError::PartitionTooSmall { action: 1, n: 1 })
        ));
        let data = random_data(&[5, 4], 3, 1);
        assert!(matches!(
            PpObjective::new(&data, &ObjectiveParams::default().mass(0.0)),
            Err(CoreError::InvalidMass(_))
        ));
        assert!(matches!(
            PpObjective::new(&data, &ObjectiveParams::default().mass(1.5)),
            Err(CoreError::InvalidMass(_))
        ));
        let obj = PpObjective::new(&data, &ObjectiveParams::default().mass(1.0)).unwrap();
        assert!(matches!(obj.evaluate(Mat::<f64>::zeros(2, 4).as_ref()), Err(CoreError::MatrixShape { .. })));
        assert!(matches!(obj.evaluate(Mat::<f64>::zeros(2, 3).as_ref()), Err(CoreError::DegenerateMatrix { .. })));
        let mut a = Mat::<f64>::identity(2, 3);
        a[(0, 1)] = f64::NAN;
        assert!(matches!(obj.evaluate(a.as_ref()), Err(CoreError::DegenerateMatrix { .. })));
    }

    #[test]
    fn finite_when_a_is_scaled_by_1e3() {
        let data = random_data(&[30, 30, 30], 5, 7);
        let obj = PpObjective::new(&data, &ObjectiveParams::default().mass(1.0)).unwrap();
        let a = Mat::from_fn(2, 5, |i, j| if i == j { 1e3 } else { 0.3e3 });
        let e = obj.evaluate(a.as_ref()).unwrap();
        assert!(e.value.is_finite() && e.gradient.col_iter().all(|c| c.iter().all(|v| v.is_finite())));
    }

    #[test]
    fn bit_identical_for_one_and_two_threads() {
        let data = random_data(&[700, 650, 720], 8, 3);
        let a = Mat::from_fn(2, 8, |i, j| if i == j { 3.0 } else { 0.1 * (i + j) as f64 });
        let run = |threads: usize, method: Method| {
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
                let obj = PpObjective::new(&data, &ObjectiveParams::default().mass(0.999).method(method)).unwrap();
                let e = obj.evaluate(a.as_ref()).unwrap();
                (
                    e.value.to_bits(),
                    e.gradient
                        .col_iter()
                        .flat_map(|c| c.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                        .collect::<Vec<_>>(),
                )
            })
        };
        for method in [Method::Exact, Method::Truncated, Method::Fast] {
            assert_eq!(run(1, method), run(2, method), "{method:?}");
            assert_eq!(run(2, method), run(2, method), "{method:?}");
        }
    }

    #[test]
    fn auto_truncates_as_far_as_the_scale_of_a_allows() {
        let data = random_data(&[600, 600], 3, 5);
        let obj = PpObjective::new(&data, &ObjectiveParams::default().mass(0.999)).unwrap();
        let all = 2 * 600 * 599;
        // At the scale where fits start, truncation keeps every pair; grown, it drops many.
        let small = Mat::from_fn(2, 3, |i, j| if i == j { 1.0 } else { 0.0 });
        let e = obj.evaluate(small.as_ref()).unwrap();
        assert_eq!((e.truncated_partitions, e.pairs), (2, all));
        let large = Mat::from_fn(2, 3, |i, j| if i == j { 60.0 } else { 0.0 });
        let e = obj.evaluate(large.as_ref()).unwrap();
        assert_eq!(e.truncated_partitions, 2);
        assert!(e.pairs < all * 3 / 4, "{} of {all}", e.pairs);
        // A partition of one block is always exact.
        let tiny = random_data(&[60, 60], 3, 5);
        assert_eq!(
            PpObjective::new(&tiny, &ObjectiveParams::default().mass(0.999))
                .unwrap()
                .evaluate(large.as_ref())
                .unwrap()
                .truncated_partitions,
            0
        );
        let exact =
            PpObjective::new(&data, &ObjectiveParams::default().mass(1.0)).unwrap().evaluate(large.as_ref()).unwrap();
        assert!((e.value - exact.value).abs() <= 1e-2 * exact.value);
    }

    #[test]
    fn fast_method_is_chosen_and_close_to_exact() {
        // Whitened-scale data at A = [I 0]: dense, every pair a neighbour, one cluster.
        let data = random_data(&[4500, 4200], 4, 6);
        let a = Mat::from_fn(2, 4, |i, j| if i == j { 1.0 } else { 0.0 });
        let exact =
            PpObjective::new(&data, &ObjectiveParams::default().mass(1.0)).unwrap().evaluate(a.as_ref()).unwrap();
        let obj = PpObjective::new(&data, &ObjectiveParams::default().mass(0.999).method(Method::Fast)).unwrap();
        let e = obj.evaluate(a.as_ref()).unwrap();
        assert_eq!((e.fast_partitions, e.truncated_partitions), (2, 0));
        let err = (&e.gradient - &exact.gradient).norm_l2() / exact.gradient.norm_l2();
        assert!(
            err <= ObjectiveParams::DEFAULT_TOLERANCE && (e.value - exact.value).abs() <= 1e-4 * exact.value,
            "{err:e}"
        );
        // Spread out, nothing is dense: the truncated kernel alone.
        let far = Mat::from_fn(2, 4, |i, j| if i == j { 500.0 } else { 0.0 });
        let e = obj.evaluate(far.as_ref()).unwrap();
        assert_eq!((e.fast_partitions, e.truncated_partitions), (0, 2));
        // The tolerance is checked; the method parses.
        for tol in [0.0, 0.5, f64::NAN] {
            let params = ObjectiveParams::default().tolerance(tol);
            assert!(matches!(PpObjective::new(&data, &params), Err(CoreError::InvalidTolerance(_))));
        }
        assert_eq!("fast".parse::<Method>(), Ok(Method::Fast));
        assert!("grid".parse::<Method>().unwrap_err().contains("fast"));
    }
}
