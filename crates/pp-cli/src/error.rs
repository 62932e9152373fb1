//! The errors of the `pp` command. Each one renders as a single line that names the file or
//! flag it concerns, followed by what is wrong with it.
use pp_core::CoreError;
use pp_linalg::LinalgError;
use thiserror::Error;

/// What is wrong with one input or output file (the file's name is added by [`CliError::File`]).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum FileError {
    /// The file could not be opened, read or written.
    #[error("cannot {action} the file: {source}")]
    Io {
        /// `"read"` or `"write"`.
        action: &'static str,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The extension is neither `.csv` nor `.npy`.
    #[error("unsupported file extension {found:?}; use .csv (comma-separated, no header) or .npy")]
    Extension {
        /// The extension found (empty when there is none).
        found: String,
    },
    /// The `.npy` header or data could not be decoded.
    #[error("not a valid .npy file: {0}")]
    Npy(String),
    /// The `.npy` element type is not a real number or integer type we can read.
    #[error("unsupported .npy dtype {0}; use a float (f8, f4) or integer array")]
    Dtype(String),
    /// The array has a shape we cannot interpret for this input.
    #[error("has shape {found:?}; expected {expected}")]
    Shape {
        /// The shape stored in the file.
        found: Vec<u64>,
        /// What this input must look like.
        expected: &'static str,
    },
    /// There is no value in the file at all.
    #[error("contains no data")]
    Empty,
    /// A CSV line has a different number of fields than the first line.
    #[error(
        "line {line} has {found} fields but line {first_line} has {expected}; every row needs the same number of columns"
    )]
    Ragged {
        /// 1-based line number of the offending line.
        line: usize,
        /// Its number of fields.
        found: usize,
        /// 1-based line number of the first data line.
        first_line: usize,
        /// The number of fields of the first data line.
        expected: usize,
    },
    /// A CSV field is not a number.
    #[error("{at}: cannot parse {text:?} as a number (CSV files are comma-separated numbers with no header row)")]
    Parse {
        /// Where, e.g. `line 4, column 2`.
        at: String,
        /// The field's text.
        text: String,
    },
    /// A value is NaN or infinite.
    #[error("{at} is {value}; every value must be finite (remove or repair that sample)")]
    NonFinite {
        /// Where, e.g. `line 4, column 2` or `element [3, 1]`.
        at: String,
        /// The value.
        value: f64,
    },
    /// An action is not a non-negative integer id.
    #[error("{at}: action {value} is {reason}; actions must be integer ids 0, 1, 2, ...")]
    Action {
        /// Where, e.g. `line 4` or `element [3]`.
        at: String,
        /// The value as read.
        value: String,
        /// Why it is not an action id.
        reason: &'static str,
    },
}

/// Everything that makes a `pp` command fail. All of them exit with status 2.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CliError {
    /// A problem with one file.
    #[error("{path}: {source}")]
    File {
        /// The file as given on the command line.
        path: String,
        /// What is wrong with it.
        source: FileError,
    },
    /// A flag's value is not acceptable.
    #[error("{flag}: {message}")]
    Flag {
        /// The flag, e.g. `--repeat`.
        flag: &'static str,
        /// What is wrong with its value.
        message: String,
    },
    /// The result could not be produced or printed.
    #[error("{what}: {message}")]
    Output {
        /// What was being written, e.g. `stdout`.
        what: &'static str,
        /// What went wrong.
        message: String,
    },
    /// The data (or a matrix) do not fit together; the context names the file(s) or flag.
    #[error("{context}: {source}")]
    Linalg {
        /// The file(s) or flag concerned.
        context: String,
        /// The library's description of the problem.
        source: LinalgError,
    },
    /// The objective or the fit rejected its input; the context names the file(s) or flag.
    #[error("{context}: {source}")]
    Core {
        /// The file(s) or flag concerned.
        context: String,
        /// The library's description of the problem.
        source: CoreError,
    },
    /// An input's shape does not fit the others (or the whitened data); the message says
    /// which shape is needed.
    #[error("{path}: {message}")]
    Shape {
        /// The file (or flag) concerned.
        path: String,
        /// The expected and found shapes, and why.
        message: String,
    },
}

impl CliError {
    /// A [`CliError::File`] for `path`.
    pub fn file(path: &std::path::Path, source: FileError) -> Self {
        CliError::File { path: path.display().to_string(), source }
    }
}

/// `Result` with [`CliError`].
pub type Result<T> = std::result::Result<T, CliError>;
