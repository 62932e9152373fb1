//! Basis functions `phi(s, a)`: one block of features per action, all blocks zero except the
//! chosen action's.
//!
//! A [`Basis`] only computes the action-independent block `psi(s)` (length
//! [`block_len`](Basis::block_len)); `phi(s, a)` places it at offset `a * block_len` of a vector
//! of length [`n_basis_functions`](Basis::n_basis_functions). LSTDQ uses that structure directly, so a sample
//! touches one `k x k` block of the LSTDQ matrix instead of the whole of it.
//!
//! Two bases are provided here: [`RbfBasis`] (the paper's radial basis functions, on a grid or
//! on a [`random_cover`] of the training points) and [`TabularBasis`] (one-hot features of a
//! finite state space, for small MDPs and tests); the [`pvf`](crate::pvf) module adds
//! [`ProtoValueBasis`](crate::ProtoValueBasis), basis functions learned from the training
//! states' neighbourhood graph.
use crate::error::{LspiError, Result};
use faer::MatRef;
use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// Features `phi(s, a)` made of one block `psi(s)` per action.
///
/// The block is the same function of the state for every action; `phi(s, a)` is zero
/// everywhere except at `a * block_len() .. (a + 1) * block_len()`, where it equals `psi(s)`.
/// Weight vectors use the same layout, [`n_basis_functions`](Self::n_basis_functions) long.
///
/// ```
/// use pp_lspi::{Basis, LspiError, RbfBasis};
/// let basis = RbfBasis::new(vec![vec![0.0], vec![1.0]], 0.5, 2)?;
/// assert_eq!((basis.block_len(), basis.n_basis_functions()), (3, 6));
/// let phi = basis.features(&[0.0], 1)?;
/// assert_eq!(&phi[..3], &[0.0; 3]);
/// assert_eq!(phi[3], 1.0); // the constant feature
/// assert_eq!(basis.features(&[0.0, 1.0], 0), Err(LspiError::StateLength { expected: 1, found: 2 }));
/// # Ok::<(), LspiError>(())
/// ```
pub trait Basis {
    /// Width of the states the basis takes (in the predictive-projections pipeline, the
    /// projected width `n_components`).
    fn n_features(&self) -> usize;
    /// Number of actions (blocks).
    fn n_actions(&self) -> usize;
    /// Number `k` of features per action block.
    fn block_len(&self) -> usize;
    /// Writes `psi(state)` into `out`.
    ///
    /// Callers guarantee `state.len() == self.n_features()` and `out.len() == self.block_len()`
    /// (this crate checks the data's width once, before any feature is computed, and
    /// [`check_state`](Self::check_state) checks a single state); an implementation may
    /// panic otherwise.
    fn block(&self, state: &[f64], out: &mut [f64]);

    /// Total number of basis functions, the length of `phi(s, a)` and of a weight vector:
    /// `block_len() * n_actions()`.
    fn n_basis_functions(&self) -> usize {
        self.block_len() * self.n_actions()
    }

    /// Checks that `state` has [`n_features`](Self::n_features) finite values.
    fn check_state(&self, state: &[f64]) -> Result<()> {
        if state.len() != self.n_features() {
            return Err(LspiError::StateLength { expected: self.n_features(), found: state.len() });
        }
        match state.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(LspiError::NonFiniteState { index }),
            None => Ok(()),
        }
    }

    /// The full feature vector `phi(state, action)` (length
    /// [`n_basis_functions`](Self::n_basis_functions)).
    ///
    /// Errors if `state` does not have [`n_features`](Self::n_features) finite values
    /// ([`LspiError::StateLength`], [`LspiError::NonFiniteState`]) or `action` is not below
    /// [`n_actions`](Self::n_actions) ([`LspiError::InvalidAction`]).
    fn features(&self, state: &[f64], action: usize) -> Result<Vec<f64>> {
        self.check_state(state)?;
        if action >= self.n_actions() {
            return Err(LspiError::InvalidAction { action, n_actions: self.n_actions() });
        }
        let k = self.block_len();
        let mut phi = vec![0.0; self.n_basis_functions()];
        self.block(state, &mut phi[action * k..(action + 1) * k]);
        Ok(phi)
    }
}

/// Checks that `per_action * n_actions` features fit in a vector of `f64`.
pub(crate) fn check_size(per_action: usize, n_actions: usize) -> Result<()> {
    let limit = isize::MAX as usize / std::mem::size_of::<f64>();
    match per_action.checked_mul(n_actions) {
        Some(n) if n <= limit => Ok(()),
        _ => Err(LspiError::TooManyFeatures { per_action, n_actions }),
    }
}

/// Parses JSON into `T` with the crate's error.
pub(crate) fn parse_json<T: serde::de::DeserializeOwned>(json: &str) -> Result<T> {
    serde_json::from_str(json).map_err(|e| LspiError::Json(e.to_string()))
}

/// Gaussian radial basis functions with a constant feature, the same for every action:
/// `psi(s) = (1, exp(-||s - mu_1||^2 / (2 sigma^2)), ..., exp(-||s - mu_n||^2 / (2 sigma^2)))`.
///
/// Lagoudakis & Parr (2003, §9.2) use a 3 x 3 grid on the pendulum; the seed paper uses a
/// [`random_cover`] of the projected training points (pendulum) and the grid `{.2,.4,.6,.8}^2`
/// with `sigma^2 = .03` (robot).
///
/// Serialises as `{"centres": [[..], ..], "sigma": .., "n_actions": ..}`; deserialising
/// validates like [`RbfBasis::new`], and [`RbfBasis::from_json`] reads a saved basis with
/// the crate's error.
///
/// ```
/// use pp_lspi::{Basis, RbfBasis};
/// let levels = [0.2, 0.4, 0.6, 0.8];
/// let basis = RbfBasis::grid(&[levels.to_vec(), levels.to_vec()], 0.03f64.sqrt(), 3)?;
/// assert_eq!(basis.block_len(), 17); // 16 RBFs and the constant
/// assert_eq!(basis.centre(1), Some(&[0.2, 0.4][..])); // the last dimension varies fastest
/// # Ok::<(), pp_lspi::LspiError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RbfBasisRepr", into = "RbfBasisRepr")]
pub struct RbfBasis {
    /// Row-major `n_centres x dim` centres.
    centres: Vec<f64>,
    dim: usize,
    sigma: f64,
    n_actions: usize,
}

/// The serialised form of an [`RbfBasis`]: centres as a list of points.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RbfBasisRepr {
    centres: Vec<Vec<f64>>,
    sigma: f64,
    n_actions: usize,
}

impl TryFrom<RbfBasisRepr> for RbfBasis {
    type Error = LspiError;
    fn try_from(r: RbfBasisRepr) -> Result<Self> {
        Self::new(r.centres, r.sigma, r.n_actions)
    }
}

impl From<RbfBasis> for RbfBasisRepr {
    fn from(b: RbfBasis) -> Self {
        Self { centres: b.centres.chunks(b.dim).map(<[f64]>::to_vec).collect(), sigma: b.sigma, n_actions: b.n_actions }
    }
}

impl RbfBasis {
    /// RBFs at the given centres (at least one, all of the same non-zero width, finite) with
    /// width `sigma > 0` (with `sigma^2` a normal number), for `n_actions >= 1` actions.
    pub fn new(centres: Vec<Vec<f64>>, sigma: f64, n_actions: usize) -> Result<Self> {
        if !(sigma > 0.0 && sigma.is_finite() && (sigma * sigma).is_normal()) {
            return Err(LspiError::InvalidSigma(sigma));
        }
        if n_actions == 0 {
            return Err(LspiError::ZeroCount("the number of actions"));
        }
        let dim = centres.first().ok_or(LspiError::NoCentres)?.len();
        if dim == 0 {
            return Err(LspiError::ZeroWidthCentres);
        }
        check_size(centres.len() + 1, n_actions)?;
        let mut flat = Vec::with_capacity(centres.len() * dim);
        for (index, c) in centres.iter().enumerate() {
            if c.len() != dim {
                return Err(LspiError::CentreWidth { index, expected: dim, found: c.len() });
            }
            if c.iter().any(|v| !v.is_finite()) {
                return Err(LspiError::NonFiniteCentre { index });
            }
            flat.extend_from_slice(c);
        }
        Ok(Self { centres: flat, dim, sigma, n_actions })
    }

    /// RBFs on the Cartesian product of per-dimension `levels`, in row-major order (the last
    /// dimension varies fastest). For example L&P's pendulum grid is
    /// `grid(&[vec![-PI / 4.0, 0.0, PI / 4.0], vec![-1.0, 0.0, 1.0]], 1.0, 3)`.
    pub fn grid(levels: &[Vec<f64>], sigma: f64, n_actions: usize) -> Result<Self> {
        if levels.is_empty() {
            return Err(LspiError::ZeroWidthCentres);
        }
        if let Some(dim) = levels.iter().position(Vec::is_empty) {
            return Err(LspiError::EmptyLevels { dim });
        }
        let n_centres = levels.iter().try_fold(1usize, |n, l| n.checked_mul(l.len()));
        check_size(n_centres.and_then(|n| n.checked_mul(levels.len())).unwrap_or(usize::MAX), 1)?;
        let mut centres = vec![Vec::new()];
        for level in levels {
            centres = centres.iter().flat_map(|c| level.iter().map(move |&v| [c.as_slice(), &[v]].concat())).collect();
        }
        Self::new(centres, sigma, n_actions)
    }

    /// Reads a basis saved as JSON (the [`Serialize`] form), validating it like
    /// [`new`](Self::new): a file that is not JSON or lacks a field gives
    /// [`LspiError::Json`], and an invalid basis the error of [`new`](Self::new).
    ///
    /// ```
    /// use pp_lspi::{LspiError, RbfBasis};
    /// let basis = RbfBasis::from_json(r#"{"centres": [[0.0, 1.0]], "sigma": 0.5, "n_actions": 3}"#)?;
    /// assert_eq!(basis.n_centres(), 1);
    /// let err = RbfBasis::from_json(r#"{"centres": [[0.0, 1.0], [2.0]], "sigma": 0.5, "n_actions": 3}"#);
    /// assert_eq!(err, Err(LspiError::CentreWidth { index: 1, expected: 2, found: 1 }));
    /// # Ok::<(), LspiError>(())
    /// ```
    pub fn from_json(json: &str) -> Result<Self> {
        Self::try_from(parse_json::<RbfBasisRepr>(json)?)
    }

    /// Number of RBF centres (the block has one more feature, the constant).
    pub fn n_centres(&self) -> usize {
        self.centres.len() / self.dim
    }

    /// Centre `i`, or `None` if `i >= n_centres()`.
    pub fn centre(&self, i: usize) -> Option<&[f64]> {
        self.centres.chunks_exact(self.dim).nth(i)
    }

    /// The RBF width `sigma`.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
}

impl Basis for RbfBasis {
    fn n_features(&self) -> usize {
        self.dim
    }
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    fn block_len(&self) -> usize {
        1 + self.n_centres()
    }
    fn block(&self, state: &[f64], out: &mut [f64]) {
        let scale = -0.5 / (self.sigma * self.sigma);
        out[0] = 1.0;
        for (o, c) in out[1..].iter_mut().zip(self.centres.chunks_exact(self.dim)) {
            let d2: f64 = state.iter().zip(c).map(|(s, m)| (s - m) * (s - m)).sum();
            *o = (scale * d2).exp();
        }
    }
}

/// The seed paper's random cover (Sprague 2009, §3.1): visit the rows of `points` in a random
/// order and keep a point as a centre unless a centre kept before lies within `radius`
/// (Euclidean distance `< radius`).
///
/// Afterwards every point lies within `radius` of a centre and the centres are pairwise at
/// least `radius` apart. The order comes from `rng` alone, so a seeded generator gives the
/// same centres on every platform. Cost: `O(n * centres * D)`.
///
/// ```
/// use pp_lspi::{RbfBasis, random_cover};
/// use rand::SeedableRng;
/// let points = faer::Mat::from_fn(100, 2, |i, j| ((i * (j + 3)) % 17) as f64 / 17.0);
/// let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(7);
/// let centres = random_cover(points.as_ref(), 0.2, &mut rng).unwrap();
/// let basis = RbfBasis::new(centres, 0.1, 3).unwrap();
/// assert!(basis.n_centres() > 1);
/// ```
pub fn random_cover<R: Rng + ?Sized>(points: MatRef<'_, f64>, radius: f64, rng: &mut R) -> Result<Vec<Vec<f64>>> {
    if !(radius > 0.0 && radius.is_finite()) {
        return Err(LspiError::InvalidRadius(radius));
    }
    let (n, dim) = (points.nrows(), points.ncols());
    if n == 0 || dim == 0 {
        return Err(LspiError::NoPoints);
    }
    let rows: Vec<Vec<f64>> = (0..n).map(|i| (0..dim).map(|j| points[(i, j)]).collect()).collect();
    if let Some(row) = rows.iter().position(|r| r.iter().any(|v| !v.is_finite())) {
        return Err(LspiError::NonFinitePoint { row });
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(rng);
    let r2 = radius * radius;
    let mut centres: Vec<Vec<f64>> = Vec::new();
    for i in order {
        let p = &rows[i];
        if centres.iter().all(|c| squared_distance(c, p) >= r2) {
            centres.push(p.clone());
        }
    }
    Ok(centres)
}

fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// One-hot features of a finite state space: the state is `[i]` with `i` in `0..n_states`
/// (stored as an `f64`), and `psi(s)` is the `i`-th unit vector. With these features LSTDQ is
/// exact policy evaluation on the empirical model of the samples.
///
/// A state that is not an integer in `0..n_states` has an all-zero block: no feature, so every
/// action's value there is 0.
///
/// Deserialising validates like [`TabularBasis::new`]; [`TabularBasis::from_json`] reads a
/// saved basis with the crate's error.
///
/// ```
/// use pp_lspi::{Basis, TabularBasis};
/// let basis = TabularBasis::new(4, 2)?;
/// assert_eq!(basis.features(&[2.0], 1)?, vec![0., 0., 0., 0., 0., 0., 1., 0.]);
/// # Ok::<(), pp_lspi::LspiError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "TabularBasisRepr", into = "TabularBasisRepr")]
pub struct TabularBasis {
    n_states: usize,
    n_actions: usize,
}

#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TabularBasisRepr {
    n_states: usize,
    n_actions: usize,
}

impl TryFrom<TabularBasisRepr> for TabularBasis {
    type Error = LspiError;
    fn try_from(r: TabularBasisRepr) -> Result<Self> {
        Self::new(r.n_states, r.n_actions)
    }
}

impl From<TabularBasis> for TabularBasisRepr {
    fn from(b: TabularBasis) -> Self {
        Self { n_states: b.n_states, n_actions: b.n_actions }
    }
}

impl TabularBasis {
    /// One-hot features for `n_states >= 1` states and `n_actions >= 1` actions.
    pub fn new(n_states: usize, n_actions: usize) -> Result<Self> {
        if n_states == 0 {
            return Err(LspiError::ZeroCount("the number of states"));
        }
        if n_actions == 0 {
            return Err(LspiError::ZeroCount("the number of actions"));
        }
        check_size(n_states, n_actions)?;
        Ok(Self { n_states, n_actions })
    }

    /// Reads a basis saved as JSON (`{"n_states": .., "n_actions": ..}`), validating it like
    /// [`new`](Self::new).
    pub fn from_json(json: &str) -> Result<Self> {
        Self::try_from(parse_json::<TabularBasisRepr>(json)?)
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.n_states
    }
}

impl Basis for TabularBasis {
    fn n_features(&self) -> usize {
        1
    }
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    fn block_len(&self) -> usize {
        self.n_states
    }
    fn block(&self, state: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        let s = state[0];
        if s >= 0.0 && s.fract() == 0.0 && s < self.n_states as f64 {
            out[s as usize] = 1.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use faer::Mat;
    use rand::RngExt;
    use rand::SeedableRng;
    use rand::rngs::Xoshiro256PlusPlus;

    #[test]
    fn rbf_block_values() {
        let basis = RbfBasis::new(vec![vec![0.0, 0.0], vec![1.0, 1.0]], 0.5, 2).unwrap();
        let mut out = [0.0; 3];
        basis.block(&[0.0, 1.0], &mut out);
        assert_eq!(out[0], 1.0);
        assert_relative_eq!(out[1], (-1.0f64 / 0.5).exp(), max_relative = 1e-15);
        assert_relative_eq!(out[2], (-1.0f64 / 0.5).exp(), max_relative = 1e-15);
        let phi = basis.features(&[0.0, 0.0], 1).unwrap();
        assert_eq!(phi.len(), 6);
        assert_eq!(&phi[..3], &[0.0; 3]);
        assert_eq!(phi[4], 1.0);
    }

    #[test]
    fn grid_is_row_major_product() {
        let b = RbfBasis::grid(&[vec![0.0, 1.0], vec![5.0, 6.0, 7.0]], 1.0, 1).unwrap();
        assert_eq!(b.n_centres(), 6);
        assert_eq!(b.centre(0), Some(&[0.0, 5.0][..]));
        assert_eq!(b.centre(2), Some(&[0.0, 7.0][..]));
        assert_eq!(b.centre(3), Some(&[1.0, 5.0][..]));
        assert_eq!(b.centre(6), None);
    }

    #[test]
    fn rejects_invalid_bases() {
        assert_eq!(RbfBasis::new(vec![vec![0.0]], 0.0, 1), Err(LspiError::InvalidSigma(0.0)));
        assert!(matches!(RbfBasis::new(vec![vec![0.0]], f64::NAN, 1), Err(LspiError::InvalidSigma(_))));
        assert_eq!(RbfBasis::new(vec![], 1.0, 1), Err(LspiError::NoCentres));
        assert_eq!(RbfBasis::new(vec![vec![]], 1.0, 1), Err(LspiError::ZeroWidthCentres));
        assert_eq!(
            RbfBasis::new(vec![vec![0.0, 1.0], vec![0.0]], 1.0, 1),
            Err(LspiError::CentreWidth { index: 1, expected: 2, found: 1 })
        );
        assert_eq!(RbfBasis::new(vec![vec![f64::INFINITY]], 1.0, 1), Err(LspiError::NonFiniteCentre { index: 0 }));
        assert!(matches!(RbfBasis::new(vec![vec![0.0]], 1.0, 0), Err(LspiError::ZeroCount(_))));
        assert_eq!(RbfBasis::grid(&[vec![0.0], vec![]], 1.0, 1), Err(LspiError::EmptyLevels { dim: 1 }));
        assert!(TabularBasis::new(0, 1).is_err());
        // sigma^2 underflows or overflows: the features would be NaN.
        for sigma in [1e-160, 1e160] {
            assert_eq!(RbfBasis::new(vec![vec![0.0]], sigma, 1), Err(LspiError::InvalidSigma(sigma)));
        }
        assert_eq!(
            RbfBasis::new(vec![vec![0.0]], 1.0, usize::MAX),
            Err(LspiError::TooManyFeatures { per_action: 2, n_actions: usize::MAX })
        );
        assert!(matches!(TabularBasis::new(usize::MAX, 2), Err(LspiError::TooManyFeatures { .. })));
    }

    #[test]
    fn features_reject_wrong_states_and_actions() {
        let basis = RbfBasis::new(vec![vec![0.0, 0.0]], 0.5, 2).unwrap();
        assert_eq!(basis.features(&[0.0], 0), Err(LspiError::StateLength { expected: 2, found: 1 }));
        assert_eq!(basis.features(&[0.0, f64::NAN], 0), Err(LspiError::NonFiniteState { index: 1 }));
        assert_eq!(basis.features(&[0.0, 0.0], 2), Err(LspiError::InvalidAction { action: 2, n_actions: 2 }));
        let tabular = TabularBasis::new(3, 1).unwrap();
        assert_eq!(tabular.features(&[1.0, 1.0], 0), Err(LspiError::StateLength { expected: 1, found: 2 }));
        // Huge but finite states give finite features.
        let phi = basis.features(&[1e300, -1e300], 1).unwrap();
        assert!(phi.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn corrupted_rbf_json_is_a_typed_error() {
        let ok = r#"{"centres":[[0.0,1.0],[2.0,3.0]],"sigma":0.5,"n_actions":3}"#;
        assert_eq!(RbfBasis::from_json(ok).unwrap().n_centres(), 2);
        let cases: [(&str, LspiError); 7] = [
            (
                r#"{"centres":[[0.0,1.0],[2.0]],"sigma":0.5,"n_actions":3}"#,
                LspiError::CentreWidth { index: 1, expected: 2, found: 1 },
            ),
            (r#"{"centres":[],"sigma":0.5,"n_actions":3}"#, LspiError::NoCentres),
            (r#"{"centres":[[]],"sigma":0.5,"n_actions":3}"#, LspiError::ZeroWidthCentres),
            (r#"{"centres":[[0.0]],"sigma":0.0,"n_actions":3}"#, LspiError::InvalidSigma(0.0)),
            (r#"{"centres":[[0.0]],"sigma":-2.0,"n_actions":3}"#, LspiError::InvalidSigma(-2.0)),
            (r#"{"centres":[[0.0]],"sigma":0.5,"n_actions":0}"#, LspiError::ZeroCount("the number of actions")),
            (r#"{"centres":[[1e999]],"sigma":0.5,"n_actions":1}"#, LspiError::Json(String::new())),
        ];
        for (json, want) in cases {
            let got = RbfBasis::from_json(json).unwrap_err();
            match want {
                LspiError::Json(_) => assert!(matches!(got, LspiError::Json(_)), "{json}: {got}"),
                want => assert_eq!(got, want, "{json}"),
            }
            // Through serde the same checks apply (the message is the crate's).
            let serde = serde_json::from_str::<RbfBasis>(json).unwrap_err().to_string();
            assert!(!serde.is_empty());
        }
        for bad in [
            "",
            "{",
            "[]",
            "null",
            r#"{"centres":[[0.0]],"sigma":0.5}"#,
            r#"{"centres":[[0.0]],"sigma":"x","n_actions":1}"#,
            r#"{"centres":[[0.0]],"sigma":0.5,"n_actions":-1}"#,
            r#"{"centres":[[0.0]],"sigma":0.5,"n_actions":1,"extra":1}"#,
            r#"{"centres":[[null]],"sigma":0.5,"n_actions":1}"#,
        ] {
            assert!(matches!(RbfBasis::from_json(bad), Err(LspiError::Json(_))), "{bad}");
        }
    }

    #[test]
    fn corrupted_tabular_json_is_a_typed_error() {
        assert_eq!(TabularBasis::from_json(r#"{"n_states":4,"n_actions":2}"#), TabularBasis::new(4, 2));
        assert_eq!(
            TabularBasis::from_json(r#"{"n_states":0,"n_actions":2}"#),
            Err(LspiError::ZeroCount("the number of states"))
        );
        assert_eq!(
            TabularBasis::from_json(r#"{"n_states":3,"n_actions":0}"#),
            Err(LspiError::ZeroCount("the number of actions"))
        );
        let huge = format!(r#"{{"n_states":{},"n_actions":2}}"#, usize::MAX);
        assert!(matches!(TabularBasis::from_json(&huge), Err(LspiError::TooManyFeatures { .. })));
        assert!(serde_json::from_str::<TabularBasis>(&huge).is_err());
        assert!(matches!(TabularBasis::from_json(r#"{"n_states":3}"#), Err(LspiError::Json(_))));
    }

    #[test]
    fn rbf_serde_round_trip_validates() {
        let b = RbfBasis::grid(&[vec![0.2, 0.8], vec![0.5]], 0.1, 3).unwrap();
        let json = serde_json::to_string(&b).unwrap();
        assert!(json.contains("[[0.2,0.5],[0.8,0.5]]"));
        assert_eq!(serde_json::from_str::<RbfBasis>(&json).unwrap(), b);
        let bad = r#"{"centres":[[0.0]],"sigma":-1.0,"n_actions":1}"#;
        assert!(serde_json::from_str::<RbfBasis>(bad).unwrap_err().to_string().contains("sigma"));
    }

    #[test]
    fn tabular_one_hot_and_out_of_range() {
        let b = TabularBasis::new(3, 2).unwrap();
        let mut out = [9.0; 3];
        b.block(&[1.0], &mut out);
        assert_eq!(out, [0.0, 1.0, 0.0]);
        for bad in [3.0, -1.0, 0.5, f64::NAN] {
            b.block(&[bad], &mut out);
            assert_eq!(out, [0.0; 3]);
        }
    }

    fn cloud(n: usize, seed: u64) -> Mat<f64> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let values: Vec<f64> = (0..2 * n).map(|_| rng.random_range(0.0..1.0)).collect();
        Mat::from_fn(n, 2, |i, j| values[2 * i + j])
    }

    #[test]
    fn random_cover_covers_and_separates() {
        let points = cloud(2000, 1);
        let radius = 0.1;
        let centres = random_cover(points.as_ref(), radius, &mut Xoshiro256PlusPlus::seed_from_u64(3)).unwrap();
        assert!(centres.len() > 20 && centres.len() < 2000, "{} centres", centres.len());
        for i in 0..points.nrows() {
            let p = [points[(i, 0)], points[(i, 1)]];
            assert!(centres.iter().any(|c| squared_distance(c, &p) < radius * radius), "point {i} is not covered");
        }
        for (i, a) in centres.iter().enumerate() {
            for b in &centres[i + 1..] {
                assert!(squared_distance(a, b).sqrt() >= radius);
            }
        }
        // Every centre is one of the points.
        assert!(centres.iter().all(|c| (0..points.nrows()).any(|i| points[(i, 0)] == c[0] && points[(i, 1)] == c[1])));
    }

    #[test]
    fn random_cover_is_seeded() {
        let points = cloud(500, 2);
        let cover = |seed| random_cover(points.as_ref(), 0.15, &mut Xoshiro256PlusPlus::seed_from_u64(seed)).unwrap();
        assert_eq!(cover(11), cover(11));
        assert_ne!(cover(11), cover(12));
    }

    #[test]
    fn random_cover_value_stability() {
        // Pins the shuffle stream: a change in rand or in the visiting order shows up here.
        let points = Mat::from_fn(10, 1, |i, _| i as f64 / 10.0);
        let centres = random_cover(points.as_ref(), 0.25, &mut Xoshiro256PlusPlus::seed_from_u64(42)).unwrap();
        assert_eq!(centres, vec![vec![0.2], vec![0.6], vec![0.9]]);
    }

    #[test]
    fn random_cover_rejects_bad_input() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        let points = cloud(10, 0);
        assert_eq!(random_cover(points.as_ref(), 0.0, &mut rng), Err(LspiError::InvalidRadius(0.0)));
        let empty = Mat::<f64>::zeros(0, 2);
        assert_eq!(random_cover(empty.as_ref(), 0.1, &mut rng), Err(LspiError::NoPoints));
        let mut nan = cloud(3, 0);
        nan[(2, 1)] = f64::NAN;
        assert_eq!(random_cover(nan.as_ref(), 0.1, &mut rng), Err(LspiError::NonFinitePoint { row: 2 }));
    }
}
