//! The fit: whiten, start from an initial `A`, minimise the objective, optionally
//! orthonormalise, and scale the projected training states to the unit box (paper §2).
//!
//! ```
//! use pp_core::{FitParams, fit};
//! use pp_linalg::{Mat, Transitions};
//! // A slow rotation in the first two coordinates, noise in the third.
//! let n = 120;
//! let s = Mat::from_fn(n, 3, |i, j| match j { 0 => (i as f64 * 0.3).cos(), 1 => (i as f64 * 0.3).sin(), _ => ((i * 7919) % 13) as f64 / 13.0 });
//! let s2 = Mat::from_fn(n, 3, |i, j| s[((i + 1) % n, j)]);
//! let data = Transitions::new(s, vec![0; n], vec![0.0; n], s2, vec![false; n], 1).unwrap();
//! let map = fit(&data, &FitParams::new(2).max_evals(30)).unwrap();
//! let z = map.transform(data.states()).unwrap();
//! assert_eq!((z.nrows(), z.ncols()), (n, 2));
//! assert!(map.trace().final_value <= map.trace().initial_value);
//! ```
use crate::error::{CoreError, Result};
use crate::minimize::{CgParams, Control, Length, Progress, StopReason, minimize_with_observer};
use crate::objective::{DEFAULT_MASS, DEFAULT_TOLERANCE, Method, PpObjective};
use faer::{Mat, MatRef};
use pp_linalg::{Transitions, UnitBox, Whitening, gram_schmidt_rows};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Default tolerance of the direction stopping rule ([`FitParams::direction_tol`]).
///
/// Measured on the noisy-mixed pendulum (n about 4400, D = 8, d = 2): the smallest canonical
/// correlation between the projection and the true `(theta, theta')` passes 0.999 after about
/// 25 evaluations, while the direction of `A` keeps moving by 1e-2 to 1e-3 per line search for
/// hundreds more as `A` grows. At 1e-2 fits stop after about 70 evaluations; at this
/// tolerance after about 130 (0.25-0.3 s against 0.5-0.6 s on two cores), and the grown `A`
/// is worth it downstream: LSPI on the pendulum reproduction balances 2841 steps on average
/// against 2614 at 1e-2, and the robot task needs it too.
pub const DEFAULT_DIRECTION_TOL: f64 = 1e-3;

/// The initial projection.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Init {
    /// `[I_d 0]`: the first `d` (whitened) principal coordinates (the paper's choice).
    #[default]
    Identity,
    /// Entries uniform in `[-1, 1]` from `Xoshiro256PlusPlus` seeded with `seed`.
    Random {
        /// The seed.
        seed: u64,
    },
    /// A given `d x k` matrix (`k` = the width after whitening).
    Given(Mat<f64>),
    /// The linear predictive projection of the (whitened) training data
    /// ([`baseline::linear_predictive_projection`](crate::baseline::linear_predictive_projection)):
    /// the directions a per-action linear model predicts best, unit rows.
    Linear,
}

/// Parameters of [`fit`]. Build with [`FitParams::new`] and the consuming setters; they are
/// validated when the fit starts, before any work.
#[derive(Debug, Clone)]
pub struct FitParams {
    n_components: usize,
    init: Init,
    mass: f64,
    method: Method,
    tolerance: f64,
    max_evals: usize,
    direction_tol: Option<f64>,
    gram_schmidt: bool,
    whiten: bool,
    warm_start: Option<WarmStart>,
}

/// Fit large data sets in two stages: first on a seeded random subsample, then on everything
/// from there (see [`FitParams::warm_start`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WarmStart {
    /// Size of the subsample (default 5000).
    pub samples: usize,
    /// Evaluations on all the data after the subsample's fit (default 5).
    pub refine_evals: usize,
    /// Seed of the subsample (default 0).
    pub seed: u64,
}

impl Default for WarmStart {
    fn default() -> Self {
        Self { samples: 5000, refine_evals: 5, seed: 0 }
    }
}

impl FitParams {
    /// Defaults: `[I 0]` start, `mass` 0.999, automatic kernel choice, at most 150
    /// evaluations, the direction stopping rule at [`DEFAULT_DIRECTION_TOL`], whitening on, no
    /// orthonormalisation.
    pub fn new(n_components: usize) -> Self {
        Self {
            n_components,
            init: Init::Identity,
            mass: DEFAULT_MASS,
            method: Method::Auto,
            tolerance: DEFAULT_TOLERANCE,
            max_evals: 150,
            direction_tol: Some(DEFAULT_DIRECTION_TOL),
            gram_schmidt: false,
            whiten: true,
            warm_start: Some(WarmStart::default()),
        }
    }
    /// Two-stage fitting for large data (on by default): with more than `2 * samples`
    /// transitions, minimise first on a seeded subsample of `samples` (where every evaluation
    /// is cheap and the direction of `A` settles), then scale `A` by `(n / samples)^(1/d)` (so
    /// each point keeps about as many effective neighbours as in the subsample) and refine on
    /// all the data for at most `refine_evals` evaluations (by then the direction has long
    /// settled; on a million pendulum transitions the refinement takes the smaller canonical
    /// correlation with the true state from 0.99988 to 0.9999, and each of its evaluations
    /// costs about 5 s, because one sample in nine is the trials' common start state and
    /// those points are all one another's neighbours). `None` always fits on all the data from
    /// the start.
    #[must_use]
    pub fn warm_start(mut self, warm_start: Option<WarmStart>) -> Self {
        self.warm_start = warm_start;
        self
    }
    fn total_budget(&self) -> usize {
        self.max_evals + self.warm_start.map_or(0, |w| w.refine_evals)
    }
    /// The initial `A`.
    #[must_use]
    pub fn init(mut self, init: Init) -> Self {
        self.init = init;
        self
    }
    /// The truncation mass in (0, 1]; 1 is the exact objective.
    #[must_use]
    pub fn mass(mut self, mass: f64) -> Self {
        self.mass = mass;
        self
    }
    /// How the neighbour sums are evaluated.
    #[must_use]
    pub fn method(mut self, method: Method) -> Self {
        self.method = method;
        self
    }
    /// The fast kernel's tolerance in (0, 0.1] (default [`DEFAULT_TOLERANCE`]; see
    /// [`PpObjective::with_tolerance`]).
    #[must_use]
    pub fn tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }
    /// The budget of objective evaluations.
    #[must_use]
    pub fn max_evals(mut self, n: usize) -> Self {
        self.max_evals = n;
        self
    }
    /// Stop once the direction `A / ||A||_F` moves by less than `tol` (Frobenius) over three
    /// line searches in a row; `None` runs to the budget or to convergence of the value. The
    /// objective keeps falling as `A` grows (sharper neighbourhoods) long after the direction,
    /// which is all the state map uses after scaling, has settled (DESIGN §1.4).
    #[must_use]
    pub fn direction_tol(mut self, tol: Option<f64>) -> Self {
        self.direction_tol = tol;
        self
    }
    /// Orthonormalise the rows of `A` after the fit (Gram-Schmidt; the paper's robot task).
    #[must_use]
    pub fn gram_schmidt(mut self, yes: bool) -> Self {
        self.gram_schmidt = yes;
        self
    }
    /// PCA-whiten the states first (on by default; the paper always does).
    #[must_use]
    pub fn whiten(mut self, yes: bool) -> Self {
        self.whiten = yes;
        self
    }
    /// The output dimension `d`.
    pub fn n_components(&self) -> usize {
        self.n_components
    }
    fn check(&self, width: usize) -> Result<()> {
        if self.n_components == 0 || self.n_components > width {
            return Err(CoreError::InvalidComponents { n_components: self.n_components, n_features: width });
        }
        if !(self.mass > 0.0 && self.mass <= 1.0) {
            return Err(CoreError::InvalidMass(self.mass));
        }
        if !(self.tolerance > 0.0 && self.tolerance <= 0.1) {
            return Err(CoreError::InvalidTolerance(self.tolerance));
        }
        if self.max_evals == 0 {
            return Err(CoreError::InvalidBudget(0));
        }
        Ok(())
    }
}

/// What the fit did.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct FitTrace {
    /// The objective after each line search, starting with the initial value.
    pub values: Vec<f64>,
    /// Objective evaluations used.
    pub evaluations: usize,
    /// `f` at the initial `A` (on the subsample, with a warm start).
    pub initial_value: f64,
    /// `f` at the returned `A` on all the data (before any orthonormalisation).
    pub final_value: f64,
    /// Wall-clock seconds of the minimisation.
    pub seconds: f64,
    /// Why the minimiser stopped, in words.
    pub stop: String,
    /// Null directions dropped by whitening.
    pub whitening_dropped: usize,
    /// Partitions evaluated with the truncated kernel at the last evaluation (the automatic
    /// choice, reported).
    pub truncated_partitions: usize,
    /// Partitions evaluated with the fast kernel at the last evaluation.
    #[serde(default)]
    pub fast_partitions: usize,
    /// Ordered pairs that entered the sums at the last evaluation (all `n_a (n_a - 1)` of
    /// each partition for the exact kernel; fewer once truncation drops block pairs; the fast
    /// kernel's only where it computed sparse rows exactly).
    #[serde(default)]
    pub pairs: usize,
    /// The subsample stage, when the fit used one.
    pub warm_start: Option<WarmStartTrace>,
}

/// What the warm-start stage did.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WarmStartTrace {
    /// Samples in the subsample.
    pub samples: usize,
    /// Evaluations spent on it.
    pub evaluations: usize,
    /// The objective on the subsample at its end.
    pub final_value: f64,
    /// Why the subsample's minimisation stopped (the fit's own `stop` is the refinement's).
    #[serde(default)]
    pub stop: String,
}

/// Progress reported to [`fit_with_progress`]'s callback after each line search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitProgress {
    /// Evaluations so far.
    pub evaluations: usize,
    /// The evaluation budget.
    pub max_evals: usize,
    /// Current objective value.
    pub value: f64,
}

/// A fitted map from raw observations to the learned state space: whitening, `A`, unit box.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StateMap {
    whitening: Option<Whitening>,
    #[serde(with = "pp_linalg::serde_mat")]
    projection: Mat<f64>,
    scaling: UnitBox,
    trace: FitTrace,
}

impl StateMap {
    /// Assembles a map from its parts (for baselines such as "the first two principal
    /// components": `Init::Identity` with no minimisation). `projection` is `d x k` where `k`
    /// is the whitening's output width (or the raw width without whitening); the unit-box
    /// scaling is fitted on the projected `training_states`.
    pub fn from_parts(
        whitening: Option<Whitening>,
        projection: Mat<f64>,
        training_states: MatRef<'_, f64>,
        trace: FitTrace,
    ) -> Result<Self> {
        let mut map = Self { whitening, projection, scaling: UnitBox::identity(0), trace };
        let z = map.project(training_states)?;
        map.scaling = UnitBox::fit(z.as_ref())?;
        Ok(map)
    }
    /// Raw observation width.
    pub fn n_features(&self) -> usize {
        self.whitening.as_ref().map_or(self.projection.ncols(), Whitening::n_features)
    }
    /// Output width `d`.
    pub fn n_components(&self) -> usize {
        self.projection.nrows()
    }
    /// `A` (`d x k`, acting on whitened coordinates when whitening is on).
    pub fn projection(&self) -> MatRef<'_, f64> {
        self.projection.as_ref()
    }
    /// The whitening, if the fit used one.
    pub fn whitening(&self) -> Option<&Whitening> {
        self.whitening.as_ref()
    }
    /// The unit-box scaling fitted on the projected training states.
    pub fn scaling(&self) -> &UnitBox {
        &self.scaling
    }
    /// What the fit did.
    pub fn trace(&self) -> &FitTrace {
        &self.trace
    }
    /// Whitening and `A`, without the unit-box scaling.
    pub fn project(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        if x.ncols() != self.n_features() {
            return Err(pp_linalg::LinalgError::ColumnMismatch {
                what: "observations for the state map",
                expected: self.n_features(),
                found: x.ncols(),
            }
            .into());
        }
        let white;
        let x = match &self.whitening {
            Some(w) => {
                white = w.apply(x)?;
                white.as_ref()
            }
            None => x,
        };
        Ok(x * self.projection.transpose())
    }
    /// Maps observations (`n x D`) to the learned state space (`n x d`, the training states
    /// in `[0, 1]^d`).
    pub fn transform(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        Ok(self.scaling.apply(self.project(x)?.as_ref())?)
    }
    /// The whole map (whitening, `A`, unit box) folded into one affine map `z = M x + c`, for
    /// mapping one observation at a time without allocating (a control loop's every step).
    /// It agrees with [`transform`](Self::transform) to rounding.
    ///
    /// ```
    /// # use pp_core::{FitParams, fit};
    /// # use pp_linalg::{Mat, Transitions};
    /// # let s = Mat::from_fn(40, 3, |i, j| ((i * (j + 2) * 37) % 23) as f64 / 7.0);
    /// # let s2 = Mat::from_fn(40, 3, |i, j| s[(i, j)] * 0.9 + 0.1 * s[(i, (j + 1) % 3)]);
    /// # let data = Transitions::new(s, (0..40).map(|i| i % 2).collect(), vec![0.0; 40], s2, vec![false; 40], 2).unwrap();
    /// let map = fit(&data, &FitParams::new(2).max_evals(10)).unwrap();
    /// let affine = map.affine();
    /// let mut z = [0.0; 2];
    /// affine.apply(&[0.5, 1.0, 2.0], &mut z).unwrap();
    /// let expected = map.transform_one(&[0.5, 1.0, 2.0]).unwrap();
    /// assert!((z[0] - expected[0]).abs() < 1e-12 && (z[1] - expected[1]).abs() < 1e-12);
    /// ```
    pub fn affine(&self) -> AffineMap {
        let (d, dim) = (self.n_components(), self.n_features());
        // The linear part of the whitening (k x D) and its centre.
        let (lin, mean) = match &self.whitening {
            Some(w) => {
                let pca = w.pca();
                let (u, var) = (pca.components(), pca.variances());
                (Mat::from_fn(u.nrows(), dim, |c, j| u[(c, j)] / var[c].sqrt()), pca.mean().to_vec())
            }
            None => (Mat::from_fn(dim, dim, |i, j| if i == j { 1.0 } else { 0.0 }), vec![0.0; dim]),
        };
        let (lo, hi) = self.scaling.bounds();
        let mut m = vec![0.0; d * dim];
        let mut c = vec![0.0; d];
        for i in 0..d {
            let width = hi[i] - lo[i];
            let (scale, offset) = if width > 0.0 { (1.0 / width, -lo[i] / width) } else { (0.0, 0.5) };
            for j in 0..dim {
                let aw: f64 = (0..lin.nrows()).map(|k| self.projection[(i, k)] * lin[(k, j)]).sum();
                m[i * dim + j] = scale * aw;
            }
            c[i] = offset - (0..dim).map(|j| m[i * dim + j] * mean[j]).sum::<f64>();
        }
        AffineMap { m, c, n_features: dim }
    }
    /// Maps one observation.
    pub fn transform_one(&self, x: &[f64]) -> Result<Vec<f64>> {
        let m = pp_linalg::from_row_major(1, x.len(), x);
        let z = self.transform(m.as_ref())?;
        Ok((0..z.ncols()).map(|j| z[(0, j)]).collect())
    }
    /// The map as JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a state map always serialises")
    }
    /// Reads a map written by [`to_json`](Self::to_json).
    pub fn from_json(s: &str) -> Result<Self> {
        serde_json::from_str(s).map_err(|e| CoreError::Serde(e.to_string()))
    }
}

/// A [`StateMap`] as one affine map `z = M x + c` (`M` is `d x D`); see [`StateMap::affine`].
#[derive(Debug, Clone, PartialEq)]
pub struct AffineMap {
    /// `M`, row-major.
    m: Vec<f64>,
    c: Vec<f64>,
    n_features: usize,
}

impl AffineMap {
    /// Observation width `D`.
    pub fn n_features(&self) -> usize {
        self.n_features
    }
    /// Output width `d`.
    pub fn n_components(&self) -> usize {
        self.c.len()
    }
    /// Writes `M x + c` into `z` (no allocation).
    ///
    /// Errors: `x` without `D` values or `z` without `d`.
    pub fn apply(&self, x: &[f64], z: &mut [f64]) -> Result<()> {
        let check = |what, expected, found| {
            if expected == found {
                Ok(())
            } else {
                Err(pp_linalg::LinalgError::ColumnMismatch { what, expected, found })
            }
        };
        check("observation for the affine state map", self.n_features, x.len())?;
        check("output of the affine state map", self.c.len(), z.len())?;
        for (i, zi) in z.iter_mut().enumerate() {
            let row = &self.m[i * self.n_features..(i + 1) * self.n_features];
            *zi = self.c[i] + row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        }
        Ok(())
    }
}

/// Fits a predictive projection; see [`fit_with_progress`].
pub fn fit(data: &Transitions, params: &FitParams) -> Result<StateMap> {
    fit_with_progress(data, params, &mut |_| {})
}

fn initial(params: &FitParams, white: &Transitions) -> Result<Mat<f64>> {
    let (d, k) = (params.n_components, white.n_features());
    Ok(match &params.init {
        Init::Linear => crate::baseline::linear_predictive_projection(white, d)?,
        Init::Identity => Mat::from_fn(d, k, |i, j| if i == j { 1.0 } else { 0.0 }),
        Init::Random { seed } => {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(*seed);
            let mut a = Mat::zeros(d, k);
            for i in 0..d {
                for j in 0..k {
                    a[(i, j)] = rng.random_range(-1.0..=1.0);
                }
            }
            a
        }
        Init::Given(a) => {
            if a.nrows() != d || a.ncols() != k {
                return Err(CoreError::MatrixShape { rows: d, cols: k, found_rows: a.nrows(), found_cols: a.ncols() });
            }
            a.clone()
        }
    })
}

/// One minimisation on one batch.
struct Stage {
    x: Vec<f64>,
    value: f64,
    values: Vec<f64>,
    evaluations: usize,
    stop: String,
    truncated_partitions: usize,
    fast_partitions: usize,
    pairs: usize,
}

/// Minimises from `x0` with the fit's rules; `offset` evaluations were used by earlier stages.
fn run_stage(
    data: &Transitions,
    params: &FitParams,
    x0: &[f64],
    budget: usize,
    offset: usize,
    progress: &mut dyn FnMut(&FitProgress),
) -> Result<Stage> {
    let objective = PpObjective::new(data, params.mass)?.with_method(params.method).with_tolerance(params.tolerance)?;
    let mut flat = objective.flat(params.n_components);
    let cg = CgParams::default().length(Length::Evaluations(budget));
    let mut previous: Option<Vec<f64>> = None;
    let mut calm = 0;
    let mut direction_stop = false;
    let result = minimize_with_observer(&mut flat, x0, &cg, |p: &Progress<'_>| {
        progress(&FitProgress {
            evaluations: offset + p.evaluations,
            max_evals: params.total_budget(),
            value: p.value,
        });
        let Some(tol) = params.direction_tol else { return Control::Continue };
        let norm = p.x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let dir: Vec<f64> = p.x.iter().map(|v| v / norm).collect();
        if let Some(prev) = &previous {
            let change = dir.iter().zip(prev).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
            calm = if change < tol { calm + 1 } else { 0 };
        }
        previous = Some(dir);
        if calm >= 3 {
            direction_stop = true;
            Control::Stop
        } else {
            Control::Continue
        }
    });
    if !result.value.is_finite() {
        // The objective rejects only a zero or non-finite A, which the start is not.
        return Err(CoreError::DegenerateMatrix { norm: x0.iter().map(|v| v * v).sum::<f64>().sqrt() });
    }
    let stop = if direction_stop && result.stop == StopReason::Observer {
        format!("the direction of A settled (moved < {:e} over 3 line searches)", params.direction_tol.unwrap_or(0.0))
    } else {
        result.stop.to_string()
    };
    Ok(Stage {
        truncated_partitions: flat.last().map_or(0, |e| e.truncated_partitions),
        fast_partitions: flat.last().map_or(0, |e| e.fast_partitions),
        pairs: flat.last().map_or(0, |e| e.pairs),
        x: result.x,
        value: result.value,
        values: result.trace,
        evaluations: result.evaluations,
        stop,
    })
}

/// A seeded random subsample for the warm start, or `None` when the data are small enough
/// (at most twice the subsample) or the subsample would leave an action with one sample.
fn warm_start_sample(data: &Transitions, w: WarmStart) -> Option<Transitions> {
    let n = data.len();
    if n <= 2 * w.samples {
        return None;
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(w.seed);
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..w.samples {
        let j = rng.random_range(i..n);
        idx.swap(i, j);
    }
    let mut keep = idx[..w.samples].to_vec();
    keep.sort_unstable();
    let sub = data.select(&keep).ok()?;
    let usable = PpObjective::new(&sub, 1.0).is_ok();
    usable.then_some(sub)
}

/// Fits a predictive projection to `data`, calling `progress` after each line search.
///
/// Steps (paper §2): whiten the states (fitted on `s`, applied to `s` and `s'`), start from
/// the initial `A`, minimise with conjugate gradients, orthonormalise if asked, and fit the
/// unit-box scaling on the projected states.
pub fn fit_with_progress(
    data: &Transitions,
    params: &FitParams,
    progress: &mut dyn FnMut(&FitProgress),
) -> Result<StateMap> {
    params.check(data.n_features())?;
    let whitening = if params.whiten { Some(Whitening::fit(data.states(), None)?) } else { None };
    let white = match &whitening {
        Some(w) => data.map_states(|m| w.apply(m).expect("width checked by the whitening fit"))?,
        None => data.clone(),
    };
    let k = white.n_features();
    if params.n_components > k {
        return Err(CoreError::InvalidComponents { n_components: params.n_components, n_features: k });
    }
    let a0 = initial(params, &white)?;
    let x0 = pp_linalg::to_row_major(a0.as_ref());
    let started = Instant::now();
    let mut stages = Vec::new();
    let mut x = x0;
    let mut used = 0;
    if let Some(sub) = params.warm_start.and_then(|w| warm_start_sample(&white, w)) {
        let stage = run_stage(&sub, params, &x, params.max_evals, 0, progress)?;
        used = stage.evaluations;
        // With n / m times more points, neighbourhoods of the same population are
        // (n / m)^(1/d) times smaller: scale A up so that the refinement starts where each
        // point has as many effective neighbours as it had in the subsample (the objective
        // falls as A grows, and the state map uses only A's direction).
        let grow = (white.len() as f64 / sub.len() as f64).powf(1.0 / params.n_components as f64);
        x = stage.x.iter().map(|v| v * grow).collect();
        stages.push((stage, sub.len()));
    }
    let budget = if stages.is_empty() { params.max_evals } else { params.warm_start.map_or(0, |w| w.refine_evals) };
    if budget > 0 {
        let stage = run_stage(&white, params, &x, budget, used, progress)?;
        stages.push((stage, white.len()));
    }
    let seconds = started.elapsed().as_secs_f64();
    let (last, _) = stages.last().expect("at least one stage runs");
    let mut a = pp_linalg::from_row_major(params.n_components, k, &last.x);
    if params.gram_schmidt {
        a = gram_schmidt_rows(a.as_ref())?;
    }
    let trace = FitTrace {
        values: stages.iter().flat_map(|(s, _)| s.values.iter().copied()).collect(),
        evaluations: stages.iter().map(|(s, _)| s.evaluations).sum(),
        initial_value: stages[0].0.values[0],
        final_value: last.value,
        seconds,
        stop: last.stop.clone(),
        whitening_dropped: whitening.as_ref().map_or(0, |w| w.pca().dropped()),
        truncated_partitions: last.truncated_partitions,
        fast_partitions: last.fast_partitions,
        pairs: last.pairs,
        warm_start: (stages.len() > 1).then(|| WarmStartTrace {
            samples: stages[0].1,
            evaluations: stages[0].0.evaluations,
            final_value: stages[0].0.value,
            stop: stages[0].0.stop.clone(),
        }),
    };
    StateMap::from_parts(whitening, a, data.states(), trace)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rotation_data(n: usize, noise_dims: usize) -> Transitions {
        // Two true coordinates rotating slowly, plus deterministic distractors, mixed.
        let dim = 2 + noise_dims;
        let raw = |i: usize| -> Vec<f64> {
            let t = i as f64 * 0.21;
            let mut v = vec![t.cos() * (1.0 + 0.3 * (t * 0.07).sin()), t.sin()];
            for k in 0..noise_dims {
                v.push((((i * 7919 + k * 104_729) % 1000) as f64 / 1000.0 - 0.5) * 3.0);
            }
            v
        };
        let mix = |v: Vec<f64>| -> Vec<f64> {
            (0..dim)
                .map(|r| {
                    (0..dim)
                        .map(|c| {
                            v[c] * (1.0 + ((r * 3 + c * 5) % 7) as f64 / 7.0)
                                * if (r + c) % 2 == 0 { 1.0 } else { -0.5 }
                        })
                        .sum()
                })
                .collect()
        };
        let mut b = Transitions::builder(dim, 1);
        for i in 0..n {
            b.push(&mix(raw(i)), 0, 0.0, &mix(raw(i + 1)), false).unwrap();
        }
        b.build().unwrap()
    }

    #[test]
    fn fit_lowers_the_objective_and_maps_to_the_unit_box() {
        let data = rotation_data(200, 3);
        let map = fit(&data, &FitParams::new(2).max_evals(60)).unwrap();
        let t = map.trace();
        assert!(t.final_value < t.initial_value, "{t:?}");
        assert!(t.evaluations <= 61);
        let z = map.transform(data.states()).unwrap();
        for c in 0..2 {
            let col: Vec<f64> = (0..z.nrows()).map(|i| z[(i, c)]).collect();
            assert_eq!(col.iter().cloned().fold(f64::INFINITY, f64::min), 0.0);
            assert_eq!(col.iter().cloned().fold(f64::NEG_INFINITY, f64::max), 1.0);
        }
    }

    #[test]
    fn json_round_trip() {
        let data = rotation_data(80, 2);
        let map = fit(&data, &FitParams::new(2).max_evals(10).gram_schmidt(true)).unwrap();
        let back = StateMap::from_json(&map.to_json()).unwrap();
        let (a, b) = (map.transform(data.states()).unwrap(), back.transform(data.states()).unwrap());
        assert!((0..a.nrows()).all(|i| (0..2).all(|j| a[(i, j)] == b[(i, j)])));
        let q = map.projection();
        let g = q * q.transpose();
        assert!((g[(0, 0)] - 1.0).abs() < 1e-12 && g[(0, 1)].abs() < 1e-12);
    }

    #[test]
    fn params_are_validated_before_work() {
        let data = rotation_data(30, 1);
        assert!(matches!(
            fit(&data, &FitParams::new(0)),
            Err(CoreError::InvalidComponents { n_components: 0, n_features: 3 })
        ));
        assert!(matches!(
            fit(&data, &FitParams::new(4)),
            Err(CoreError::InvalidComponents { n_components: 4, n_features: 3 })
        ));
        assert!(matches!(fit(&data, &FitParams::new(2).mass(0.0)), Err(CoreError::InvalidMass(_))));
        assert!(matches!(fit(&data, &FitParams::new(2).max_evals(0)), Err(CoreError::InvalidBudget(0))));
        let bad = Init::Given(Mat::zeros(2, 2));
        assert!(matches!(fit(&data, &FitParams::new(2).init(bad)), Err(CoreError::MatrixShape { .. })));
        assert!(StateMap::from_json("{").is_err());
    }

    #[test]
    fn the_affine_form_agrees_with_transform() {
        for whiten in [true, false] {
            let data = rotation_data(300, 3);
            let map = fit(&data, &FitParams::new(2).whiten(whiten).max_evals(15)).unwrap();
            let affine = map.affine();
            assert_eq!((affine.n_features(), affine.n_components()), (5, 2));
            let slow = map.transform(data.states()).unwrap();
            let mut z = [0.0; 2];
            for i in 0..data.len() {
                let x: Vec<f64> = (0..5).map(|j| data.states()[(i, j)]).collect();
                affine.apply(&x, &mut z).unwrap();
                assert!((z[0] - slow[(i, 0)]).abs() < 1e-12 && (z[1] - slow[(i, 1)]).abs() < 1e-12);
            }
            assert!(affine.apply(&[0.0; 4], &mut z).is_err());
            assert!(affine.apply(&[0.0; 5], &mut [0.0; 3]).is_err());
        }
    }

    #[test]
    fn warm_start_fits_a_subsample_then_refines() {
        let data = rotation_data(400, 2);
        let w = WarmStart { samples: 100, refine_evals: 5, seed: 3 };
        let map = fit(&data, &FitParams::new(2).max_evals(40).warm_start(Some(w))).unwrap();
        let t = map.trace();
        let ws = t.warm_start.as_ref().expect("400 > 2 * 100 samples");
        assert_eq!(ws.samples, 100);
        assert!(ws.evaluations <= 40 && t.evaluations <= ws.evaluations + 5, "{t:?}");
        assert!(!ws.stop.is_empty() && !t.stop.is_empty(), "{t:?}");
        // The refinement ran on all 400 samples: at most 400 * 399 ordered pairs.
        assert!(t.pairs > 0 && t.pairs <= 400 * 399, "{t:?}");
        // Without a warm start (or with too little data for one) the trace says so.
        let plain = fit(&data, &FitParams::new(2).max_evals(10).warm_start(None)).unwrap();
        assert!(plain.trace().warm_start.is_none());
        let small =
            fit(&data, &FitParams::new(2).max_evals(10).warm_start(Some(WarmStart { samples: 300, ..w }))).unwrap();
        assert!(small.trace().warm_start.is_none());
    }

    #[test]
    fn random_init_is_seeded() {
        let data = rotation_data(60, 2);
        let p = FitParams::new(2).init(Init::Random { seed: 4 }).max_evals(5);
        let (a, b) = (fit(&data, &p).unwrap(), fit(&data, &p).unwrap());
        assert_eq!(a.projection(), b.projection());
    }
}
