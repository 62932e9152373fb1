//! Proto-value functions (Mahadevan & Maggioni 2007): basis functions discovered from the
//! geometry of the sampled states instead of placed by hand, as the seed paper proposes for
//! its learned spaces (Sprague 2009, §4).
//!
//! # Construction
//!
//! From the training states (in the predictive-projections pipeline, the projected states),
//! [`ProtoValueBasis::new`] keeps each distinct state once and draws a seeded subsample
//! `x_1, ..., x_m` of at most [`samples`](ProtoValueParams::samples) of them. With `r(x)` the
//! distance from `x` to its `(k + 1)`-th nearest sample point (`k` =
//! [`neighbours`](ProtoValueParams::neighbours); a sample point is its own nearest, so for
//! `x_j` it is the distance to its `k`-th nearest other point), the graph's weights are
//!
//! ```text
//! w(x, y) = exp(-||x - y||^2 / (2 sigma^2))   if ||x - y|| <= max(r(x), r(y)),   else 0,
//! W_jk = w(x_j, x_k),   d_j = sum_k W_jk,   sigma = mean_j r(x_j),
//! ```
//!
//! the symmetric k-nearest-neighbour graph ("`j` among `k`'s neighbours or `k` among `j`'s"),
//! with a self-loop of weight 1 at every point. The weights are Gaussian rather than 0/1 so
//! that the features extended to new states vary with the distance instead of jumping by a
//! whole neighbour's share whenever the neighbour set changes; the width is the mean neighbour
//! distance, so it is not one more parameter to set.
//!
//! The normalised graph Laplacian `L = I - D^{-1/2} W D^{-1/2}` has eigenvalues in `[0, 2)`;
//! its eigenvectors of the smallest eigenvalues `lambda_1 <= lambda_2 <= ...` vary slowest over
//! the graph (the first is `D^{1/2} 1` up to scale on a connected graph). The basis keeps
//! `n = `[`eigenvectors`](ProtoValueParams::eigenvectors) of them, `v_1, ..., v_n`, unit
//! length, computed as the top eigenvectors of `S = D^{-1/2} W D^{-1/2}` (eigenvalues
//! `mu_i = 1 - lambda_i`) by [`pp_linalg::symmetric_eigen`].
//!
//! # The Nystrom extension
//!
//! `S v_i = mu_i v_i` says `v_i(j) = (1 / mu_i) sum_k W_jk v_i(k) / sqrt(d_j d_k)`. The same
//! formula with the kernel `w` evaluated at a new state `x` extends the eigenvector:
//!
//! ```text
//! phi_i(x) = sqrt(m) / (mu_i sqrt(d(x))) * sum_k w(x, x_k) v_i(k) / sqrt(d_k),   d(x) = sum_k w(x, x_k),
//! ```
//!
//! which at a sample point is `sqrt(m) v_i(j)` exactly (the graph's weights are the kernel's
//! values there, self-loop included). The factor `sqrt(m)` gives the features a mean square of
//! 1 over the sample, the scale of an RBF's values. A state so far from every sample point that
//! all its weights underflow to zero gets zero features, as far-off RBFs do. `mu_i` must be
//! positive: [`ProtoValueBasis::new`] refuses eigenvalues `lambda_i >= 1 - `[`MIN_PVF_MU`].
//!
//! # Features
//!
//! As with [`RbfBasis`](crate::RbfBasis), each action's block is a constant 1 followed by the
//! functions: `psi(x) = (1, phi_1(x), ..., phi_n(x))`, so [`block_len`](Basis::block_len) is
//! `n + 1`. Evaluating `psi(x)` costs `O(m D)` for the distances and `O(k n)` for the sums
//! (only the neighbours have non-zero weight).
//!
//! Everything runs in a fixed order (the eigendecomposition on the calling thread), so the
//! basis is bit-identical for any number of rayon threads.
//!
//! # Reference
//! S. Mahadevan and M. Maggioni, "Proto-value functions: a Laplacian framework for learning
//! representation and control in Markov decision processes", Journal of Machine Learning
//! Research 8 (2007) 2169-2231.
use crate::basis::{Basis, check_size, parse_json};
use crate::error::{LspiError, Result};
use faer::{Mat, MatRef};
use pp_linalg::{Transitions, symmetric_eigen};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::collections::HashSet;

/// The default subsample size of [`ProtoValueParams`]: 500 sample points (the graph's dense
/// eigendecomposition costs `O(m^3)`).
pub const DEFAULT_PVF_SAMPLES: usize = 500;
/// The default number `k` of nearest neighbours of each sample point in the graph (chosen on
/// the pendulum; see docs/extensions.md).
pub const DEFAULT_PVF_NEIGHBOURS: usize = 20;
/// The default number of Laplacian eigenvectors kept (the block has one more feature, the
/// constant; chosen on the pendulum, see docs/extensions.md).
pub const DEFAULT_PVF_EIGENVECTORS: usize = 50;
/// The default seed of the subsample.
pub const DEFAULT_PVF_SEED: u64 = 0;
/// Smallest `mu_i = 1 - lambda_i` the Nystrom extension divides by (see the
/// [module docs](self)).
pub const MIN_PVF_MU: f64 = 1e-8;

/// Parameters of a [`ProtoValueBasis`]: the subsample size (default [`DEFAULT_PVF_SAMPLES`]),
/// the neighbours per point (default [`DEFAULT_PVF_NEIGHBOURS`]), the number of eigenvectors
/// (default [`DEFAULT_PVF_EIGENVECTORS`]) and the subsample's seed (default
/// [`DEFAULT_PVF_SEED`]). [`ProtoValueBasis::new`] calls [`check`](Self::check) before any
/// work.
///
/// Serialises as `{"samples": .., "neighbours": .., "eigenvectors": .., "seed": ..}` (any field
/// may be left out for its default); deserialising validates like [`check`](Self::check).
///
/// ```
/// use pp_lspi::{LspiError, ProtoValueParams};
/// let params = ProtoValueParams::new().samples(300).neighbours(8).eigenvectors(20).seed(7);
/// assert!(params.check().is_ok());
/// let bad = ProtoValueParams::new().samples(10).neighbours(10);
/// assert_eq!(bad.check(), Err(LspiError::PvfNeighbours { neighbours: 10, points: 10 }));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "ProtoValueParamsRepr", into = "ProtoValueParamsRepr")]
pub struct ProtoValueParams {
    samples: usize,
    neighbours: usize,
    eigenvectors: usize,
    seed: u64,
}

/// The serialised form of [`ProtoValueParams`].
#[derive(Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ProtoValueParamsRepr {
    samples: usize,
    neighbours: usize,
    eigenvectors: usize,
    seed: u64,
}

impl Default for ProtoValueParamsRepr {
    fn default() -> Self {
        ProtoValueParams::new().into()
    }
}

impl TryFrom<ProtoValueParamsRepr> for ProtoValueParams {
    type Error = LspiError;
    fn try_from(r: ProtoValueParamsRepr) -> Result<Self> {
        let params = Self::new().samples(r.samples).neighbours(r.neighbours).eigenvectors(r.eigenvectors).seed(r.seed);
        params.check()?;
        Ok(params)
    }
}

impl From<ProtoValueParams> for ProtoValueParamsRepr {
    fn from(p: ProtoValueParams) -> Self {
        Self { samples: p.samples, neighbours: p.neighbours, eigenvectors: p.eigenvectors, seed: p.seed }
    }
}

impl Default for ProtoValueParams {
    fn default() -> Self {
        Self::new()
    }
}

impl ProtoValueParams {
    /// The defaults.
    pub fn new() -> Self {
        Self {
            samples: DEFAULT_PVF_SAMPLES,
            neighbours: DEFAULT_PVF_NEIGHBOURS,
            eigenvectors: DEFAULT_PVF_EIGENVECTORS,
            seed: DEFAULT_PVF_SEED,
        }
    }
    /// Sets the subsample size `m >= 1`: at most this many distinct training states become the
    /// graph's points (all of them if there are fewer). Default [`DEFAULT_PVF_SAMPLES`].
    #[must_use]
    pub fn samples(mut self, samples: usize) -> Self {
        self.samples = samples;
        self
    }
    /// Sets the number `k >= 1` of nearest neighbours of each point in the graph, below the
    /// subsample size. Default [`DEFAULT_PVF_NEIGHBOURS`].
    #[must_use]
    pub fn neighbours(mut self, neighbours: usize) -> Self {
        self.neighbours = neighbours;
        self
    }
    /// Sets the number `n >= 1` of Laplacian eigenvectors kept, at most the subsample size.
    /// Default [`DEFAULT_PVF_EIGENVECTORS`].
    #[must_use]
    pub fn eigenvectors(mut self, eigenvectors: usize) -> Self {
        self.eigenvectors = eigenvectors;
        self
    }
    /// Sets the seed of the subsample. Default [`DEFAULT_PVF_SEED`].
    #[must_use]
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// Checks the counts: all at least 1, fewer neighbours than sample points and no more
    /// eigenvectors than sample points. (The data may hold fewer distinct states than
    /// `samples`; [`ProtoValueBasis::new`] checks the same against the points it keeps.)
    pub fn check(&self) -> Result<()> {
        if self.samples == 0 {
            return Err(LspiError::ZeroCount("the subsample size of a proto-value basis"));
        }
        if self.neighbours == 0 {
            return Err(LspiError::ZeroCount("the number of neighbours of a proto-value basis"));
        }
        if self.eigenvectors == 0 {
            return Err(LspiError::ZeroCount("the number of eigenvectors of a proto-value basis"));
        }
        check_counts(self.samples, self.neighbours, self.eigenvectors)
    }
}

/// `neighbours < points` and `eigenvectors <= points`.
fn check_counts(points: usize, neighbours: usize, eigenvectors: usize) -> Result<()> {
    if neighbours >= points {
        return Err(LspiError::PvfNeighbours { neighbours, points });
    }
    if eigenvectors > points {
        return Err(LspiError::PvfEigenvectors { requested: eigenvectors, points });
    }
    Ok(())
}

/// Proto-value functions: the smallest eigenvectors of the normalised Laplacian of a
/// k-nearest-neighbour graph on (a subsample of) the training states, extended to every state
/// by the Nystrom method, with a constant feature, the same for every action. The
/// [module docs](self) give the formulas.
///
/// Serialises as `{"points": [[..], ..], "neighbours": .., "eigenvalues": [..],
/// "eigenvectors": [[..], ..], "n_actions": ..}`: the sample points, `k`, the Laplacian's
/// eigenvalues `lambda_i` (increasing) and the unit eigenvectors' values at the sample points;
/// the width, degrees and neighbour distances are recomputed on loading. Deserialising checks
/// the shapes and values (not that the vectors are eigenvectors) like
/// [`ProtoValueBasis::from_parts`]; [`ProtoValueBasis::from_json`] reads a saved basis with the
/// crate's error.
///
/// ```
/// use pp_lspi::{Basis, ProtoValueBasis, ProtoValueParams};
/// // 200 points on a 20 x 10 grid of the unit square.
/// let points = faer::Mat::from_fn(200, 2, |i, j| if j == 0 { (i / 10) as f64 / 19.0 } else { (i % 10) as f64 / 9.0 });
/// let params = ProtoValueParams::new().samples(150).neighbours(6).eigenvectors(8);
/// let basis = ProtoValueBasis::new(points.as_ref(), 3, &params)?;
/// assert_eq!((basis.n_points(), basis.block_len(), basis.n_basis_functions()), (150, 9, 27));
/// assert!(basis.eigenvalues()[0].abs() < 1e-10); // the graph is connected
/// let phi = basis.features(&[0.5, 0.5], 1)?;
/// assert_eq!(phi[9], 1.0); // action 1's block starts with the constant
/// # Ok::<(), pp_lspi::LspiError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ProtoValueBasisRepr", into = "ProtoValueBasisRepr")]
pub struct ProtoValueBasis {
    /// Row-major `m x dim` sample points.
    points: Vec<f64>,
    dim: usize,
    neighbours: usize,
    /// The Laplacian's eigenvalues `lambda_i`, increasing.
    eigenvalues: Vec<f64>,
    /// Row-major `n x m`: the unit eigenvectors at the sample points.
    vectors: Vec<f64>,
    n_actions: usize,
    /// Squared distance of each point to its `(k + 1)`-th nearest sample point.
    radii2: Vec<f64>,
    /// The Gaussian width, the mean of the neighbour distances.
    sigma: f64,
    /// Row-major `m x n`: `sqrt(m) v_i(k) / (mu_i sqrt(d_k))`, point `k`'s row.
    coefficients: Vec<f64>,
}

/// The serialised form of a [`ProtoValueBasis`].
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProtoValueBasisRepr {
    points: Vec<Vec<f64>>,
    neighbours: usize,
    eigenvalues: Vec<f64>,
    eigenvectors: Vec<Vec<f64>>,
    n_actions: usize,
}

impl TryFrom<ProtoValueBasisRepr> for ProtoValueBasis {
    type Error = LspiError;
    fn try_from(r: ProtoValueBasisRepr) -> Result<Self> {
        Self::from_parts(r.points, r.neighbours, r.eigenvalues, r.eigenvectors, r.n_actions)
    }
}

impl From<ProtoValueBasis> for ProtoValueBasisRepr {
    fn from(b: ProtoValueBasis) -> Self {
        let m = b.n_points();
        Self {
            points: b.points.chunks_exact(b.dim).map(<[f64]>::to_vec).collect(),
            neighbours: b.neighbours,
            eigenvalues: b.eigenvalues,
            eigenvectors: b.vectors.chunks_exact(m).map(<[f64]>::to_vec).collect(),
            n_actions: b.n_actions,
        }
    }
}

thread_local! {
    /// Per-thread buffers of [`ProtoValueBasis::block`]: the squared distances and a copy for
    /// the selection of the neighbour distance, so that a feature evaluation does not allocate.
    static SCRATCH: RefCell<(Vec<f64>, Vec<f64>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// The `(k + 1)`-th smallest of `d2` (reordering `tmp`, a copy).
fn kth_smallest(d2: &[f64], tmp: &mut Vec<f64>, k: usize) -> f64 {
    tmp.clear();
    tmp.extend_from_slice(d2);
    *tmp.select_nth_unstable_by(k, f64::total_cmp).1
}

/// The graph's kernel for squared distance `d2` with squared neighbour radii `ra2`, `rb2`.
fn kernel(d2: f64, ra2: f64, rb2: f64, scale: f64) -> f64 {
    if d2 <= ra2.max(rb2) { (scale * d2).exp() } else { 0.0 }
}

impl ProtoValueBasis {
    /// Proto-value functions of the rows of `points` (the training states, at least one
    /// finite coordinate each) for `n_actions >= 1` actions (see the [module docs](self)).
    ///
    /// Exact duplicate rows count once; if more than [`samples`](ProtoValueParams::samples)
    /// distinct rows remain, a subsample of that size is drawn with the parameters' seed (the
    /// same on every platform), kept in the order of the data.
    ///
    /// Errors: the parameters' ([`ProtoValueParams::check`]); no points
    /// ([`LspiError::NoPoints`]), a non-finite one ([`LspiError::NonFinitePoint`]); too few
    /// distinct points for the neighbours or eigenvectors asked for
    /// ([`LspiError::PvfNeighbours`], [`LspiError::PvfEigenvectors`]); neighbour distances whose
    /// square is not a normal number ([`LspiError::PvfScale`]); an eigenvalue `lambda_i >=
    /// 1 - MIN_PVF_MU` among those kept ([`LspiError::PvfEigenvalue`]); and the
    /// eigendecomposition's ([`LspiError::Linalg`]).
    pub fn new(points: MatRef<'_, f64>, n_actions: usize, params: &ProtoValueParams) -> Result<Self> {
        params.check()?;
        check_actions(params.eigenvectors, n_actions)?;
        let (n, dim) = (points.nrows(), points.ncols());
        if n == 0 || dim == 0 {
            return Err(LspiError::NoPoints);
        }
        // Distinct rows, in the data's order (-0.0 and 0.0 are the same point).
        let mut seen = HashSet::with_capacity(n);
        let mut distinct = Vec::new();
        let mut row = vec![0.0; dim];
        for i in 0..n {
            for (j, r) in row.iter_mut().enumerate() {
                *r = points[(i, j)] + 0.0;
            }
            if row.iter().any(|v| !v.is_finite()) {
                return Err(LspiError::NonFinitePoint { row: i });
            }
            if seen.insert(row.iter().map(|v| v.to_bits()).collect::<Vec<u64>>()) {
                distinct.push(i);
            }
        }
        if distinct.len() > params.samples {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(params.seed);
            distinct.shuffle(&mut rng);
            distinct.truncate(params.samples);
            distinct.sort_unstable();
        }
        check_counts(distinct.len(), params.neighbours, params.eigenvectors)?;
        let flat: Vec<f64> = distinct.iter().flat_map(|&i| (0..dim).map(move |j| points[(i, j)] + 0.0)).collect();
        let graph = Graph::new(flat, dim, params.neighbours)?;
        let m = graph.m;
        let s = graph.normalised_adjacency();
        let eigen = symmetric_eigen(s.as_ref())?;
        let k = params.eigenvectors;
        let mut eigenvalues = Vec::with_capacity(k);
        let mut vectors = Vec::with_capacity(k * m);
        for i in 0..k {
            let mu = eigen.values()[i];
            if mu.is_nan() || mu < MIN_PVF_MU {
                return Err(LspiError::PvfEigenvalue { index: i, value: 1.0 - mu });
            }
            eigenvalues.push(1.0 - mu);
            vectors.extend((0..m).map(|j| eigen.vectors()[(i, j)]));
        }
        Ok(graph.into_basis(eigenvalues, vectors, n_actions))
    }

    /// [`new`](Self::new) on the states of `data`, for its number of actions.
    pub fn from_transitions(data: &Transitions, params: &ProtoValueParams) -> Result<Self> {
        Self::new(data.states(), data.n_actions(), params)
    }

    /// A basis from its saved parts (the [`Serialize`] form): the sample points, `k`, the
    /// Laplacian's eigenvalues (increasing) and the eigenvectors' values at the points.
    ///
    /// Checks what the features need: points as for [`new`](Self::new) plus equal widths
    /// ([`LspiError::PointWidth`]); `1 <= k < m`; at least one eigenvector, no more than `m`,
    /// as many as eigenvalues ([`LspiError::PvfVectorCount`]), each of length `m`
    /// ([`LspiError::PvfVectorLength`]) and finite ([`LspiError::NonFiniteEigen`]); eigenvalues
    /// finite and below `1 - MIN_PVF_MU` ([`LspiError::PvfEigenvalue`]). It does not check that
    /// the vectors are the graph's eigenvectors.
    pub fn from_parts(
        points: Vec<Vec<f64>>,
        neighbours: usize,
        eigenvalues: Vec<f64>,
        eigenvectors: Vec<Vec<f64>>,
        n_actions: usize,
    ) -> Result<Self> {
        let dim = points.first().ok_or(LspiError::NoPoints)?.len();
        if dim == 0 {
            return Err(LspiError::NoPoints);
        }
        let m = points.len();
        let mut flat = Vec::with_capacity(m * dim);
        for (row, p) in points.iter().enumerate() {
            if p.len() != dim {
                return Err(LspiError::PointWidth { row, expected: dim, found: p.len() });
            }
            if p.iter().any(|v| !v.is_finite()) {
                return Err(LspiError::NonFinitePoint { row });
            }
            flat.extend(p.iter().map(|v| v + 0.0));
        }
        if neighbours == 0 {
            return Err(LspiError::ZeroCount("the number of neighbours of a proto-value basis"));
        }
        if eigenvalues.is_empty() {
            return Err(LspiError::ZeroCount("the number of eigenvectors of a proto-value basis"));
        }
        check_counts(m, neighbours, eigenvalues.len())?;
        if eigenvectors.len() != eigenvalues.len() {
            return Err(LspiError::PvfVectorCount { values: eigenvalues.len(), vectors: eigenvectors.len() });
        }
        check_actions(eigenvalues.len(), n_actions)?;
        for (index, &lambda) in eigenvalues.iter().enumerate() {
            if !(lambda.is_finite() && 1.0 - lambda >= MIN_PVF_MU) {
                return Err(LspiError::PvfEigenvalue { index, value: lambda });
            }
        }
        let mut vectors = Vec::with_capacity(eigenvalues.len() * m);
        for (index, v) in eigenvectors.iter().enumerate() {
            if v.len() != m {
                return Err(LspiError::PvfVectorLength { index, expected: m, found: v.len() });
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(LspiError::NonFiniteEigen { index });
            }
            vectors.extend_from_slice(v);
        }
        Ok(Graph::new(flat, dim, neighbours)?.into_basis(eigenvalues, vectors, n_actions))
    }

    /// Reads a basis saved as JSON (the [`Serialize`] form), validating it like
    /// [`from_parts`](Self::from_parts): text that is not JSON or lacks a field gives
    /// [`LspiError::Json`], an invalid basis the error of [`from_parts`](Self::from_parts).
    pub fn from_json(json: &str) -> Result<Self> {
        Self::try_from(parse_json::<ProtoValueBasisRepr>(json)?)
    }

    /// Number `m` of sample points (the graph's vertices).
    pub fn n_points(&self) -> usize {
        self.points.len() / self.dim
    }

    /// Sample point `i`, or `None` if `i >= n_points()`.
    pub fn point(&self, i: usize) -> Option<&[f64]> {
        self.points.chunks_exact(self.dim).nth(i)
    }

    /// The number `k` of nearest neighbours per point.
    pub fn neighbours(&self) -> usize {
        self.neighbours
    }

    /// Number `n` of proto-value functions (the block has one more feature, the constant).
    pub fn n_eigenvectors(&self) -> usize {
        self.eigenvalues.len()
    }

    /// The normalised Laplacian's eigenvalues `lambda_1 <= ... <= lambda_n` of the functions
    /// kept.
    pub fn eigenvalues(&self) -> &[f64] {
        &self.eigenvalues
    }

    /// Eigenvector `i`'s values at the sample points (unit length), or `None` if
    /// `i >= n_eigenvectors()`.
    pub fn eigenvector(&self, i: usize) -> Option<&[f64]> {
        self.vectors.chunks_exact(self.n_points()).nth(i)
    }

    /// The Gaussian width `sigma` of the graph's weights: the mean distance from a sample
    /// point to its `k`-th nearest other point.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The `m x m` normalised graph Laplacian `L = I - D^{-1/2} W D^{-1/2}` of the sample
    /// points, whose eigenvectors the basis holds.
    pub fn laplacian(&self) -> Mat<f64> {
        let graph = Graph {
            points: self.points.clone(),
            dim: self.dim,
            m: self.n_points(),
            neighbours: self.neighbours,
            radii2: self.radii2.clone(),
            sigma: self.sigma,
        };
        let s = graph.normalised_adjacency();
        Mat::from_fn(s.nrows(), s.ncols(), |i, j| if i == j { 1.0 } else { 0.0 } - s[(i, j)])
    }

    /// Calls `w(k, w(state, x_k))` for every sample point `k` of non-zero weight, in order,
    /// using `d2` and `tmp` as buffers; returns the weights' sum `d(state)`.
    fn weights(&self, state: &[f64], d2: &mut Vec<f64>, tmp: &mut Vec<f64>, mut w: impl FnMut(usize, f64)) -> f64 {
        d2.clear();
        d2.extend(self.points.chunks_exact(self.dim).map(|p| squared_distance(state, p)));
        let r2 = kth_smallest(d2, tmp, self.neighbours);
        let scale = -0.5 / (self.sigma * self.sigma);
        let mut degree = 0.0;
        for (k, (&d, &rk)) in d2.iter().zip(&self.radii2).enumerate() {
            let weight = kernel(d, r2, rk, scale);
            if weight > 0.0 {
                degree += weight;
                w(k, weight);
            }
        }
        degree
    }
}

fn check_actions(eigenvectors: usize, n_actions: usize) -> Result<()> {
    if n_actions == 0 {
        return Err(LspiError::ZeroCount("the number of actions"));
    }
    check_size(eigenvectors + 1, n_actions)
}

/// The sample points and what the kernel needs: the neighbour radii and the width.
struct Graph {
    points: Vec<f64>,
    dim: usize,
    m: usize,
    neighbours: usize,
    radii2: Vec<f64>,
    sigma: f64,
}

impl Graph {
    /// The neighbour radii and the width of `m >= k + 1` points (row-major, width `dim`).
    fn new(points: Vec<f64>, dim: usize, neighbours: usize) -> Result<Self> {
        let m = points.len() / dim;
        let radii2: Vec<f64> = (0..m)
            .into_par_iter()
            .map_init(
                || (Vec::with_capacity(m), Vec::with_capacity(m)),
                |(d2, tmp), j| {
                    let x = &points[j * dim..(j + 1) * dim];
                    d2.clear();
                    d2.extend(points.chunks_exact(dim).map(|p| squared_distance(x, p)));
                    kth_smallest(d2, tmp, neighbours)
                },
            )
            .collect();
        let sigma = radii2.iter().map(|r| r.sqrt()).sum::<f64>() / m as f64;
        if !(sigma * sigma).is_normal() || !sigma.is_finite() {
            return Err(LspiError::PvfScale(sigma));
        }
        Ok(Self { points, dim, m, neighbours, radii2, sigma })
    }

    /// The weights `W` (`m x m`, row-major) and the degrees.
    fn weights(&self) -> (Vec<f64>, Vec<f64>) {
        let (m, dim) = (self.m, self.dim);
        let scale = -0.5 / (self.sigma * self.sigma);
        let mut w = vec![0.0; m * m];
        w.par_chunks_exact_mut(m).enumerate().for_each(|(j, row)| {
            let x = &self.points[j * dim..(j + 1) * dim];
            for (k, (o, p)) in row.iter_mut().zip(self.points.chunks_exact(dim)).enumerate() {
                *o = kernel(squared_distance(x, p), self.radii2[j], self.radii2[k], scale);
            }
        });
        let degrees = w.chunks_exact(m).map(|row| row.iter().sum()).collect();
        (w, degrees)
    }

    /// `S = D^{-1/2} W D^{-1/2}`.
    fn normalised_adjacency(&self) -> Mat<f64> {
        let (w, d) = self.weights();
        let m = self.m;
        Mat::from_fn(m, m, |j, k| w[j * m + k] / (d[j] * d[k]).sqrt())
    }

    /// The basis of the eigenpairs `(lambda_i, v_i)` (row-major `n x m` vectors).
    fn into_basis(self, eigenvalues: Vec<f64>, vectors: Vec<f64>, n_actions: usize) -> ProtoValueBasis {
        let (_, degrees) = self.weights();
        let (m, n) = (self.m, eigenvalues.len());
        let root_m = (m as f64).sqrt();
        let mut coefficients = vec![0.0; m * n];
        for (k, row) in coefficients.chunks_exact_mut(n).enumerate() {
            for (i, c) in row.iter_mut().enumerate() {
                *c = root_m * vectors[i * m + k] / ((1.0 - eigenvalues[i]) * degrees[k].sqrt());
            }
        }
        ProtoValueBasis {
            points: self.points,
            dim: self.dim,
            neighbours: self.neighbours,
            eigenvalues,
            vectors,
            n_actions,
            radii2: self.radii2,
            sigma: self.sigma,
            coefficients,
        }
    }
}

impl Basis for ProtoValueBasis {
    fn n_features(&self) -> usize {
        self.dim
    }
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    fn block_len(&self) -> usize {
        1 + self.eigenvalues.len()
    }
    fn block(&self, state: &[f64], out: &mut [f64]) {
        out[0] = 1.0;
        let phi = &mut out[1..];
        phi.fill(0.0);
        let n = phi.len();
        let degree = SCRATCH.with(|scratch| {
            let (d2, tmp) = &mut *scratch.borrow_mut();
            self.weights(state, d2, tmp, |k, w| {
                for (o, c) in phi.iter_mut().zip(&self.coefficients[k * n..(k + 1) * n]) {
                    *o += w * c;
                }
            })
        });
        if degree > 0.0 && degree.is_finite() {
            let inv = 1.0 / degree.sqrt();
            phi.iter_mut().for_each(|o| *o *= inv);
        } else {
            phi.fill(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lspi::{LspiParams, LspiResult, lspi};
    use crate::testing::{chain_samples, random_samples};
    use rand::RngExt;

    fn cloud(n: usize, seed: u64) -> Mat<f64> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let values: Vec<f64> = (0..2 * n).map(|_| rng.random_range(0.0..1.0)).collect();
        Mat::from_fn(n, 2, |i, j| values[2 * i + j])
    }

    fn params(samples: usize, neighbours: usize, eigenvectors: usize) -> ProtoValueParams {
        ProtoValueParams::new().samples(samples).neighbours(neighbours).eigenvectors(eigenvectors).seed(5)
    }

    fn psi(basis: &ProtoValueBasis, x: &[f64]) -> Vec<f64> {
        let mut out = vec![f64::NAN; basis.block_len()];
        basis.block(x, &mut out);
        out
    }

    #[test]
    fn eigenvectors_satisfy_the_laplacian_eigen_equation() {
        let basis = ProtoValueBasis::new(cloud(300, 1).as_ref(), 3, &params(200, 8, 12)).unwrap();
        let m = basis.n_points();
        assert_eq!((m, basis.n_eigenvectors(), basis.block_len()), (200, 12, 13));
        let l = basis.laplacian();
        for j in 0..m {
            for k in 0..m {
                assert_eq!(l[(j, k)], l[(k, j)], "the Laplacian is symmetric");
            }
        }
        let lambda = basis.eigenvalues();
        assert!(lambda.windows(2).all(|w| w[0] <= w[1]), "{lambda:?}");
        assert!(lambda[0].abs() < 1e-12 && lambda[1] > 1e-6, "one connected component: {lambda:?}");
        assert!(lambda.iter().all(|&x| (0.0..1.0).contains(&(x + 1e-12))));
        for (i, &lambda_i) in lambda.iter().enumerate() {
            let v = basis.eigenvector(i).unwrap();
            let norm: f64 = v.iter().map(|x| x * x).sum();
            assert!((norm - 1.0).abs() < 1e-12);
            for j in 0..m {
                let lv: f64 = (0..m).map(|k| l[(j, k)] * v[k]).sum();
                assert!((lv - lambda_i * v[j]).abs() < 1e-12, "eigenvector {i}, row {j}: {lv} vs {}", lambda_i * v[j]);
            }
            for i2 in 0..i {
                let dot: f64 = v.iter().zip(basis.eigenvector(i2).unwrap()).map(|(a, b)| a * b).sum();
                assert!(dot.abs() < 1e-12, "eigenvectors {i2} and {i} are orthogonal");
            }
        }
        // On a connected graph the first eigenvector is D^{1/2} 1, up to scale.
        let (_, d) = Graph::new(basis.points.clone(), 2, 8).unwrap().weights();
        let v0 = basis.eigenvector(0).unwrap();
        let norm = d.iter().sum::<f64>().sqrt();
        for (x, dj) in v0.iter().zip(&d) {
            assert!((x - dj.sqrt() / norm).abs() < 1e-12);
        }
    }

    #[test]
    fn nystrom_extension_reproduces_the_eigenvectors_at_the_sample_points() {
        let basis = ProtoValueBasis::new(cloud(400, 2).as_ref(), 2, &params(250, 10, 20)).unwrap();
        let m = basis.n_points();
        let root_m = (m as f64).sqrt();
        for j in 0..m {
            let out = psi(&basis, basis.point(j).unwrap());
            assert_eq!(out[0], 1.0);
            for i in 0..basis.n_eigenvectors() {
                let want = root_m * basis.eigenvector(i).unwrap()[j];
                assert!((out[1 + i] - want).abs() < 1e-10, "point {j}, function {i}: {} vs {want}", out[1 + i]);
            }
        }
        // The features' mean square over the sample is 1.
        for i in 0..basis.n_eigenvectors() {
            let ms = (0..m).map(|j| psi(&basis, basis.point(j).unwrap())[1 + i].powi(2)).sum::<f64>() / m as f64;
            assert!((ms - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn the_extension_is_finite_everywhere_and_zero_far_away() {
        let basis = ProtoValueBasis::new(cloud(200, 3).as_ref(), 1, &params(200, 6, 10)).unwrap();
        for x in [[0.5, 0.5], [-0.3, 1.2], [2.0, 2.0], [1e300, -1e300]] {
            assert!(psi(&basis, &x).iter().all(|v| v.is_finite()), "{x:?}");
        }
        let far = psi(&basis, &[100.0, 100.0]);
        assert_eq!(far[0], 1.0);
        assert!(far[1..].iter().all(|&v| v == 0.0));
        // Between sample points the features lie within the range of the neighbours' values,
        // up to the degree normalisation: check a coarse bound.
        let bound = (0..basis.n_points())
            .flat_map(|j| psi(&basis, basis.point(j).unwrap()))
            .fold(0.0f64, |a, v| a.max(v.abs()));
        for x in cloud(100, 4).row_iter() {
            let out = psi(&basis, &[x[0], x[1]]);
            assert!(out.iter().all(|v| v.abs() <= 3.0 * bound), "{out:?}");
        }
    }

    #[test]
    fn bit_identical_for_any_number_of_threads() {
        let data = random_samples(3000, 8);
        let p = params(300, 8, 15);
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let basis = ProtoValueBasis::from_transitions(&data, &p).unwrap();
                let result = lspi(&data, basis.clone(), &LspiParams::new(0.95).ridge(1e-2)).unwrap();
                (basis, result)
            })
        };
        let (one, r1) = run(1);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let weights = |r: &LspiResult<ProtoValueBasis>| bits(r.policy.weights());
        for threads in [2, 4] {
            let (other, r) = run(threads);
            assert_eq!(bits(&one.vectors), bits(&other.vectors));
            assert_eq!(bits(&one.coefficients), bits(&other.coefficients));
            assert_eq!(one, other);
            assert_eq!(weights(&r1), weights(&r));
            assert_eq!(r1.termination, r.termination);
        }
    }

    #[test]
    fn the_subsample_is_seeded_and_duplicates_count_once() {
        let points = cloud(500, 6);
        let build = |seed| ProtoValueBasis::new(points.as_ref(), 1, &params(100, 5, 4).seed(seed)).unwrap();
        let (a, b, c) = (build(1), build(1), build(2));
        assert_eq!(a, b);
        assert_ne!(a.points, c.points);
        // Every sample point is a row of the data, in the data's order.
        let rows: Vec<[f64; 2]> = points.row_iter().map(|r| [r[0], r[1]]).collect();
        let index = |p: &[f64]| rows.iter().position(|r| r[..] == *p).unwrap();
        let order: Vec<usize> = (0..a.n_points()).map(|i| index(a.point(i).unwrap())).collect();
        assert!(order.windows(2).all(|w| w[0] < w[1]));
        // Each row three times (and -0.0 for 0.0) gives the same points as once.
        let mut few = Mat::from_fn(60, 2, |i, j| points[(i % 20, j)]);
        few[(0, 0)] = 0.0;
        few[(20, 0)] = -0.0;
        few[(40, 0)] = 0.0;
        let basis = ProtoValueBasis::new(few.as_ref(), 1, &params(500, 5, 4)).unwrap();
        assert_eq!(basis.n_points(), 20);
    }

    #[test]
    fn pinned_subsample() {
        // Pins the shuffle stream: a change in rand or in the drawing shows up here.
        let points = Mat::from_fn(12, 1, |i, _| (i * i) as f64);
        let basis = ProtoValueBasis::new(points.as_ref(), 1, &params(6, 2, 3).seed(42)).unwrap();
        let kept: Vec<f64> = (0..6).map(|i| basis.point(i).unwrap()[0]).collect();
        assert_eq!(kept, vec![1.0, 4.0, 16.0, 25.0, 36.0, 81.0]);
    }

    #[test]
    fn with_as_many_functions_as_states_lspi_solves_the_chain() {
        // Four states on a line: the constant and three eigenvectors span every function on
        // them, so LSPI finds the optimal policy as with one-hot features.
        let data = chain_samples(&[0, 1]);
        let basis = ProtoValueBasis::from_transitions(&data, &params(10, 1, 3)).unwrap();
        assert_eq!(basis.n_points(), 4);
        let result = lspi(&data, basis, &LspiParams::new(0.9)).unwrap();
        let policy: Vec<usize> = (0..4).map(|s| result.policy.act(&[s as f64]).unwrap()).collect();
        assert_eq!(policy, vec![1, 1, 0, 0]);
    }

    #[test]
    fn bad_parameters_and_points_are_errors() {
        let points = cloud(50, 9);
        let new = |p: &ProtoValueParams, n_actions| ProtoValueBasis::new(points.as_ref(), n_actions, p);
        assert!(matches!(new(&params(0, 5, 4), 1), Err(LspiError::ZeroCount(_))));
        assert!(matches!(new(&params(40, 0, 4), 1), Err(LspiError::ZeroCount(_))));
        assert!(matches!(new(&params(40, 5, 0), 1), Err(LspiError::ZeroCount(_))));
        assert!(matches!(new(&params(40, 5, 4), 0), Err(LspiError::ZeroCount("the number of actions"))));
        assert_eq!(new(&params(40, 40, 4), 1), Err(LspiError::PvfNeighbours { neighbours: 40, points: 40 }));
        assert_eq!(new(&params(40, 5, 41), 1), Err(LspiError::PvfEigenvectors { requested: 41, points: 40 }));
        // Fewer distinct points than the subsample size: checked against the points kept.
        assert_eq!(new(&params(500, 50, 4), 1), Err(LspiError::PvfNeighbours { neighbours: 50, points: 50 }));
        assert_eq!(new(&params(500, 5, 51), 1), Err(LspiError::PvfEigenvectors { requested: 51, points: 50 }));
        let twice = Mat::from_fn(6, 1, |i, _| (i % 3) as f64);
        assert_eq!(
            ProtoValueBasis::new(twice.as_ref(), 1, &params(500, 3, 2)),
            Err(LspiError::PvfNeighbours { neighbours: 3, points: 3 })
        );
        assert!(matches!(new(&params(40, 5, 4), usize::MAX), Err(LspiError::TooManyFeatures { .. })));
        assert_eq!(
            ProtoValueBasis::new(Mat::<f64>::zeros(0, 2).as_ref(), 1, &params(40, 5, 4)),
            Err(LspiError::NoPoints)
        );
        assert_eq!(
            ProtoValueBasis::new(Mat::<f64>::zeros(5, 0).as_ref(), 1, &params(40, 5, 4)),
            Err(LspiError::NoPoints)
        );
        let mut nan = cloud(50, 9);
        nan[(7, 1)] = f64::NAN;
        assert_eq!(ProtoValueBasis::new(nan.as_ref(), 1, &params(40, 5, 4)), Err(LspiError::NonFinitePoint { row: 7 }));
        let tiny = Mat::from_fn(10, 1, |i, _| i as f64 * 1e-170);
        assert!(matches!(ProtoValueBasis::new(tiny.as_ref(), 1, &params(40, 2, 2)), Err(LspiError::PvfScale(_))));
        // A 4-cycle (the corners of a square, k = 2) has a Laplacian eigenvalue above 1: the
        // Nystrom extension of its eigenvector is undefined.
        let square = Mat::from_fn(4, 2, |i, j| [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]][i][j]);
        assert!(ProtoValueBasis::new(square.as_ref(), 1, &params(4, 2, 3)).is_ok());
        match ProtoValueBasis::new(square.as_ref(), 1, &params(4, 2, 4)) {
            Err(LspiError::PvfEigenvalue { index: 3, value }) => assert!(value > 1.0, "{value}"),
            other => panic!("{other:?}"),
        }
        // The messages say what to change.
        assert!(LspiError::PvfNeighbours { neighbours: 3, points: 3 }.to_string().contains("neighbours"));
        assert!(LspiError::PvfEigenvalue { index: 3, value: 1.2 }.to_string().contains("fewer eigenvectors"));
    }

    #[test]
    fn params_serde_validates() {
        let p = params(300, 7, 12);
        let json = serde_json::to_string(&p).unwrap();
        assert_eq!(json, r#"{"samples":300,"neighbours":7,"eigenvectors":12,"seed":5}"#);
        assert_eq!(serde_json::from_str::<ProtoValueParams>(&json).unwrap(), p);
        assert_eq!(serde_json::from_str::<ProtoValueParams>("{}").unwrap(), ProtoValueParams::default());
        for bad in [r#"{"samples":0}"#, r#"{"neighbours":500}"#, r#"{"eigenvectors":501}"#, r#"{"extra":1}"#] {
            assert!(serde_json::from_str::<ProtoValueParams>(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn serde_round_trip_gives_the_same_features() {
        let basis = ProtoValueBasis::new(cloud(120, 10).as_ref(), 3, &params(80, 6, 7)).unwrap();
        let json = serde_json::to_string(&basis).unwrap();
        let back: ProtoValueBasis = serde_json::from_str(&json).unwrap();
        assert_eq!(back, basis);
        assert_eq!(ProtoValueBasis::from_json(&json).unwrap(), basis);
        for x in [[0.1, 0.9], [0.5, 0.5], [1.5, -0.2]] {
            let (a, b) = (psi(&basis, &x), psi(&back, &x));
            assert_eq!(
                a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
        }
    }

    #[test]
    fn corrupted_json_is_a_typed_error() {
        let ok = |points: &str, k: usize, values: &str, vectors: &str, n_actions: usize| {
            format!(
                r#"{{"points":{points},"neighbours":{k},"eigenvalues":{values},"eigenvectors":{vectors},"n_actions":{n_actions}}}"#
            )
        };
        let pts = "[[0.0],[1.0],[3.0]]";
        assert!(ProtoValueBasis::from_json(&ok(pts, 1, "[0.0]", "[[0.5,0.5,0.5]]", 2)).is_ok());
        let cases: [(String, LspiError); 10] = [
            (ok("[]", 1, "[0.0]", "[[0.5]]", 2), LspiError::NoPoints),
            (ok("[[]]", 1, "[0.0]", "[[0.5]]", 2), LspiError::NoPoints),
            (
                ok("[[0.0],[1.0,2.0],[3.0]]", 1, "[0.0]", "[[0.5,0.5,0.5]]", 2),
                LspiError::PointWidth { row: 1, expected: 1, found: 2 },
            ),
            (ok(pts, 3, "[0.0]", "[[0.5,0.5,0.5]]", 2), LspiError::PvfNeighbours { neighbours: 3, points: 3 }),
            (
                ok(pts, 0, "[0.0]", "[[0.5,0.5,0.5]]", 2),
                LspiError::ZeroCount("the number of neighbours of a proto-value basis"),
            ),
            (ok(pts, 1, "[]", "[]", 2), LspiError::ZeroCount("the number of eigenvectors of a proto-value basis")),
            (ok(pts, 1, "[0.0, 0.5]", "[[0.5,0.5,0.5]]", 2), LspiError::PvfVectorCount { values: 2, vectors: 1 }),
            (ok(pts, 1, "[0.0]", "[[0.5,0.5]]", 2), LspiError::PvfVectorLength { index: 0, expected: 3, found: 2 }),
            (ok(pts, 1, "[1.0]", "[[0.5,0.5,0.5]]", 2), LspiError::PvfEigenvalue { index: 0, value: 1.0 }),
            (ok(pts, 1, "[0.0]", "[[0.5,0.5,0.5]]", 0), LspiError::ZeroCount("the number of actions")),
        ];
        for (json, want) in cases {
            assert_eq!(ProtoValueBasis::from_json(&json), Err(want), "{json}");
            assert!(serde_json::from_str::<ProtoValueBasis>(&json).is_err());
        }
        for bad in [
            "",
            "{",
            "null",
            r#"{"points":[[0.0],[1.0]],"neighbours":1,"eigenvalues":[0.0],"n_actions":1}"#,
            &ok(pts, 1, "[0.0]", "[[0.5,0.5,0.5]]", 2).replace("}", r#","extra":1}"#),
            &ok("[[0.0],[1e999],[3.0]]", 1, "[0.0]", "[[0.5,0.5,0.5]]", 2),
            &ok(pts, 1, "[0.0]", "[[0.5,null,0.5]]", 2),
        ] {
            assert!(matches!(ProtoValueBasis::from_json(bad), Err(LspiError::Json(_))), "{bad}");
        }
    }
}
