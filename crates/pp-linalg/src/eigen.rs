//! Symmetric eigenproblems with reproducible output: ordinary ones (`M v = lambda v`) and
//! generalised ones (`R v = lambda T v` with `T` positive definite), the closed-form step of
//! the linear baselines (TICA and the linear predictive projection).
//!
//! Eigenvalues come in decreasing order and each eigenvector's sign is fixed (its
//! largest-magnitude entry is positive; the first such entry on ties), as in [`Pca`](crate::Pca).
//! faer's routine runs on the calling thread, so the output never depends on a thread count
//! (the proto-value functions of `pp-lspi` decompose matrices of hundreds of rows, where
//! faer would otherwise split the work over rayon's threads).
use crate::error::{LinalgError, Result};
use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors};
use faer::{Mat, MatRef, Par};

/// Relative eigenvalue below which a positive semi-definite matrix counts as singular.
pub const SINGULAR_EIGENVALUE: f64 = 1e-10;

/// The eigendecomposition of a symmetric matrix.
#[derive(Debug, Clone)]
pub struct SymmetricEigen {
    /// Eigenvalues, decreasing.
    values: Vec<f64>,
    /// `k x k`: row `i` is the unit eigenvector of `values[i]`.
    vectors: Mat<f64>,
}

impl SymmetricEigen {
    /// Eigenvalues, decreasing.
    pub fn values(&self) -> &[f64] {
        &self.values
    }
    /// Row `i` is the eigenvector of `values()[i]` (unit length, sign fixed).
    pub fn vectors(&self) -> MatRef<'_, f64> {
        self.vectors.as_ref()
    }
}

fn check_square(what: &'static str, m: MatRef<'_, f64>) -> Result<()> {
    if m.nrows() == 0 {
        return Err(LinalgError::Empty(what));
    }
    if m.nrows() != m.ncols() {
        return Err(LinalgError::ColumnMismatch { what, expected: m.nrows(), found: m.ncols() });
    }
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if !m[(i, j)].is_finite() {
                return Err(LinalgError::NonFinite { what, row: i, col: j, value: m[(i, j)] });
            }
        }
    }
    Ok(())
}

/// Flips `v` so that its largest-magnitude entry (the first on ties) is positive.
fn fix_sign(v: &mut [f64]) {
    let pivot = (0..v.len()).max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs()).then(b.cmp(&a))).unwrap_or(0);
    if v[pivot] < 0.0 {
        v.iter_mut().for_each(|x| *x = -*x);
    }
}

/// Eigenvalues (decreasing) and sign-fixed unit eigenvectors of the symmetric matrix `m`
/// (only its lower triangle is read).
///
/// Errors: `m` empty, not square or not finite.
///
/// ```
/// use pp_linalg::{Mat, symmetric_eigen};
/// let m = Mat::from_fn(2, 2, |i, j| if i == j { 2.0 } else { 1.0 });
/// let e = symmetric_eigen(m.as_ref()).unwrap();
/// assert!((e.values()[0] - 3.0).abs() < 1e-12 && (e.values()[1] - 1.0).abs() < 1e-12);
/// let v = e.vectors();
/// assert!((v[(0, 0)] - v[(0, 1)]).abs() < 1e-12);
/// ```
pub fn symmetric_eigen(m: MatRef<'_, f64>) -> Result<SymmetricEigen> {
    check_square("symmetric matrix", m)?;
    let k = m.nrows();
    // Symmetrise explicitly, so that only the lower triangle matters and rounding in the
    // caller's products cannot make the answer depend on which triangle faer reads.
    let sym = Mat::from_fn(k, k, |i, j| if i >= j { m[(i, j)] } else { m[(j, i)] });
    let (mut s, mut u) = (Diag::<f64>::zeros(k), Mat::<f64>::zeros(k, k));
    let mut mem =
        MemBuffer::new(evd::self_adjoint_evd_scratch::<f64>(k, ComputeEigenvectors::Yes, Par::Seq, Default::default()));
    let done = evd::self_adjoint_evd(
        sym.as_ref(),
        s.as_mut(),
        Some(u.as_mut()),
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    );
    crate::clear_upper_registers();
    done.map_err(|_| LinalgError::NoConvergence("symmetric eigendecomposition"))?;
    let s = s.column_vector();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| s[b].total_cmp(&s[a]).then(a.cmp(&b)));
    let mut vectors = Mat::zeros(k, k);
    let mut values = Vec::with_capacity(k);
    for (r, &c) in order.iter().enumerate() {
        let mut v: Vec<f64> = (0..k).map(|j| u[(j, c)]).collect();
        fix_sign(&mut v);
        for (j, x) in v.into_iter().enumerate() {
            vectors[(r, j)] = x;
        }
        values.push(s[c]);
    }
    Ok(SymmetricEigen { values, vectors })
}

/// The generalised symmetric eigenproblem `R v = lambda T v` with `T` symmetric positive
/// definite: eigenvalues decreasing, and row `i` of `vectors()` the eigenvector of
/// `values()[i]`, normalised so that `v^T T v = 1` (the eigenvectors are `T`-orthonormal), sign
/// fixed. Solved as the ordinary problem of `T^{-1/2} R T^{-1/2}`.
///
/// Errors: inputs empty, not square, of different sizes or not finite, and
/// [`LinalgError::Singular`] when `T` has an eigenvalue at or below [`SINGULAR_EIGENVALUE`]
/// times its largest (the directions it weighs have no variance).
///
/// ```
/// use pp_linalg::{Mat, generalized_symmetric_eigen};
/// // R = diag(1, 4), T = diag(2, 1): eigenvalues 4 and 1/2.
/// let r = Mat::from_fn(2, 2, |i, j| if i == j { [1.0, 4.0][i] } else { 0.0 });
/// let t = Mat::from_fn(2, 2, |i, j| if i == j { [2.0, 1.0][i] } else { 0.0 });
/// let e = generalized_symmetric_eigen(r.as_ref(), t.as_ref(), "T").unwrap();
/// assert!((e.values()[0] - 4.0).abs() < 1e-12 && (e.values()[1] - 0.5).abs() < 1e-12);
/// assert!((e.vectors()[(1, 0)] - 0.5f64.sqrt()).abs() < 1e-12);
/// ```
pub fn generalized_symmetric_eigen(
    r: MatRef<'_, f64>,
    t: MatRef<'_, f64>,
    what: &'static str,
) -> Result<SymmetricEigen> {
    check_square("generalised eigenproblem's left matrix", r)?;
    check_square(what, t)?;
    if r.nrows() != t.nrows() {
        return Err(LinalgError::ColumnMismatch { what, expected: r.nrows(), found: t.nrows() });
    }
    let k = t.nrows();
    let te = symmetric_eigen(t)?;
    let top = te.values[0];
    let smallest = te.values[k - 1];
    if top.is_nan() || top <= 0.0 || smallest <= SINGULAR_EIGENVALUE * top {
        return Err(LinalgError::Singular { what, smallest, largest: top });
    }
    // T^{-1/2} = Q diag(lambda^{-1/2}) Q^T, with Q's columns the rows of te.vectors.
    let q = te.vectors();
    let inv_sqrt = Mat::from_fn(k, k, |i, j| (0..k).map(|c| q[(c, i)] * q[(c, j)] / te.values[c].sqrt()).sum::<f64>());
    let mut m = Mat::zeros(k, k);
    let mut tmp = Mat::zeros(k, k);
    crate::matmul(tmp.as_mut(), faer::Accum::Replace, inv_sqrt.as_ref(), r, 1.0);
    crate::matmul(m.as_mut(), faer::Accum::Replace, tmp.as_ref(), inv_sqrt.as_ref(), 1.0);
    let me = symmetric_eigen(m.as_ref())?;
    let mut vectors = Mat::zeros(k, k);
    for row in 0..k {
        let mut v: Vec<f64> = (0..k).map(|j| (0..k).map(|c| inv_sqrt[(j, c)] * me.vectors[(row, c)]).sum()).collect();
        fix_sign(&mut v);
        for (j, x) in v.into_iter().enumerate() {
            vectors[(row, j)] = x;
        }
    }
    Ok(SymmetricEigen { values: me.values, vectors })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sym(k: usize, f: impl Fn(usize, usize) -> f64) -> Mat<f64> {
        Mat::from_fn(k, k, |i, j| if i >= j { f(i, j) } else { f(j, i) })
    }

    #[test]
    fn eigenpairs_satisfy_the_equation_and_signs_are_fixed() {
        let m = sym(4, |i, j| ((i * 3 + j * 5) % 7) as f64 - 2.0 + if i == j { 3.0 } else { 0.0 });
        let e = symmetric_eigen(m.as_ref()).unwrap();
        assert!(e.values().windows(2).all(|w| w[0] >= w[1]));
        for r in 0..4 {
            let v = e.vectors().row(r);
            for i in 0..4 {
                let mv: f64 = (0..4).map(|j| m[(i, j)] * v[j]).sum();
                assert!((mv - e.values()[r] * v[i]).abs() < 1e-10);
            }
            let big = (0..4).map(|j| v[j]).max_by(|a, b| a.abs().total_cmp(&b.abs())).unwrap();
            assert!(big > 0.0);
        }
        let neg = Mat::from_fn(4, 4, |i, j| -m[(i, j)]);
        let f = symmetric_eigen(neg.as_ref()).unwrap();
        for r in 0..4 {
            assert!((f.values()[r] + e.values()[3 - r]).abs() < 1e-10);
        }
    }

    #[test]
    fn generalised_pairs_are_t_orthonormal() {
        let r = sym(3, |i, j| ((i + 2 * j) % 5) as f64 * 0.3 + if i == j { 1.0 } else { 0.0 });
        let t = sym(3, |i, j| if i == j { 2.0 + i as f64 } else { 0.4 });
        let e = generalized_symmetric_eigen(r.as_ref(), t.as_ref(), "T").unwrap();
        let v = e.vectors();
        for a in 0..3 {
            for i in 0..3 {
                let rv: f64 = (0..3).map(|j| r[(i, j)] * v[(a, j)]).sum();
                let tv: f64 = (0..3).map(|j| t[(i, j)] * v[(a, j)]).sum();
                assert!((rv - e.values()[a] * tv).abs() < 1e-10);
            }
            for b in 0..3 {
                let g: f64 = (0..3).map(|i| (0..3).map(|j| v[(a, i)] * t[(i, j)] * v[(b, j)]).sum::<f64>()).sum();
                assert!((g - if a == b { 1.0 } else { 0.0 }).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn singular_and_malformed_inputs_are_errors() {
        let r = sym(2, |_, _| 1.0);
        let t = sym(2, |_, _| 1.0);
        assert!(matches!(generalized_symmetric_eigen(r.as_ref(), t.as_ref(), "T"), Err(LinalgError::Singular { .. })));
        let wide = Mat::<f64>::zeros(2, 3);
        assert!(symmetric_eigen(wide.as_ref()).is_err());
        let nan = sym(2, |_, _| f64::NAN);
        assert!(matches!(symmetric_eigen(nan.as_ref()), Err(LinalgError::NonFinite { .. })));
        assert!(matches!(symmetric_eigen(Mat::<f64>::zeros(0, 0).as_ref()), Err(LinalgError::Empty(_))));
    }
}
