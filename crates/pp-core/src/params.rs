//! The fit's settings as one value: [`FitParams`], its parts ([`Init`], [`Rows`],
//! [`WarmStart`]) and their defaults. Every part serialises (serde) and is checked when read
//! back, so a saved setting is valid or an error, and a fitted map's trace records the
//! settings it was fitted with ([`FitTrace::params`](crate::FitTrace::params)).
use crate::error::{CoreError, Result};
use crate::minimize::stiefel::{DEFAULT_STIEFEL_EVALS, StiefelParams};
use crate::minimize::{CgParams, DEFAULT_CG_EVALS, Length};
use crate::objective::ObjectiveParams;
use faer::Mat;
use pp_linalg::{KeepComponents, PcaSolver};
use serde::{Deserialize, Serialize};

/// How the default search judges the paper's fit, which runs first ([`Search::judge`]): the
/// orthonormal fit's objective on the screen's subsample at the paper's row space
/// (Gram-Schmidt of its `A`) and its best single width, against the best screened start. One
/// serialisable value, recorded in every fitted map's settings
/// ([`FitTrace::params`](crate::FitTrace::params)); docs/results.md measures the thresholds.
///
/// ```
/// use pp_core::Judge;
/// let j: Judge = serde_json::from_str(r#"{"tolerance": 3.0}"#).unwrap();
/// assert_eq!(j, Judge { tolerance: 3.0, ..Judge::default() });
/// assert!(serde_json::from_str::<Judge>(r#"{"tolerance": 0.5}"#).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields, default)]
pub struct Judge {
    /// How many times the best screened value the paper's answer may score and still be kept
    /// when it has not collapsed (default 2.5; at least 1).
    pub tolerance: f64,
    /// The smallest ratio of the smallest to the largest singular value of the paper's `A`
    /// (whitened coordinates) at which [`tolerance`](Self::tolerance) applies; below it the
    /// answer counts as collapsed and is kept only if it scores no higher than the best
    /// screened start (default 0.03; in `[0, 1]`).
    pub min_conditioning: f64,
    /// Where an uncollapsed answer is rejected: the share of a direction's variance between
    /// the actions' means at or above which the search runs again without that direction and
    /// judges the paper's answer there (default `Some(0.9)`; `None` judges once; in `(0, 1]`).
    pub echo_share: Option<f64>,
    /// The golden-section search for the paper's row space's best width runs over `ln w`
    /// this far either side of its own width (default 4; positive).
    pub width_span: f64,
    /// ... to within this (on `ln w`; default 0.02; positive).
    pub width_tol: f64,
}
crate::checked_serde!(Judge);

impl Default for Judge {
    fn default() -> Self {
        Self { tolerance: 2.5, min_conditioning: 0.03, echo_share: Some(0.9), width_span: 4.0, width_tol: 0.02 }
    }
}

impl Judge {
    /// The verdict on the paper's answer scoring `value` against the best screened start's
    /// `best_screened`, its `A` conditioned `conditioning`: kept if no higher, or, when
    /// `conditioning` is at least [`min_conditioning`](Self::min_conditioning), no higher
    /// than [`tolerance`](Self::tolerance) times it.
    ///
    /// ```
    /// let v = pp_core::Judge::default().verdict(2.0, 1.0, 0.5);
    /// assert!(v.kept);
    /// assert!(!pp_core::Judge::default().verdict(2.0, 1.0, 0.01).kept);
    /// ```
    pub fn verdict(&self, value: f64, best_screened: f64, conditioning: f64) -> Verdict {
        let tolerance = if self.uncollapsed(conditioning) { self.tolerance } else { 1.0 };
        Verdict { value, best_screened, conditioning, kept: value <= tolerance * best_screened }
    }
    /// Whether an `A` of this conditioning counts as not collapsed.
    pub(crate) fn uncollapsed(&self, conditioning: f64) -> bool {
        conditioning >= self.min_conditioning
    }
    /// Checks the settings.
    ///
    /// Errors: [`CoreError::InvalidParameter`] naming the field out of its range.
    pub fn check(&self) -> Result<()> {
        let bad =
            |name, value: f64, expected| Err(CoreError::InvalidParameter { name, value: value.to_string(), expected });
        if !(self.tolerance.is_finite() && self.tolerance >= 1.0) {
            return bad("search.judge.tolerance", self.tolerance, "finite and at least 1");
        }
        if !(0.0..=1.0).contains(&self.min_conditioning) {
            return bad("search.judge.min_conditioning", self.min_conditioning, "in [0, 1]");
        }
        if let Some(share) = self.echo_share
            && !(share > 0.0 && share <= 1.0)
        {
            return bad("search.judge.echo_share", share, "in (0, 1], or None to judge once");
        }
        if !(self.width_span.is_finite() && self.width_span > 0.0) {
            return bad("search.judge.width_span", self.width_span, "finite and positive");
        }
        if !(self.width_tol.is_finite() && self.width_tol > 0.0) {
            return bad("search.judge.width_tol", self.width_tol, "finite and positive");
        }
        Ok(())
    }
}

/// The paper's fit judged by the search ([`Judge::verdict`](Judge::verdict)).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Verdict {
    /// The orthonormal objective on the screen's subsample at the paper's row space and its
    /// best single width (infinite when its `A` lost a direction).
    pub value: f64,
    /// The lowest value of the screened starts.
    pub best_screened: f64,
    /// The ratio of the smallest to the largest singular value of the paper's `A` (on the
    /// whitened coordinates; 0 when it lost a direction).
    #[serde(default)]
    pub conditioning: f64,
    /// Whether the paper's answer was kept: `value <= best_screened`, or, when
    /// `conditioning` is at least the judge's `min_conditioning`, `value <= tolerance *
    /// best_screened` ([`Judge::verdict`](Judge::verdict)).
    pub kept: bool,
}

/// One line: the two values, their ratio, the conditioning and the outcome.
///
/// ```
/// let v = pp_core::Judge::default().verdict(3.0, 2.0, 0.1);
/// assert_eq!(
///     v.to_string(),
///     "its row space scores 3.000000 against the best screened 2.000000 (1.50x; its A's smallest/largest \
///      singular value 0.1000): its answer is kept"
/// );
/// ```
impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "its row space scores {:.6} against the best screened {:.6} ({:.2}x; its A's smallest/largest singular \
             value {:.4}): {}",
            self.value,
            self.best_screened,
            self.value / self.best_screened,
            self.conditioning,
            if self.kept { "its answer is kept" } else { "the search's answer is fitted" }
        )
    }
}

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

impl Init {
    /// Which start this is, without its matrix: what a fit's trace records
    /// ([`FitStart::Init`](crate::FitStart::Init)).
    ///
    /// ```
    /// use pp_core::{Init, InitKind};
    /// assert_eq!(Init::Random { seed: 3 }.kind(), InitKind::Random { seed: 3 });
    /// assert_eq!(Init::Given(faer::Mat::zeros(1, 2)).kind(), InitKind::Given);
    /// ```
    pub fn kind(&self) -> InitKind {
        match self {
            Init::Identity => InitKind::Identity,
            Init::Random { seed } => InitKind::Random { seed: *seed },
            Init::Given(_) => InitKind::Given,
            Init::Linear => InitKind::Linear,
        }
    }
}

/// An [`Init`] without its matrix ([`Init::kind`]): a fit's trace records it for a start
/// made as an [`Init`] makes it ([`FitStart::Init`](crate::FitStart::Init)).
///
/// Serialised as [`Init`] is, with `"given"` for a given matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitKind {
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
    /// `Q Q^T = I`, `w > 0` with [`minimize_stiefel`](crate::minimize::stiefel::minimize_stiefel). It cannot lose
    /// a dimension. It starts from the initial `A`'s row space (orthonormalised) and the width
    /// `||A_0||_F / sqrt(d)`, the root-mean-square row norm of the initial `A` (1 for
    /// `[I 0]`, where the start is the plain fit's own). The direction stopping rule then
    /// watches the row space of `Q`, the width plays the part of the growing `||A||`, and the
    /// trace records the final width ([`FitTrace::width`](crate::FitTrace::width)). See
    /// docs/algorithm.md.
    Orthonormal,
}

impl Default for Rows {
    /// [`FitParams::DEFAULT_ROWS`].
    fn default() -> Self {
        FitParams::DEFAULT_ROWS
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
/// [`candidates`](Self::candidates) random starts with orthonormal rows. With a
/// [`judge`](Self::judge) the paper's fit runs first and is kept unless a screened start beats
/// it clearly. Build with [`Default`] and the setters; read back from JSON, missing fields
/// take their defaults and the settings are checked.
///
/// ```
/// use pp_core::{Judge, Search};
/// let s: Search = serde_json::from_str(r#"{"candidates": 8}"#).unwrap();
/// assert_eq!(s, Search::default().candidates(8));
/// let plain: Search = serde_json::from_str(r#"{"judge": null}"#).unwrap();
/// assert_eq!(plain, Search::default().judge(None));
/// // The form of earlier versions: `paper_first` for the judge.
/// let judged: Search = serde_json::from_str(r#"{"paper_first": true}"#).unwrap();
/// assert_eq!(judged, Search::default().judge(Judge::default()));
/// assert!(serde_json::from_str::<Search>(r#"{"keep": 0}"#).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SearchForm")]
pub struct Search {
    pub(crate) candidates: usize,
    pub(crate) samples: usize,
    pub(crate) evals: usize,
    pub(crate) keep: usize,
    pub(crate) seed: u64,
    /// `None`: not set, resolved by [`FitParams::check`] (the default judge with orthonormal
    /// rows, none with other rows).
    #[serde(skip_serializing_if = "Option::is_none", serialize_with = "set_option::serialize")]
    pub(crate) judge: Option<Option<Judge>>,
}

/// [`Search`] as read: its fields, and `paper_first` for the judge in the form of earlier
/// versions (`true`: the default judge, `false`: none).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SearchForm {
    #[serde(default = "defaults::search_candidates")]
    candidates: usize,
    #[serde(default = "defaults::search_samples")]
    samples: usize,
    #[serde(default = "defaults::search_evals")]
    evals: usize,
    #[serde(default = "defaults::search_keep")]
    keep: usize,
    #[serde(default)]
    seed: u64,
    #[serde(default, deserialize_with = "set_option::deserialize")]
    judge: Option<Option<Judge>>,
    #[serde(default)]
    paper_first: Option<bool>,
}

impl TryFrom<SearchForm> for Search {
    type Error = CoreError;
    fn try_from(f: SearchForm) -> Result<Self> {
        let judge = match (f.judge, f.paper_first) {
            (Some(_), Some(_)) => {
                return Err(CoreError::InvalidParameter {
                    name: "search.paper_first",
                    value: "given with search.judge".into(),
                    expected: "one of the two (judge replaces paper_first)",
                });
            }
            (judge, None) => judge,
            (None, Some(first)) => Some(first.then(Judge::default)),
        };
        let s =
            Self { candidates: f.candidates, samples: f.samples, evals: f.evals, keep: f.keep, seed: f.seed, judge };
        s.check()?;
        Ok(s)
    }
}

/// Serde for a setting that may be left unset (`Option<Option<T>>`): a missing field is
/// unset (`None`), `null` is `Some(None)`, a value `Some(Some(v))`.
mod set_option {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    pub(super) fn serialize<T: Serialize, S: Serializer>(v: &Option<Option<T>>, s: S) -> Result<S::Ok, S::Error> {
        // Unset fields are skipped before this is called.
        v.as_ref().and_then(Option::as_ref).serialize(s)
    }
    pub(super) fn deserialize<'de, T: Deserialize<'de>, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Option<Option<T>>, D::Error> {
        Option::<T>::deserialize(d).map(Some)
    }
}

impl Default for Search {
    /// 16 random starts screened for 20 evaluations on a 1000-sample subsample, the best one
    /// fitted; the judge not set ([`judge`](Self::judge)).
    fn default() -> Self {
        Self {
            candidates: defaults::search_candidates(),
            samples: defaults::search_samples(),
            evals: defaults::search_evals(),
            keep: defaults::search_keep(),
            seed: 0,
            judge: None,
        }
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
    /// Run the paper's fit (the same settings with [`Rows::Free`], its first and reward-led
    /// starts) first, and keep its answer unless a screened start beats it clearly, as
    /// `judge` decides ([`Judge`]; `None`: no paper's fit, the search's best start is fitted).
    /// Not set, the fit's check resolves it: [`Judge::default`] with [`Rows::Orthonormal`],
    /// none with other rows (a judge needs orthonormal rows). Where the paper's fit finds the
    /// state it stands, bit for bit, and the search costs one screen; where it collapses, its
    /// row space scores worse than the best screened start, which is fitted as usual. The
    /// trace's [`SearchTrace::paper`](crate::SearchTrace::paper) records the verdict.
    #[must_use]
    pub fn judge(mut self, judge: impl Into<Option<Judge>>) -> Self {
        self.judge = Some(judge.into());
        self
    }

    /// Checks the settings.
    ///
    /// Errors: [`CoreError::InvalidParameter`] for a subsample of fewer than 2 samples, zero
    /// evaluations or kept starts, or a judge out of range ([`Judge::check`]).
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
        if let Some(Some(judge)) = &self.judge {
            judge.check()?;
        }
        Ok(())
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
        FitParams::DEFAULT_MAX_EVALS
    }
    pub(super) fn direction_tol() -> Option<f64> {
        Some(FitParams::DEFAULT_DIRECTION_TOL)
    }
    pub(super) fn whitening() -> Option<KeepComponents> {
        FitParams::DEFAULT_WHITENING
    }
    pub(super) fn warm_start() -> Option<WarmStart> {
        Some(WarmStart::default())
    }
    pub(super) fn reward_start() -> bool {
        true
    }
    pub(super) fn search_candidates() -> usize {
        16
    }
    pub(super) fn search_samples() -> usize {
        1000
    }
    pub(super) fn search_evals() -> usize {
        20
    }
    pub(super) fn search_keep() -> usize {
        1
    }
}

/// The settings of [`fit`](crate::fit()), as one value. Build with [`FitParams::new`] and the
/// consuming setters, each of which sets one thing; the fit checks them
/// ([`FitParams::check`], which resolves the defaults that depend on other settings) before
/// any work.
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
    pub(crate) n_components: usize,
    #[serde(default)]
    pub(crate) init: Init,
    #[serde(default)]
    pub(crate) objective: ObjectiveParams,
    #[serde(default = "defaults::max_evals")]
    pub(crate) max_evals: usize,
    #[serde(default = "defaults::direction_tol")]
    pub(crate) direction_tol: Option<f64>,
    #[serde(default)]
    pub(crate) rows: Rows,
    #[serde(default = "defaults::whitening")]
    pub(crate) whitening: Option<KeepComponents>,
    #[serde(default)]
    pub(crate) whitening_solver: PcaSolver,
    #[serde(default = "defaults::warm_start")]
    pub(crate) warm_start: Option<WarmStart>,
    #[serde(default)]
    pub(crate) restarts: usize,
    #[serde(default = "defaults::reward_start")]
    pub(crate) reward_start: bool,
    /// `None`: not set, resolved by [`FitParams::check`] (a search with orthonormal rows,
    /// none with other rows).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        serialize_with = "set_option::serialize",
        deserialize_with = "set_option::deserialize"
    )]
    pub(crate) search: Option<Option<Search>>,
    #[serde(default)]
    pub(crate) action_echo: Option<f64>,
    #[serde(default)]
    pub(crate) seed: u64,
    #[serde(default)]
    pub(crate) cg: CgParams,
    #[serde(default)]
    pub(crate) stiefel: StiefelParams,
}
crate::checked_serde!(FitParams);

/// [`FitParams`] after [`FitParams::check`]: valid, and with every default that depends on
/// another setting resolved (the search and its judge, which follow the rows). What a fitted
/// map records ([`FitTrace::params`](crate::FitTrace::params)).
///
/// ```
/// use pp_core::{FitParams, Judge, Rows, Search};
/// let valid = FitParams::new(2).check().unwrap();
/// assert_eq!(valid.search(), Some(Search::default().judge(Judge::default())));
/// // Other rows have no search unless one is set; a judge needs orthonormal rows.
/// assert_eq!(FitParams::new(2).rows(Rows::Free).check().unwrap().search(), None);
/// assert!(FitParams::new(2).rows(Rows::Free).search(Search::default().judge(Judge::default())).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ValidFitParams(FitParams);

impl ValidFitParams {
    /// The settings, every default resolved (they check to themselves).
    pub fn params(&self) -> &FitParams {
        &self.0
    }
    /// The resolved settings, owned.
    pub fn into_params(self) -> FitParams {
        self.0
    }
    /// The search, resolved (`None`: no search).
    pub fn search(&self) -> Option<Search> {
        self.0.search.flatten()
    }
    /// The search's judge, resolved (`None`: the paper's fit does not run first).
    pub fn judge(&self) -> Option<Judge> {
        self.search().and_then(|s| s.judge.flatten())
    }
}

impl std::ops::Deref for ValidFitParams {
    type Target = FitParams;
    fn deref(&self) -> &FitParams {
        &self.0
    }
}

impl FitParams {
    /// Default tolerance of the direction stopping rule ([`direction_tol`](Self::direction_tol);
    /// docs/performance.md, section "The fit's stopping rule", measures the choice).
    pub const DEFAULT_DIRECTION_TOL: f64 = 1e-3;
    /// The rows of [`new`](Self::new) ([`rows`](Self::rows)): [`Rows::Orthonormal`], which
    /// cannot lose a dimension. The paper's unconstrained fit is [`paper`](Self::paper).
    pub const DEFAULT_ROWS: Rows = Rows::Orthonormal;
    /// The evaluation budget of each start ([`max_evals`](Self::max_evals)), for the library
    /// and `pp fit`.
    pub const DEFAULT_MAX_EVALS: usize = 150;
    /// The whitening of [`new`](Self::new) ([`whitening`](Self::whitening)): every non-null
    /// principal direction, as the paper does.
    pub const DEFAULT_WHITENING: Option<KeepComponents> = Some(KeepComponents::All);
    /// How many times heavier the reward term weighs in the lead stage of the reward-led start
    /// ([`reward_start`](Self::reward_start)) than in the fit: enough that the reward error
    /// steers that stage wherever the data have any reward signal.
    pub const REWARD_LEAD_FACTOR: f64 = 1e4;

    /// A fit to `n_components` dimensions (`d`) with every other setting at its default
    /// (stated on each setter): whitening, orthonormal rows ([`FitParams::DEFAULT_ROWS`]) and the paper's
    /// fit first, kept unless a search over starts beats it clearly (the search left unset,
    /// which [`check`](Self::check) resolves to [`Search::default`] judged by
    /// [`Judge::default`]). [`paper`](Self::paper) is the paper's fit alone.
    pub fn new(n_components: usize) -> Self {
        Self {
            n_components,
            init: Init::Identity,
            objective: ObjectiveParams::default(),
            max_evals: FitParams::DEFAULT_MAX_EVALS,
            direction_tol: Some(FitParams::DEFAULT_DIRECTION_TOL),
            rows: FitParams::DEFAULT_ROWS,
            whitening: FitParams::DEFAULT_WHITENING,
            whitening_solver: PcaSolver::Auto,
            warm_start: Some(WarmStart::default()),
            restarts: 0,
            reward_start: true,
            search: None,
            action_echo: None,
            seed: 0,
            cg: CgParams::default(),
            stiefel: StiefelParams::default(),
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
    /// [`DEFAULT_REWARD_WEIGHT`](crate::ObjectiveParams::DEFAULT_REWARD_WEIGHT). This sets the objective's
    /// [`ObjectiveParams::reward_weight`] (a later [`objective`](Self::objective) call
    /// replaces it).
    #[must_use]
    pub fn reward_weight(mut self, reward_weight: f64) -> Self {
        self.objective = self.objective.reward_weight(reward_weight);
        self
    }
    /// The budget of objective evaluations of each start, at least 1 (default
    /// [`FitParams::DEFAULT_MAX_EVALS`]).
    #[must_use]
    pub fn max_evals(mut self, max_evals: usize) -> Self {
        self.max_evals = max_evals;
        self
    }
    /// Stop once the direction `A / ||A||_F` moves by less than `tol` (Frobenius) over three
    /// line searches in a row (default `Some(`[`FitParams::DEFAULT_DIRECTION_TOL`]`)`); `None` runs to the
    /// budget or to convergence of the value. The objective keeps falling as `A` grows
    /// (sharper neighbourhoods) long after the direction, which is all the state map uses
    /// after scaling, has settled (docs/algorithm.md, section "Stopping the fit").
    #[must_use]
    pub fn direction_tol(mut self, direction_tol: Option<f64>) -> Self {
        self.direction_tol = direction_tol;
        self
    }
    /// What the fit does with the rows of `A` (default [`FitParams::DEFAULT_ROWS`], [`Rows::Orthonormal`]:
    /// orthonormal during the fit): leave them free, the paper's unconstrained fit
    /// ([`Rows::Free`]), or orthonormalise them after it ([`Rows::GramSchmidt`]).
    ///
    /// With the default search (the paper's fit first, judged) the fitted `A` is the paper's,
    /// with free rows, wherever the judge keeps it; `.search(None)` fits with orthonormal rows
    /// always. The judge scores by the orthonormal objective, so with other rows an unset
    /// search resolves to none ([`check`](Self::check)); the order of the setters does not
    /// matter:
    ///
    /// ```
    /// use pp_core::{FitParams, Rows, Search};
    /// let valid = |p: FitParams| p.check().unwrap();
    /// assert_eq!(valid(FitParams::new(2).rows(Rows::Free)), valid(FitParams::paper(2)));
    /// let searched = FitParams::new(2).rows(Rows::Free).search(Search::default());
    /// assert_eq!(searched, FitParams::new(2).search(Search::default()).rows(Rows::Free));
    /// assert_eq!(valid(FitParams::new(2).rows(Rows::Free).rows(Rows::Orthonormal)), valid(FitParams::new(2)));
    /// ```
    #[must_use]
    pub fn rows(mut self, rows: Rows) -> Self {
        self.rows = rows;
        self
    }
    /// The PCA whitening of the states before the fit (default [`FitParams::DEFAULT_WHITENING`], every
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
    /// ([`FitTrace::starts`](crate::FitTrace::starts)). Default 0; each restart costs about as
    /// much as the first fit. They run once, after every other start: with the paper's fit
    /// first and kept ([`Search::judge`]) with free rows beside its starts, otherwise with the
    /// fit's rows beside the search's.
    #[must_use]
    pub fn restarts(mut self, restarts: usize) -> Self {
        self.restarts = restarts;
        self
    }
    /// With the reward term on ([`reward_weight`](Self::reward_weight) > 0), fit a second time
    /// by the reward-led start and keep the lower (reward-aware) objective (default
    /// `true`; ignored with the term off). The reward-led start
    /// begins where the first start does ([`init`](Self::init)) with a lead stage of a third
    /// of the budget ([`max_evals`](Self::max_evals), rounded up; on the warm start's
    /// subsample when there is one) in which the reward term weighs
    /// [`REWARD_LEAD_FACTOR`](Self::REWARD_LEAD_FACTOR) times more, so that the fit first moves to directions that predict the reward; then,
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
    /// Search over many starts before the fit (not set by default: [`check`](Self::check)
    /// resolves it to [`Search::default`] with orthonormal rows, none with other rows):
    /// screen them on a subsample and fit the best on all the data in place of the single
    /// start of [`init`](Self::init) (see [`Search`]); `None` turns it off. The reward-led
    /// start and the restarts still run after it.
    #[must_use]
    pub fn search(mut self, search: impl Into<Option<Search>>) -> Self {
        self.search = Some(search.into());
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
    /// sets"). `share` must be in `(0, 1]`; [`FitTrace::action_echo`](crate::FitTrace::action_echo)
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
    /// The conjugate-gradient minimiser's settings, which every stage with free or
    /// Gram-Schmidt rows runs with (default [`CgParams::default`]; the paper's fit that the
    /// judge runs first is one). Its budget is the fit's ([`max_evals`](Self::max_evals), the
    /// search's and the warm start's evaluations), so its
    /// [`length`](CgParams::length) stays at the default ([`check`](Self::check) says so).
    #[must_use]
    pub fn cg(mut self, cg: CgParams) -> Self {
        self.cg = cg;
        self
    }
    /// The Riemannian minimiser's settings, which every stage with orthonormal rows runs with
    /// (default [`StiefelParams::default`]). Its budget is the fit's, as for
    /// [`cg`](Self::cg), so its [`length`](StiefelParams::length) stays at the default.
    #[must_use]
    pub fn stiefel(mut self, stiefel: StiefelParams) -> Self {
        self.stiefel = stiefel;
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
    /// ([`CoreError::InvalidParameter`]), invalid minimiser settings ([`CgParams::check`],
    /// [`StiefelParams::check`]) or a minimiser's length set (the fit sets the budgets), or a
    /// judge with rows other than orthonormal.
    ///
    /// On success, the settings with every default resolved ([`ValidFitParams`]): an unset
    /// search is [`Search::default`] with orthonormal rows and none with other rows; an unset
    /// judge is [`Judge::default`] with orthonormal rows and none with other rows.
    pub fn check(&self) -> Result<ValidFitParams> {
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
        self.cg.check()?;
        self.stiefel.check()?;
        let own_budget =
            "the default: the fit sets each stage's budget (max_evals, the search's and the warm start's evals)";
        if self.cg != self.cg.clone().length(Length::Evaluations(DEFAULT_CG_EVALS)) {
            return Err(CoreError::InvalidParameter { name: "cg.length", value: "set".into(), expected: own_budget });
        }
        if self.stiefel != self.stiefel.clone().length(Length::Evaluations(DEFAULT_STIEFEL_EVALS)) {
            return Err(CoreError::InvalidParameter {
                name: "stiefel.length",
                value: "set".into(),
                expected: own_budget,
            });
        }
        let orthonormal = self.rows == Rows::Orthonormal;
        let search = match self.search {
            None => orthonormal.then(Search::default),
            Some(search) => search,
        };
        let search = match search {
            Some(s) => {
                s.check()?;
                let judge = s.judge.unwrap_or(orthonormal.then(Judge::default));
                if judge.is_some() && !orthonormal {
                    return Err(CoreError::InvalidParameter {
                        name: "search.judge",
                        value: "set".into(),
                        expected: "rows = orthonormal (the paper's fit is judged by the orthonormal objective)",
                    });
                }
                Some(Search { judge: Some(judge), ..s })
            }
            None => None,
        };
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
        Ok(ValidFitParams(Self { search: Some(search), ..self.clone() }))
    }
    /// Checks `d` against the width the fit works on.
    pub(crate) fn check_width(&self, width: usize) -> Result<()> {
        if self.n_components == 0 || self.n_components > width {
            return Err(CoreError::InvalidComponents { n_components: self.n_components, n_features: width });
        }
        Ok(())
    }
}
