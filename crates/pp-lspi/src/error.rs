//! The crate's error type.
use pp_linalg::LinalgError;
use thiserror::Error;

/// Everything that can be wrong with the bases, parameters, data and files handed to this
/// crate.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum LspiError {
    /// An error from the shared data types (for example invalid transitions).
    #[error(transparent)]
    Linalg(#[from] LinalgError),
    /// The RBF width is zero, negative, not finite, or so small or large that `sigma^2` is
    /// not a normal floating-point number.
    #[error(
        "RBF width sigma = {0} is invalid; it must be positive and finite with sigma^2 a normal number (about 1e-154 < sigma < 1e154; the paper's pendulum works with 0.05)"
    )]
    InvalidSigma(f64),
    /// The random-cover radius is zero, negative or not finite.
    #[error("cover radius {0} is invalid; it must be positive and finite (the paper uses 0.05 in the unit square)")]
    InvalidRadius(f64),
    /// A basis was asked for with no RBF centre.
    #[error(
        "an RBF basis needs at least one centre; give a non-empty list or a grid with at least one level per dimension"
    )]
    NoCentres,
    /// A centre has zero width.
    #[error("RBF centres must have at least one coordinate")]
    ZeroWidthCentres,
    /// Two centres have different widths.
    #[error(
        "RBF centre {index} has {found} coordinates but centre 0 has {expected}; all centres need the state's width"
    )]
    CentreWidth {
        /// Which centre.
        index: usize,
        /// Width of centre 0.
        expected: usize,
        /// Width of the offending centre.
        found: usize,
    },
    /// A centre has a NaN or infinite coordinate.
    #[error("RBF centre {index} has a non-finite coordinate; centres must be finite points")]
    NonFiniteCentre {
        /// Which centre.
        index: usize,
    },
    /// A grid dimension has no level.
    #[error("grid dimension {dim} has no level; give at least one centre coordinate per dimension")]
    EmptyLevels {
        /// Which dimension.
        dim: usize,
    },
    /// There are no points to cover, or they have no coordinate.
    #[error("the random cover needs at least one point with at least one coordinate")]
    NoPoints,
    /// A point to cover has a NaN or infinite coordinate.
    #[error("point {row} to cover has a non-finite coordinate; remove or repair it")]
    NonFinitePoint {
        /// Which point (row).
        row: usize,
    },
    /// A basis or a tabular state space was given zero actions or zero states.
    #[error("{0} must be at least 1")]
    ZeroCount(&'static str),
    /// A basis would have more features than a vector can hold.
    #[error(
        "a basis of {per_action} features per action and {n_actions} actions is too large to hold in memory; use fewer centres, states or actions"
    )]
    TooManyFeatures {
        /// Features per action block.
        per_action: usize,
        /// Number of actions.
        n_actions: usize,
    },
    /// The discount is outside `[0, 1)`.
    #[error("discount gamma = {0} is invalid; it must lie in [0, 1) (L&P use 0.9 on the chain, 0.95 on the pendulum)")]
    InvalidGamma(f64),
    /// The stopping threshold is not positive.
    #[error("stopping threshold epsilon = {0} is invalid; it must be positive and finite (default 1e-5)")]
    InvalidEpsilon(f64),
    /// The ridge is negative or not finite.
    #[error(
        "ridge delta = {0} is invalid; it must be finite and >= 0 (0 is plain LSTDQ; ~1e-2 stops wide RBF bases from cycling)"
    )]
    InvalidRidge(f64),
    /// Policy iteration was allowed no iteration.
    #[error("max_iterations must be at least 1 (L&P use 20)")]
    ZeroIterations,
    /// The basis expects states of another width than the data have.
    #[error(
        "the basis expects {basis}-dimensional states but the data have {data}; build the basis in the space the samples live in"
    )]
    StateWidth {
        /// Width the basis expects.
        basis: usize,
        /// Width of the data.
        data: usize,
    },
    /// The basis has another number of actions than the data.
    #[error(
        "the basis has {basis} action blocks but the data have {data} actions; build the basis with {data} actions"
    )]
    ActionCount {
        /// Actions of the basis.
        basis: usize,
        /// Actions of the data.
        data: usize,
    },
    /// A state handed to a basis or a policy has the wrong number of values.
    #[error(
        "the state has {found} values but the basis takes {expected}; give the state in the space the basis was built in (after the projection)"
    )]
    StateLength {
        /// Width the basis takes ([`Basis::state_dim`](crate::Basis::state_dim)).
        expected: usize,
        /// Length of the state given.
        found: usize,
    },
    /// A state handed to a basis or a policy has a NaN or infinite value.
    #[error("state value {index} is not finite; a state must be finite numbers")]
    NonFiniteState {
        /// Which value.
        index: usize,
    },
    /// An action id handed to a basis is not below its number of actions.
    #[error("action {action} is not valid: the basis has {n_actions} actions, ids 0..{n_actions}")]
    InvalidAction {
        /// The action given.
        action: usize,
        /// Number of actions of the basis.
        n_actions: usize,
    },
    /// A weight vector has the wrong length for its basis.
    #[error("expected {expected} weights (features per action x actions), found {found}")]
    WeightCount {
        /// Number of basis functions of the basis.
        expected: usize,
        /// Length given.
        found: usize,
    },
    /// A weight is NaN or infinite.
    #[error("weight {index} is not finite; weights must be finite numbers")]
    NonFiniteWeight {
        /// Which weight.
        index: usize,
    },
    /// A policy handed to LSTDQ chose an action that does not exist.
    #[error(
        "the policy chose action {action} at the next state of sample {row}, but there are only {n_actions} actions (ids 0..{n_actions})"
    )]
    PolicyAction {
        /// Sample whose next state was asked.
        row: usize,
        /// Action returned.
        action: usize,
        /// Number of actions.
        n_actions: usize,
    },
    /// Neither the LU solve nor the least-squares fallback gave a finite solution.
    #[error(
        "the LSTDQ system could not be solved ({0}); check the features for huge values or add a ridge (LspiParams::ridge)"
    )]
    SolveFailed(&'static str),
    /// A JSON text (a saved basis, policy or parameter set) is not valid JSON, does not have
    /// the expected fields, or describes an invalid value (the message says which).
    #[error("invalid JSON: {0}")]
    Json(String),
}

/// `Result` with [`LspiError`].
pub type Result<T> = std::result::Result<T, LspiError>;
