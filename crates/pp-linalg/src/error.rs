//! The crate's error type.
use thiserror::Error;

/// Everything that can be wrong with the data handed to this crate.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LinalgError {
    /// Two inputs that must have the same number of rows do not.
    #[error(
        "{what}: expected {expected} rows, found {found}; every sample needs a state, an action, a reward, a next state and a terminal flag"
    )]
    RowMismatch { what: &'static str, expected: usize, found: usize },
    /// Two inputs that must have the same width do not.
    #[error("{what}: expected {expected} columns, found {found}")]
    ColumnMismatch { what: &'static str, expected: usize, found: usize },
    /// A value is NaN or infinite.
    #[error("{what} contains a non-finite value ({value}) at row {row}, column {col}; remove or repair that sample")]
    NonFinite { what: &'static str, row: usize, col: usize, value: f64 },
    /// An action id is not below the number of actions.
    #[error(
        "action {action} at row {row} is not below the number of actions ({n_actions}); actions are ids 0..n_actions"
    )]
    ActionOutOfRange { row: usize, action: usize, n_actions: usize },
    /// There is no data, or no column, to work with.
    #[error("{0}: the input is empty")]
    Empty(&'static str),
    /// There is no variance left to whiten.
    #[error(
        "the data have no variance in any direction (all {n} samples are the same point); whitening needs at least two distinct samples"
    )]
    NoVariance { n: usize },
    /// Whitening/PCA was asked for more components than the data support.
    #[error(
        "asked for {asked} principal components but the data only span {rank} directions (of {dim}); ask for at most {rank}"
    )]
    RankTooLow { asked: usize, rank: usize, dim: usize },
    /// A matrix has a row that is (numerically) in the span of the rows before it.
    #[error("row {row} of the matrix is linearly dependent on the rows before it; Gram-Schmidt needs independent rows")]
    DependentRows { row: usize },
    /// A matrix that must be positive definite is (numerically) singular.
    #[error(
        "{what} is singular: its smallest eigenvalue {smallest:e} is negligible against its largest {largest:e}; some direction of the data has no variance (drop constant or duplicated columns, or collect more varied samples)"
    )]
    Singular { what: &'static str, smallest: f64, largest: f64 },
    /// An iterative decomposition did not converge.
    #[error("{0} did not converge (the input is finite; please report it with the data)")]
    NoConvergence(&'static str),
}

/// `Result` with [`LinalgError`].
pub type Result<T> = std::result::Result<T, LinalgError>;
