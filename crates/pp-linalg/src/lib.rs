//! Linear-algebra glue over [`faer`] shared by the predictive-projections crates.
//!
//! The pipeline's data steps live here, each in a module named after it:
//!
//! * [`transitions`]: a validated batch of `(s, a, r, s', terminal)` samples and its action partitions;
//! * [`whiten`]: PCA and PCA whitening (components by decreasing variance, fixed signs,
//!   rank deficiency handled explicitly);
//! * [`randomized`]: the randomized PCA solver for wide data (camera frames), and
//!   [`PcaSolver`], the choice between it and the exact one;
//! * [`rows`]: data read a block of rows at a time ([`Rows`]; row-major `u8`, `f32` or `f64`
//!   slices through [`RowMajor`]);
//! * [`eigen`]: symmetric and generalised symmetric eigenproblems (decreasing eigenvalues,
//!   fixed signs), for the linear baselines;
//! * [`orthonormal`]: Gram-Schmidt orthonormalisation of the rows of a matrix;
//! * [`scale`]: unit-box scaling fitted on training points and applied to new ones;
//! * [`decompose`]: LU and SVD of small square systems, on the calling thread;
//! * [`serde_mat`]: (de)serialisation of faer matrices as nested row arrays.
//!
//! ```
//! use pp_linalg::{Transitions, Mat};
//! let s = Mat::from_fn(4, 2, |i, j| (i + j) as f64);
//! let s2 = Mat::from_fn(4, 2, |i, j| (i * j) as f64);
//! let t = Transitions::new(s, vec![0, 1, 0, 1], vec![0.0; 4], s2, vec![false; 4], 2).unwrap();
//! assert_eq!(t.partitions(), vec![vec![0, 2], vec![1, 3]]);
//! ```
pub mod decompose;
pub mod eigen;
pub mod error;
pub mod orthonormal;
pub mod randomized;
pub mod rows;
pub mod scale;
pub mod serde_mat;
pub mod transitions;
pub mod whiten;

pub use decompose::{Lu, Svd};
pub use eigen::{SymmetricEigen, generalized_symmetric_eigen, symmetric_eigen};
pub use error::{LinalgError, Result};
use faer::Par;
pub use faer::{Accum, Mat, MatMut, MatRef};
pub use orthonormal::{gram_schmidt_rows, gram_schmidt_rows_in_place};
pub use randomized::{AUTO_MIN_FEATURES, AUTO_SEED, DEFAULT_OVERSAMPLING, PcaSolver};
pub use rows::{Element, RowMajor, Rows};
pub use scale::UnitBox;
pub use transitions::{Transitions, TransitionsBuilder, TransitionsView, check_finite};
pub use whiten::{KeepComponents, Pca, Whitening};

/// `dst = alpha * lhs * rhs` (or `dst += ...` with [`Accum::Add`]) on the calling thread, so
/// the sums never depend on a thread count; afterwards the AVX registers' upper halves are
/// marked clean, so that the scalar code that follows runs at full speed (see [`decompose`]).
pub fn matmul(dst: MatMut<'_, f64>, accum: Accum, lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>, alpha: f64) {
    faer::linalg::matmul::matmul(dst, accum, lhs, rhs, alpha, Par::Seq);
    clear_upper_registers();
}

/// Marks the upper halves of the AVX registers clean (`vzeroupper`) where the CPU has AVX.
///
/// faer's vectorised routines can return with those halves in use; until they are cleared,
/// every scalar floating-point instruction that follows on the same thread carries a false
/// dependency and runs several times slower (see docs/performance.md, section "Objective +
/// gradient"). Every wrapper of a faer product, factorisation or decomposition in this crate
/// ([`matmul`], [`Lu`], [`Svd`], PCA) calls it before returning to scalar work; it costs a few
/// cycles. Other crates reach faer's routines through those wrappers, so this stays internal.
#[inline]
pub(crate) fn clear_upper_registers() {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX, which is all `vzeroupper` needs; it changes no values that
        // compiled code holds (the compiler keeps nothing in upper halves across this call).
        unsafe { std::arch::x86_64::_mm256_zeroupper() }
    }
}

/// Copies the rows of a column-major faer matrix into one row-major `Vec` (`n * ncols` values).
pub fn to_row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    let (n, c) = (m.nrows(), m.ncols());
    let mut out = Vec::with_capacity(n * c);
    for i in 0..n {
        for j in 0..c {
            out.push(m[(i, j)]);
        }
    }
    out
}

/// Builds an `nrows x ncols` matrix from row-major values.
///
/// # Panics
/// If `values.len() != nrows * ncols` (a programming error, not a data error).
#[track_caller]
pub fn from_row_major(nrows: usize, ncols: usize, values: &[f64]) -> Mat<f64> {
    assert_eq!(values.len(), nrows * ncols, "row-major buffer has the wrong length");
    Mat::from_fn(nrows, ncols, |i, j| values[i * ncols + j])
}
