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
//! * [`baseline`]: the closed-form linear baselines (TICA, the linear predictive projection);
//! * [`fit`](mod@fit): whitening, the initial `A`, the minimisation and the resulting [`StateMap`].
pub mod baseline;
pub mod error;
pub mod fit;
mod kernel;
pub mod minimize;
pub mod objective;
pub mod stiefel;

pub use error::{CoreError, Result};
pub use fit::{
    AffineMap, DEFAULT_DIRECTION_TOL, DEFAULT_MAX_EVALS, DEFAULT_ORTHONORMAL, DEFAULT_RESTARTS, DEFAULT_REWARD_START,
    FitParams, FitProgress, FitStart, FitStartSummary, FitStop, FitTrace, Init, REWARD_LEAD_FACTOR, StateMap,
    WarmStart, WarmStartTrace, fit, fit_view, fit_with_observer, fit_with_progress,
};
pub use minimize::{
    CgParams, Control, Length, Minimum, Objective, Progress, StopReason, minimize, minimize_with_observer,
};
pub use objective::{
    DEFAULT_MASS, DEFAULT_REWARD_WEIGHT, DEFAULT_TOLERANCE, Evaluation, FlatObjective, Method, ObjectiveParams,
    PpObjective,
};
pub use stiefel::{
    DEFAULT_MAX_LOG_STEP, DEFAULT_MAX_STEP, DEFAULT_STIEFEL_EVALS, StiefelMinimum, StiefelParams, StiefelProgress,
    minimize_stiefel, minimize_stiefel_with_observer,
};
