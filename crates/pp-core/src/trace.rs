//! What a fit did: [`FitTrace`] (with one [`FitStartSummary`] per start), why it stopped
//! ([`FitStop`]) and the progress its observer sees ([`FitProgress`]).
use crate::minimize::StopReason;
use crate::params::{FitParams, InitKind, Verdict};
use serde::{Deserialize, Serialize};
use std::fmt;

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
    /// The caller's observer stopped the fit ([`fit_view`](crate::fit_view)); later stages and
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
    /// TICA's projection ([`StateMap::tica`](crate::StateMap::tica)), a screened start of the
    /// search ([`FitParams::search`]).
    Tica,
    /// Random start number `index` (from 1) with orthonormal rows, screened by the search
    /// ([`Search::candidates`](crate::Search::candidates)).
    Candidate {
        /// Which candidate.
        index: usize,
    },
    /// Random restart number `index` (from 1), from random orthonormal rows
    /// ([`FitParams::restarts`]; read also from the `orthonormal: {restart}` of earlier
    /// versions).
    #[serde(alias = "orthonormal")]
    Restart {
        /// Which restart.
        #[serde(alias = "restart")]
        index: usize,
    },
    /// The reward-led start ([`FitParams::reward_start`]): from the first start's matrix, a
    /// lead stage with the reward term `10^4` times heavier, then the fit's objective.
    RewardLed,
    /// A start made as an [`Init`](crate::Init) makes it: the one [`FitParams::init`] asks
    /// for, or `[I 0]` and the linear predictive projection screened by the search.
    /// Serialised as its [`InitKind`] alone (`"identity"`, `{"random": {"seed": 3}}`,
    /// `"given"`, `"linear"`), as before this variant existed.
    #[serde(untagged)]
    Init(InitKind),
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
    /// The objective after each accepted line search, starting with the initial value.
    pub values: Vec<f64>,
    /// Objective evaluations used.
    pub evaluations: usize,
    /// `f` at the initial `A` (on the subsample, with a warm start).
    pub initial_value: f64,
    /// `f` at the returned `A` on all the data (before any orthonormalisation).
    pub final_value: f64,
    /// Wall-clock seconds of the minimisation (every start together, the search and the
    /// judged paper's fit included).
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
    /// The learned width `w` of an orthonormal fit ([`Rows::Orthonormal`](crate::Rows::Orthonormal)), where the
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
    /// The search's screen, when the fit ran one ([`FitParams::search`]); the starts it kept
    /// are the first of [`starts`](Self::starts).
    #[serde(default)]
    pub search: Option<SearchTrace>,
    /// With [`FitParams::action_echo`]: the directions of the next states the action alone
    /// set, and which of them the fit left out.
    #[serde(default)]
    pub action_echo: Option<ActionEchoTrace>,
    /// The settings the map was fitted with, every default resolved
    /// ([`ValidFitParams::params`](crate::ValidFitParams::params), the judge included;
    /// `None` in maps saved before the trace recorded them).
    #[serde(default)]
    pub params: Option<FitParams>,
}

/// What [`FitParams::action_echo`] found: for each direction of the (whitened) next states,
/// the share of its variance that lies between the actions' means (1: the action alone sets
/// it; 0: the action does not move its mean).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ActionEchoTrace {
    /// The share at or above which a direction was left out (the setting).
    pub share: f64,
    /// The shares of the directions left out, largest first (empty: none reached `share`).
    pub dropped: Vec<f64>,
    /// The largest share among the directions kept.
    pub largest_kept: f64,
}

/// What the search's screen did ([`FitParams::search`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SearchTrace {
    /// Samples the starts were screened on.
    pub samples: usize,
    /// Every screened start in the order screened.
    pub screened: Vec<ScreenedStart>,
    /// Wall-clock seconds of the screen.
    pub seconds: f64,
    /// With a judge ([`Search::judge`](crate::Search::judge)): the paper's fit judged
    /// against the screened starts.
    #[serde(default)]
    pub paper: Option<Verdict>,
    /// Where `paper` rejected an uncollapsed paper's answer and some directions of the next
    /// states are set by the action alone (a share of at least the judge's
    /// [`echo_share`](crate::Judge::echo_share)): those directions.
    #[serde(default)]
    pub echo: Option<ActionEchoTrace>,
    /// Then the search run again on the coordinates without [`echo`](Self::echo)'s
    /// directions, its `paper` the second verdict: if it keeps the paper's answer, that
    /// answer is returned whole; otherwise this search's answer (and
    /// [`FitTrace::action_echo`] names the directions its `A` leaves out).
    #[serde(default)]
    pub without_echo: Option<Box<SearchTrace>>,
}

/// One screened start of the search.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ScreenedStart {
    /// Where it began.
    pub init: FitStart,
    /// Evaluations it used on the subsample.
    pub evaluations: usize,
    /// The objective on the subsample at its end (the ranking).
    pub value: f64,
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

/// Progress reported to [`fit_view`](crate::fit_view)'s and [`fit_rows`](crate::fit_rows)'s observer after each evaluation of the
/// objective.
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
