//! The crate's error type.
use thiserror::Error;

/// Everything that can be wrong with the data handed to this crate.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum LinalgError {
    /// Two inputs that must have the same number of rows do not.
    #[error(
        "{what}: expected {expected} rows, found {found}; every sample needs a state, an action, a reward, a next state and a terminal flag"
    )]
    RowMismatch {
        /// Which input.
        what: &'static str,
        /// The rows it must have.
        expected: usize,
        /// The rows it has.
        found: usize,
    },
    /// Two inputs that must have the same width do not.
    #[error("{what}: expected {expected} columns, found {found}")]
    ColumnMismatch {
        /// Which input.
        what: &'static str,
        /// The columns it must have.
        expected: usize,
        /// The columns it has.
        found: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what} contains a non-finite value ({value}) at row {row}, column {col}; remove or repair that sample")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// The row of the value.
        row: usize,
        /// Its column.
        col: usize,
        /// The value.
        value: f64,
    },
    /// An action id is not below the number of actions.
    #[error(
        "action {action} at row {row} is not below the number of actions ({n_actions}); actions are ids 0..n_actions"
    )]
    ActionOutOfRange {
        /// The sample.
        row: usize,
        /// Its action id.
        action: usize,
        /// The number of actions.
        n_actions: usize,
    },
    /// There is no data, or no column, to work with.
    #[error("{0}: the input is empty")]
    Empty(&'static str),
    /// There is no variance left to whiten.
    #[error(
        "the data have no variance in any direction (all {n} samples are the same point); whitening needs at least two distinct samples"
    )]
    NoVariance {
        /// The number of samples.
        n: usize,
    },
    /// Whitening/PCA was asked for more components than the data support.
    #[error(
        "asked for {asked} principal components but the data only span {rank} directions (of {dim}); ask for at most {rank}"
    )]
    RankTooLow {
        /// The components asked for.
        asked: usize,
        /// The directions the data span.
        rank: usize,
        /// The data width.
        dim: usize,
    },
    /// A variance fraction to keep is not in (0, 1].
    #[error("the variance fraction to keep must be in (0, 1], got {0}")]
    InvalidVarianceFraction(f64),
    /// A matrix has a row that is (numerically) in the span of the rows before it.
    #[error("row {row} of the matrix is linearly dependent on the rows before it; Gram-Schmidt needs independent rows")]
    DependentRows {
        /// The dependent row.
        row: usize,
    },
    /// A matrix that must be positive definite is (numerically) singular.
    #[error(
        "{what} is singular: its smallest eigenvalue {smallest:e} is negligible against its largest {largest:e}; some direction of the data has no variance (drop constant or duplicated columns, or collect more varied samples)"
    )]
    Singular {
        /// Which matrix.
        what: &'static str,
        /// Its smallest eigenvalue.
        smallest: f64,
        /// Its largest eigenvalue.
        largest: f64,
    },
    /// An iterative decomposition did not converge.
    #[error("{0} did not converge (the input is finite; please report it with the data)")]
    NoConvergence(&'static str),
    /// Two parts of a deserialised value disagree in size (for example a PCA mean one entry
    /// longer than its components are wide).
    #[error("{what}: found {found}, expected {expected} ({rule}); the parts of a saved value must agree")]
    ShapeMismatch {
        /// The size that disagrees, e.g. `"PCA mean length"`.
        what: &'static str,
        /// The size found.
        found: usize,
        /// The size the other parts require.
        expected: usize,
        /// Which part requires it, e.g. `"one entry per column of the components"`.
        rule: &'static str,
    },
    /// A number in a deserialised value is outside what it can be (NaN, infinite, a variance
    /// that is not positive).
    #[error("{what}{at} is {value}; it must be {expected}")]
    InvalidValue {
        /// The part that holds the number, e.g. `"PCA variances"`.
        what: &'static str,
        /// Where in it: `"[2]"` in a vector, `"[1, 0]"` in a matrix, empty for a single number.
        at: String,
        /// The number.
        value: f64,
        /// What it must be, e.g. `"positive and finite"`.
        expected: &'static str,
    },
    /// A deserialised unit-box scaling has a coordinate whose minimum exceeds its maximum.
    #[error(
        "unit-box coordinate {coordinate} has the range [{min}, {max}], which is empty; the minimum must not exceed the maximum"
    )]
    EmptyRange {
        /// The coordinate, from 0.
        coordinate: usize,
        /// Its minimum.
        min: f64,
        /// Its maximum.
        max: f64,
    },
    /// A data matrix to fit has no rows or no columns.
    #[error(
        "{what} is {rows} x {cols}, which holds no values; PCA needs at least two samples (rows) of at least one feature (column)"
    )]
    EmptyData {
        /// Which input.
        what: &'static str,
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
    },
    /// A flat buffer does not hold the `rows * cols` values it is said to.
    #[error(
        "{what}: a buffer of {len} values cannot be {rows} x {cols}, which needs {expected}; pass the number of samples and the values per sample (e.g. pixels per frame) that the buffer holds"
    )]
    BufferLength {
        /// Which input.
        what: &'static str,
        /// The buffer's length.
        len: usize,
        /// The rows it was said to have.
        rows: usize,
        /// The columns it was said to have.
        cols: usize,
        /// `rows * cols` (saturating).
        expected: usize,
    },
    /// The randomized PCA solver was asked for something other than a number of components.
    #[error(
        "the randomized PCA solver computes a fixed number of components and cannot keep {keep}; pass KeepComponents::Count(k) (explained_variance_ratio() then says how much of the variance the k components keep), or use PcaSolver::Exact or PcaSolver::Auto, which decompose the full covariance"
    )]
    RandomizedNeedsCount {
        /// What was asked for, e.g. `"KeepComponents::All"`.
        keep: &'static str,
    },
}

/// `Result` with [`LinalgError`].
pub type Result<T> = std::result::Result<T, LinalgError>;
