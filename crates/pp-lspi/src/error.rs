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
    /// There are no points to cover or to build proto-value functions on, or they have no
    /// coordinate.
    #[error(
        "the random cover and the proto-value basis need at least one point with at least one coordinate; pass the (projected) training states"
    )]
    NoPoints,
    /// A point to cover or to build proto-value functions on has a NaN or infinite coordinate.
    #[error("point {row} has a non-finite coordinate; remove or repair it")]
    NonFinitePoint {
        /// Which point (row).
        row: usize,
    },
    /// A saved proto-value basis has points of different widths.
    #[error("sample point {row} has {found} coordinates but point 0 has {expected}; all points need the state's width")]
    PointWidth {
        /// Which point.
        row: usize,
        /// Width of point 0.
        expected: usize,
        /// Width of the offending point.
        found: usize,
    },
    /// A proto-value graph was asked for at least as many neighbours per point as it has
    /// points.
    #[error(
        "a proto-value basis with {neighbours} neighbours per point needs more than {neighbours} distinct sample points but has {points}; lower ProtoValueParams::neighbours or give more (distinct) states"
    )]
    PvfNeighbours {
        /// Neighbours asked for (`k`).
        neighbours: usize,
        /// Distinct sample points available (or the subsample size, in
        /// [`ProtoValueParams::check`](crate::ProtoValueParams::check)).
        points: usize,
    },
    /// More proto-value functions were asked for than the graph has points.
    #[error(
        "{requested} proto-value functions asked for, but the graph has only {points} distinct sample points (one eigenvector each); lower ProtoValueParams::eigenvectors or raise ProtoValueParams::samples"
    )]
    PvfEigenvectors {
        /// Eigenvectors asked for.
        requested: usize,
        /// Distinct sample points.
        points: usize,
    },
    /// A Laplacian eigenvalue kept is so close to 1 (or above) that the Nystrom extension,
    /// which divides by `1 - lambda`, is undefined (or the saved value is not finite).
    #[error(
        "Laplacian eigenvalue {index} is {value}, too close to or above 1 for the Nystrom extension (it divides by 1 - lambda); keep fewer eigenvectors (ProtoValueParams::eigenvectors)"
    )]
    PvfEigenvalue {
        /// Which eigenvalue (0 = the smallest).
        index: usize,
        /// Its value `lambda`.
        value: f64,
    },
    /// The sample points' neighbour distances are too small or too large for Gaussian weights.
    #[error(
        "the sample points' mean neighbour distance {0} is too small or too large for Gaussian weights (its square must be a normal number); rescale the states, for example to the unit box"
    )]
    PvfScale(f64),
    /// A saved proto-value basis has a different number of eigenvalues and eigenvectors.
    #[error("a saved proto-value basis has {values} eigenvalues but {vectors} eigenvectors; they must match")]
    PvfVectorCount {
        /// Eigenvalues given.
        values: usize,
        /// Eigenvectors given.
        vectors: usize,
    },
    /// A saved eigenvector does not have one value per sample point.
    #[error(
        "eigenvector {index} has {found} values but the basis has {expected} sample points; give one value per point"
    )]
    PvfVectorLength {
        /// Which eigenvector.
        index: usize,
        /// Number of sample points.
        expected: usize,
        /// Length given.
        found: usize,
    },
    /// A saved eigenvector has a NaN or infinite value.
    #[error("eigenvector {index} has a non-finite value; a saved basis must hold finite numbers")]
    NonFiniteEigen {
        /// Which eigenvector.
        index: usize,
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
        /// Width the basis takes ([`Basis::n_features`](crate::Basis::n_features)).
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
    /// A forest was asked to try more input dimensions per split than its inputs have, or
    /// none.
    #[error(
        "a forest over {width} inputs cannot try {candidates} of them per split; give between 1 and {width} (the default tries all)"
    )]
    InvalidCandidates {
        /// Dimensions asked for.
        candidates: usize,
        /// The input width.
        width: usize,
    },
    /// A regression target (a reward) is NaN or infinite.
    #[error("target (reward) {row} is not finite; rewards must be finite numbers")]
    NonFiniteTarget {
        /// Which sample.
        row: usize,
    },
    /// The sweeps' tolerance is not positive.
    #[error("tolerance {0} is invalid; it must be positive and finite (default 1e-4)")]
    InvalidTolerance(f64),
    /// An action was never taken in the samples, so its action values have no data.
    #[error(
        "action {action} of {n_actions} never occurs in the samples, so its action values cannot be fitted; collect data that takes every action (for example some random steps)"
    )]
    UnseenAction {
        /// The action.
        action: usize,
        /// The number of actions.
        n_actions: usize,
    },
    /// Forests or policies to join differ in what they take.
    #[error(
        "{what} {index} takes {found} {unit} but the first takes {expected}; join only forests or policies learned on the same states and actions"
    )]
    JoinMismatch {
        /// `"forest"` or `"policy"`.
        what: &'static str,
        /// Which one (in the order given).
        index: usize,
        /// `"state values"` or `"actions"`.
        unit: &'static str,
        /// What the first takes.
        expected: usize,
        /// What this one takes.
        found: usize,
    },
    /// A JSON text (a saved basis, policy or parameter set) is not valid JSON, does not have
    /// the expected fields, or describes an invalid value (the message says which).
    #[error("invalid JSON: {0}")]
    Json(String),
}

/// `Result` with [`LspiError`].
pub type Result<T> = std::result::Result<T, LspiError>;
