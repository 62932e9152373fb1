//! Dense factorisations of small square systems on the calling thread: LU with partial
//! pivoting and the singular value decomposition.
//!
//! Each runs faer's routine sequentially (so the results never depend on a thread count) and
//! then marks the AVX registers' upper halves clean, as [`matmul`](crate::matmul) does: faer's
//! vectorised code can return with them in use, and every scalar floating-point instruction
//! that follows on the thread then carries a false dependency and runs several times slower.
//!
//! ```
//! use pp_linalg::{Lu, Mat};
//! let a = Mat::from_fn(2, 2, |i, j| [[4.0, 1.0], [2.0, 3.0]][i][j]);
//! let b = Mat::from_fn(2, 1, |i, _| [9.0, 11.0][i]);
//! let x = Lu::new(a.as_ref()).solve(b.as_ref());
//! assert!((x[(0, 0)] - 1.6).abs() < 1e-12 && (x[(1, 0)] - 2.6).abs() < 1e-12);
//! ```
use crate::clear_upper_registers;
use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor as lu_factor, solve as lu_solve};
use faer::linalg::svd::{self as faer_svd, ComputeSvdVectors};
use faer::perm::PermRef;
use faer::{Mat, MatRef, Par};

/// The LU factorisation `P A = L U` of a square matrix, with partial (row) pivoting.
#[derive(Debug, Clone)]
pub struct Lu {
    /// `L` (unit lower triangle, diagonal implied) and `U` (upper triangle) in one matrix.
    factors: Mat<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
}

impl Lu {
    /// Factors the square matrix `a`.
    ///
    /// # Panics
    /// If `a` is not square (a programming error of the caller).
    #[track_caller]
    pub fn new(a: MatRef<'_, f64>) -> Self {
        assert_eq!(a.nrows(), a.ncols(), "LU needs a square matrix");
        let n = a.nrows();
        let mut factors = a.to_owned();
        let (mut perm, mut perm_inv) = (vec![0usize; n], vec![0usize; n]);
        let mut mem = MemBuffer::new(lu_factor::lu_in_place_scratch::<usize, f64>(n, n, Par::Seq, Default::default()));
        lu_factor::lu_in_place(
            factors.as_mut(),
            &mut perm,
            &mut perm_inv,
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        );
        clear_upper_registers();
        Self { factors, perm, perm_inv }
    }

    /// The diagonal of `U`, the pivots (a relatively tiny one means `a` is numerically
    /// singular, and [`solve`](Self::solve)'s result is not to be trusted).
    pub fn pivots(&self) -> Vec<f64> {
        (0..self.factors.nrows()).map(|i| self.factors[(i, i)]).collect()
    }

    /// `x` with `a x = b`, for `b` with as many rows as `a`.
    ///
    /// # Panics
    /// If `b` has a different number of rows (a programming error of the caller).
    #[track_caller]
    pub fn solve(&self, b: MatRef<'_, f64>) -> Mat<f64> {
        let n = self.factors.nrows();
        assert_eq!(b.nrows(), n, "the right-hand side needs as many rows as the matrix");
        let perm = PermRef::new_checked(&self.perm, &self.perm_inv, n);
        let mut x = b.to_owned();
        let mut mem = MemBuffer::new(lu_solve::solve_in_place_scratch::<usize, f64>(n, x.ncols(), Par::Seq));
        let f = self.factors.as_ref();
        lu_solve::solve_in_place(f, f, perm, x.as_mut(), Par::Seq, MemStack::new(&mut mem));
        clear_upper_registers();
        x
    }
}

/// The singular value decomposition `A = U diag(s) V^T` of a square matrix.
#[derive(Debug, Clone)]
pub struct Svd {
    /// The singular values, in faer's order (non-increasing).
    pub s: Vec<f64>,
    /// The left singular vectors, one per column.
    pub u: Mat<f64>,
    /// The right singular vectors, one per column.
    pub v: Mat<f64>,
}

impl Svd {
    /// The full SVD of the square matrix `a`; `None` if the iteration did not converge.
    ///
    /// # Panics
    /// If `a` is not square (a programming error of the caller).
    #[track_caller]
    pub fn new(a: MatRef<'_, f64>) -> Option<Self> {
        assert_eq!(a.nrows(), a.ncols(), "this SVD needs a square matrix");
        let n = a.nrows();
        let (mut s, mut u, mut v) = (Diag::<f64>::zeros(n), Mat::<f64>::zeros(n, n), Mat::<f64>::zeros(n, n));
        let mut mem = MemBuffer::new(faer_svd::svd_scratch::<f64>(
            n,
            n,
            ComputeSvdVectors::Full,
            ComputeSvdVectors::Full,
            Par::Seq,
            Default::default(),
        ));
        let done = faer_svd::svd(
            a,
            s.as_mut(),
            Some(u.as_mut()),
            Some(v.as_mut()),
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        );
        clear_upper_registers();
        done.ok()?;
        let s = s.column_vector();
        Some(Self { s: (0..n).map(|i| s[i]).collect(), u, v })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn system() -> (Mat<f64>, Mat<f64>) {
        let a = Mat::from_fn(4, 4, |i, j| 1.0 / (1 + i + j) as f64 + if i == j { 2.0 } else { 0.0 });
        let b = Mat::from_fn(4, 1, |i, _| i as f64 - 1.5);
        (a, b)
    }

    #[test]
    fn lu_solves_the_system() {
        let (a, b) = system();
        let lu = Lu::new(a.as_ref());
        assert!(lu.pivots().iter().all(|p| p.abs() > 1.0));
        let x = lu.solve(b.as_ref());
        let r = &a * &x - &b;
        assert!((0..4).all(|i| r[(i, 0)].abs() < 1e-12), "{r:?}");
    }

    #[test]
    fn svd_reconstructs_the_matrix() {
        let (a, _) = system();
        let svd = Svd::new(a.as_ref()).unwrap();
        assert!(svd.s.windows(2).all(|w| w[0] >= w[1]));
        let back = Mat::from_fn(4, 4, |i, j| (0..4).map(|c| svd.u[(i, c)] * svd.s[c] * svd.v[(j, c)]).sum::<f64>());
        assert!((0..4).all(|i| (0..4).all(|j| (back[(i, j)] - a[(i, j)]).abs() < 1e-12)));
    }
}
