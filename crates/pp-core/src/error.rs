//! The crate's error type.
use pp_linalg::LinalgError;
use thiserror::Error;

/// Everything that can be wrong with a fit's or an objective's input.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum CoreError {
    /// The data themselves are malformed (shapes, NaN, action ids, rank).
    #[error(transparent)]
    Linalg(#[from] LinalgError),
    /// An action partition has a single sample: it has no neighbour to predict from.
    #[error(
        "action {action} has only {n} sample; every action that occurs needs at least 2 samples (collect more data or drop that action)"
    )]
    PartitionTooSmall {
        /// The action id.
        action: usize,
        /// Its number of samples.
        n: usize,
    },
    /// The number of components `d` is zero or larger than the state width `D`.
    #[error("n_components d = {n_components} must be between 1 and the state width D = {n_features}")]
    InvalidComponents {
        /// The requested output width `d`.
        n_components: usize,
        /// The state width `D` it must not exceed (after whitening, when whitening is on).
        n_features: usize,
    },
    /// The projection matrix has the wrong shape.
    #[error("projection matrix is {found_rows} x {found_cols}, expected {rows} x {cols} (d x D)")]
    MatrixShape {
        /// The rows expected (`d`).
        rows: usize,
        /// The columns expected (`D`, or `k` after whitening).
        cols: usize,
        /// The rows found.
        found_rows: usize,
        /// The columns found.
        found_cols: usize,
    },
    /// The projection matrix is zero or not finite.
    #[error("projection matrix must be finite and non-zero (its Frobenius norm is {norm})")]
    DegenerateMatrix {
        /// Its Frobenius norm.
        norm: f64,
    },
    /// The truncation mass is outside (0, 1].
    #[error("mass must be in (0, 1] (1 is the exact objective), got {0}")]
    InvalidMass(f64),
    /// The fast kernel's tolerance is not a positive fraction.
    #[error("tolerance must be in (0, 0.1] (the fast kernel's relative gradient error; 1e-4 is the default), got {0}")]
    InvalidTolerance(f64),
    /// The evaluation budget is zero.
    #[error("the evaluation budget must be at least 1, got {0}")]
    InvalidBudget(usize),
    /// A parameter is outside the values it can take.
    #[error("{name} = {value} is invalid: it must be {expected}")]
    InvalidParameter {
        /// The parameter (the setter's name).
        name: &'static str,
        /// The value given.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
    /// One action has too few samples for the linear predictive projection's least squares.
    #[error(
        "action {action} has {n_samples} samples, too few for a linear least squares over {n_features} (whitened) directions; collect at least {n_features} + 2 samples of that action, whiten to fewer components, or drop it"
    )]
    SingularRegression {
        /// The action.
        action: usize,
        /// Its samples.
        n_samples: usize,
        /// The whitened state width.
        n_features: usize,
    },
    /// The reward term is on but every reward is the same: there is nothing to predict.
    #[error(
        "the reward term is on (reward_weight > 0) but every reward equals {value}: there is nothing to predict; give rewards that vary or set reward_weight to 0"
    )]
    ConstantRewards {
        /// The one reward value.
        value: f64,
    },
    /// [`FitParams::action_echo`](crate::FitParams::action_echo) left out so many directions
    /// that fewer than `d` remain.
    #[error(
        "action_echo = {share} left out {dropped} of the {width} (whitened) directions as set by the action alone, leaving {remaining}, fewer than n_components d = {n_components}; lower d, whiten to more components, or raise action_echo"
    )]
    ActionEchoTooWide {
        /// The setting.
        share: f64,
        /// The directions left out.
        dropped: usize,
        /// The width before.
        width: usize,
        /// The width after.
        remaining: usize,
        /// The requested `d`.
        n_components: usize,
    },
    /// The serialised state map is not JSON (or ends early).
    #[error("state map: {0}")]
    Serde(String),
    /// A serialised state map reads as JSON but is not a valid map: a part is missing or of the
    /// wrong type, fails its own checks, or disagrees with another part (a corrupted or
    /// hand-edited file); the message says what is wrong.
    #[error("state map: {0}; the file is corrupted, fit the map again")]
    InvalidStateMap(String),
}

/// `Result` with [`CoreError`].
pub type Result<T> = std::result::Result<T, CoreError>;
