//! The heart of predictive projections (Sprague, IJCAI 2009): the objective, its gradient,
//! truncated soft-nearest-neighbour sums, a conjugate-gradient minimiser and the fit.
//!
//! * [`objective`]: `f(A) = (1/||A||_F^2) sum_i mu_i`, the expected squared error of
//!   predicting projected next states by soft nearest neighbours in the projected space;
//! * the pairwise sums behind it, internal to the crate and chosen by [`Method`]: exact,
//!   truncated to a probability mass, and fast (truncated with dense clusters summed on a grid);
//! * [`minimize`](mod@minimize): Rasmussen-style nonlinear conjugate gradients over a small [`Objective`] trait;
//! * [`stiefel`]: the same kind of minimiser over `A = w Q` with orthonormal rows `Q` and one
//!   width `w` (the paper's remedy for a rank-deficient `A`);
//! * the direction stopping rule the fit runs on top of both minimisers (internal);
//! * [`baseline`]: the closed-form linear baselines (TICA, the linear predictive projection);
//! * [`fit`](mod@fit): the fit's settings ([`FitParams`], one serialisable value), its driver
//!   (whitening, the planned starts, the minimisation) and its trace;
//! * [`state_map`]: the resulting [`StateMap`] with every way to build one.
//!
//! The data flow one way: `objective` and the minimisers know nothing of the fit; the fit
//! drives them; the state map is what the fit (or a closed-form baseline) returns.
//!
//! Every setting type ([`FitParams`], [`ObjectiveParams`], [`CgParams`], [`StiefelParams`],
//! [`WarmStart`]) serialises with serde and is checked when it is read back, so a saved
//! setting is valid or an error.

/// Serde for a settings type through its derived `#[serde(remote = "Self")]` code, with the
/// type's `check()` run on the way in: a deserialised value is a valid one.
macro_rules! checked_serde {
    ($t:ty) => {
        impl serde::Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
                <$t>::serialize(self, serializer)
            }
        }
        impl<'de> serde::Deserialize<'de> for $t {
            fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
                let value = <$t>::deserialize(deserializer)?;
                value.check().map_err(<D::Error as serde::de::Error>::custom)?;
                Ok(value)
            }
        }
    };
}
pub(crate) use checked_serde;

pub mod baseline;
pub mod error;
pub mod fit;
mod kernel;
pub mod minimize;
pub mod objective;
pub mod state_map;
pub mod stiefel;
mod stop;

pub use error::{CoreError, Result};
pub use fit::{
    ActionEchoTrace, DEFAULT_DIRECTION_TOL, DEFAULT_MAX_EVALS, DEFAULT_RESTARTS, DEFAULT_REWARD_START, DEFAULT_ROWS,
    DEFAULT_SEARCH, DEFAULT_WHITENING, FitParams, FitProgress, FitStart, FitStartSummary, FitStop, FitTrace, Init,
    PAPER_CONDITIONING, PAPER_ECHO_SHARE, PAPER_TOLERANCE, PaperVerdict, REWARD_LEAD_FACTOR, Rows, ScreenedStart,
    Search, SearchTrace, WarmStart, WarmStartTrace, fit, fit_rows, fit_view, fit_with_observer, fit_with_progress,
};
pub use minimize::{
    CgParams, Control, DEFAULT_CG_EVALS, DEFAULT_TOL, Length, Minimum, Objective, Progress, StopReason, minimize,
    minimize_with_observer,
};
pub use objective::{
    DEFAULT_MASS, DEFAULT_REWARD_WEIGHT, DEFAULT_TOLERANCE, Evaluation, FlatObjective, Method, ObjectiveParams,
    PpObjective,
};
pub use state_map::{AffineMap, StateMap};
pub use stiefel::{
    DEFAULT_MAX_LOG_STEP, DEFAULT_MAX_STEP, DEFAULT_STIEFEL_EVALS, StiefelMinimum, StiefelParams, StiefelProgress,
    minimize_stiefel, minimize_stiefel_with_observer,
};
