//! The fit's settings as one value: [`FitParams`], its parts ([`Init`], [`Rows`],
//! [`WarmStart`]) and their defaults. Every part serialises (serde) and is checked when read
//! back, so a saved setting is valid or an error, and a fitted map's trace records the
//! settings it was fitted with ([`FitTrace::params`](crate::FitTrace::params)).
use crate::error::{CoreError, Result};
use crate::objective::ObjectiveParams;
use faer::Mat;
use pp_linalg::{KeepComponents, PcaSolver};
use serde::{Deserialize, Serialize};

/// Default tolerance of the direction stopping rule ([`FitParams::direction_tol`]); how it
/// was chosen is measured in docs/performance.md, section "The fit's stopping rule".
pub const DEFAULT_DIRECTION_TOL: f64 = 1e-3;

/// How [`FitParams::new`] treats the rows of `A` ([`FitParams::rows`]): [`Rows::Orthonormal`],
/// which cannot lose a dimension, with [`DEFAULT_SEARCH`]. The paper's unconstrained fit is
/// [`FitParams::paper`]; docs/results.md measures both on every task.
pub const DEFAULT_ROWS: Rows = Rows::Orthonormal;

/// Whether [`FitParams::new`] searches over many starts before the fit ([`FitParams::search`]):
/// the paper's fit first, kept unless a screened start beats it clearly
/// ([`Search::paper_first`]), with the search's other settings at their defaults
/// ([`Search::default`]). Where the paper's fit finds the state it stands bit for bit; where it
/// collapses (CartPole, the velocity cart, the chaotic map: docs/results.md) the search's best
/// start is fitted instead.
pub const DEFAULT_SEARCH: Option<Search> = Some(Search { paper_first: true, ..PLAIN_SEARCH });

/// [`Search::default`]: 16 random starts screened for 20 evaluations on a 1000-sample
/// subsample, the best one fitted, without the paper's fit first.
const PLAIN_SEARCH: Search = Search { candidates: 16, samples: 1000, evals: 20, keep: 1, seed: 0, paper_first: false };

/// Default evaluation budget of a fit ([`FitParams::max_evals`]), for the library and `pp fit`.
pub const DEFAULT_MAX_EVALS: usize = 150;

/// Default number of random restarts after the first start ([`FitParams::restarts`]).
pub const DEFAULT_RESTARTS: usize = 0;

/// Whether a fit with the reward term on also runs the reward-led start
/// ([`FitParams::reward_start`]): `true`. From `[I 0]` alone a fit can stay at a predictable
/// but reward-irrelevant part of the observation (docs/extensions.md measures it).
pub const DEFAULT_REWARD_START: bool = true;

/// The whitening of [`FitParams::new`] ([`FitParams::whitening`]): every non-null principal
/// direction, as the paper does.
pub const DEFAULT_WHITENING: Option<KeepComponents> = Some(KeepComponents::All);

/// How many times heavier the reward term weighs in the lead stage of the reward-led start
/// ([`FitParams::reward_start`]) than in the fit: `10^4`, enough that the reward error
/// steers that stage wherever the data have any reward signal (at the default weight 100 the
/// term weighs `10^6` there, the state term `10` to `50`).
pub const REWARD_LEAD_FACTOR: f64 = 1e4;

/// How far above the best screened start's value the paper's answer may score and still be
/// kept by [`Search::paper_first`], when it has not collapsed ([`PAPER_CONDITIONING`]): its
/// row space judged with one width can score up to about twice the best start's and still be
/// the better state (the camera robot's, where LSPI earns more on it), while the
/// uncollapsed answers that missed the state scored 3.35 and more (docs/results.md).
pub const PAPER_TOLERANCE: f64 = 2.5;

/// The smallest ratio of the smallest to the largest singular value of the paper's `A` (on
/// the whitened coordinates) at which [`PAPER_TOLERANCE`] applies; a lower ratio counts as
/// collapsed, and then the paper's answer is kept only if it scores no higher than the best
/// screened start. The answers that held the state scored ratios of 0.017 and more (0.087
/// and more where the tolerance was needed), the collapsed ones 0.0098 and less.
pub const PAPER_CONDITIONING: f64 = 0.03;

/// The share of a direction's variance between the actions' means at or above which
/// [`Search::paper_first`] judges the paper's answer a second time without it (the
/// documented value of [`FitParams::action_echo`]; docs/algorithm.md).
pub const PAPER_ECHO_SHARE: f64 = 0.9;

/// The initial projection.
///
/// Serialised in snake case: `"identity"`, `"linear"`, `{"random": {"seed": 3}}`,
/// `{"given": [[...], ...]}` (the matrix row by row).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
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
    Given(#[serde(with = "pp_linalg::serde_mat")] Mat<f64>),
    /// The linear predictive projection of the (whitened) training data
    /// ([`baseline::linear_predictive_projection`](crate::baseline::linear_predictive_projection)):
    /// the directions a per-action linear model predicts best, unit rows.
    Linear,
}

/// What the fit does with the rows of `A` ([`FitParams::rows`]).
///
/// Serialised as `"free"`, `"gram_schmidt"` or `"orthonormal"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rows {
    /// Nothing: the paper's unconstrained fit (its rows may lose rank, paper §2).
    Free,
    /// The unconstrained fit, its rows orthonormalised afterwards (Gram-Schmidt; the paper's
    /// robot task). The state map is the fitted `A`'s row space in another basis.
    GramSchmidt,
    /// Orthonormal rows during the fit, with one learned width: minimise over `A = w Q`,
    /// `Q Q^T = I`, `w > 0` with [`minimize_stiefel`](crate::minimize_stiefel). It cannot lose
    /// a dimension. It starts from the initial `A`'s row space (orthonormalised) and the width
    /// `||A_0||_F / sqrt(d)`, the root-mean-square row norm of the initial `A` (1 for
    /// `[I 0]`, where the start is the plain fit's own). The direction stopping rule then
    /// watches the row space of `Q`, the width plays the part of the growing `||A||`, and the
    /// trace records the final width ([`FitTrace::width`](crate::FitTrace::width)). See
    /// docs/algorithm.md.
    Orthonormal,
}

impl Default for Rows {
    /// [`DEFAULT_ROWS`].
    fn default() -> Self {
        DEFAULT_ROWS
    }
}

/// Fit large data sets in two stages: first on a seeded random subsample, then on everything
/// from there (see [`FitParams::warm_start`]). Build with [`Default`] and the setters; read
/// back from JSON, missing fields take their defaults and the settings are checked.
///
/// ```
/// use pp_core::WarmStart;
/// let w: WarmStart = serde_json::from_str(r#"{"samples": 2000}"#).unwrap();
/// assert_eq!(w, WarmStart::default().samples(2000));
/// assert!(serde_json::from_str::<WarmStart>(r#"{"samples": 1}"#).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct WarmStart {
    #[serde(default = "defaults::warm_samples")]
    pub(super) samples: usize,
    #[serde(default = "defaults::warm_refine_evals")]
    pub(super) refine_evals: usize,
    #[serde(default)]
    pub(super) seed: u64,
}
crate::checked_serde!(WarmStart);

impl Default for WarmStart {
    fn default() -> Self {
        Self { samples: defaults::warm_samples(), refine_evals: defaults::warm_refine_evals(), seed: 0 }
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

/// A global search over starts before the fit ([`FitParams::search`]): screen many starts with
/// a short budget on a small seeded subsample, keep the best few by their objective there, and
/// fit those on all the data (one round of successive halving). The screened starts are the
/// one [`FitParams::init`] asks for, `[I 0]`, the linear predictive projection, TICA and
/// [`candidates`](Self::candidates) random starts with orthonormal rows. Build with
/// [`Default`] and the setters; read back from JSON, missing fields take their defaults and
/// the settings are checked.
///
/// ```
/// use pp_core::Search;
/// let s: Search = serde_json::from_str(r#"{"candidates": 8}"#).unwrap();
/// assert_eq!(s, Search::default().candidates(8));
/// assert!(serde_json::from_str::<Search>(r#"{"keep": 0}"#).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct Search {
    #[serde(default = "defaults::search_candidates")]
    pub(super) candidates: usize,
    #[serde(default = "defaults::search_samples")]
    pub(super) samples: usize,
    #[serde(default = "defaults::search_evals")]
    pub(super) evals: usize,
    #[serde(default = "defaults::search_keep")]
    pub(super) keep: usize,
    #[serde(default)]
    pub(super) seed: u64,
    #[serde(default)]
    pub(super) paper_first: bool,
}
crate::checked_serde!(Search);

impl Default for Search {
    fn default() -> Self {
        PLAIN_SEARCH
    }
}

impl Search {
    /// Random starts with orthonormal rows screened besides the closed-form ones (default 16).
    #[must_use]
    pub fn candidates(mut self, candidates: usize) -> Self {
        self.candidates = candidates;
        self
    }
    /// Size of the screening subsample, at least 2 (default 1000; data sets of at most
    /// twice this size are screened on all their samples).
    #[must_use]
    pub fn samples(mut self, samples: usize) -> Self {
        self.samples = samples;
        self
    }
    /// Evaluations of each screened start, at least 1 (default 20).
    #[must_use]
    pub fn evals(mut self, evals: usize) -> Self {
        self.evals = evals;
        self
    }
    /// Screened starts fitted on all the data, the lowest screened objectives first, at
    /// least 1 (default 1).
    #[must_use]
    pub fn keep(mut self, keep: usize) -> Self {
        self.keep = keep;
        self
    }
    /// Seed of the subsample and of the random starts (default 0).
    #[must_use]
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// Run the paper's fit (the same settings with [`Rows::Free`] and no search) first, and
    /// keep its answer unless a screened start beats it clearly (`false` in
    /// [`Search::default`], `true` in the fit's default search, [`DEFAULT_SEARCH`]; needs
    /// [`Rows::Orthonormal`]). The judge is the orthonormal fit's objective on the screen's
    /// subsample: the paper's row space (Gram-Schmidt of its `A`) at its best single width,
    /// against every screened start after its screen; an `A` that has not collapsed (its
    /// singular values within [`PAPER_CONDITIONING`] of each other) may score up to
    /// [`PAPER_TOLERANCE`] times the best ([`PaperVerdict::judge`](super::PaperVerdict::judge)).
    /// Where the paper's fit finds the state it stands, bit for bit, and the search costs one
    /// screen; where it collapses, its row space scores worse than the best screened start,
    /// which is fitted as usual. The trace's [`SearchTrace::paper`](super::SearchTrace::paper)
    /// records the verdict.
    #[must_use]
    pub fn paper_first(mut self, paper_first: bool) -> Self {
        self.paper_first = paper_first;
        self
    }

    /// Checks the settings.
    ///
    /// Errors: [`CoreError::InvalidParameter`] for a subsample of fewer than 2 samples, or
    /// zero evaluations or kept starts.
    pub fn check(&self) -> Result<()> {
        let bad = |name, value: usize, expected| {
            Err(CoreError::InvalidParameter { name, value: value.to_string(), expected })
        };
        if self.samples < 2 {
            return bad("search.samples", self.samples, "at least 2");
        }
        if self.evals == 0 {
            return bad("search.evals", self.evals, "at least 1");
        }
        if self.keep == 0 {
            return bad("search.keep", self.keep, "at least 1");
        }
        Ok(())
    }
    /// The number of screened starts at most: the first, `[I 0]`, the linear and TICA
    /// projections, and the random ones.
    pub(super) fn screened(&self) -> usize {
        4 + self.candidates
    }
}

/// The defaults of the serialised forms (the same as the setters').
mod defaults {
    use super::*;
    pub(super) fn warm_samples() -> usize {
        5000
    }
    pub(super) fn warm_refine_evals() -> usize {
        5
    }
    pub(super) fn max_evals() -> usize {
        DEFAULT_MAX_EVALS
    }
    pub(super) fn direction_tol() -> Option<f64> {
        Some(DEFAULT_DIRECTION_TOL)
    }
    pub(super) fn whitening() -> Option<KeepComponents> {
        DEFAULT_WHITENING
    }
    pub(super) fn warm_start() -> Option<WarmStart> {
        Some(WarmStart::default())
    }
    pub(super) fn restarts() -> usize {
        DEFAULT_RESTARTS
    }
    pub(super) fn reward_start() -> bool {
        DEFAULT_REWARD_START
    }
    pub(super) fn search() -> Option<Search> {
        DEFAULT_SEARCH
    }
    pub(super) fn search_candidates() -> usize {
        PLAIN_SEARCH.candidates
    }
    pub(super) fn search_samples() -> usize {
        PLAIN_SEARCH.samples
    }
    pub(super) fn search_evals() -> usize {
        PLAIN_SEARCH.evals
    }
    pub(super) fn search_keep() -> usize {
        PLAIN_SEARCH.keep
    }
}

/// The settings of [`fit`](crate::fit()), as one value. Build with [`FitParams::new`] and the
/// consuming setters; the fit checks them ([`FitParams::check`]) before any work.
///
/// It serialises (the `pp` command, the Python package and a fitted map's trace use that
/// form); reading it back fills in the default of every field but `n_components`, rejects
/// unknown fields and checks the settings:
///
/// ```
/// use pp_core::{FitParams, Rows};
/// let p = FitParams::from_json(r#"{"n_components": 2, "rows": "orthonormal", "restarts": 4}"#).unwrap();
/// assert_eq!(p, FitParams::new(2).rows(Rows::Orthonormal).restarts(4));
/// assert_eq!(FitParams::from_json(&p.to_json()).unwrap(), p);
/// assert!(FitParams::from_json(r#"{"n_components": 2, "max_evals": 0}"#).is_err());
/// assert!(FitParams::from_json(r#"{"n_components": 2, "orthonormal": true}"#).is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct FitParams {
    pub(super) n_components: usize,
    #[serde(default)]
    pub(super) init: Init,
    #[serde(default)]
    pub(super) objective: ObjectiveParams,
    #[serde(default = "defaults::max_evals")]
    pub(super) max_evals: usize,
    #[serde(default = "defaults::direction_tol")]
    pub(super) direction_tol: Option<f64>,
    #[serde(default)]
    pub(super) rows: Rows,
    #[serde(default = "defaults::whitening")]
    pub(super) whitening: Option<KeepComponents>,
    #[serde(default)]
    pub(super) whitening_solver: PcaSolver,
    #[serde(default = "defaults::warm_start")]
    pub(super) warm_start: Option<WarmStart>,
    #[serde(default = "defaults::restarts")]
    pub(super) restarts: usize,
    #[serde(default = "defaults::reward_start")]
    pub(super) reward_start: bool,
    #[serde(default = "defaults::search")]
    pub(super) search: Option<Search>,
    #[serde(default)]
    pub(super) action_echo: Option<f64>,
    #[serde(default)]
    pub(super) seed: u64,
}

impl Serialize for FitParams {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        FitParams::serialize(self, serializer)
    }
}

/// Read as [`FitParams::new`] and its setters would build it: without a `search` field, rows
/// other than orthonormal have no search ([`FitParams::rows`]); then checked.
impl<'de> Deserialize<'de> for FitParams {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        use serde::de::Error;
        let value = serde_json::Value::deserialize(deserializer)?;
        let search_given = value.get("search").is_some();
        let mut params = FitParams::deserialize(value).map_err(D::Error::custom)?;
        if !search_given && params.rows != Rows::Orthonormal {
            params.search = None;
        }
        params.check().map_err(D::Error::custom)?;
        Ok(params)
    }
}

impl FitParams {
    /// A fit to `n_components` dimensions (`d`) with every other setting at its default
    /// (stated on each setter): whitening, orthonormal rows ([`DEFAULT_ROWS`]) and the paper's
    /// fit first, kept unless a search over starts beats it clearly ([`DEFAULT_SEARCH`]). It
    /// finds the state where the paper's fit collapses and returns the paper's answer, bit for
    /// bit, where that holds (docs/results.md); [`paper`](Self::paper) is the paper's fit alone.
    pub fn new(n_components: usize) -> Self {
        Self {
            n_components,
            init: Init::Identity,
            objective: ObjectiveParams::default(),
            max_evals: DEFAULT_MAX_EVALS,
            direction_tol: Some(DEFAULT_DIRECTION_TOL),
            rows: DEFAULT_ROWS,
            whitening: DEFAULT_WHITENING,
            whitening_solver: PcaSolver::Auto,
            warm_start: Some(WarmStart::default()),
            restarts: DEFAULT_RESTARTS,
            reward_start: DEFAULT_REWARD_START,
            search: DEFAULT_SEARCH,
            action_echo: None,
            seed: 0,
        }
    }
    /// The paper's fit (Sprague 2009, §2) to `n_components` dimensions, whatever the
    /// defaults of [`new`](Self::new) become: whitening, one start from `[I 0]`, free rows, no
    /// search and no restarts, the paper's objective (no reward term), with the library's
    /// budget, stopping rule and warm start.
    ///
    /// ```
    /// use pp_core::{FitParams, Init, Rows};
    /// let p = FitParams::paper(2);
    /// assert_eq!(p, FitParams::new(2).init(Init::Identity).rows(Rows::Free).restarts(0).search(None));
    /// ```
    pub fn paper(n_components: usize) -> Self {
        Self::new(n_components)
            .init(Init::Identity)
            .rows(Rows::Free)
            .restarts(0)
            .search(None)
            .reward_weight(0.0)
            .action_echo(None)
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
    /// the data ([`Transitions::rewards`](pp_linalg::Transitions::rewards)), `nu_i` the
    /// expected squared error of predicting sample `i`'s reward from its soft neighbours
    /// (docs/extensions.md). Turn it on with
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
    /// What the fit does with the rows of `A` (default [`DEFAULT_ROWS`], [`Rows::Orthonormal`]:
    /// orthonormal during the fit): leave them free, the paper's unconstrained fit
    /// ([`Rows::Free`]), or orthonormalise them after it ([`Rows::GramSchmidt`]).
    ///
    /// With the default search ([`DEFAULT_SEARCH`], the paper's fit first) the fitted `A` is
    /// the paper's, with free rows, wherever the judge keeps it; `.search(None)` fits with
    /// orthonormal rows always. That search judges by the orthonormal objective, so rows
    /// other than orthonormal turn it off when it is still the default (a search set before
    /// or after this call stays):
    ///
    /// ```
    /// use pp_core::{FitParams, Rows, Search};
    /// assert_eq!(FitParams::new(2).rows(Rows::Free), FitParams::paper(2));
    /// assert_eq!(FitParams::new(2).rows(Rows::GramSchmidt), FitParams::paper(2).rows(Rows::GramSchmidt));
    /// let searched = FitParams::new(2).rows(Rows::Free).search(Search::default());
    /// assert_eq!(searched, FitParams::paper(2).search(Search::default()));
    /// ```
    #[must_use]
    pub fn rows(mut self, rows: Rows) -> Self {
        self.rows = rows;
        if rows != Rows::Orthonormal && self.search == DEFAULT_SEARCH {
            self.search = None;
        }
        self
    }
    /// The PCA whitening of the states before the fit (default [`DEFAULT_WHITENING`], every
    /// non-null direction, as the paper does): `Some(KeepComponents::Count(25))` is the
    /// paper's PCA to 25 dimensions on the robot's images, `None` fits on the raw states.
    /// Takes a [`KeepComponents`] or an `Option` of one.
    #[must_use]
    pub fn whitening(mut self, whitening: impl Into<Option<KeepComponents>>) -> Self {
        self.whitening = whitening.into();
        self
    }
    /// How the whitening finds its principal directions (default [`PcaSolver::Auto`]: the
    /// exact eigendecomposition, except for [`KeepComponents::Count`]`(k)` on states at least
    /// 2048 wide with `k + 10 <= D / 4`, such as camera frames, where the seeded randomized
    /// range finder finds the `k` leading directions in a fraction of the time and memory;
    /// [`PcaSolver::resolve`] states the rule). Every narrower fit is exact, with the same bits
    /// as before this setting existed. [`PcaSolver::Randomized`] asks for the randomized
    /// solver whatever the width (it needs [`KeepComponents::Count`]; the fit reports
    /// [`LinalgError::RandomizedNeedsCount`](pp_linalg::LinalgError::RandomizedNeedsCount)
    /// otherwise), [`PcaSolver::Exact`] for the exact one.
    ///
    /// ```
    /// use pp_core::FitParams;
    /// use pp_linalg::{KeepComponents, PcaSolver};
    /// // 30 components of 2 x 40 x 60 grey frames by the randomized solver (Auto's choice):
    /// let p = FitParams::new(4).whitening(KeepComponents::Count(30));
    /// assert_eq!(p.whitening_solver_for(4800), PcaSolver::randomized(0));
    /// assert_eq!(p.clone().whitening_solver(PcaSolver::Exact).whitening_solver_for(4800), PcaSolver::Exact);
    /// ```
    #[must_use]
    pub fn whitening_solver(mut self, solver: PcaSolver) -> Self {
        self.whitening_solver = solver;
        self
    }
    /// The solver the whitening runs on states `n_features` wide ([`PcaSolver::resolve`] of
    /// [`whitening_solver`](Self::whitening_solver)); [`PcaSolver::Exact`] without whitening.
    pub fn whitening_solver_for(&self, n_features: usize) -> PcaSolver {
        self.whitening.map_or(PcaSolver::Exact, |keep| self.whitening_solver.resolve(keep, n_features))
    }
    /// After the start [`init`](Self::init) asks for, fit again from `restarts` random starts
    /// with orthonormal rows (seeded by [`seed`](Self::seed)) and keep the fit with the lowest
    /// final objective; the trace lists every start's outcome
    /// ([`FitTrace::starts`](crate::FitTrace::starts)). Default [`DEFAULT_RESTARTS`]; each
    /// restart costs about as much as the first fit.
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
    /// own objective with the usual budget. It runs after the first start and before any
    /// random restart ([`FitStart::RewardLed`](crate::FitStart::RewardLed) in the trace; its
    /// `evaluations` include the lead stage's, its values and `final_value` are the fit's own
    /// objective).
    #[must_use]
    pub fn reward_start(mut self, reward_start: bool) -> Self {
        self.reward_start = reward_start;
        self
    }
    /// Search over many starts before the fit (default [`DEFAULT_SEARCH`]): screen them on a
    /// subsample and fit the best on all the data in place of the single start of
    /// [`init`](Self::init) (see [`Search`]). The reward-led start and the restarts still run
    /// after it.
    #[must_use]
    pub fn search(mut self, search: impl Into<Option<Search>>) -> Self {
        self.search = search.into();
        self
    }
    /// Leave out the directions of the (whitened) states that the action alone sets (default
    /// `None`: keep every direction). With `Some(share)`, each direction of the next states
    /// whose variance lies at least `share` between the actions' means (the generalised
    /// eigenvectors of the between-action covariance against the next states' covariance;
    /// at most one fewer than the actions) is left out before the fit, and `A`'s rows are
    /// confined to the rest. The multi-action objective predicts such a direction perfectly
    /// without looking at the state (its value is the same for every sample of an action),
    /// so a fit with orthonormal rows spends rows on it: Gymnasium's Pendulum-v1 frames draw
    /// the last torque as an arrow. It is also how `pp_envs::tasks::VelocityCart`'s velocity is made,
    /// so there it leaves the velocity out (docs/algorithm.md, "Directions the action alone
    /// sets"). `share` must be in `(0, 1]`; [`FitTrace::action_echo`](super::FitTrace::action_echo)
    /// records every share.
    #[must_use]
    pub fn action_echo(mut self, share: impl Into<Option<f64>>) -> Self {
        self.action_echo = share.into();
        self
    }
    /// Seed of the random restarts (default 0). [`Init::Random`] has a seed of its own.
    #[must_use]
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// The output dimension `d`.
    pub fn n_components(&self) -> usize {
        self.n_components
    }
    /// The settings as JSON (the form [`from_json`](Self::from_json) reads).
    ///
    /// # Panics
    ///
    /// Never: every part serialises (a failure would be a bug in the derived serialisation).
    #[track_caller]
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("fit settings always serialise")
    }
    /// Reads settings written by [`to_json`](Self::to_json), or any JSON object with
    /// `n_components` and some of the other fields (the rest take their defaults).
    ///
    /// Errors: [`CoreError::Serde`] for text that is not such an object (an unknown field, a
    /// value of the wrong type) or settings that fail [`check`](Self::check) (the message
    /// says which).
    pub fn from_json(s: &str) -> Result<Self> {
        serde_json::from_str(s).map_err(|e| CoreError::Serde(format!("fit settings: {e}")))
    }
    /// Checks every setting that does not depend on the data (the fit also checks `d`
    /// against the state width).
    ///
    /// Errors: `d = 0`, invalid objective settings
    /// ([`ObjectiveParams::check`]), a zero budget ([`CoreError::InvalidBudget`]), a direction
    /// tolerance that is not finite and positive, an invalid warm start or search, or the
    /// randomized whitening solver without a count of components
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
        if let Some(s) = &self.search {
            s.check()?;
            if s.paper_first && self.rows != Rows::Orthonormal {
                return Err(CoreError::InvalidParameter {
                    name: "search.paper_first",
                    value: "true".into(),
                    expected: "rows = orthonormal (the paper's fit is judged by the orthonormal objective)",
                });
            }
        }
        if let Some(share) = self.action_echo
            && !(share > 0.0 && share <= 1.0)
        {
            return Err(CoreError::InvalidParameter {
                name: "action_echo",
                value: share.to_string(),
                expected: "in (0, 1] (the share of a direction's variance between the actions' means at which it is \
                           left out; 0.9 leaves out Pendulum-v1's torque arrow), or None to keep every direction",
            });
        }
        if let PcaSolver::Randomized { .. } = self.whitening_solver
            && !matches!(self.whitening, Some(KeepComponents::Count(_)))
        {
            return Err(CoreError::InvalidParameter {
                name: "whitening_solver",
                value: "randomized".into(),
                expected: "whitening to a count of components (the randomized solver finds the k leading \
                           directions; use \"auto\" or \"exact\" with every direction or a variance fraction)",
            });
        }
        Ok(())
    }
    /// Checks `d` against the width the fit works on.
    pub(super) fn check_width(&self, width: usize) -> Result<()> {
        if self.n_components == 0 || self.n_components > width {
            return Err(CoreError::InvalidComponents { n_components: self.n_components, n_features: width });
        }
        Ok(())
    }
    /// The evaluation budget of one start (both stages of a warm start).
    pub(super) fn start_budget(&self) -> usize {
        self.max_evals + self.warm_start.map_or(0, |w| w.refine_evals)
    }
}
