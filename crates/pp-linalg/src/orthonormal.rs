//! Gram-Schmidt orthonormalisation of the rows of a matrix (the paper's step after the fit).
use crate::error::{LinalgError, Result};
use faer::{Mat, MatRef};

/// Returns a matrix with orthonormal rows spanning the same row space as `a`, row by row
/// (modified Gram-Schmidt with one re-orthogonalisation pass, so row `i` of the result lies in
/// the span of rows `0..=i` of `a`).
///
/// Errors with [`LinalgError::DependentRows`] when a row is (numerically) in the span of the
/// rows before it.
///
/// ```
/// use pp_linalg::{gram_schmidt_rows, Mat};
/// let a = Mat::from_fn(2, 3, |i, j| (1 + i * 3 + j) as f64);
/// let q = gram_schmidt_rows(a.as_ref()).unwrap();
/// let g = &q * q.transpose();
/// assert!((g[(0, 0)] - 1.0).abs() < 1e-12 && g[(0, 1)].abs() < 1e-12);
/// ```
pub fn gram_schmidt_rows(a: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let (rows, cols) = (a.nrows(), a.ncols());
    let mut q = crate::to_row_major(a);
    gram_schmidt_rows_in_place(&mut q, rows, cols)?;
    Ok(crate::from_row_major(rows, cols, &q))
}

/// [`gram_schmidt_rows`] on a row-major `rows x cols` matrix in place (for callers that keep
/// matrices as flat vectors, such as a minimiser's retraction): the same arithmetic, the same
/// bits. On an error `q` is left part-way.
///
/// ```
/// use pp_linalg::gram_schmidt_rows_in_place;
/// let mut q = [3.0, 4.0, 1.0, 0.0];
/// gram_schmidt_rows_in_place(&mut q, 2, 2).unwrap();
/// assert!((q[0] - 0.6).abs() < 1e-15 && (q[2] * 0.6 + q[3] * 0.8).abs() < 1e-15);
/// ```
///
/// Errors: [`LinalgError::DependentRows`] as [`gram_schmidt_rows`] (a row that is zero or not
/// finite among them); `q` without `rows * cols` entries is a programming error (panics).
pub fn gram_schmidt_rows_in_place(q: &mut [f64], rows: usize, cols: usize) -> Result<()> {
    assert_eq!(q.len(), rows * cols, "gram_schmidt_rows_in_place: q must hold rows * cols values");
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    for i in 0..rows {
        let original = norm(&q[i * cols..(i + 1) * cols]);
        for _pass in 0..2 {
            for p in 0..i {
                let dot: f64 = (0..cols).map(|j| q[i * cols + j] * q[p * cols + j]).sum();
                for j in 0..cols {
                    q[i * cols + j] -= dot * q[p * cols + j];
                }
            }
        }
        let left = norm(&q[i * cols..(i + 1) * cols]);
        if !left.is_finite() || left <= 1e-10 * original.max(f64::MIN_POSITIVE) {
            return Err(LinalgError::DependentRows { row: i });
        }
        q[i * cols..(i + 1) * cols].iter_mut().for_each(|v| *v /= left);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dependent_rows_are_an_error() {
        let a = Mat::from_fn(2, 3, |i, j| ((i + 1) * (j + 1)) as f64);
        assert_eq!(gram_schmidt_rows(a.as_ref()).unwrap_err(), LinalgError::DependentRows { row: 1 });
    }

    #[test]
    fn keeps_first_direction() {
        let a = Mat::from_fn(2, 2, |i, j| if i == 0 { [3.0, 4.0][j] } else { [1.0, 0.0][j] });
        let q = gram_schmidt_rows(a.as_ref()).unwrap();
        assert!((q[(0, 0)] - 0.6).abs() < 1e-15 && (q[(0, 1)] - 0.8).abs() < 1e-15);
        assert!((q[(1, 0)] * 0.6 + q[(1, 1)] * 0.8).abs() < 1e-15);
    }
}
