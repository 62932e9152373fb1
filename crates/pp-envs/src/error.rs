//! The crate's error type.
use pp_linalg::LinalgError;
use thiserror::Error;

/// Everything that can go wrong when an environment is built, reset or stepped, or when
/// samples are collected from one.
///
/// Implementors of [`Env`](crate::Env) for real hardware report device failures as
/// [`Io`](EnvError::Io) (serial ports, sockets) or [`Device`](EnvError::Device) (anything else).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum EnvError {
    /// The action id is not below the number of actions.
    #[error("action {action} is not valid: this environment has {n_actions} actions, ids 0..{n_actions}")]
    InvalidAction {
        /// The rejected action.
        action: usize,
        /// The number of actions of the environment.
        n_actions: usize,
    },
    /// `step` was called before the first `reset` or after the episode terminated.
    #[error("step called before reset or after the episode terminated; call reset to start an episode")]
    NeedsReset,
    /// A constructor or function argument is out of its range.
    #[error("{name} = {value} is invalid: it must be {requirement}")]
    InvalidParameter {
        /// The argument's name.
        name: &'static str,
        /// The rejected value, formatted.
        value: String,
        /// What the value must be.
        requirement: &'static str,
    },
    /// An observation has the wrong number of values (a wrapped environment broke its `n_features`).
    #[error(
        "observation has {found} values but n_features() is {expected}; the environment must return n_features() values"
    )]
    ObservationWidth {
        /// The promised width, `n_features()`.
        expected: usize,
        /// The width found.
        found: usize,
    },
    /// Collected samples do not form a valid batch.
    #[error(transparent)]
    Batch(#[from] LinalgError),
    /// An I/O operation of a real device (serial port, camera, socket) failed.
    #[error("device I/O failed: {0}")]
    Io(#[from] std::io::Error),
    /// Any other failure of a real device (a sensor timed out, a frame could not be decoded).
    #[error("device failure: {0}")]
    Device(String),
}

impl EnvError {
    pub(crate) fn invalid(name: &'static str, value: impl std::fmt::Debug, requirement: &'static str) -> Self {
        Self::InvalidParameter { name, value: format!("{value:?}"), requirement }
    }
}

/// `Result` with [`EnvError`].
pub type Result<T> = std::result::Result<T, EnvError>;
