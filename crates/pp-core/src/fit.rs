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
//! let trace = map.trace().expect("a fitted map has a trace");
//! assert!(trace.final_value <= trace.initial_value);
//! ```
use crate::error::{CoreError, Result};
use crate::minimize::{CgParams, Control, Length, Objective, Progress, StopReason, minimize_with_observer, norm};
use crate::objective::{ObjectiveParams, PpObjective};
use crate::stiefel::{StiefelParams, StiefelProgress, minimize_stiefel_with_observer};
use faer::{Mat, MatRef};
use pp_linalg::{KeepComponents, Transitions, TransitionsView, UnitBox, Whitening, gram_schmidt_rows};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use serde::{Deserialize, Serialize};
use std::cell::Cell;
use std::fmt;
use std::time::Instant;

/// Default tolerance of the direction stopping rule ([`FitParams::direction_tol`]); how it
/// was chosen is measured in docs/performance.md, section "The fit's stopping rule".
pub const DEFAULT_DIRECTION_TOL: f64 = 1e-3;

/// Whether [`FitParams::new`] fits with orthonormal rows ([`FitParams::orthonormal`]): `false`,
/// the paper's unconstrained fit. The orthonormal fit matches it on the pendulum but, started
/// from `[I 0]`, stays on noise directions on the robot task and on tasks where the plain fit
/// collapses; the numbers are in docs/reproducing.md, "Orthonormal fit".
pub const DEFAULT_ORTHONORMAL: bool = false;
/// Default evaluation budget of a fit ([`FitParams::max_evals`]), for the library and `pp fit`.
pub const DEFAULT_MAX_EVALS: usize = 150;

/// Default number of random restarts after the first start ([`FitParams::restarts`]).
pub const DEFAULT_RESTARTS: usize = 0;

/// Whether a fit with the reward term on also runs the reward-led start
/// ([`FitParams::reward_start`]): `true`. From `[I 0]` alone a fit can stay at a predictable
/// but reward-irrelevant part of the observation (docs/extensions.md measures it).
pub const DEFAULT_REWARD_START: bool = true;

/// How many times heavier the reward term weighs in the lead stage of the reward-led start
/// ([`FitParams::reward_start`]) than in the fit: `10^4`, enough that the reward error
/// steers that stage wherever the data have any reward signal (at the default weight 100 the
/// term weighs `10^6` there, the state term `10` to `50`).
pub const REWARD_LEAD_FACTOR: f64 = 1e4;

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

/// Parameters of [`fit`]. Build with [`FitParams::new`] and the consuming setters; the fit
/// checks them ([`FitParams::check`]) before any work.
#[derive(Debug, Clone)]
pub struct FitParams {
    n_components: usize,
    init: Init,
    objective: ObjectiveParams,
    max_evals: usize,
    direction_tol: Option<f64>,
    gram_schmidt: bool,
    orthonormal: bool,
    whiten: bool,
    whitening: KeepComponents,
    warm_start: Option<WarmStart>,
    restarts: usize,
    reward_start: bool,
    seed: u64,
}

/// Fit large data sets in two stages: first on a seeded random subsample, then on everything
/// from there (see [`FitParams::warm_start`]). Build with [`Default`] and the setters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WarmStart {
    samples: usize,
    refine_evals: usize,
    seed: u64,
}

impl Default for WarmStart {
    fn default() -> Self {
        Self { samples: 5000, refine_evals: 5, seed: 0 }
    }
}

impl WarmStart {
    /// Size of the subsample, at least 2 (default 5000). Data sets of at most twice this size
    /// are fitted on all their samples from the start.
    #[must_use]
    pub fn samples(mut self, samples: usize) -> Self {
        self.samples = samples;
        self
    }
    /// Evaluations on all the data after the subsample's fit (default 5; 0 keeps the
    /// subsample's `A`, scaled).
    #[must_use]
    pub fn refine_evals(mut self, refine_evals: usize) -> Self {
        self.refine_evals = refine_evals;
        self
    }
    /// Seed of the subsample (default 0).
    #[must_use]
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// Checks the settings.
    ///
    /// Errors: [`CoreError::InvalidParameter`] for a subsample of fewer than 2 samples.
    pub fn check(&self) -> Result<()> {
        if self.samples < 2 {
            return Err(CoreError::InvalidParameter {
                name: "warm_start.samples",
                value: self.samples.to_string(),
                expected: "at least 2",
            });
        }
        Ok(())
    }
}

impl FitParams {
    /// A fit to `n_components` dimensions (`d`) with every other setting at its default
    /// (stated on each setter).
    pub fn new(n_components: usize) -> Self {
        Self {
            n_components,
            init: Init::Identity,
            objective: ObjectiveParams::default(),
            max_evals: DEFAULT_MAX_EVALS,
            direction_tol: Some(DEFAULT_DIRECTION_TOL),
            gram_schmidt: false,
            orthonormal: DEFAULT_ORTHONORMAL,
            whiten: true,
            whitening: KeepComponents::All,
            warm_start: Some(WarmStart::default()),
            restarts: DEFAULT_RESTARTS,
            reward_start: DEFAULT_REWARD_START,
            seed: 0,
        }
    }
    /// Two-stage fitting for large data (default: `Some(WarmStart::default())`): with more
    /// than `2 * samples` transitions, minimise first on a seeded subsample of `samples`
    /// (where every evaluation is cheap and the direction of `A` settles), then scale `A` by
    /// `(n / samples)^(1/d)` (so each point keeps about as many effective neighbours as in
    /// the subsample) and refine on all the data for at most `refine_evals` evaluations (by
    /// then the direction has long settled; docs/performance.md, section "A million
    /// transitions", measures both stages). `None` always fits on all the data from the start.
    #[must_use]
    pub fn warm_start(mut self, warm_start: Option<WarmStart>) -> Self {
        self.warm_start = warm_start;
        self
    }
    /// The evaluation budget of one start (both stages of a warm start).
    fn start_budget(&self) -> usize {
        self.max_evals + self.warm_start.map_or(0, |w| w.refine_evals)
    }
    /// The initial `A` (default [`Init::Identity`], `[I 0]`).
    #[must_use]
    pub fn init(mut self, init: Init) -> Self {
        self.init = init;
        self
    }
    /// The objective's settings: truncation mass, kernel choice, fast-kernel tolerance
    /// (default [`ObjectiveParams::default`]).
    #[must_use]
    pub fn objective(mut self, objective: ObjectiveParams) -> Self {
        self.objective = objective;
        self
    }
    /// The weight of the reward term (default 0, off: the paper's objective): the fit
    /// minimises `U / ||A||_F^2 + reward_weight * sum_i nu_i / (2 n var(r))` with the rewards of
    /// the data ([`Transitions::rewards`]), `nu_i` the expected squared error of predicting
    /// sample `i`'s reward from its soft neighbours (docs/extensions.md). Turn it on with
    /// [`DEFAULT_REWARD_WEIGHT`](crate::DEFAULT_REWARD_WEIGHT). This sets the objective's
    /// [`ObjectiveParams::reward_weight`] (a later [`objective`](Self::objective) call
    /// replaces it).
    #[must_use]
    pub fn reward_weight(mut self, reward_weight: f64) -> Self {
        self.objective = self.objective.reward_weight(reward_weight);
        self
    }
    /// The budget of objective evaluations of each start, at least 1 (default
    /// [`DEFAULT_MAX_EVALS`]).
    #[must_use]
    pub fn max_evals(mut self, max_evals: usize) -> Self {
        self.max_evals = max_evals;
        self
    }
    /// Stop once the direction `A / ||A||_F` moves by less than `tol` (Frobenius) over three
    /// line searches in a row (default `Some(`[`DEFAULT_DIRECTION_TOL`]`)`); `None` runs to the
    /// budget or to convergence of the value. The objective keeps falling as `A` grows
    /// (sharper neighbourhoods) long after the direction, which is all the state map uses
    /// after scaling, has settled (docs/algorithm.md, section "Stopping the fit").
    #[must_use]
    pub fn direction_tol(mut self, direction_tol: Option<f64>) -> Self {
        self.direction_tol = direction_tol;
        self
    }
    /// Orthonormalise the rows of `A` after the fit (Gram-Schmidt; the paper's robot task;
    /// default `false`).
    #[must_use]
    pub fn gram_schmidt(mut self, gram_schmidt: bool) -> Self {
        self.gram_schmidt = gram_schmidt;
        self
    }
    /// Keep the rows of `A` orthonormal during the fit, with one learned width: minimise over
    /// `A = w Q`, `Q Q^T = I`, `w > 0` with [`minimize_stiefel`](crate::minimize_stiefel)
    /// (default [`DEFAULT_ORTHONORMAL`], `false`: the paper's unconstrained fit). The paper (§2) notes that the plain
    /// objective can prefer an `A` that is not of full rank, losing state dimensions; the
    /// constrained fit cannot. It starts from the initial `A`'s row space (orthonormalised)
    /// and the width `||A_0||_F / sqrt(d)`, the root-mean-square row norm of the initial `A`
    /// (1 for `[I 0]`, where the start is the plain fit's own). The direction stopping rule
    /// then watches the row space of `Q`, the width plays the part of the growing `||A||`, and
    /// the trace records the final width ([`FitTrace::width`]). See docs/algorithm.md.
    #[must_use]
    pub fn orthonormal(mut self, yes: bool) -> Self {
        self.orthonormal = yes;
        self
    }
    /// PCA-whiten the states first (default `true`; the paper always does).
    #[must_use]
    pub fn whiten(mut self, whiten: bool) -> Self {
        self.whiten = whiten;
        self
    }
    /// Which principal directions the whitening keeps (default [`KeepComponents::All`], every
    /// non-null one); `KeepComponents::Count(25)` is the paper's PCA to 25 dimensions on the
    /// robot's images. Ignored without whitening.
    #[must_use]
    pub fn whitening(mut self, whitening: KeepComponents) -> Self {
        self.whitening = whitening;
        self
    }
    /// After the start [`init`](Self::init) asks for, fit again from `restarts` random starts
    /// with orthonormal rows (seeded by [`seed`](Self::seed)) and keep the fit with the lowest
    /// final objective; the trace lists every start's outcome ([`FitTrace::starts`]). Default
    /// [`DEFAULT_RESTARTS`]; each restart costs about as much as the first fit.
    #[must_use]
    pub fn restarts(mut self, restarts: usize) -> Self {
        self.restarts = restarts;
        self
    }
    /// With the reward term on ([`reward_weight`](Self::reward_weight) > 0), fit a second time
    /// by the reward-led start and keep the lower (reward-aware) objective (default
    /// [`DEFAULT_REWARD_START`], `true`; ignored with the term off). The reward-led start
    /// begins where the first start does ([`init`](Self::init)) with a lead stage of a third
    /// of the budget ([`max_evals`](Self::max_evals), rounded up; on the warm start's
    /// subsample when there is one) in which the reward term weighs [`REWARD_LEAD_FACTOR`]
    /// times more, so that the fit first moves to directions that predict the reward; then,
    /// from the lead's direction at the first start's scale (the lead grows `A` to
    /// nearest-neighbour scale, where the fit's own objective is flat), it minimises the fit's
    /// own objective with the usual budget. It runs after the
    /// first start and before any random restart ([`FitStart::RewardLed`] in the trace; its
    /// `evaluations` include the lead stage's, its values and `final_value` are the fit's own
    /// objective).
    #[must_use]
    pub fn reward_start(mut self, reward_start: bool) -> Self {
        self.reward_start = reward_start;
        self
    }
    /// Seed of the random restarts (default 0).
    #[must_use]
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// The output dimension `d`.
    pub fn n_components(&self) -> usize {
        self.n_components
    }
    /// Checks every setting that does not depend on the data (the fit also checks `d`
    /// against the state width).
    ///
    /// Errors: `d = 0`, invalid objective settings
    /// ([`ObjectiveParams::check`]), a zero budget ([`CoreError::InvalidBudget`]), a direction
    /// tolerance that is not finite and positive, or an invalid warm start
    /// ([`CoreError::InvalidParameter`]).
    pub fn check(&self) -> Result<()> {
        if self.n_components == 0 {
            return Err(CoreError::InvalidParameter {
                name: "n_components",
                value: "0".into(),
                expected: "at least 1",
            });
        }
        self.objective.check()?;
        if self.max_evals == 0 {
            return Err(CoreError::InvalidBudget(0));
        }
        if let Some(tol) = self.direction_tol
            && !(tol.is_finite() && tol > 0.0)
        {
            return Err(CoreError::InvalidParameter {
                name: "direction_tol",
                value: tol.to_string(),
                expected: "finite and positive (None turns the rule off)",
            });
        }
        if let Some(w) = &self.warm_start {
            w.check()?;
        }
        Ok(())
    }
    fn check_width(&self, width: usize) -> Result<()> {
        if self.n_components == 0 || self.n_components > width {
            return Err(CoreError::InvalidComponents { n_components: self.n_components, n_features: width });
        }
        Ok(())
    }
}

/// Why a fit (or one stage of it) stopped.
///
/// ```
/// use pp_core::FitStop;
/// assert_eq!(FitStop::Budget.to_string(), "the budget is used up");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum FitStop {
    /// The evaluation budget is used up.
    Budget,
    /// The minimiser converged (the value or the gradient fell below its tolerance).
    Converged,
    /// Two line searches in a row failed: no further progress is possible.
    LineSearchFailed,
    /// The direction of `A` moved by less than `tol` over three line searches in a row
    /// ([`FitParams::direction_tol`]).
    DirectionSettled {
        /// The tolerance.
        tol: f64,
    },
    /// The caller's observer stopped the fit ([`fit_with_observer`]); later stages and
    /// restarts did not run.
    Stopped,
}

impl fmt::Display for FitStop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Budget => f.write_str(&StopReason::Budget.to_string()),
            Self::Converged => f.write_str(&StopReason::Converged.to_string()),
            Self::LineSearchFailed => f.write_str(&StopReason::LineSearchFailed.to_string()),
            Self::DirectionSettled { tol } => {
                write!(f, "the direction of A settled (moved < {tol:e} over 3 line searches)")
            }
            Self::Stopped => f.write_str("stopped by the caller"),
        }
    }
}

/// Where one start of a fit began ([`FitStartSummary::init`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum FitStart {
    /// `[I 0]` ([`Init::Identity`]).
    Identity,
    /// [`Init::Random`] with this seed.
    Random {
        /// The seed.
        seed: u64,
    },
    /// A given matrix ([`Init::Given`]).
    Given,
    /// The linear predictive projection ([`Init::Linear`]).
    Linear,
    /// Restart number `restart` (from 1): random orthonormal rows ([`FitParams::restarts`]).
    Orthonormal {
        /// Which restart.
        restart: usize,
    },
    /// The reward-led start ([`FitParams::reward_start`]): from the first start's matrix, a
    /// lead stage with the reward term [`REWARD_LEAD_FACTOR`] times heavier, then the fit's
    /// objective.
    RewardLed,
}

/// The outcome of one start of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitStartSummary {
    /// Where it began.
    pub init: FitStart,
    /// Objective evaluations it used (both stages of a warm start).
    pub evaluations: usize,
    /// `f` where it ended, on all the data.
    pub final_value: f64,
    /// Why its last stage stopped.
    pub stop: FitStop,
    /// Wall-clock seconds of its minimisation.
    pub seconds: f64,
}

/// What the fit did. With restarts, every field but [`starts`](Self::starts) describes the
/// start that was kept ([`best_start`](Self::best_start)).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FitTrace {
    /// The objective after each line search, starting with the initial value.
    pub values: Vec<f64>,
    /// Objective evaluations used.
    pub evaluations: usize,
    /// `f` at the initial `A` (on the subsample, with a warm start).
    pub initial_value: f64,
    /// `f` at the returned `A` on all the data (before any orthonormalisation).
    pub final_value: f64,
    /// Wall-clock seconds of the minimisation (every start together).
    pub seconds: f64,
    /// Why the minimiser stopped.
    pub stop: FitStop,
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
    /// The learned width `w` of an orthonormal fit ([`FitParams::orthonormal`]), where the
    /// returned `A` is `w Q`; `None` for the plain fit.
    #[serde(default)]
    pub width: Option<f64>,
    /// Every start in order: the first from [`FitParams::init`], then the reward-led one
    /// ([`FitParams::reward_start`], with the reward term on), then the restarts.
    #[serde(default)]
    pub starts: Vec<FitStartSummary>,
    /// Index into [`starts`](Self::starts) of the start that was kept (the lowest final
    /// objective; the earliest of equals).
    #[serde(default)]
    pub best_start: usize,
    /// With the reward term on: the normalised reward error at the last evaluation
    /// ([`Evaluation::reward_error`](crate::Evaluation::reward_error), unweighted; `final_value`
    /// includes it times the weight). `None` with the term off.
    #[serde(default)]
    pub reward_error: Option<f64>,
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
    pub stop: FitStop,
}

/// Progress reported to [`fit_with_progress`]'s and [`fit_with_observer`]'s callback after each
/// evaluation of the objective.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitProgress {
    /// Evaluations so far (every start together).
    pub evaluations: usize,
    /// The evaluation budget (every start together).
    pub max_evals: usize,
    /// The lowest objective value so far in the current stage (the subsample's while a warm
    /// start runs on it).
    pub value: f64,
}

/// A fitted map from raw observations to the learned state space: whitening, `A`, unit box.
///
/// Built by [`fit`], by [`StateMap::principal_components`] (the PCA baseline) or by
/// [`StateMap::from_projection`] (any given `A`); read back by [`StateMap::from_json`], which
/// checks that the parts agree.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "StateMapParts")]
pub struct StateMap {
    whitening: Option<Whitening>,
    #[serde(with = "pp_linalg::serde_mat")]
    projection: Mat<f64>,
    scaling: UnitBox,
    trace: Option<FitTrace>,
}

/// A [`StateMap`] as read, before its parts are checked against one another.
#[derive(Deserialize)]
struct StateMapParts {
    whitening: Option<Whitening>,
    #[serde(with = "pp_linalg::serde_mat")]
    projection: Mat<f64>,
    scaling: UnitBox,
    #[serde(default)]
    trace: Option<FitTrace>,
}

impl TryFrom<StateMapParts> for StateMap {
    type Error = CoreError;
    fn try_from(p: StateMapParts) -> Result<Self> {
        let map = Self { whitening: p.whitening, projection: p.projection, scaling: p.scaling, trace: p.trace };
        map.validate()?;
        Ok(map)
    }
}

impl StateMap {
    /// A map with a given projection `a` (`d x k`, `k` the whitening's output width, or the
    /// raw width without whitening) and no fit: the unit-box scaling is fitted on the
    /// projected `training_states` (`n x D`, raw). For baselines such as a random or a
    /// linear-model projection; [`principal_components`](Self::principal_components) is the
    /// PCA one.
    ///
    /// Errors: `training_states` of the wrong width or empty, an `a` of the wrong width, with
    /// no rows or more rows than columns, or one that is zero or not finite.
    pub fn from_projection(
        whitening: Option<Whitening>,
        a: Mat<f64>,
        training_states: MatRef<'_, f64>,
    ) -> Result<Self> {
        let k = whitening.as_ref().map_or(training_states.ncols(), Whitening::n_components);
        if a.ncols() != k || a.nrows() == 0 || a.nrows() > k {
            return Err(CoreError::MatrixShape {
                rows: a.nrows().clamp(1, k.max(1)),
                cols: k,
                found_rows: a.nrows(),
                found_cols: a.ncols(),
            });
        }
        let values = pp_linalg::to_row_major(a.as_ref());
        let norm = norm(&values);
        if !(norm.is_finite() && norm > 0.0) {
            return Err(CoreError::DegenerateMatrix { norm });
        }
        Self::assemble(whitening, a, training_states, None)
    }

    /// The first `n_components` principal components, whitened and scaled to the unit box:
    /// the baseline predictive projections is compared against (the fit's starting point
    /// `[I 0]`, with no minimisation). The whitening keeps exactly `n_components` directions.
    ///
    /// ```
    /// use pp_core::StateMap;
    /// use pp_linalg::{Mat, Transitions};
    /// let s = Mat::from_fn(30, 3, |i, j| ((i * (j + 3) * 17) % 11) as f64);
    /// let s2 = Mat::from_fn(30, 3, |i, j| s[((i + 1) % 30, j)]);
    /// let data = Transitions::new(s, vec![0; 30], vec![0.0; 30], s2, vec![false; 30], 1).unwrap();
    /// let pca = StateMap::principal_components(&data, 2).unwrap();
    /// assert_eq!((pca.n_features(), pca.n_components()), (3, 2));
    /// assert!(pca.trace().is_none());
    /// ```
    ///
    /// Errors: `n_components` zero or above the state width, or data that do not span
    /// `n_components` directions (or cannot be whitened at all).
    pub fn principal_components(data: &Transitions, n_components: usize) -> Result<Self> {
        if n_components == 0 || n_components > data.n_features() {
            return Err(CoreError::InvalidComponents { n_components, n_features: data.n_features() });
        }
        let whitening = Whitening::fit(data.states(), KeepComponents::Count(n_components))?;
        let identity = Mat::from_fn(n_components, n_components, |i, j| if i == j { 1.0 } else { 0.0 });
        Self::assemble(Some(whitening), identity, data.states(), None)
    }

    /// Fits the unit box on the projected training states; the parts are known to agree.
    fn assemble(
        whitening: Option<Whitening>,
        projection: Mat<f64>,
        training_states: MatRef<'_, f64>,
        trace: Option<FitTrace>,
    ) -> Result<Self> {
        let mut map = Self { whitening, projection, scaling: UnitBox::identity(0), trace };
        let z = map.project(training_states)?;
        map.scaling = UnitBox::fit(z.as_ref())?;
        Ok(map)
    }

    /// Checks that the parts agree in shape and hold finite numbers (for maps read from a
    /// file).
    fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(CoreError::InvalidStateMap(what));
        let (d, k) = (self.projection.nrows(), self.projection.ncols());
        if d == 0 || k == 0 {
            return bad(format!("the projection is {d} x {k}; it needs at least one row and one column"));
        }
        if d > k {
            return bad(format!("the projection is {d} x {k}; it cannot have more rows than columns"));
        }
        // Each part has checked itself while it was read (pp-linalg's `Pca` and `UnitBox`
        // validate their own shapes and numbers); what is left is that they agree.
        if let Some(w) = &self.whitening {
            let u = w.pca().components();
            if u.nrows() != k {
                return bad(format!(
                    "the whitening has {} components but the projection has {k} columns; they must agree",
                    u.nrows()
                ));
            }
        }
        let (lo, hi) = self.scaling.bounds();
        if lo.len() != d || hi.len() != d {
            return bad(format!(
                "the scaling has {} minima and {} maxima but the projection has {d} rows; they must agree",
                lo.len(),
                hi.len()
            ));
        }
        Ok(())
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
    /// The whitening, if the map uses one.
    pub fn whitening(&self) -> Option<&Whitening> {
        self.whitening.as_ref()
    }
    /// The unit-box scaling fitted on the projected training states.
    pub fn scaling(&self) -> &UnitBox {
        &self.scaling
    }
    /// What the fit did; `None` for a map that was not fitted
    /// ([`principal_components`](Self::principal_components),
    /// [`from_projection`](Self::from_projection)).
    pub fn trace(&self) -> Option<&FitTrace> {
        self.trace.as_ref()
    }
    /// Whitening and `A`, without the unit-box scaling.
    ///
    /// Errors: observations without `D` columns, or with a value that is not finite (a NaN
    /// in would otherwise come out as a NaN state).
    pub fn project(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        if x.ncols() != self.n_features() {
            return Err(pp_linalg::LinalgError::ColumnMismatch {
                what: "observations for the state map",
                expected: self.n_features(),
                found: x.ncols(),
            }
            .into());
        }
        pp_linalg::check_finite("observations for the state map", x)?;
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
    /// The same transitions with states and next states mapped by
    /// [`transform`](Self::transform) (actions, rewards and terminal flags unchanged): the
    /// data LSPI learns from in the learned state space.
    ///
    /// Errors: transitions of another state width than the map's.
    pub fn transform_transitions(&self, data: &Transitions) -> Result<Transitions> {
        data.try_map_states(|m| self.transform(m))
    }
    /// Maps one observation.
    pub fn transform_one(&self, x: &[f64]) -> Result<Vec<f64>> {
        let m = pp_linalg::from_row_major(1, x.len(), x);
        let z = self.transform(m.as_ref())?;
        Ok((0..z.ncols()).map(|j| z[(0, j)]).collect())
    }
    /// The map as JSON.
    ///
    /// # Panics
    ///
    /// Never for a map built by this crate: every part serialises (a failure would be a bug
    /// in the derived serialisation).
    #[track_caller]
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a state map always serialises")
    }
    /// Reads a map written by [`to_json`](Self::to_json) and checks that its parts agree:
    /// the whitening's output width is the projection's column count, the scaling's width
    /// its row count, every number is finite and every scaling range non-empty.
    ///
    /// Errors: [`CoreError::Serde`] for text that is not a state map,
    /// [`CoreError::InvalidStateMap`] (saying what disagrees) for one whose parts do not fit.
    pub fn from_json(s: &str) -> Result<Self> {
        // A part that reads as JSON but fails its own checks (a whitening whose mean and
        // components disagree, say) is a corrupted map, like parts that disagree with each other.
        let parts: StateMapParts = serde_json::from_str(s).map_err(|e| match e.classify() {
            serde_json::error::Category::Data => CoreError::InvalidStateMap(e.to_string()),
            _ => CoreError::Serde(e.to_string()),
        })?;
        Self::try_from(parts)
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
    /// Errors: `x` without `D` values or with a value that is not finite, or `z` without `d`.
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
        if let Some(col) = x.iter().position(|v| !v.is_finite()) {
            let what = "observation for the affine state map";
            return Err(pp_linalg::LinalgError::NonFinite { what, row: 0, col, value: x[col] }.into());
        }
        for (i, zi) in z.iter_mut().enumerate() {
            let row = &self.m[i * self.n_features..(i + 1) * self.n_features];
            *zi = self.c[i] + row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        }
        Ok(())
    }
}

/// Fits a predictive projection; see [`fit_with_progress`].
pub fn fit(data: &Transitions, params: &FitParams) -> Result<StateMap> {
    fit_with_observer(data, params, &mut |_| Control::Continue)
}

fn initial(params: &FitParams, white: &Transitions) -> Result<Mat<f64>> {
    let (d, k) = (params.n_components, white.n_features());
    Ok(match &params.init {
        Init::Linear => crate::baseline::linear_predictive_projection(white, d)?,
        Init::Identity => Mat::from_fn(d, k, |i, j| if i == j { 1.0 } else { 0.0 }),
        Init::Random { seed } => uniform_matrix(&mut Xoshiro256PlusPlus::seed_from_u64(*seed), d, k),
        Init::Given(a) => {
            if a.nrows() != d || a.ncols() != k {
                return Err(CoreError::MatrixShape { rows: d, cols: k, found_rows: a.nrows(), found_cols: a.ncols() });
            }
            a.clone()
        }
    })
}

/// A `d x k` matrix of entries uniform in `[-1, 1]`, drawn row by row.
fn uniform_matrix(rng: &mut Xoshiro256PlusPlus, d: usize, k: usize) -> Mat<f64> {
    let mut a = Mat::zeros(d, k);
    for i in 0..d {
        for j in 0..k {
            a[(i, j)] = rng.random_range(-1.0..=1.0);
        }
    }
    a
}

/// A random `d x k` matrix with orthonormal rows (uniform entries, then Gram-Schmidt; drawn
/// again in the measure-zero case of dependent rows).
fn orthonormal_matrix(rng: &mut Xoshiro256PlusPlus, d: usize, k: usize) -> Mat<f64> {
    loop {
        if let Ok(q) = gram_schmidt_rows(uniform_matrix(rng, d, k).as_ref()) {
            return q;
        }
    }
}

/// One minimisation on one batch.
struct Stage {
    x: Vec<f64>,
    value: f64,
    values: Vec<f64>,
    evaluations: usize,
    stop: FitStop,
    truncated_partitions: usize,
    fast_partitions: usize,
    pairs: usize,
    width: Option<f64>,
    reward_error: f64,
}

/// The objective as the minimisers see it during a fit: it reports every evaluation to the
/// caller's observer ([`fit_with_observer`]) and, once the observer has asked to stop, answers
/// every further evaluation with NaN at once, so the minimiser backs off to its best point and
/// ends within microseconds (its stage then reports [`FitStop::Stopped`]).
struct Watched<'f, O: ?Sized> {
    inner: &'f mut O,
    observer: &'f mut dyn FnMut(&FitProgress) -> Control,
    stopped: &'f Cell<bool>,
    /// Evaluations before this stage, and the budget of every stage together.
    offset: usize,
    total: usize,
    /// Evaluations computed in this stage (those answered with NaN after a stop not counted).
    evaluations: usize,
    lowest: f64,
}

impl<'f, O: Objective + ?Sized> Watched<'f, O> {
    fn new(
        inner: &'f mut O,
        observer: &'f mut dyn FnMut(&FitProgress) -> Control,
        stopped: &'f Cell<bool>,
        (offset, total): (usize, usize),
    ) -> Self {
        Self { inner, observer, stopped, offset, total, evaluations: 0, lowest: f64::INFINITY }
    }
}

impl<O: Objective + ?Sized> Objective for Watched<'_, O> {
    fn n_params(&self) -> usize {
        self.inner.n_params()
    }
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        if self.stopped.get() {
            grad.fill(f64::NAN);
            return f64::NAN;
        }
        let value = self.inner.value_and_gradient(x, grad);
        self.evaluations += 1;
        self.lowest = self.lowest.min(value);
        let progress =
            FitProgress { evaluations: self.offset + self.evaluations, max_evals: self.total, value: self.lowest };
        if (self.observer)(&progress) == Control::Stop {
            self.stopped.set(true);
        }
        value
    }
}

/// Minimises from `x0` with the fit's rules; `offset` evaluations were used before, of
/// `total` in all.
fn run_stage(
    data: &Transitions,
    params: &FitParams,
    x0: &[f64],
    budget: usize,
    offsets: (usize, usize),
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<Stage> {
    let objective = PpObjective::new(data, &params.objective)?;
    let mut flat = objective.flat(params.n_components);
    if params.orthonormal {
        return run_orthonormal_stage(&mut flat, params, x0, budget, offsets, observer);
    }
    let cg = CgParams::default().length(Length::Evaluations(budget));
    let mut rule = DirectionRule::new(params.direction_tol);
    let stopped = Cell::new(false);
    let mut watched = Watched::new(&mut flat, observer, &stopped, offsets);
    let result = minimize_with_observer(&mut watched, x0, &cg, |p: &Progress<'_>| {
        if stopped.get() {
            return Control::Stop;
        }
        rule.observe(
            || {
                let norm = norm(p.x);
                p.x.iter().map(|v| v / norm).collect()
            },
            |prev, dir| dir.iter().zip(prev).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt(),
        )
    })?;
    let evaluations = watched.evaluations;
    if !result.value.is_finite() {
        // The objective rejects only a zero or non-finite A, which the start is not.
        return Err(CoreError::DegenerateMatrix { norm: norm(x0) });
    }
    let stop = if stopped.get() { FitStop::Stopped } else { rule.stop(result.stop) };
    Ok(Stage {
        truncated_partitions: flat.last().map_or(0, |e| e.truncated_partitions),
        fast_partitions: flat.last().map_or(0, |e| e.fast_partitions),
        pairs: flat.last().map_or(0, |e| e.pairs),
        reward_error: flat.last().map_or(0.0, |e| e.reward_error),
        x: result.x,
        value: result.value,
        values: result.trace,
        evaluations,
        stop,
        width: None,
    })
}

/// The fit's direction stopping rule ([`FitParams::direction_tol`]), the minimisers' only
/// observer besides a caller's stop: stop once the direction has moved by less than `tol`
/// over three line searches in a row.
struct DirectionRule {
    tol: Option<f64>,
    previous: Option<Vec<f64>>,
    calm: usize,
    stopped: bool,
}

impl DirectionRule {
    fn new(tol: Option<f64>) -> Self {
        Self { tol, previous: None, calm: 0, stopped: false }
    }

    /// After a line search: `direction` gives the current direction, `change` how far it
    /// moved from the previous one (neither is called when the rule is off).
    fn observe(&mut self, direction: impl FnOnce() -> Vec<f64>, change: impl FnOnce(&[f64], &[f64]) -> f64) -> Control {
        let Some(tol) = self.tol else { return Control::Continue };
        let dir = direction();
        if let Some(prev) = &self.previous {
            self.calm = if change(prev, &dir) < tol { self.calm + 1 } else { 0 };
        }
        self.previous = Some(dir);
        if self.calm >= 3 {
            self.stopped = true;
            Control::Stop
        } else {
            Control::Continue
        }
    }

    /// The fit's stop reason for the minimiser's (when the caller did not stop the fit).
    fn stop(&self, reason: StopReason) -> FitStop {
        match reason {
            StopReason::Budget => FitStop::Budget,
            StopReason::Converged => FitStop::Converged,
            StopReason::LineSearchFailed => FitStop::LineSearchFailed,
            StopReason::Observer => {
                debug_assert!(self.stopped, "without a caller's stop the direction rule is the only observer");
                FitStop::DirectionSettled { tol: self.tol.unwrap_or(0.0) }
            }
        }
    }
}

/// [`run_stage`] for [`FitParams::orthonormal`]: `x0` is taken apart into its row space and
/// the width `||x0||_F / sqrt(d)`, and the result is put back together as `w Q`.
fn run_orthonormal_stage(
    flat: &mut crate::objective::FlatObjective<'_, '_>,
    params: &FitParams,
    x0: &[f64],
    budget: usize,
    offsets: (usize, usize),
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<Stage> {
    let d = params.n_components;
    let k = x0.len() / d;
    let norm = norm(x0);
    let log_width = (norm / (d as f64).sqrt()).ln();
    let mut rule = DirectionRule::new(params.direction_tol);
    let stopped = Cell::new(false);
    let mut watched = Watched::new(flat, observer, &stopped, offsets);
    let result = minimize_stiefel_with_observer(
        &mut watched,
        d,
        x0,
        log_width,
        &StiefelParams::default().max_evals(budget),
        |p: &StiefelProgress<'_>| {
            if stopped.get() {
                return Control::Stop;
            }
            // The direction is the row space of Q.
            rule.observe(|| p.q.to_vec(), |prev, q| row_space_change(prev, q, d, k))
        },
    )?;
    let evaluations = watched.evaluations;
    if !result.value.is_finite() {
        return Err(CoreError::DegenerateMatrix { norm });
    }
    let stop = if stopped.get() { FitStop::Stopped } else { rule.stop(result.stop) };
    let w = result.log_width.exp();
    Ok(Stage {
        truncated_partitions: flat.last().map_or(0, |e| e.truncated_partitions),
        fast_partitions: flat.last().map_or(0, |e| e.fast_partitions),
        pairs: flat.last().map_or(0, |e| e.pairs),
        reward_error: flat.last().map_or(0.0, |e| e.reward_error),
        x: result.q.iter().map(|v| w * v).collect(),
        value: result.value,
        values: result.trace,
        evaluations,
        stop,
        width: Some(w),
    })
}

/// How far the row space moved between two orthonormal `d x k` row sets, on the scale of the
/// plain fit's direction rule: `sqrt((d - ||Q1 Q2^T||_F^2) / d)`, which is
/// `||sin(principal angles)|| / sqrt(d)`, about `||dQ||_F / ||Q||_F` for small moves that do
/// not just rotate the rows within their span (those leave the objective unchanged).
fn row_space_change(q1: &[f64], q2: &[f64], d: usize, k: usize) -> f64 {
    let mut overlap = 0.0;
    for i in 0..d {
        for j in 0..d {
            let c: f64 = (0..k).map(|c| q1[i * k + c] * q2[j * k + c]).sum();
            overlap += c * c;
        }
    }
    ((d as f64 - overlap).max(0.0) / d as f64).sqrt()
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
    let usable = PpObjective::new(&sub, &ObjectiveParams::default().mass(1.0)).is_ok();
    usable.then_some(sub)
}

/// One start of the fit (one or two stages) on the whitened data.
struct StartRun {
    /// The stages with the number of samples each ran on.
    stages: Vec<(Stage, usize)>,
    /// Evaluations of the reward-led start's lead stage (on its heavier objective, so not
    /// among `stages`); 0 for every other start.
    lead_evaluations: usize,
    seconds: f64,
}

impl StartRun {
    fn last(&self) -> &Stage {
        &self.stages.last().expect("at least one stage runs").0
    }
    fn evaluations(&self) -> usize {
        self.lead_evaluations + self.stages.iter().map(|(s, _)| s.evaluations).sum::<usize>()
    }
}

/// Runs one start from `x0`: the warm start's subsample stage when it applies, then all the
/// data. `used` evaluations were spent by earlier starts, of `total`.
fn run_start(
    white: &Transitions,
    sub: Option<&Transitions>,
    params: &FitParams,
    x0: Vec<f64>,
    (used, total): (usize, usize),
    progress: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StartRun> {
    let started = Instant::now();
    let mut stages = Vec::new();
    let mut x = x0;
    let mut offset = used;
    if let Some(sub) = sub {
        let stage = run_stage(sub, params, &x, params.max_evals, (offset, total), progress)?;
        offset += stage.evaluations;
        // With n / m times more points, neighbourhoods of the same population are
        // (n / m)^(1/d) times smaller: scale A up so that the refinement starts where each
        // point has as many effective neighbours as it had in the subsample (the objective
        // falls as A grows, and the state map uses only A's direction).
        let grow = (white.len() as f64 / sub.len() as f64).powf(1.0 / params.n_components as f64);
        x = stage.x.iter().map(|v| v * grow).collect();
        stages.push((stage, sub.len()));
    }
    let budget = if stages.is_empty() { params.max_evals } else { params.warm_start.map_or(0, |w| w.refine_evals) };
    let stopped = stages.last().is_some_and(|(s, _)| s.stop == FitStop::Stopped);
    if budget > 0 && !stopped {
        let stage = run_stage(white, params, &x, budget, (offset, total), progress)?;
        stages.push((stage, white.len()));
    }
    Ok(StartRun { stages, lead_evaluations: 0, seconds: started.elapsed().as_secs_f64() })
}

/// Fits a predictive projection to `data`, calling `progress` after each line search; see
/// [`fit_with_observer`] for the steps and the errors.
pub fn fit_with_progress(
    data: &Transitions,
    params: &FitParams,
    progress: &mut dyn FnMut(&FitProgress),
) -> Result<StateMap> {
    fit_with_observer(data, params, &mut |p| {
        progress(p);
        Control::Continue
    })
}

/// Fits a predictive projection to `data`, calling `observer` after each evaluation; when it
/// returns [`Control::Stop`] the fit ends there (no later stage or restart runs) and returns
/// the best map found so far, its trace's `stop` [`FitStop::Stopped`]. This is how an
/// interactive caller cancels a long fit (the Python package's Ctrl-C and `callback`).
///
/// Steps (paper §2): whiten the states (fitted on `s`, applied to `s` and `s'`), start from
/// the initial `A`, minimise with conjugate gradients (again from each random restart,
/// keeping the lowest objective), orthonormalise if asked, and fit the unit-box scaling on
/// the projected states.
///
/// Errors: invalid parameters ([`FitParams::check`]), `d` above the (whitened) state width,
/// data that cannot be whitened, an initial matrix of the wrong shape, or an action with a
/// single sample.
pub fn fit_with_observer(
    data: &Transitions,
    params: &FitParams,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StateMap> {
    fit_view(data.view(), params, observer)
}

/// [`fit_with_observer`] on borrowed data: states in any layout (a caller's row-major arrays,
/// for example) are read in place, so the fit holds only the whitened copy it works on (with
/// `whiten(false)`, a copy of the states). The same bits as the owned batch's fit.
pub fn fit_view(
    data: TransitionsView<'_>,
    params: &FitParams,
    progress: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StateMap> {
    params.check_width(data.n_features())?;
    params.check()?;
    let whitening = if params.whiten { Some(Whitening::fit(data.states(), params.whitening)?) } else { None };
    let white = match &whitening {
        Some(w) => data.try_map_states(|m| w.apply(m))?,
        None => data.to_owned(),
    };
    let k = white.n_features();
    params.check_width(k)?;
    let a0 = initial(params, &white)?;
    let sub = params.warm_start.and_then(|w| warm_start_sample(&white, w));
    let led = params.reward_start && params.objective.rewards_on();
    let extra = usize::from(led);
    let lead_budget = params.max_evals.div_ceil(3);
    let total = params.start_budget() * (1 + extra + params.restarts) + extra * lead_budget;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(params.seed);
    let mut runs: Vec<(FitStart, StartRun)> = Vec::with_capacity(1 + extra + params.restarts);
    let mut used = 0;
    for start in 0..=params.restarts + extra {
        let (kind, a) = if start == 0 {
            let kind = match &params.init {
                Init::Identity => FitStart::Identity,
                Init::Random { seed } => FitStart::Random { seed: *seed },
                Init::Given(_) => FitStart::Given,
                Init::Linear => FitStart::Linear,
            };
            (kind, a0.clone())
        } else if start == 1 && led {
            (FitStart::RewardLed, a0.clone())
        } else {
            (FitStart::Orthonormal { restart: start - extra }, orthonormal_matrix(&mut rng, params.n_components, k))
        };
        let mut x0 = pp_linalg::to_row_major(a.as_ref());
        let mut lead = None;
        if kind == FitStart::RewardLed {
            let heavier = params.objective.reward_weight(params.objective.weight() * REWARD_LEAD_FACTOR);
            let lead_params = params.clone().objective(heavier);
            let started = Instant::now();
            let stage =
                run_stage(sub.as_ref().unwrap_or(&white), &lead_params, &x0, lead_budget, (used, total), progress)?;
            used += stage.evaluations;
            if stage.stop == FitStop::Stopped {
                break;
            }
            // The heavier reward term grows A until the neighbourhoods are nearest neighbours,
            // where the fit's own objective is flat: keep the lead's direction, not its scale.
            let rescale = norm(&x0) / norm(&stage.x);
            x0 = stage.x.iter().map(|v| v * rescale).collect();
            lead = Some((stage.evaluations, started.elapsed().as_secs_f64()));
        }
        let mut run = run_start(&white, sub.as_ref(), params, x0, (used, total), progress)?;
        used += run.evaluations();
        if let Some((evaluations, seconds)) = lead {
            run.lead_evaluations = evaluations;
            run.seconds += seconds;
        }
        let stopped = run.last().stop == FitStop::Stopped;
        runs.push((kind, run));
        if stopped {
            break;
        }
    }
    let best = (0..runs.len())
        .min_by(|&i, &j| runs[i].1.last().value.total_cmp(&runs[j].1.last().value).then(i.cmp(&j)))
        .expect("at least one start runs");
    let starts: Vec<FitStartSummary> = runs
        .iter()
        .map(|(kind, run)| FitStartSummary {
            init: kind.clone(),
            evaluations: run.evaluations(),
            final_value: run.last().value,
            stop: run.last().stop,
            seconds: run.seconds,
        })
        .collect();
    let seconds = runs.iter().map(|(_, r)| r.seconds).sum();
    let run = &runs[best].1;
    let stages = &run.stages;
    let last = run.last();
    let mut a = pp_linalg::from_row_major(params.n_components, k, &last.x);
    if params.gram_schmidt {
        a = gram_schmidt_rows(a.as_ref())?;
    }
    let trace = FitTrace {
        values: stages.iter().flat_map(|(s, _)| s.values.iter().copied()).collect(),
        evaluations: run.evaluations(),
        initial_value: stages[0].0.values[0],
        final_value: last.value,
        seconds,
        stop: last.stop,
        whitening_dropped: whitening.as_ref().map_or(0, |w| w.pca().dropped()),
        truncated_partitions: last.truncated_partitions,
        fast_partitions: last.fast_partitions,
        pairs: last.pairs,
        width: last.width,
        warm_start: (stages.len() > 1).then(|| WarmStartTrace {
            samples: stages[0].1,
            evaluations: stages[0].0.evaluations,
            final_value: stages[0].0.value,
            stop: stages[0].0.stop,
        }),
        starts,
        best_start: best,
        reward_error: params.objective.rewards_on().then_some(last.reward_error),
    };
    StateMap::assemble(whitening, a, data.states(), Some(trace))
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
        let t = map.trace().unwrap();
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
        let no_mass = FitParams::new(2).objective(ObjectiveParams::default().mass(0.0));
        assert!(matches!(fit(&data, &no_mass), Err(CoreError::InvalidMass(_))));
        assert!(matches!(no_mass.check(), Err(CoreError::InvalidMass(_))));
        assert!(matches!(
            fit(&data, &FitParams::new(2).direction_tol(Some(f64::NAN))),
            Err(CoreError::InvalidParameter { name: "direction_tol", .. })
        ));
        assert!(matches!(
            fit(&data, &FitParams::new(2).warm_start(Some(WarmStart::default().samples(1)))),
            Err(CoreError::InvalidParameter { name: "warm_start.samples", .. })
        ));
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
        let w = WarmStart::default().samples(100).refine_evals(5).seed(3);
        let map = fit(&data, &FitParams::new(2).max_evals(40).warm_start(Some(w))).unwrap();
        let t = map.trace().unwrap();
        let ws = t.warm_start.as_ref().expect("400 > 2 * 100 samples");
        assert_eq!(ws.samples, 100);
        assert!(ws.evaluations <= 40 && t.evaluations <= ws.evaluations + 5, "{t:?}");
        assert!(matches!(t.stop, FitStop::Budget | FitStop::Converged | FitStop::DirectionSettled { .. }), "{t:?}");
        assert_ne!(ws.stop, FitStop::LineSearchFailed, "{t:?}");
        // The refinement ran on all 400 samples: at most 400 * 399 ordered pairs.
        assert!(t.pairs > 0 && t.pairs <= 400 * 399, "{t:?}");
        // Without a warm start (or with too little data for one) the trace says so.
        let plain = fit(&data, &FitParams::new(2).max_evals(10).warm_start(None)).unwrap();
        assert!(plain.trace().unwrap().warm_start.is_none());
        let small = fit(&data, &FitParams::new(2).max_evals(10).warm_start(Some(w.samples(300)))).unwrap();
        assert!(small.trace().unwrap().warm_start.is_none());
    }

    #[test]
    fn orthonormal_fit_keeps_orthonormal_rows_and_learns_a_width() {
        let data = rotation_data(300, 3);
        for method in [crate::Method::Exact, crate::Method::Truncated, crate::Method::Fast, crate::Method::Auto] {
            let params =
                FitParams::new(2).orthonormal(true).objective(ObjectiveParams::default().method(method)).max_evals(40);
            let map = fit(&data, &params).unwrap();
            let t = map.trace().expect("a fitted map has a trace");
            let w = t.width.expect("an orthonormal fit records its width");
            assert!(w.is_finite() && w > 0.0, "{t:?}");
            assert!(t.final_value < t.initial_value && t.evaluations <= 40, "{method:?}: {t:?}");
            assert!(t.values.windows(2).all(|v| v[1] <= v[0]), "{t:?}");
            // A = w Q with orthonormal rows.
            let a = map.projection();
            let g = a * a.transpose();
            for i in 0..2 {
                for j in 0..2 {
                    let expected = if i == j { w * w } else { 0.0 };
                    assert!((g[(i, j)] - expected).abs() <= 1e-10 * w * w, "{method:?}: A A^T = {g:?}, w = {w}");
                }
            }
            // The plain fit has no width.
            assert!(fit(&data, &FitParams::new(2).max_evals(5)).unwrap().trace().unwrap().width.is_none());
        }
    }

    #[test]
    fn orthonormal_fit_with_a_warm_start_and_a_given_start() {
        let data = rotation_data(400, 2);
        let w = WarmStart { samples: 100, refine_evals: 4, seed: 3 };
        let map = fit(&data, &FitParams::new(2).orthonormal(true).max_evals(30).warm_start(Some(w))).unwrap();
        let t = map.trace().expect("a fitted map has a trace");
        assert!(t.warm_start.is_some() && t.width.is_some(), "{t:?}");
        // The start's row space and width: a rank-deficient start cannot be orthonormalised.
        let rank_one = Init::Given(Mat::from_fn(2, 4, |i, _| (i + 1) as f64));
        let err = fit(&data, &FitParams::new(2).orthonormal(true).init(rank_one.clone())).unwrap_err();
        assert!(matches!(err, CoreError::DegenerateMatrix { .. }), "{err}");
        // The plain fit starts from it (its rank is free to change).
        assert!(fit(&data, &FitParams::new(2).init(rank_one).max_evals(5)).is_ok());
        // A scaled start keeps its scale as the width: [2I 0] starts at w = 2, the plain start's ||A||.
        let scaled = Init::Given(Mat::from_fn(2, 4, |i, j| if i == j { 2.0 } else { 0.0 }));
        let one = fit(&data, &FitParams::new(2).orthonormal(true).init(scaled).max_evals(1)).unwrap();
        assert_eq!(one.trace().unwrap().width, Some(2.0));
    }

    #[test]
    fn the_row_space_change_ignores_rotations_within_the_span() {
        let (c, s) = (0.6f64, 0.8f64);
        let q1 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let rotated = [c, s, 0.0, -s, c, 0.0];
        assert!(row_space_change(&q1, &rotated, 2, 3) < 1e-12);
        // A tilt by angle t out of the span: sqrt(sin^2 t / 2).
        let t = 0.01f64;
        let tilted = [t.cos(), 0.0, t.sin(), 0.0, 1.0, 0.0];
        assert!((row_space_change(&q1, &tilted, 2, 3) - (t.sin().powi(2) / 2.0).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn random_init_is_seeded() {
        let data = rotation_data(60, 2);
        let p = FitParams::new(2).init(Init::Random { seed: 4 }).max_evals(5);
        let (a, b) = (fit(&data, &p).unwrap(), fit(&data, &p).unwrap());
        assert_eq!(a.projection(), b.projection());
    }

    #[test]
    fn restarts_keep_the_lowest_objective_and_list_every_start() {
        let data = rotation_data(150, 3);
        let single = fit(&data, &FitParams::new(2).max_evals(20)).unwrap();
        let params = FitParams::new(2).max_evals(20).restarts(3).seed(11);
        let map = fit(&data, &params).unwrap();
        let t = map.trace().unwrap();
        assert_eq!(t.starts.len(), 4);
        assert_eq!(t.starts[0].init, FitStart::Identity);
        assert_eq!(t.starts[0].final_value, single.trace().unwrap().final_value);
        for (r, s) in t.starts.iter().enumerate().skip(1) {
            assert_eq!(s.init, FitStart::Orthonormal { restart: r });
            assert!(s.evaluations >= 1 && s.evaluations <= 20, "{s:?}");
        }
        let lowest = t.starts.iter().map(|s| s.final_value).fold(f64::INFINITY, f64::min);
        assert_eq!(t.final_value, lowest);
        assert_eq!(t.starts[t.best_start].final_value, lowest);
        assert_eq!(t.evaluations, t.starts[t.best_start].evaluations);
        // Seeded: the same restarts again, other ones with another seed.
        let again = fit(&data, &params).unwrap();
        let values = |m: &StateMap| m.trace().unwrap().starts.iter().map(|s| s.final_value).collect::<Vec<_>>();
        assert_eq!(values(&again), values(&map));
        assert_eq!(again.projection(), map.projection());
        let other = fit(&data, &params.clone().seed(12)).unwrap();
        assert_ne!(values(&other)[1..], values(&map)[1..]);
    }

    #[test]
    fn an_observer_stop_ends_the_fit_and_skips_the_restarts() {
        let data = rotation_data(150, 3);
        for orthonormal in [false, true] {
            let params = FitParams::new(2).max_evals(50).restarts(2).orthonormal(orthonormal);
            let full = fit(&data, &params.clone().restarts(0)).unwrap();
            let mut seen = Vec::new();
            let map = fit_with_observer(&data, &params, &mut |p| {
                seen.push(*p);
                if seen.len() == 5 { Control::Stop } else { Control::Continue }
            })
            .unwrap();
            let t = map.trace().unwrap();
            assert_eq!(seen.len(), 5, "no evaluation is reported after the stop");
            assert_eq!(seen.iter().map(|p| p.evaluations).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
            assert!(seen.windows(2).all(|w| w[1].value <= w[0].value), "the lowest value so far");
            assert_eq!(t.stop, FitStop::Stopped);
            assert_eq!(t.evaluations, 5);
            assert_eq!(t.starts.len(), 1, "no restart runs after a stop");
            // The line searches completed before the stop are the uninterrupted fit's; the cut
            // one ends at the best point it had evaluated.
            assert!(t.final_value.is_finite() && t.final_value <= t.initial_value);
            let full_values = &full.trace().unwrap().values;
            assert_eq!(t.values[0], full_values[0]);
            let done = &t.values[..t.values.len() - 1];
            assert_eq!(done, &full_values[..done.len()]);
        }
    }

    #[test]
    fn non_finite_observations_are_errors_not_nan_states() {
        let data = rotation_data(120, 2);
        let map = StateMap::principal_components(&data, 2).unwrap();
        for bad in [f64::NAN, f64::INFINITY] {
            let mut x = vec![0.5; map.n_features()];
            x[1] = bad;
            let err = map.transform_one(&x).unwrap_err().to_string();
            assert!(err.contains("observations for the state map"), "{err}");
            let mut z = vec![0.0; 2];
            assert!(map.affine().apply(&x, &mut z).is_err());
        }
    }

    #[test]
    fn a_row_major_view_fits_the_same_bits_as_the_owned_batch() {
        let data = rotation_data(300, 3);
        let (n, k) = (data.len(), data.n_features());
        let (s, s2) = (pp_linalg::to_row_major(data.states()), pp_linalg::to_row_major(data.next_states()));
        let view = TransitionsView::new(
            MatRef::from_row_major_slice(&s, n, k),
            data.actions(),
            data.rewards(),
            MatRef::from_row_major_slice(&s2, n, k),
            data.terminal(),
            data.n_actions(),
        )
        .unwrap();
        for params in [FitParams::new(2).max_evals(30), FitParams::new(2).max_evals(30).whiten(false)] {
            let owned = fit(&data, &params).unwrap();
            let viewed = fit_view(view, &params, &mut |_| Control::Continue).unwrap();
            assert_eq!(owned.projection(), viewed.projection());
            assert_eq!(owned.trace().unwrap().values, viewed.trace().unwrap().values);
            assert_eq!(owned.transform(data.states()).unwrap(), viewed.transform(data.states()).unwrap());
        }
    }

    #[test]
    fn random_restart_starts_have_orthonormal_rows() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let q = orthonormal_matrix(&mut rng, 3, 7);
        let g = &q * q.transpose();
        for i in 0..3 {
            for j in 0..3 {
                assert!((g[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn fit_stop_reads_as_before_and_round_trips() {
        assert_eq!(FitStop::Budget.to_string(), "the budget is used up");
        assert_eq!(FitStop::Converged.to_string(), "converged");
        assert_eq!(FitStop::LineSearchFailed.to_string(), "the line search failed twice in a row");
        let settled = FitStop::DirectionSettled { tol: 1e-3 };
        assert_eq!(settled.to_string(), "the direction of A settled (moved < 1e-3 over 3 line searches)");
        let json = serde_json::to_string(&settled).unwrap();
        assert_eq!(serde_json::from_str::<FitStop>(&json).unwrap(), settled);
    }

    #[test]
    fn principal_components_is_the_unfitted_start() {
        let data = rotation_data(120, 3);
        let pca = StateMap::principal_components(&data, 2).unwrap();
        assert!(pca.trace().is_none());
        assert_eq!((pca.n_features(), pca.n_components()), (5, 2));
        // The same as [I 0] on the full whitening, to rounding.
        let w = Whitening::fit(data.states(), KeepComponents::All).unwrap();
        let k = w.n_components();
        let a = Mat::from_fn(2, k, |i, j| if i == j { 1.0 } else { 0.0 });
        let full = StateMap::from_projection(Some(w), a, data.states()).unwrap();
        assert!(full.trace().is_none());
        let (z, y) = (pca.transform(data.states()).unwrap(), full.transform(data.states()).unwrap());
        assert!((0..z.nrows()).all(|i| (0..2).all(|j| (z[(i, j)] - y[(i, j)]).abs() < 1e-12)));
        assert!(matches!(
            StateMap::principal_components(&data, 6),
            Err(CoreError::InvalidComponents { n_components: 6, n_features: 5 })
        ));
        assert!(StateMap::principal_components(&data, 0).is_err());
    }

    #[test]
    fn from_projection_checks_its_parts() {
        let data = rotation_data(60, 2);
        let raw = StateMap::from_projection(None, Mat::from_fn(1, 4, |_, j| j as f64), data.states()).unwrap();
        assert_eq!((raw.n_features(), raw.n_components()), (4, 1));
        let z = raw.transform(data.states()).unwrap();
        assert!((0..z.nrows()).all(|i| (0.0..=1.0).contains(&z[(i, 0)])));
        let shape = StateMap::from_projection(None, Mat::zeros(2, 3), data.states());
        assert!(matches!(shape, Err(CoreError::MatrixShape { cols: 4, found_cols: 3, .. })));
        let zero = StateMap::from_projection(None, Mat::zeros(2, 4), data.states());
        assert!(matches!(zero, Err(CoreError::DegenerateMatrix { .. })));
        let nan = StateMap::from_projection(None, Mat::from_fn(2, 4, |_, _| f64::NAN), data.states());
        assert!(matches!(nan, Err(CoreError::DegenerateMatrix { .. })));
        let w = Whitening::fit(data.states(), KeepComponents::Count(3)).unwrap();
        let wide = StateMap::from_projection(Some(w), Mat::from_fn(2, 4, |i, j| (i + j) as f64), data.states());
        assert!(matches!(wide, Err(CoreError::MatrixShape { cols: 3, found_cols: 4, .. })));
    }

    #[test]
    fn transform_transitions_maps_both_state_matrices() {
        let data = rotation_data(80, 2);
        let map = fit(&data, &FitParams::new(2).max_evals(5)).unwrap();
        let mapped = map.transform_transitions(&data).unwrap();
        assert_eq!(mapped.states(), map.transform(data.states()).unwrap());
        assert_eq!(mapped.next_states(), map.transform(data.next_states()).unwrap());
        assert_eq!((mapped.actions(), mapped.rewards()), (data.actions(), data.rewards()));
        let narrow = rotation_data(80, 1);
        assert!(map.transform_transitions(&narrow).is_err());
    }

    #[test]
    fn a_fitted_whitening_keeps_the_components_asked_for() {
        let data = rotation_data(200, 3);
        let map = fit(&data, &FitParams::new(2).whitening(KeepComponents::Count(3)).max_evals(10)).unwrap();
        assert_eq!(map.whitening().unwrap().n_components(), 3);
        assert_eq!(map.projection().ncols(), 3);
        assert!(fit(&data, &FitParams::new(4).whitening(KeepComponents::Count(3))).is_err());
    }

    /// `f` applied to the parsed JSON of `map`, written back.
    fn corrupt(map: &StateMap, f: impl FnOnce(&mut serde_json::Value)) -> String {
        let mut v: serde_json::Value = serde_json::from_str(&map.to_json()).unwrap();
        f(&mut v);
        v.to_string()
    }

    #[test]
    fn loading_checks_that_the_parts_agree() {
        let data = rotation_data(80, 2);
        let map = fit(&data, &FitParams::new(2).max_evals(5)).unwrap();
        assert!(StateMap::from_json(&map.to_json()).is_ok());
        let pca = StateMap::principal_components(&data, 2).unwrap();
        assert!(StateMap::from_json(&pca.to_json()).unwrap().trace().is_none());
        let cases: Vec<(&str, String)> = vec![
            ("mean", corrupt(&map, |v| v["whitening"]["pca"]["mean"].as_array_mut().unwrap().push(1.0.into()))),
            (
                "variances",
                corrupt(&map, |v| v["whitening"]["pca"]["variances"].as_array_mut().unwrap().pop().map(drop).unwrap()),
            ),
            (
                "projection",
                corrupt(&map, |v| {
                    v["projection"]
                        .as_array_mut()
                        .unwrap()
                        .iter_mut()
                        .for_each(|r| r.as_array_mut().unwrap().push(1.0.into()))
                }),
            ),
            ("rows", corrupt(&map, |v| v["projection"].as_array_mut().unwrap().pop().map(drop).unwrap())),
            ("scaling", corrupt(&map, |v| v["scaling"]["min"].as_array_mut().unwrap().push(0.0.into()))),
            ("empty", corrupt(&map, |v| v["scaling"]["min"][0] = 1e9.into())),
            ("variance", corrupt(&map, |v| v["whitening"]["pca"]["variances"][0] = (-1.0).into())),
            ("nothing", corrupt(&map, |v| v["projection"] = serde_json::json!([]))),
        ];
        for (what, json) in cases {
            match StateMap::from_json(&json) {
                Err(CoreError::InvalidStateMap(msg)) => assert!(!msg.is_empty(), "{what}"),
                other => panic!("{what}: {other:?}"),
            }
        }
        // JSON of the wrong shape is a corrupted map too; text that is not JSON is a read error.
        assert!(matches!(StateMap::from_json("[1, 2]"), Err(CoreError::InvalidStateMap(_))));
        assert!(matches!(StateMap::from_json("{\"projection\": [[1"), Err(CoreError::Serde(_))));
    }

    /// A large, predictable rotation that says nothing about the reward (whitened components
    /// 0 and 1), a smaller noisy drift that decides it (component 2) and weak noise (3).
    fn distractor_data(n: usize) -> Transitions {
        let mut x = 0.0f64;
        let mut rows = Vec::with_capacity(n + 1);
        for i in 0..=n {
            let t = i as f64 * 0.3;
            let h = ((i * 7919) % 1000) as f64 / 1000.0 - 0.5;
            x = 0.9 * x + h;
            let noise = (((i * 104_729) % 997) as f64 / 997.0 - 0.5) * 0.5;
            rows.push([5.0 * t.cos(), 5.0 * t.sin(), x, noise]);
        }
        let s = Mat::from_fn(n, 4, |i, j| rows[i][j]);
        let s2 = Mat::from_fn(n, 4, |i, j| rows[i + 1][j]);
        let r = (0..n).map(|i| if rows[i][2] > 0.3 { -1.0 } else { 0.0 }).collect();
        Transitions::new(s, vec![0; n], r, s2, vec![false; n], 1).unwrap()
    }

    fn a_bits(m: &StateMap) -> Vec<u64> {
        let a = m.projection();
        (0..a.nrows()).flat_map(|i| (0..a.ncols()).map(move |j| a[(i, j)].to_bits())).collect()
    }

    #[test]
    fn reward_weight_zero_is_the_plain_fit() {
        let data = distractor_data(300);
        let plain = fit(&data, &FitParams::new(2).max_evals(25)).unwrap();
        let zero = fit(&data, &FitParams::new(2).max_evals(25).reward_weight(0.0)).unwrap();
        assert_eq!(a_bits(&plain), a_bits(&zero));
        let (p, z) = (plain.trace().unwrap(), zero.trace().unwrap());
        assert_eq!((&p.values, p.evaluations, p.starts.len()), (&z.values, z.evaluations, 1));
        assert_eq!((p.reward_error, z.reward_error), (None, None));
    }

    #[test]
    fn the_reward_led_start_runs_second_counts_its_lead_and_the_lower_objective_is_kept() {
        let data = distractor_data(300);
        let params = FitParams::new(1).max_evals(25).reward_weight(crate::DEFAULT_REWARD_WEIGHT);
        let map = fit(&data, &params).unwrap();
        let trace = map.trace().unwrap();
        assert_eq!(trace.starts.len(), 2);
        assert_eq!((&trace.starts[0].init, &trace.starts[1].init), (&FitStart::Identity, &FitStart::RewardLed));
        let best = trace.starts.iter().map(|s| s.final_value).fold(f64::INFINITY, f64::min);
        assert_eq!(trace.final_value, best);
        assert!(trace.reward_error.is_some_and(|e| e > 0.0 && e < 1.5), "{:?}", trace.reward_error);
        // The lead stage has a third of the budget (9 of 25) on top of the start's own 25; its
        // values are not among the trace's (they are of the heavier objective).
        let led = &trace.starts[1];
        assert!(led.evaluations > 25 && led.evaluations <= 25 + 9, "{led:?}");
        // Off: one start only, the same as the first start above.
        let first = fit(&data, &params.clone().reward_start(false)).unwrap();
        assert_eq!(
            first.trace().unwrap().starts,
            trace.starts[..1]
                .iter()
                .map(|s| FitStartSummary { seconds: first.trace().unwrap().starts[0].seconds, ..s.clone() })
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn reward_aware_fits_are_thread_independent_and_work_orthonormal() {
        let data = distractor_data(400);
        let params = FitParams::new(2).max_evals(20).reward_weight(crate::DEFAULT_REWARD_WEIGHT);
        let run = |threads: usize, p: &FitParams| {
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| fit(&data, p).unwrap())
        };
        assert_eq!(a_bits(&run(1, &params)), a_bits(&run(2, &params)));
        let ortho = params.clone().orthonormal(true);
        let (m1, m2) = (run(1, &ortho), run(2, &ortho));
        assert_eq!(a_bits(&m1), a_bits(&m2));
        let t = m1.trace().unwrap();
        assert!(t.final_value < t.initial_value && t.width.is_some() && t.reward_error.is_some());
        // A = w Q with orthonormal rows.
        let (a, w) = (m1.projection(), t.width.unwrap());
        for i in 0..2 {
            for j in 0..2 {
                let dot: f64 = (0..a.ncols()).map(|c| a[(i, c)] * a[(j, c)]).sum::<f64>() / (w * w);
                assert!((dot - f64::from(u8::from(i == j))).abs() < 1e-10, "{dot}");
            }
        }
    }
}
