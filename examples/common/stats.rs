//! The examples' statistics: the mean of a sequence, and the canonical correlations between two
//! sets of variables measured on the same samples (confidence intervals: `pp::report::Summary`).
use pp::linalg::{Mat, MatRef};

/// The mean of `values`, summed in order from 0 (NaN when there are none).
pub fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    s / n as f64
}

/// The canonical correlations between the columns of `x` (`n x p`) and of `y` (`n x q`),
/// largest first (`min(p, q)` values in `[0, 1]`).
///
/// They are the singular values of `Lx^-1 Cxy Ly^-T`, where `Cxy` is the cross-covariance and
/// `Lx`, `Ly` are the Cholesky factors of the two covariances. All are 1 exactly when the
/// column spaces of the centred `x` and `y` coincide, i.e. when `x` is an invertible linear
/// function of `y`. The sums run sequentially, so the result does not depend on threads.
pub fn canonical_correlations(x: MatRef<'_, f64>, y: MatRef<'_, f64>) -> Vec<f64> {
    assert_eq!(x.nrows(), y.nrows(), "canonical correlations need paired samples");
    let cxx = covariance(x, x);
    let cyy = covariance(y, y);
    let cxy = covariance(x, y);
    let (lx, ly) = (cholesky(&cxx), cholesky(&cyy));
    // M = Lx^-1 Cxy Ly^-T: solve Lx T = Cxy, then Ly M^T = T^T.
    let t = forward_solve(&lx, &cxy);
    let m = forward_solve(&ly, &t.transpose().to_owned()).transpose().to_owned();
    let mut s = m.singular_values().expect("a small SVD converges");
    s.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
    s
}

fn covariance(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let n = a.nrows();
    let mean = |m: MatRef<'_, f64>, j: usize| (0..n).map(|i| m[(i, j)]).sum::<f64>() / n as f64;
    let (ma, mb): (Vec<f64>, Vec<f64>) =
        ((0..a.ncols()).map(|j| mean(a, j)).collect(), (0..b.ncols()).map(|j| mean(b, j)).collect());
    Mat::from_fn(a.ncols(), b.ncols(), |p, q| {
        (0..n).map(|i| (a[(i, p)] - ma[p]) * (b[(i, q)] - mb[q])).sum::<f64>() / n as f64
    })
}

/// Lower Cholesky factor of a small symmetric positive definite matrix.
fn cholesky(c: &Mat<f64>) -> Mat<f64> {
    let k = c.nrows();
    let mut l = Mat::<f64>::zeros(k, k);
    for i in 0..k {
        for j in 0..=i {
            let s: f64 = c[(i, j)] - (0..j).map(|p| l[(i, p)] * l[(j, p)]).sum::<f64>();
            l[(i, j)] = if i == j { s.max(f64::MIN_POSITIVE).sqrt() } else { s / l[(j, j)] };
        }
    }
    l
}

/// Solves `L X = B` for lower-triangular `L`.
fn forward_solve(l: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
    let mut x = b.clone();
    for c in 0..b.ncols() {
        for i in 0..l.nrows() {
            let s: f64 = x[(i, c)] - (0..i).map(|p| l[(i, p)] * x[(p, c)]).sum::<f64>();
            x[(i, c)] = s / l[(i, i)];
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_images_correlate_perfectly_and_noise_does_not() {
        let y = Mat::from_fn(500, 2, |i, j| ((i * (j + 3) * 7919) % 101) as f64 / 101.0);
        let x = Mat::from_fn(500, 2, |i, j| if j == 0 { 2.0 * y[(i, 0)] - y[(i, 1)] + 3.0 } else { y[(i, 1)] * 0.5 });
        let c = canonical_correlations(x.as_ref(), y.as_ref());
        assert!(c.iter().all(|v| (v - 1.0).abs() < 1e-9), "{c:?}");
        let z = Mat::from_fn(500, 2, |i, j| ((i * (j + 11) * 104_729) % 97) as f64);
        let c = canonical_correlations(z.as_ref(), y.as_ref());
        assert!(c[0] < 0.3, "{c:?}");
    }
}
