//! The heart of predictive projections (Sprague, IJCAI 2009): the objective, its gradient,
//! truncated soft-nearest-neighbour sums, a conjugate-gradient minimiser and the fit.
//!
//! * the objective ([`PpObjective`], [`ObjectiveParams`]): `f(A) = (1/||A||_F^2) sum_i mu_i`, the expected squared error of
//!   predicting projected next states by soft nearest neighbours in the projected space;
//! * the pairwise sums behind it, internal to the crate and chosen by [`Method`]: exact,
//!   truncated to a probability mass, and fast (truncated with dense clusters summed on a grid);
//! * [`minimize`]: the minimisers, Rasmussen-style nonlinear conjugate gradients over a small
//!   [`Objective`](minimize::Objective) trait and, in [`minimize::stiefel`], the same kind of
//!   minimiser over `A = w Q` with orthonormal rows `Q` and one width `w` (the paper's remedy
//!   for a rank-deficient `A`);
//! * [`baseline`]: the closed-form linear baselines (TICA, the linear predictive projection);
//! * the fit's settings ([`FitParams`], one serialisable value, checked into
//!   [`ValidFitParams`]) and its trace ([`FitTrace`]), low in the crate: the state map
//!   records the trace, and the fit returns a state map;
//! * the fit ([`fit`](fit()), [`fit_view`], [`fit_rows`]): whitening, one plan of the paper's
//!   fit, the screen, the judge and the starts, run by one executor;
//! * the resulting [`StateMap`] with every way to build one.
//!
//! The data flow one way: the objective and the minimisers know nothing of the fit; the fit
//! drives them; the state map is what the fit (or a closed-form baseline) returns.
//!
//! Every setting type ([`FitParams`], [`ObjectiveParams`], [`Search`], [`Judge`],
//! [`WarmStart`], the minimisers' [`CgParams`](minimize::CgParams) and
//! [`StiefelParams`](minimize::stiefel::StiefelParams)) serialises with serde and is checked
//! when it is read back, so a saved setting is valid or an error.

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
mod error;
mod fit;
mod kernel;
pub mod minimize;
mod objective;
mod params;
mod state_map;
mod trace;
mod vector;

pub use error::{CoreError, Result};
pub use fit::{fit, fit_rows, fit_view};
pub use objective::{Evaluation, FlatObjective, Method, ObjectiveParams, PpObjective};
pub use params::{FitParams, Init, InitKind, Judge, Rows, Search, ValidFitParams, Verdict, WarmStart};
pub use state_map::{AffineMap, StateMap};
pub use trace::{
    ActionEchoTrace, FitProgress, FitStart, FitStartSummary, FitStop, FitTrace, ScreenedStart, SearchTrace,
    WarmStartTrace,
};

/// An observer's answer, after each step it sees (a minimiser's line search, a fit's
/// evaluation): go on or stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Control {
    /// Go on.
    #[default]
    Continue,
    /// Stop now and return the best point so far.
    Stop,
}
