//! The directions of the next states that the action alone sets
//! ([`FitParams::action_echo`](crate::FitParams::action_echo)):
//! found by a generalised eigenproblem and left out before the fit.
use crate::error::{CoreError, Result};
use crate::trace::ActionEchoTrace;
use crate::vector::{dot, norm};
use faer::{Mat, MatRef};
use pp_linalg::{Accum, Transitions, generalized_symmetric_eigen, matmul};

/// What [`action_echo`] found: the trace, and (when a direction was left out) the `k x k'`
/// matrix with orthonormal columns that spans the rows `A` may have.
pub(super) struct Echo {
    pub(super) trace: ActionEchoTrace,
    pub(super) basis: Option<Mat<f64>>,
}

/// The shares of the next states' variance between the actions' means, direction by direction
/// (the generalised eigenvalues of the between-action covariance `B` against the next states'
/// covariance `T`, both on `data`'s coordinates), and the basis of the rows orthogonal in `T`
/// to every direction whose share is at least `share`.
///
/// A row `r` reads `r s'`; its share is `r B r / r T r`. The generalised eigenvectors `v_i`
/// diagonalise both, so the rows whose reading moves with the action by at most the kept
/// shares are the span of the kept `v_i`: the vectors orthogonal to `T v_i` for every dropped
/// `i`. The basis is that complement, built by Gram-Schmidt from the coordinate axes in order,
/// so its first columns stay near the leading (whitened) principal components and `[I 0]`
/// keeps its meaning.
pub(super) fn action_echo(data: &Transitions, share: f64, n_components: usize) -> Result<Echo> {
    let (n, k) = (data.len(), data.n_features());
    let s2 = data.next_states();
    let mean: Vec<f64> = (0..k).map(|j| (0..n).map(|i| s2[(i, j)]).sum::<f64>() / n as f64).collect();
    let centred = Mat::from_fn(n, k, |i, j| s2[(i, j)] - mean[j]);
    let mut t = Mat::zeros(k, k);
    matmul(t.as_mut(), Accum::Replace, centred.transpose(), centred.as_ref(), 1.0 / n as f64);
    // A direction in which the next states do not vary at all has no share; a ridge of 1e-8
    // of the largest variance keeps T invertible there without moving the others' shares.
    let top = (0..k).map(|j| t[(j, j)]).fold(0.0, f64::max);
    for j in 0..k {
        t[(j, j)] += 1e-8 * top;
    }
    let mut b = Mat::zeros(k, k);
    for part in data.partitions().iter().filter(|p| !p.is_empty()) {
        let w = part.len() as f64 / n as f64;
        let dev: Vec<f64> =
            (0..k).map(|j| part.iter().map(|&i| centred[(i, j)]).sum::<f64>() / part.len() as f64).collect();
        for r in 0..k {
            for c in 0..k {
                b[(r, c)] += w * dev[r] * dev[c];
            }
        }
    }
    let eigen = generalized_symmetric_eigen(b.as_ref(), t.as_ref(), "the next states' covariance")?;
    let values = eigen.values();
    let dropped: Vec<f64> = values.iter().copied().take_while(|&v| v >= share).collect();
    let largest_kept = values.get(dropped.len()).copied().unwrap_or(0.0).max(0.0);
    let trace = ActionEchoTrace { share, dropped: dropped.clone(), largest_kept };
    if dropped.is_empty() {
        return Ok(Echo { trace, basis: None });
    }
    let remaining = k - dropped.len();
    if remaining < n_components {
        return Err(CoreError::ActionEchoTooWide { share, dropped: dropped.len(), width: k, remaining, n_components });
    }
    // The rows to avoid: T v_i for the dropped i (eigen.vectors() holds v_i as row i).
    let v = eigen.vectors();
    let mut avoid: Vec<Vec<f64>> = Vec::with_capacity(dropped.len());
    for i in 0..dropped.len() {
        let mut u: Vec<f64> = (0..k).map(|r| (0..k).map(|c| t[(r, c)] * v[(i, c)]).sum()).collect();
        project_out(&mut u, &avoid);
        normalise(&mut u);
        avoid.push(u);
    }
    let mut kept: Vec<Vec<f64>> = Vec::with_capacity(remaining);
    for axis in 0..k {
        if kept.len() == remaining {
            break;
        }
        let mut u: Vec<f64> = (0..k).map(|j| if j == axis { 1.0 } else { 0.0 }).collect();
        project_out(&mut u, &avoid);
        project_out(&mut u, &kept);
        // An axis (nearly) inside the span already taken adds nothing new.
        if norm(&u) > 1e-6 {
            normalise(&mut u);
            kept.push(u);
        }
    }
    debug_assert_eq!(kept.len(), remaining);
    let basis = Mat::from_fn(k, kept.len(), |r, c| kept[c][r]);
    Ok(Echo { trace, basis: Some(basis) })
}

/// `u` made orthogonal to the orthonormal `against` (twice, for rounding).
fn project_out(u: &mut [f64], against: &[Vec<f64>]) {
    for _ in 0..2 {
        for q in against {
            let along = dot(u, q);
            u.iter_mut().zip(q).for_each(|(a, b)| *a -= along * b);
        }
    }
}

fn normalise(u: &mut [f64]) {
    let len = norm(u);
    if len > 0.0 {
        u.iter_mut().for_each(|a| *a /= len);
    }
}

/// The data on the coordinates `s P` (states and next states; `basis`: `P`, `k x k'`).
pub(super) fn reduce(data: &Transitions, basis: &Mat<f64>) -> Result<Transitions> {
    Ok(data.map_states(|m| onto(m, basis))?)
}

/// `a P`: rows (or states) of the whole coordinates on the reduced ones.
pub(super) fn onto(a: MatRef<'_, f64>, basis: &Mat<f64>) -> Mat<f64> {
    let mut out = Mat::zeros(a.nrows(), basis.ncols());
    matmul(out.as_mut(), Accum::Replace, a, basis.as_ref(), 1.0);
    out
}

/// `A_P P^T`: rows fitted on the reduced coordinates, on the whole ones.
pub(super) fn lift(a_p: &Mat<f64>, basis: &Mat<f64>) -> Mat<f64> {
    let mut a = Mat::zeros(a_p.nrows(), basis.nrows());
    matmul(a.as_mut(), Accum::Replace, a_p.as_ref(), basis.transpose(), 1.0);
    a
}
