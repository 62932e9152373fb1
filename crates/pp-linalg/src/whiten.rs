//! PCA and PCA whitening.
//!
//! Components come in order of decreasing variance and each eigenvector's sign is fixed (its
//! largest-magnitude entry is positive), so results are reproducible. Directions whose variance
//! is below `1e-10` of the largest (a constant column, duplicated columns, fewer samples than
//! dimensions) are *dropped* and counted in [`Pca::dropped`]; nothing is ever divided by ~0.
//!
//! [`Pca::fit`] forms the `D x D` covariance: right for the paper's feature vectors (`D` in
//! the tens to about a thousand), out of reach for camera frames (`D = 19,200`). For those,
//! [`Pca::fit_rows`] reads a [`Rows`] source (a `u8` pixel log, say) a block of rows at a
//! time and, with [`PcaSolver::Randomized`], finds the leading `k` directions by a randomized
//! range finder ([`randomized`](mod@crate::randomized)); [`Whitening::apply_rows`] whitens such
//! a source the same way.
use crate::error::{LinalgError, Result};
use crate::randomized::{self, PcaSolver};
use crate::rows::{Blocks, Rows};
use faer::{Mat, MatRef, Side};
use serde::{Deserialize, Serialize};

/// Relative variance below which a principal direction counts as null.
pub const NULL_VARIANCE: f64 = 1e-10;

/// How many principal directions a [`Pca`] or [`Whitening`] keeps.
///
/// ```
/// use pp_linalg::{KeepComponents, Mat, Whitening};
/// let x = Mat::from_fn(50, 3, |i, j| ((i * 7 + j * 13) % 11) as f64 * (j + 1) as f64);
/// assert_eq!(Whitening::fit(x.as_ref(), KeepComponents::Count(2)).unwrap().n_components(), 2);
/// let all = Whitening::fit(x.as_ref(), KeepComponents::All).unwrap();
/// let most = Whitening::fit(x.as_ref(), KeepComponents::VarianceFraction(0.5)).unwrap();
/// assert!(most.n_components() <= all.n_components());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeepComponents {
    /// Every non-null direction (variance above [`NULL_VARIANCE`] of the largest).
    #[default]
    All,
    /// Exactly this many leading directions; an error if it is 0 or the data span fewer.
    Count(usize),
    /// The fewest leading directions whose variances add up to at least this fraction, in
    /// (0, 1], of the total variance (at most the non-null ones).
    VarianceFraction(f64),
}

/// A principal component analysis fitted on the rows of a data matrix.
///
/// Deserialising checks what [`fit`](Self::fit) guarantees, so a corrupted file is a
/// [`LinalgError`] rather than a panic or NaN later: at least one component; a mean with one
/// entry per column of the components; one variance per component, each positive and finite;
/// every number finite; a total variance at least the kept variances' sum; no more kept and
/// dropped directions than the input width.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "PcaParts")]
pub struct Pca {
    mean: Vec<f64>,
    /// `k x D`: row `c` is the `c`-th unit eigenvector.
    #[serde(with = "crate::serde_mat")]
    components: Mat<f64>,
    variances: Vec<f64>,
    total_variance: f64,
    dropped: usize,
}

impl Pca {
    /// Fits on the `n x D` rows of `x`, keeping the leading directions that `keep` asks for.
    ///
    /// Errors: empty input, non-finite values, no variance at all, zero components or more
    /// than the data span, or a variance fraction outside (0, 1].
    pub fn fit(x: MatRef<'_, f64>, keep: KeepComponents) -> Result<Self> {
        let (n, dim) = (x.nrows(), x.ncols());
        if let KeepComponents::VarianceFraction(f) = keep
            && !(f > 0.0 && f <= 1.0)
        {
            return Err(LinalgError::InvalidVarianceFraction(f));
        }
        if n == 0 || dim == 0 {
            return Err(LinalgError::Empty("PCA input"));
        }
        for j in 0..dim {
            for i in 0..n {
                if !x[(i, j)].is_finite() {
                    return Err(LinalgError::NonFinite { what: "PCA input", row: i, col: j, value: x[(i, j)] });
                }
            }
        }
        let mean: Vec<f64> = (0..dim).map(|j| (0..n).map(|i| x[(i, j)]).sum::<f64>() / n as f64).collect();
        let centred = Mat::from_fn(n, dim, |i, j| x[(i, j)] - mean[j]);
        let denom = (n.max(2) - 1) as f64;
        let cov = Mat::from_fn(dim, dim, |_, _| 0.0) + centred.transpose() * &centred * faer::Scale(1.0 / denom);
        let evd = cov.self_adjoint_eigen(Side::Lower);
        crate::clear_upper_registers();
        match evd {
            Ok(evd) => {
                let (u, s) = (evd.U(), evd.S());
                let lambda: Vec<f64> = (0..dim).map(|c| s[c].max(0.0)).collect();
                let total_variance: f64 = lambda.iter().sum();
                Self::assemble(mean, n, &lambda, u, total_variance, keep, false)
            }
            // The eigensolver can fail to converge on covariances with many exactly zero rows
            // and columns (pixels that never change: a rendered frame's background). Those
            // columns are eigenvectors of eigenvalue 0, so decomposing the covariance of the
            // other columns and embedding its vectors is the same decomposition.
            Err(_) => Self::fit_varying_columns(&cov, mean, n, keep),
        }
    }

    /// The decomposition of the covariance `cov` on the columns that vary (a nonzero
    /// diagonal: some centred value is not zero), the others given eigenvalue 0: the retry
    /// of both exact fits when the eigensolver does not converge (see `fit`).
    fn fit_varying_columns(cov: &Mat<f64>, mean: Vec<f64>, n: usize, keep: KeepComponents) -> Result<Self> {
        let dim = cov.nrows();
        let varying: Vec<usize> = (0..dim).filter(|&j| cov[(j, j)] != 0.0).collect();
        if varying.is_empty() {
            return Err(LinalgError::NoVariance { n });
        }
        if varying.len() == dim {
            return Err(LinalgError::NoConvergence("the eigendecomposition of the covariance"));
        }
        let m = varying.len();
        let sub = Mat::from_fn(m, m, |a, b| cov[(varying[a], varying[b])]);
        let evd = sub.self_adjoint_eigen(Side::Lower);
        crate::clear_upper_registers();
        let evd = evd.map_err(|_| LinalgError::NoConvergence("the eigendecomposition of the covariance"))?;
        let (u, s) = (evd.U(), evd.S());
        let mut lambda: Vec<f64> = (0..m).map(|c| s[c].max(0.0)).collect();
        lambda.resize(dim, 0.0);
        let mut vectors = Mat::<f64>::zeros(dim, dim);
        for c in 0..m {
            for (a, &j) in varying.iter().enumerate() {
                vectors[(j, c)] = u[(a, c)];
            }
        }
        // The constant columns' own unit vectors, after the varying ones.
        for (c, j) in (0..dim).filter(|j| varying.binary_search(j).is_err()).enumerate() {
            vectors[(j, m + c)] = 1.0;
        }
        let total_variance: f64 = lambda.iter().sum();
        Self::assemble(mean, n, &lambda, vectors.as_ref(), total_variance, keep, false)
    }

    /// Fits like [`fit`](Self::fit) with the given [`PcaSolver`].
    ///
    /// [`PcaSolver::Exact`] is [`fit`](Self::fit) itself (the same bits);
    /// [`PcaSolver::Randomized`] is [`fit_rows`](Self::fit_rows) on `x`; [`PcaSolver::Auto`]
    /// picks one by its rule ([`PcaSolver::resolve`]: randomized only for
    /// [`KeepComponents::Count`] on data at least 2048 columns wide), so every narrower fit
    /// stays exactly what [`fit`](Self::fit) gives.
    ///
    /// ```
    /// use pp_linalg::{KeepComponents, Mat, Pca, PcaSolver};
    /// let x = Mat::from_fn(300, 40, |i, j| ((i * 7 + j * 13) % 17) as f64 * (1 + j % 3) as f64);
    /// let exact = Pca::fit(x.as_ref(), KeepComponents::Count(3)).unwrap();
    /// let fast = Pca::fit_with(x.as_ref(), KeepComponents::Count(3), PcaSolver::randomized(7)).unwrap();
    /// for (a, b) in exact.variances().iter().zip(fast.variances()) {
    ///     assert!((a - b).abs() <= 1e-6 * a);
    /// }
    /// ```
    pub fn fit_with(x: MatRef<'_, f64>, keep: KeepComponents, solver: PcaSolver) -> Result<Self> {
        match solver.resolve(keep, x.ncols()) {
            PcaSolver::Exact => Self::fit(x, keep),
            solver => Self::fit_rows(&x, keep, solver),
        }
    }

    /// Fits on the rows of any [`Rows`] source (a row-major `u8`, `f32` or `f64` slice wrapped
    /// in [`RowMajor`](crate::RowMajor), or a faer matrix), reading it a block of rows at a
    /// time: the data are never copied whole to `f64`.
    ///
    /// The mean, the variance convention (`1 / (n - 1)`), the order (decreasing variance), the
    /// sign of each component (its largest-magnitude entry positive) and the total variance
    /// (the exact sum of the column variances) are those of [`fit`](Self::fit), so the two are
    /// interchangeable; the bits differ, since the sums run over row blocks.
    ///
    /// * [`PcaSolver::Exact`] accumulates the `D x D` covariance block by block and
    ///   decomposes it (memory: the data plus `O(D^2)`).
    /// * [`PcaSolver::Randomized`] finds the leading `k` directions of
    ///   [`KeepComponents::Count`]`(k)` by the randomized range finder of
    ///   [`randomized`](mod@crate::randomized) (memory: the data plus `O((n + D)(k + p))`; on
    ///   data with a clear gap after the `k`-th variance it agrees with the exact fit to
    ///   about 1e-6 or better). `All` and `VarianceFraction` are
    ///   [`LinalgError::RandomizedNeedsCount`]: the solver never sees the directions past
    ///   its sketch, so it cannot tell how many reach a fraction; fit `Count(k_max)` and read
    ///   [`explained_variance_ratio`](Self::explained_variance_ratio) instead. Null
    ///   directions (variance below [`NULL_VARIANCE`] of the largest) are found only inside
    ///   the sketch: [`dropped`](Self::dropped) is exact when the data span fewer than
    ///   `k + p` directions (then asking for more than they span is
    ///   [`LinalgError::RankTooLow`], as for the exact fit), and otherwise counts only the
    ///   directions that `n` centred samples cannot span (`D - (n - 1)` when `n <= D`, else
    ///   0), as the exact fit does for data of full rank.
    /// * [`PcaSolver::Auto`] picks one of the two by [`PcaSolver::resolve`].
    ///
    /// The result depends only on the data, `keep` and the solver (with its seed), never on
    /// the number of rayon threads.
    ///
    /// Errors: no rows or no columns ([`LinalgError::EmptyData`]), a non-finite value (the
    /// first in row-major order), no variance, zero components or more than the data span,
    /// a variance fraction outside (0, 1], and `All` or a fraction with the randomized
    /// solver.
    ///
    /// ```
    /// use pp_linalg::{KeepComponents, Pca, PcaSolver, RowMajor};
    /// // 200 frames of 64 pixels: two moving gradients plus a little texture.
    /// let pixels: Vec<u8> = (0..200 * 64)
    ///     .map(|v| {
    ///         let (i, j) = (v / 64, v % 64);
    ///         let t = i as f64 * 0.1;
    ///         (128.0 + 60.0 * (t + j as f64 * 0.1).sin() + 30.0 * (2.0 * t).cos() + ((i * 31 + j * 17) % 5) as f64)
    ///             as u8
    ///     })
    ///     .collect();
    /// let frames = RowMajor::new(&pixels, 200, 64).unwrap();
    /// let pca = Pca::fit_rows(&frames, KeepComponents::Count(3), PcaSolver::randomized(1)).unwrap();
    /// assert_eq!(pca.components().shape(), (3, 64));
    /// assert!(pca.explained_variance_ratio() > 0.9);
    /// ```
    pub fn fit_rows<R: Rows + ?Sized>(rows: &R, keep: KeepComponents, solver: PcaSolver) -> Result<Self> {
        const WHAT: &str = "PCA input";
        let (n, dim) = (rows.n_rows(), rows.n_cols());
        if let KeepComponents::VarianceFraction(f) = keep
            && !(f > 0.0 && f <= 1.0)
        {
            return Err(LinalgError::InvalidVarianceFraction(f));
        }
        if n == 0 || dim == 0 {
            return Err(LinalgError::EmptyData { what: WHAT, rows: n, cols: dim });
        }
        let solver = solver.resolve(keep, dim);
        if let PcaSolver::Randomized { .. } = solver {
            match keep {
                KeepComponents::All => return Err(LinalgError::RandomizedNeedsCount { keep: "KeepComponents::All" }),
                KeepComponents::VarianceFraction(_) => {
                    return Err(LinalgError::RandomizedNeedsCount { keep: "KeepComponents::VarianceFraction" });
                }
                KeepComponents::Count(0) => return Err(LinalgError::Empty("PCA components (asked for 0)")),
                KeepComponents::Count(_) => {}
            }
        }
        let blocks = Blocks::new(rows);
        let (mean, same) = blocks.mean(WHAT)?;
        if same {
            return Err(LinalgError::NoVariance { n });
        }
        match solver {
            PcaSolver::Randomized { oversampling, power_iterations, seed } => {
                let KeepComponents::Count(k) = keep else { unreachable!("checked above") };
                let sketch = randomized::sketch(&blocks, &mean, k, oversampling, power_iterations, seed)?;
                let (variances, directions) = (sketch.variances, sketch.directions);
                Self::assemble(mean, n, &variances, directions.as_ref(), sketch.total_variance, keep, true)
            }
            _ => {
                let scale = 1.0 / (n.max(2) - 1) as f64;
                let mut cov = blocks.centred_gram(&mean);
                for col in cov.col_iter_mut() {
                    col.iter_mut().for_each(|v| *v *= scale);
                }
                // The crate's symmetric eigendecomposition (decreasing values, rows the
                // vectors); `assemble` orders, signs and counts them as for every solver.
                let e = match crate::symmetric_eigen(cov.as_ref()) {
                    Ok(e) => e,
                    // Rendered frames' constant background pixels (see `fit`).
                    Err(LinalgError::NoConvergence(_)) => return Self::fit_varying_columns(&cov, mean, n, keep),
                    Err(e) => return Err(e),
                };
                drop(cov);
                let lambda: Vec<f64> = e.values().iter().map(|v| v.max(0.0)).collect();
                let total_variance: f64 = lambda.iter().sum();
                Self::assemble(mean, n, &lambda, e.vectors().transpose(), total_variance, keep, false)
            }
        }
    }

    /// Keeps the leading directions that `keep` asks for: candidate `c` has the variance
    /// `lambda[c]` (at least 0) and the unit direction `vectors.col(c)`. With `sketch`, the
    /// candidates are a randomized sketch's, not every direction of the data.
    fn assemble(
        mean: Vec<f64>,
        n: usize,
        lambda: &[f64],
        vectors: MatRef<'_, f64>,
        total_variance: f64,
        keep: KeepComponents,
        sketch: bool,
    ) -> Result<Self> {
        let dim = mean.len();
        let mut order: Vec<usize> = (0..lambda.len()).collect();
        order.sort_by(|&a, &b| lambda[b].total_cmp(&lambda[a]).then(a.cmp(&b)));
        let top = lambda[order[0]];
        if top.is_nan() || top <= f64::MIN_POSITIVE {
            return Err(LinalgError::NoVariance { n });
        }
        let rank = order.iter().filter(|&&c| lambda[c] > NULL_VARIANCE * top).count();
        let k = match keep {
            KeepComponents::Count(k) if k > rank => return Err(LinalgError::RankTooLow { asked: k, rank, dim }),
            KeepComponents::Count(0) => return Err(LinalgError::Empty("PCA components (asked for 0)")),
            KeepComponents::Count(k) => k,
            KeepComponents::All => rank,
            KeepComponents::VarianceFraction(f) => {
                let mut sum = 0.0;
                let needed = order.iter().take(rank).position(|&c| {
                    sum += lambda[c];
                    sum >= f * total_variance
                });
                needed.map_or(rank, |i| i + 1)
            }
        };
        // A sketch that found null directions, or that spans every direction, saw the rank.
        let dropped = if !sketch || rank < lambda.len() || lambda.len() == dim {
            dim - rank
        } else {
            dim.saturating_sub(n.saturating_sub(1)).min(dim - k)
        };
        let mut components = Mat::zeros(k, dim);
        let mut variances = Vec::with_capacity(k);
        for (r, &c) in order.iter().take(k).enumerate() {
            let col = vectors.col(c);
            let pivot = (0..dim).max_by(|&a, &b| col[a].abs().total_cmp(&col[b].abs()).then(b.cmp(&a))).unwrap_or(0);
            let sign = if col[pivot] < 0.0 { -1.0 } else { 1.0 };
            for j in 0..dim {
                components[(r, j)] = sign * col[j];
            }
            variances.push(lambda[c]);
        }
        Ok(Self { mean, components, variances, total_variance, dropped })
    }

    /// Input width `D`.
    pub fn n_features(&self) -> usize {
        self.mean.len()
    }
    /// Number of kept components `k`.
    pub fn n_components(&self) -> usize {
        self.variances.len()
    }
    /// The variance along each kept component, decreasing.
    pub fn variances(&self) -> &[f64] {
        &self.variances
    }
    /// The fraction of the total variance that the kept components explain.
    pub fn explained_variance_ratio(&self) -> f64 {
        self.variances.iter().sum::<f64>() / self.total_variance
    }
    /// The total variance of the data: the sum of the variances along every direction (the
    /// trace of the covariance), of which [`variances`](Self::variances) are the kept part.
    pub fn total_variance(&self) -> f64 {
        self.total_variance
    }
    /// How many null directions (variance below [`NULL_VARIANCE`] of the largest) were dropped
    /// (see [`fit_rows`](Self::fit_rows) for the randomized solver's count).
    pub fn dropped(&self) -> usize {
        self.dropped
    }
    /// The data mean.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
    /// The `k x D` component matrix (unit rows).
    pub fn components(&self) -> MatRef<'_, f64> {
        self.components.as_ref()
    }

    fn check_width(&self, x: MatRef<'_, f64>) -> Result<()> {
        if x.ncols() != self.n_features() {
            return Err(LinalgError::ColumnMismatch {
                what: "data to project",
                expected: self.n_features(),
                found: x.ncols(),
            });
        }
        Ok(())
    }

    /// Projects rows onto the kept components: `(x - mean) U` (`n x k`).
    pub fn project(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        self.check_width(x)?;
        let centred = Mat::from_fn(x.nrows(), x.ncols(), |i, j| x[(i, j)] - self.mean[j]);
        Ok(centred * self.components.transpose())
    }

    /// Projects the rows of a [`Rows`] source onto the kept components, `(x - mean) U`
    /// (`n x k`), reading it a block of rows at a time (the same numbers as
    /// [`project`](Self::project) up to rounding; independent of the number of threads).
    ///
    /// Errors: a width other than [`n_features`](Self::n_features), or a non-finite value
    /// (the first in row-major order).
    pub fn project_rows<R: Rows + ?Sized>(&self, rows: &R) -> Result<Mat<f64>> {
        if rows.n_cols() != self.n_features() {
            return Err(LinalgError::ColumnMismatch {
                what: "data to project",
                expected: self.n_features(),
                found: rows.n_cols(),
            });
        }
        Blocks::new(rows).centred_times(&self.mean, self.components.transpose(), Some("data to project"))
    }
}

/// PCA whitening: `x -> (x - mean) U diag(lambda)^-1/2`, so the output has identity covariance.
///
/// Deserialising checks the [`Pca`] inside (see there).
///
/// ```
/// use pp_linalg::{KeepComponents, Mat, Whitening};
/// let x = Mat::from_fn(50, 3, |i, j| ((i * 7 + j * 13) % 11) as f64 + j as f64);
/// let w = Whitening::fit(x.as_ref(), KeepComponents::All).unwrap();
/// let y = w.apply(x.as_ref()).unwrap();
/// let var0: f64 = (0..50).map(|i| y[(i, 0)] * y[(i, 0)]).sum::<f64>() / 49.0;
/// assert!((var0 - 1.0).abs() < 1e-9);
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Whitening {
    pca: Pca,
}

impl Whitening {
    /// Fits on the rows of `x`, keeping the directions `keep` asks for (see [`Pca::fit`]).
    pub fn fit(x: MatRef<'_, f64>, keep: KeepComponents) -> Result<Self> {
        Ok(Self { pca: Pca::fit(x, keep)? })
    }
    /// Fits with the given solver (see [`Pca::fit_with`]; [`PcaSolver::Exact`] is
    /// [`fit`](Self::fit)).
    pub fn fit_with(x: MatRef<'_, f64>, keep: KeepComponents, solver: PcaSolver) -> Result<Self> {
        Ok(Self { pca: Pca::fit_with(x, keep, solver)? })
    }
    /// Fits on the rows of a [`Rows`] source, read in blocks (see [`Pca::fit_rows`]).
    pub fn fit_rows<R: Rows + ?Sized>(rows: &R, keep: KeepComponents, solver: PcaSolver) -> Result<Self> {
        Ok(Self { pca: Pca::fit_rows(rows, keep, solver)? })
    }
    /// The underlying PCA (components, variances, dropped directions).
    pub fn pca(&self) -> &Pca {
        &self.pca
    }
    /// Input width `D`.
    pub fn n_features(&self) -> usize {
        self.pca.n_features()
    }
    /// Output width (kept components).
    pub fn n_components(&self) -> usize {
        self.pca.n_components()
    }
    /// Whitens rows of `x` (`n x D` to `n x k`).
    pub fn apply(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        let mut y = self.pca.project(x)?;
        for (c, &v) in self.pca.variances.iter().enumerate() {
            let s = 1.0 / v.sqrt();
            for i in 0..y.nrows() {
                y[(i, c)] *= s;
            }
        }
        Ok(y)
    }
    /// Whitens the rows of a [`Rows`] source (`n x D` to `n x k`), reading it a block of rows
    /// at a time, so that a `u8` pixel log is whitened without an `f64` copy of it (the same
    /// numbers as [`apply`](Self::apply) up to rounding).
    ///
    /// Errors: a width other than [`n_features`](Self::n_features), or a non-finite value.
    pub fn apply_rows<R: Rows + ?Sized>(&self, rows: &R) -> Result<Mat<f64>> {
        let mut y = self.pca.project_rows(rows)?;
        for (c, &v) in self.pca.variances.iter().enumerate() {
            let s = 1.0 / v.sqrt();
            for i in 0..y.nrows() {
                y[(i, c)] *= s;
            }
        }
        Ok(y)
    }
}

/// A [`Pca`] as stored, before its checks.
#[derive(Deserialize)]
struct PcaParts {
    mean: Vec<f64>,
    #[serde(with = "crate::serde_mat")]
    components: Mat<f64>,
    variances: Vec<f64>,
    total_variance: f64,
    dropped: usize,
}

impl TryFrom<PcaParts> for Pca {
    type Error = LinalgError;
    fn try_from(parts: PcaParts) -> Result<Self> {
        let PcaParts { mean, components, variances, total_variance, dropped } = parts;
        let (k, dim) = (components.nrows(), mean.len());
        if dim == 0 {
            return Err(LinalgError::Empty("PCA mean"));
        }
        if k == 0 {
            return Err(LinalgError::Empty("PCA components"));
        }
        let shapes = [
            ("PCA components width", components.ncols(), dim, "one column per entry of the mean"),
            ("PCA variances length", variances.len(), k, "one per component (row of the components)"),
        ];
        for (what, found, expected, rule) in shapes {
            if found != expected {
                return Err(LinalgError::ShapeMismatch { what, found, expected, rule });
            }
        }
        if k.saturating_add(dropped) > dim {
            return Err(LinalgError::ShapeMismatch {
                what: "PCA kept plus dropped directions",
                found: k.saturating_add(dropped),
                expected: dim,
                rule: "at most the mean's length, the input width",
            });
        }
        if let Some(j) = mean.iter().position(|v| !v.is_finite()) {
            return Err(LinalgError::InvalidValue {
                what: "PCA mean",
                at: format!("[{j}]"),
                value: mean[j],
                expected: "finite",
            });
        }
        for i in 0..k {
            if let Some(j) = (0..dim).find(|&j| !components[(i, j)].is_finite()) {
                return Err(LinalgError::InvalidValue {
                    what: "PCA components",
                    at: format!("[{i}, {j}]"),
                    value: components[(i, j)],
                    expected: "finite",
                });
            }
        }
        if let Some(c) = variances.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(LinalgError::InvalidValue {
                what: "PCA variances",
                at: format!("[{c}]"),
                value: variances[c],
                expected: "positive and finite",
            });
        }
        // The kept variances are part of the total; allow for the two sums' rounding.
        let kept: f64 = variances.iter().sum();
        if !(total_variance.is_finite() && total_variance >= kept * (1.0 - 1e-9)) {
            return Err(LinalgError::InvalidValue {
                what: "PCA total variance",
                at: String::new(),
                value: total_variance,
                expected: "finite and at least the sum of the kept variances",
            });
        }
        Ok(Self { mean, components, variances, total_variance, dropped })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn data() -> Mat<f64> {
        // Three correlated columns with different variances.
        Mat::from_fn(200, 3, |i, j| {
            let t = i as f64 * 0.37;
            let a = t.sin() * 3.0;
            let b = (t * 1.7).cos();
            match j {
                0 => a + 0.1 * b,
                1 => b - 0.5 * a,
                _ => (t * 0.3).sin() * 0.2 + 1.0,
            }
        })
    }

    #[test]
    fn whitened_covariance_is_identity() {
        let x = data();
        let w = Whitening::fit(x.as_ref(), KeepComponents::All).unwrap();
        let y = w.apply(x.as_ref()).unwrap();
        let cov = y.transpose() * &y * faer::Scale(1.0 / 199.0);
        for a in 0..3 {
            for b in 0..3 {
                assert_relative_eq!(cov[(a, b)], if a == b { 1.0 } else { 0.0 }, epsilon = 1e-9);
            }
        }
        let v = w.pca().variances();
        assert!(v[0] >= v[1] && v[1] >= v[2]);
    }

    #[test]
    fn signs_are_fixed() {
        let x = data();
        let neg = Mat::from_fn(200, 3, |i, j| -x[(i, j)]);
        let p = Pca::fit(x.as_ref(), KeepComponents::All).unwrap();
        let q = Pca::fit(neg.as_ref(), KeepComponents::All).unwrap();
        for r in 0..3 {
            let c = p.components().row(r);
            let big = (0..3).map(|j| c[j]).max_by(|a, b| a.abs().total_cmp(&b.abs())).unwrap();
            assert!(big > 0.0);
            for j in 0..3 {
                assert_relative_eq!(c[j], q.components()[(r, j)], epsilon = 1e-9);
            }
        }
    }

    #[test]
    fn rank_deficiency_drops_directions() {
        let x = data();
        // A constant column and a duplicated column: two null directions.
        let y = Mat::from_fn(200, 5, |i, j| match j {
            3 => 4.0,
            4 => x[(i, 0)],
            _ => x[(i, j)],
        });
        let w = Whitening::fit(y.as_ref(), KeepComponents::All).unwrap();
        assert_eq!(w.pca().dropped(), 2);
        assert_eq!(w.n_components(), 3);
        let z = w.apply(y.as_ref()).unwrap();
        assert!((0..200).all(|i| (0..3).all(|j| z[(i, j)].is_finite())));
        let err = Whitening::fit(y.as_ref(), KeepComponents::Count(4)).unwrap_err();
        assert!(matches!(err, LinalgError::RankTooLow { asked: 4, rank: 3, dim: 5 }));
    }

    #[test]
    fn keeps_a_count_or_a_variance_fraction() {
        let x = data();
        let all = Pca::fit(x.as_ref(), KeepComponents::All).unwrap();
        let v = all.variances().to_vec();
        let total: f64 = v.iter().sum();
        let two = Pca::fit(x.as_ref(), KeepComponents::Count(2)).unwrap();
        assert_eq!(two.n_components(), 2);
        assert_eq!(two.components().row(1), all.components().row(1));
        // Just under the first direction's share, then just over it.
        let first = v[0] / total;
        assert_eq!(Pca::fit(x.as_ref(), KeepComponents::VarianceFraction(first - 1e-9)).unwrap().n_components(), 1);
        assert_eq!(Pca::fit(x.as_ref(), KeepComponents::VarianceFraction(first + 1e-9)).unwrap().n_components(), 2);
        assert_eq!(Pca::fit(x.as_ref(), KeepComponents::VarianceFraction(1.0)).unwrap().n_components(), 3);
        for f in [0.0, -0.5, 1.5, f64::NAN] {
            assert!(matches!(
                Pca::fit(x.as_ref(), KeepComponents::VarianceFraction(f)),
                Err(LinalgError::InvalidVarianceFraction(_))
            ));
        }
    }

    #[test]
    fn constant_data_is_an_error() {
        let x = Mat::from_fn(10, 2, |_, _| 1.5);
        assert!(matches!(Pca::fit(x.as_ref(), KeepComponents::All), Err(LinalgError::NoVariance { n: 10 })));
    }

    #[test]
    fn the_varying_columns_decomposition_is_the_full_one() {
        // Columns 1, 3 and 4 never change (a frame's background); the others vary.
        let x = Mat::from_fn(40, 6, |i, j| match j {
            1 | 3 | 4 => 7.0,
            _ => ((i * (j + 3) * 31) % 17) as f64 + (i as f64 * 0.1 * j as f64).sin(),
        });
        let n = x.nrows();
        let mean: Vec<f64> = (0..6).map(|j| (0..n).map(|i| x[(i, j)]).sum::<f64>() / n as f64).collect();
        let centred = Mat::from_fn(n, 6, |i, j| x[(i, j)] - mean[j]);
        let cov = centred.transpose() * &centred * faer::Scale(1.0 / (n - 1) as f64);
        let full = Pca::fit(x.as_ref(), KeepComponents::All).unwrap();
        let part = Pca::fit_varying_columns(&cov, mean, n, KeepComponents::All).unwrap();
        assert_eq!(part.n_components(), 3);
        assert_eq!(full.n_components(), 3);
        for (a, b) in full.variances().iter().zip(part.variances()) {
            assert!((a - b).abs() <= 1e-10 * a, "{a} {b}");
        }
        let (pf, pp) = (full.project(x.as_ref()).unwrap(), part.project(x.as_ref()).unwrap());
        for i in 0..n {
            for c in 0..3 {
                assert!((pf[(i, c)] - pp[(i, c)]).abs() <= 1e-9 * (1.0 + pf[(i, c)].abs()), "{i} {c}");
            }
        }
        // Nothing varies: no variance, as from the full decomposition.
        let flat = Mat::from_fn(5, 3, |_, _| 2.0);
        assert!(matches!(
            Pca::fit_varying_columns(&Mat::zeros(3, 3), vec![2.0; 3], 5, KeepComponents::All),
            Err(LinalgError::NoVariance { n: 5 })
        ));
        assert!(Pca::fit(flat.as_ref(), KeepComponents::All).is_err());
    }

    #[test]
    fn fewer_samples_than_dimensions() {
        let x = Mat::from_fn(3, 6, |i, j| ((i + 1) * (j + 2)) as f64 + (i * j * j) as f64);
        let w = Whitening::fit(x.as_ref(), KeepComponents::All).unwrap();
        assert!(w.n_components() <= 2);
        assert!(w.apply(x.as_ref()).unwrap().col(0).iter().all(|v| v.is_finite()));
    }
}
