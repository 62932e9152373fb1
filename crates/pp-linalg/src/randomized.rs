//! Randomized PCA for wide data (camera frames): the leading `k` principal directions without
//! forming the `D x D` covariance, by the randomized range finder with power iterations of
//! Halko, Martinsson & Tropp (2011, algorithms 4.4 and 5.1), as in scikit-learn's
//! `randomized_svd`.
//!
//! With `Xc` the centred data (never formed: each row block is centred as it is read) and
//! `l = min(k + oversampling, n, D)`:
//!
//! 1. draw `Omega` (`D x l`) standard normal from `Xoshiro256PlusPlus` seeded with `seed`
//!    (row by row), and form `Y = Xc Omega`;
//! 2. `q` times: `Y = Xc qr(Xc^T qr(Y))` (each `qr` keeps the orthonormal factor, so the
//!    columns never collapse onto the top direction);
//! 3. `Q = qr(Y)`, `B = Q^T Xc` (`l x D`), and the SVD of `B` (through the QR of `B^T` and
//!    the SVD of its small triangle): its right singular vectors are the principal
//!    directions, `s^2 / (n - 1)` their variances.
//!
//! Each product reads the data once, a row block at a time ([`Rows`]): with the
//! mean, `2 q + 3` passes, and memory beyond the data of `O((n + D) l)` plus one block per
//! thread. Every product runs on the calling thread at fixed block boundaries, so the result
//! depends on the seed alone, never on the number of rayon threads.
use crate::decompose::Svd;
use crate::error::{LinalgError, Result};
use crate::rows::{Blocks, Rows};
use crate::whiten::KeepComponents;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::householder;
use faer::linalg::qr::no_pivoting::factor as qr;
use faer::{Accum, Conj, Mat, Par};
use rand::{SeedableRng, rngs::Xoshiro256PlusPlus};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The oversampling `p` of [`PcaSolver::randomized`] and of [`PcaSolver::Auto`]: the sketch
/// has `k + p` columns.
pub const DEFAULT_OVERSAMPLING: usize = 10;

/// The narrowest input for which [`PcaSolver::Auto`] picks the randomized solver.
pub const AUTO_MIN_FEATURES: usize = 2048;

/// The seed [`PcaSolver::Auto`] uses when it picks the randomized solver.
pub const AUTO_SEED: u64 = 0;

/// How [`Pca::fit_with`](crate::Pca::fit_with) and [`Pca::fit_rows`](crate::Pca::fit_rows)
/// find the principal directions.
///
/// ```
/// use pp_linalg::{KeepComponents, PcaSolver};
/// let keep = KeepComponents::Count(30);
/// assert_eq!(PcaSolver::Auto.resolve(keep, 19_200), PcaSolver::randomized(0));
/// assert_eq!(PcaSolver::Auto.resolve(keep, 1200), PcaSolver::Exact);
/// assert_eq!(PcaSolver::Auto.resolve(KeepComponents::VarianceFraction(0.9), 19_200), PcaSolver::Exact);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PcaSolver {
    /// Form the `D x D` covariance and decompose it completely: `O(n D^2 + D^3)` time and
    /// `O(D^2)` memory, which camera frames make slow and, at their full size, too large
    /// (docs/performance.md measures both solvers).
    Exact,
    /// The randomized range finder (see the [module](self) documentation): `O(n D (k + p) q)`
    /// time. Needs [`KeepComponents::Count`]; anything else is
    /// [`LinalgError::RandomizedNeedsCount`].
    Randomized {
        /// Extra sketch columns `p` beyond the `k` asked for (scikit-learn's default is 10).
        oversampling: usize,
        /// Power iterations `q`; `None` picks scikit-learn's rule: 7 when `k` is below a tenth
        /// of `min(n, D)`, else 4.
        power_iterations: Option<usize>,
        /// The seed of the Gaussian test matrix; the same seed gives the same bits.
        seed: u64,
    },
    /// [`Randomized`](Self::Randomized) (oversampling [`DEFAULT_OVERSAMPLING`], default power
    /// iterations, seed [`AUTO_SEED`]) for [`KeepComponents::Count`]`(k)` on data at least
    /// [`AUTO_MIN_FEATURES`] wide with `k + 10 <= D / 4`; [`Exact`](Self::Exact) otherwise
    /// (so every fit narrower than 2048 columns, and every `All` or variance fraction, is
    /// exact). See [`resolve`](Self::resolve).
    #[default]
    Auto,
}

impl PcaSolver {
    /// The randomized solver with the default oversampling and power iterations.
    pub const fn randomized(seed: u64) -> Self {
        Self::Randomized { oversampling: DEFAULT_OVERSAMPLING, power_iterations: None, seed }
    }

    /// The solver that runs for `keep` on data `n_features` wide: [`Auto`](Self::Auto) turns
    /// into [`Exact`](Self::Exact) or [`Randomized`](Self::Randomized) by its rule; the
    /// others stay as they are.
    pub fn resolve(self, keep: KeepComponents, n_features: usize) -> Self {
        match (self, keep) {
            (Self::Auto, KeepComponents::Count(k))
                if n_features >= AUTO_MIN_FEATURES && k.saturating_add(DEFAULT_OVERSAMPLING) <= n_features / 4 =>
            {
                Self::randomized(AUTO_SEED)
            }
            (Self::Auto, _) => Self::Exact,
            (solver, _) => solver,
        }
    }
}

/// The Ritz pairs of a randomized sketch: `variances[c]` (decreasing) belongs to column `c`
/// of `directions` (`D x l`, orthonormal columns).
pub(crate) struct Sketch {
    pub(crate) variances: Vec<f64>,
    pub(crate) directions: Mat<f64>,
    /// The exact total variance: the sum of the column variances.
    pub(crate) total_variance: f64,
}

/// The sketch of `k` directions (see the module documentation), for centred data whose
/// column means are `mean`.
pub(crate) fn sketch<R: Rows + ?Sized>(
    blocks: &Blocks<'_, R>,
    mean: &[f64],
    k: usize,
    oversampling: usize,
    power_iterations: Option<usize>,
    seed: u64,
) -> Result<Sketch> {
    let (n, d) = (blocks.n_rows(), mean.len());
    let l = k.saturating_add(oversampling).min(n).min(d);
    let q = power_iterations.unwrap_or(if k.saturating_mul(10) < n.min(d) { 7 } else { 4 });
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut omega = Mat::zeros(d, l);
    for i in 0..d {
        for c in 0..l {
            omega[(i, c)] = StandardNormal.sample(&mut rng);
        }
    }
    let mut y = blocks.centred_times(mean, omega.as_ref(), None)?;
    drop(omega);
    for _ in 0..q {
        let (qy, _) = thin_qr(y);
        let z = blocks.centred_transpose_times(mean, qy.as_ref(), None);
        let (qz, _) = thin_qr(z);
        y = blocks.centred_times(mean, qz.as_ref(), None)?;
    }
    let (qy, _) = thin_qr(y);
    let mut sq = Vec::new();
    // B^T = Xc^T Q (D x l) = Q2 R, R = U S W^T: B = W S (Q2 U)^T.
    let bt = blocks.centred_transpose_times(mean, qy.as_ref(), Some(&mut sq));
    drop(qy);
    let (q2, r) = thin_qr(bt);
    let svd = Svd::new(r.as_ref()).ok_or(LinalgError::NoConvergence("randomized PCA's small SVD"))?;
    let mut directions = Mat::zeros(d, l);
    crate::matmul(directions.as_mut(), Accum::Replace, q2.as_ref(), svd.u.as_ref(), 1.0);
    let denom = (n.max(2) - 1) as f64;
    let variances = svd.s.iter().map(|s| s * s / denom).collect();
    let total_variance = sq.iter().sum::<f64>() / denom;
    Ok(Sketch { variances, directions, total_variance })
}

/// The thin QR factorisation of `a` (`m x c`, `m >= c`) on the calling thread: `Q` (`m x c`,
/// orthonormal columns) and `R` (`c x c`, upper triangular).
pub(crate) fn thin_qr(a: Mat<f64>) -> (Mat<f64>, Mat<f64>) {
    let (m, c) = a.shape();
    let size = m.min(c);
    let bs = qr::recommended_block_size::<f64>(m, c);
    let mut factors = a;
    let mut coeff = Mat::zeros(bs, size);
    let mut mem = MemBuffer::new(qr::qr_in_place_scratch::<f64>(m, c, bs, Par::Seq, Default::default()));
    qr::qr_in_place(factors.as_mut(), coeff.as_mut(), Par::Seq, MemStack::new(&mut mem), Default::default());
    let r = Mat::from_fn(size, c, |i, j| if i <= j { factors[(i, j)] } else { 0.0 });
    // The Householder basis: the strict lower part, with a unit diagonal (as faer's `Qr`).
    let basis = Mat::from_fn(m, size, |i, j| match i.cmp(&j) {
        std::cmp::Ordering::Greater => factors[(i, j)],
        std::cmp::Ordering::Equal => 1.0,
        std::cmp::Ordering::Less => 0.0,
    });
    drop(factors);
    let mut q = Mat::identity(m, size);
    let mut mem =
        MemBuffer::new(householder::apply_block_householder_sequence_on_the_left_in_place_scratch::<f64>(m, bs, size));
    householder::apply_block_householder_sequence_on_the_left_in_place_with_conj(
        basis.as_ref(),
        coeff.as_ref(),
        Conj::No,
        q.as_mut(),
        Par::Seq,
        MemStack::new(&mut mem),
    );
    crate::clear_upper_registers();
    (q, r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_orthonormal(q: &Mat<f64>) {
        for a in 0..q.ncols() {
            for b in 0..q.ncols() {
                let dot: f64 = (0..q.nrows()).map(|i| q[(i, a)] * q[(i, b)]).sum();
                assert!((dot - if a == b { 1.0 } else { 0.0 }).abs() < 1e-12, "{a} {b} {dot}");
            }
        }
    }

    #[test]
    fn thin_qr_reconstructs() {
        let a = Mat::from_fn(40, 6, |i, j| ((i * 7 + j * 3) % 13) as f64 - 6.0 + if i == j { 5.0 } else { 0.0 });
        let (q, r) = thin_qr(a.clone());
        check_orthonormal(&q);
        let back = &q * &r;
        assert!((0..40).all(|i| (0..6).all(|j| (back[(i, j)] - a[(i, j)]).abs() < 1e-12)));
    }

    #[test]
    fn thin_qr_of_rank_deficient_input_is_orthonormal() {
        check_orthonormal(&thin_qr(Mat::zeros(30, 5)).0);
        let a = Mat::from_fn(30, 5, |i, j| if j < 2 { (i * (j + 1)) as f64 } else { 0.0 });
        check_orthonormal(&thin_qr(a).0);
    }
}
