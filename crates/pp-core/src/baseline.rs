//! Closed-form linear baselines for predictive projections: TICA and the linear predictive
//! projection, each one eigendecomposition on the whitened transitions.
//!
//! Both act, like the fit, on the states whitened by a PCA fitted on the states (the next
//! states go through the same whitening, so both are centred by the states' mean):
//!
//! * **TICA** (time-lagged independent component analysis, the linear slow features): the
//!   top-`d` eigenvectors of the symmetrised lag-one cross-covariance
//!   `C = (X^T X' + X'^T X) / 2n` of the whitened states `X` and next states `X'`. Directions
//!   whose value persists from one step to the next come first. It ignores the actions.
//! * **The linear predictive projection**: for each action `a`, the least-squares fit of the
//!   whitened next state on the whitened state with an intercept, `x' ~ B_a^T x + c_a`, with
//!   residuals `E_a`; `R = (1/n) sum_a E_a^T E_a` is the pooled residual covariance and `T` the
//!   covariance of the whitened next states. The `d` generalised eigenvectors `v` of
//!   `R v = lambda T v` with the smallest `lambda` are the directions of the next state that a
//!   linear model of each action predicts best (`lambda` is the fraction of the variance of
//!   `v^T x'` left unexplained); applied to the current state they give the projection. It is
//!   the linear analogue of the objective of the paper (Sprague, IJCAI 2009, §2), which
//!   predicts projected next states by soft nearest neighbours in the projected space instead.
//!
//! Each returns `A` in whitened coordinates with unit rows (the fit's `[I 0]` start has unit
//! rows too), eigenvector signs fixed (largest-magnitude entry positive). The
//! [`StateMap`](crate::StateMap) constructors [`StateMap::tica`](crate::StateMap::tica) and
//! [`StateMap::linear_predictive`](crate::StateMap::linear_predictive) wrap them
//! with the whitening and the unit-box scaling, ready for LSPI.
//!
//! ```
//! use pp_core::{StateMap, baseline};
//! use pp_linalg::{Mat, Transitions};
//! // x0 follows x0' = 0.9 x0 + 0.1 exactly; x1 and x2 are fresh noise every step.
//! let n = 200;
//! let noise = |i: usize, k: usize| (((i * 7919 + k * 104_729) % 1000) as f64 / 1000.0 - 0.5);
//! let x0 = |i: usize| (0..i).fold(1.0, |x, _| 0.9 * x + 0.1 + 0.3 * noise(i, 0));
//! let s = Mat::from_fn(n, 3, |i, j| if j == 0 { x0(i) } else { noise(i, j) });
//! let s2 = Mat::from_fn(n, 3, |i, j| if j == 0 { 0.9 * s[(i, 0)] + 0.1 } else { noise(i + 1, j) });
//! let data = Transitions::new(s, vec![0; n], vec![0.0; n], s2, vec![false; n], 1)?;
//! let map = StateMap::linear_predictive(&data, 1)?;
//! assert_eq!(map.n_components(), 1);
//! let white = data.try_map_states(|m| map.whitening().expect("whitened").apply(m))?;
//! let a = baseline::linear_predictive_projection(&white, 1)?;
//! assert_eq!(a.nrows(), 1);
//! # Ok::<(), pp_core::CoreError>(())
//! ```
use crate::error::{CoreError, Result};
use faer::{Mat, MatRef};
use pp_linalg::{KeepComponents, Transitions, Whitening, generalized_symmetric_eigen, symmetric_eigen};

/// Relative eigenvalue of an action's state covariance below which its least squares is
/// singular and the linear predictive projection adds the ridge [`SINGULAR_RIDGE`].
const SINGULAR: f64 = 1e-10;

/// The ridge of the linear predictive projection's least squares where an action's state
/// covariance `G` is singular (its smallest eigenvalue below `1e-10` of its largest, as on
/// pixels, where the whitened states of one action need not span every direction):
/// `G + lambda (tr G / k) I` with `lambda = 1e-3`, the ridge solution in place of a least
/// squares that has none. Where `G` is not singular nothing is added, so the projection is
/// the plain least squares' (and its bits do not change).
pub const SINGULAR_RIDGE: f64 = 1e-3;

fn check_components(n_components: usize, width: usize) -> Result<()> {
    if n_components == 0 || n_components > width {
        return Err(CoreError::InvalidComponents { n_components, n_features: width });
    }
    Ok(())
}

/// `a^T b / n` for `n x k` matrices, on one thread.
fn cross(a: MatRef<'_, f64>, b: MatRef<'_, f64>, n: f64) -> Mat<f64> {
    let mut out = Mat::zeros(a.ncols(), b.ncols());
    pp_linalg::matmul(out.as_mut(), pp_linalg::Accum::Replace, a.transpose(), b, 1.0 / n);
    out
}

/// The first `d` rows of `v`, each scaled to unit length.
fn unit_rows(v: MatRef<'_, f64>, rows: impl Iterator<Item = usize>) -> Mat<f64> {
    let rows: Vec<usize> = rows.collect();
    let k = v.ncols();
    Mat::from_fn(rows.len(), k, |i, j| {
        let norm = (0..k).map(|c| v[(rows[i], c)] * v[(rows[i], c)]).sum::<f64>().sqrt();
        v[(rows[i], j)] / norm
    })
}

/// TICA on whitened transitions: the `d x k` matrix whose rows are the top-`d` unit
/// eigenvectors of `(X^T X' + X'^T X) / 2n` (see the [module](self) docs).
///
/// Errors: `n_components` zero or above the state width `k`.
pub fn tica_projection(white: &Transitions, n_components: usize) -> Result<Mat<f64>> {
    let k = white.n_features();
    check_components(n_components, k)?;
    let n = white.len() as f64;
    let c = cross(white.states(), white.next_states(), n);
    let sym = Mat::from_fn(k, k, |i, j| 0.5 * (c[(i, j)] + c[(j, i)]));
    let e = symmetric_eigen(sym.as_ref())?;
    Ok(unit_rows(e.vectors(), 0..n_components))
}

/// The linear predictive projection on whitened transitions: the `d x k` matrix whose rows
/// are the generalised eigenvectors of `(R, T)` with the `d` smallest eigenvalues, scaled to
/// unit length (see the [module](self) docs).
///
/// Errors: `n_components` zero or above the state width `k`;
/// [`CoreError::SingularRegression`] when an action that occurs has fewer than `k + 2`
/// samples (an action whose states do not span all `k` whitened directions gets the ridge
/// [`SINGULAR_RIDGE`] instead);
/// [`pp_linalg::LinalgError::Singular`] when the next states have no variance in some
/// direction.
pub fn linear_predictive_projection(white: &Transitions, n_components: usize) -> Result<Mat<f64>> {
    let k = white.n_features();
    check_components(n_components, k)?;
    let (s, s2) = (white.states(), white.next_states());
    let n = white.len();
    let mut r = Mat::<f64>::zeros(k, k);
    for (action, idx) in white.partitions().into_iter().enumerate() {
        if idx.is_empty() {
            continue;
        }
        let m = idx.len();
        if m < k + 2 {
            return Err(CoreError::SingularRegression { action, n_samples: m, n_features: k });
        }
        // Centring both sides by the action's means is the least squares with an intercept.
        let mean = |x: MatRef<'_, f64>, j: usize| idx.iter().map(|&i| x[(i, j)]).sum::<f64>() / m as f64;
        let (mx, my): (Vec<f64>, Vec<f64>) = (0..k).map(|j| (mean(s, j), mean(s2, j))).unzip();
        let x = Mat::from_fn(m, k, |r, j| s[(idx[r], j)] - mx[j]);
        let y = Mat::from_fn(m, k, |r, j| s2[(idx[r], j)] - my[j]);
        let gram = cross(x.as_ref(), x.as_ref(), m as f64);
        let ge = symmetric_eigen(gram.as_ref())?;
        let (top, low) = (ge.values()[0], ge.values()[k - 1]);
        if top.is_nan() || top <= 0.0 {
            return Err(CoreError::SingularRegression { action, n_samples: m, n_features: k });
        }
        // The ridge only where the least squares has no unique solution.
        let ridge =
            if low <= SINGULAR * top { SINGULAR_RIDGE * ge.values().iter().sum::<f64>() / k as f64 } else { 0.0 };
        // B = (G + ridge I)^{-1} X^T Y / m through the eigendecomposition of G (already at
        // hand, and well conditioned with the ridge).
        let xty = cross(x.as_ref(), y.as_ref(), m as f64);
        let v = ge.vectors();
        let b = Mat::from_fn(k, k, |i, j| {
            (0..k)
                .map(|c| v[(c, i)] * (0..k).map(|l| v[(c, l)] * xty[(l, j)]).sum::<f64>() / (ge.values()[c] + ridge))
                .sum()
        });
        let mut e = y.clone();
        pp_linalg::matmul(e.as_mut(), pp_linalg::Accum::Add, x.as_ref(), b.as_ref(), -1.0);
        pp_linalg::matmul(r.as_mut(), pp_linalg::Accum::Add, e.transpose(), e.as_ref(), 1.0 / n as f64);
    }
    let my: Vec<f64> = (0..k).map(|j| (0..n).map(|i| s2[(i, j)]).sum::<f64>() / n as f64).collect();
    let y = Mat::from_fn(n, k, |i, j| s2[(i, j)] - my[j]);
    let t = cross(y.as_ref(), y.as_ref(), n as f64);
    let e = generalized_symmetric_eigen(r.as_ref(), t.as_ref(), "the covariance of the whitened next states")?;
    Ok(unit_rows(e.vectors(), (0..n_components).map(|i| k - 1 - i)))
}

/// The states whitened on the components `keep` asks for, and the whitening (the closed-form
/// maps' first step, [`StateMap::tica_with`](crate::StateMap::tica_with) and
/// [`StateMap::linear_predictive_with`](crate::StateMap::linear_predictive_with)), found by
/// [`PcaSolver::Auto`](pp_linalg::PcaSolver::Auto) as the fit's default finds them (exact
/// below 2048 columns; the randomized solver for a count of components on wider frames).
pub(crate) fn whiten(data: &Transitions, keep: KeepComponents) -> Result<(Whitening, Transitions)> {
    let w = Whitening::fit_with(data.states(), keep, pp_linalg::PcaSolver::Auto)?;
    let white = data.try_map_states(|m| w.apply(m))?;
    Ok((w, white))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StateMap;
    use rand::{SeedableRng, rngs::Xoshiro256PlusPlus};
    use rand_distr::{Distribution, StandardNormal};

    /// The raw linear functional (`d x D`) of a state map's projection: `A W` where `W` is the
    /// whitening's linear part.
    fn raw_rows(map: &StateMap) -> Mat<f64> {
        let w = map.whitening().unwrap().pca();
        let (u, var) = (w.components(), w.variances());
        let a = map.projection();
        Mat::from_fn(a.nrows(), u.ncols(), |i, j| (0..u.nrows()).map(|c| a[(i, c)] * u[(c, j)] / var[c].sqrt()).sum())
    }

    /// |cos| between row `r` of `m` and the unit vector `e_axis`.
    fn alignment(m: MatRef<'_, f64>, r: usize, axis: usize) -> f64 {
        let norm = (0..m.ncols()).map(|j| m[(r, j)] * m[(r, j)]).sum::<f64>().sqrt();
        m[(r, axis)].abs() / norm
    }

    fn mixed(raw: &[Vec<f64>], mix: &[Vec<f64>]) -> Mat<f64> {
        Mat::from_fn(raw.len(), mix.len(), |i, r| (0..mix.len()).map(|c| mix[r][c] * raw[i][c]).sum())
    }

    /// The fixed mixing `M` of the test data (raw `x = M u`): a well-conditioned
    /// deterministic matrix, or the identity when `mix` is false.
    fn mixing(dim: usize, mix: bool) -> Vec<Vec<f64>> {
        (0..dim)
            .map(|r| {
                (0..dim)
                    .map(|c| {
                        if mix {
                            ((r * 3 + c * 5) % 7) as f64 / 3.0 - 1.0 + if r == c { 2.0 } else { 0.0 }
                        } else if r == c {
                            1.0
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// Coordinate 0 follows `x0' = rho x0 + shift[a]` exactly; the others are fresh standard
    /// normal noise each step. Returns the raw transitions (optionally mixed).
    fn predictable(n: usize, dim: usize, n_actions: usize, seed: u64, mix: bool) -> Transitions {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
        let shift = [0.5, -0.4, 0.1];
        let (mut s, mut s2, mut actions) = (Vec::new(), Vec::new(), Vec::new());
        let mut x0 = 0.0;
        for i in 0..n {
            let a = i % n_actions;
            // Occasional resets keep x0 varied.
            if i % 17 == 0 {
                x0 = 2.0 * g();
            }
            let mut state = vec![x0];
            state.extend((1..dim).map(|_| g()));
            let next0 = 0.8 * x0 + shift[a];
            let mut next = vec![next0];
            next.extend((1..dim).map(|_| g()));
            s.push(state);
            s2.push(next);
            actions.push(a);
            x0 = next0;
        }
        let m = mixing(dim, mix);
        Transitions::new(mixed(&s, &m), actions, vec![0.0; n], mixed(&s2, &m), vec![false; n], n_actions).unwrap()
    }

    #[test]
    fn linear_predictive_finds_an_exactly_predictable_coordinate() {
        for mix in [false, true] {
            let data = predictable(600, 4, 3, 1, mix);
            let map = StateMap::linear_predictive(&data, 1).unwrap();
            // The raw functional must be the one that is exactly predictable: in the unmixed
            // coordinates, e_0. Undo the mixing: rows of A W M, where the raw x = M u.
            let a = raw_rows(&map);
            let m = mixing(4, mix);
            let am = Mat::from_fn(1, 4, |_, c| (0..4).map(|r| a[(0, r)] * m[r][c]).sum::<f64>());
            assert!(alignment(am.as_ref(), 0, 0) > 1.0 - 1e-10, "{am:?}");
            assert!(map.trace().is_none());
        }
    }

    #[test]
    fn tica_finds_the_slow_coordinate() {
        // Coordinate 1 is an AR(1) with coefficient 0.95; the others are white noise.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
        let n = 5000;
        let mut x = 0.0;
        let (mut s, mut s2) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let next = 0.95 * x + 0.3 * g();
            s.push(vec![g(), x, g()]);
            s2.push(vec![g(), next, g()]);
            x = next;
        }
        let id: Vec<Vec<f64>> = (0..3).map(|r| (0..3).map(|c| f64::from(u8::from(r == c))).collect()).collect();
        let data =
            Transitions::new(mixed(&s, &id), vec![0; n], vec![0.0; n], mixed(&s2, &id), vec![false; n], 1).unwrap();
        let map = StateMap::tica(&data, 1).unwrap();
        assert!(alignment(raw_rows(&map).as_ref(), 0, 1) > 0.99);
        // The projection is an eigenvector of the symmetrised lag-one covariance, in
        // whitened coordinates, with its largest entry positive.
        let w = map.whitening().unwrap();
        let white = data.map_states(|m| w.apply(m).unwrap()).unwrap();
        let a = tica_projection(&white, 3).unwrap();
        let c = cross(white.states(), white.next_states(), n as f64);
        for r in 0..3 {
            let v: Vec<f64> = (0..3).map(|j| a[(r, j)]).collect();
            let cv: Vec<f64> = (0..3).map(|i| (0..3).map(|j| 0.5 * (c[(i, j)] + c[(j, i)]) * v[j]).sum()).collect();
            let lambda: f64 = cv.iter().zip(&v).map(|(p, q)| p * q).sum();
            assert!(cv.iter().zip(&v).all(|(p, q)| (p - lambda * q).abs() < 1e-10));
            assert!(v.iter().copied().max_by(|p, q| p.abs().total_cmp(&q.abs())).unwrap() > 0.0);
        }
    }

    #[test]
    fn rank_problems_are_typed_errors() {
        let data = predictable(600, 4, 3, 2, false);
        assert!(matches!(
            StateMap::linear_predictive(&data, 5),
            Err(CoreError::InvalidComponents { n_components: 5, n_features: 4 })
        ));
        assert!(matches!(StateMap::tica(&data, 0), Err(CoreError::InvalidComponents { .. })));
        // An action with fewer samples than the regression needs.
        let mut actions = data.actions().to_vec();
        actions.iter_mut().for_each(|a| *a = usize::from(*a != 0));
        actions[0] = 2;
        let few = Transitions::new(
            data.states().to_owned(),
            actions,
            data.rewards().to_vec(),
            data.next_states().to_owned(),
            data.terminal().to_vec(),
            3,
        )
        .unwrap();
        assert!(matches!(
            StateMap::linear_predictive(&few, 1),
            Err(CoreError::SingularRegression { action: 2, n_samples: 1, n_features: 4 })
        ));
        // One action's states miss a direction the others have: its least squares is
        // singular, and the ridge solves it.
        let mut states = data.states().to_owned();
        for i in 0..600 {
            if data.actions()[i] == 0 {
                states[(i, 3)] = 0.5;
            }
        }
        let deficient = Transitions::new(
            states,
            data.actions().to_vec(),
            data.rewards().to_vec(),
            data.next_states().to_owned(),
            data.terminal().to_vec(),
            3,
        )
        .unwrap();
        let map = StateMap::linear_predictive(&deficient, 2).unwrap();
        let z = map.transform(deficient.states()).unwrap();
        assert!((0..600).all(|i| z[(i, 0)].is_finite() && z[(i, 1)].is_finite()));
        // Next states constant in one direction: T is singular.
        let flat = Transitions::new(
            data.states().to_owned(),
            data.actions().to_vec(),
            data.rewards().to_vec(),
            Mat::from_fn(600, 4, |i, j| if j == 3 { 1.0 } else { data.next_states()[(i, j)] }),
            data.terminal().to_vec(),
            3,
        )
        .unwrap();
        assert!(matches!(
            StateMap::linear_predictive(&flat, 1),
            Err(CoreError::Linalg(pp_linalg::LinalgError::Singular { .. }))
        ));
    }

    #[test]
    fn results_are_deterministic_and_json_round_trips() {
        let data = predictable(300, 3, 2, 5, true);
        let (a, b) = (StateMap::linear_predictive(&data, 2).unwrap(), StateMap::linear_predictive(&data, 2).unwrap());
        assert_eq!(a.projection(), b.projection());
        let back = StateMap::from_json(&a.to_json()).unwrap();
        assert_eq!(back.transform(data.states()).unwrap(), a.transform(data.states()).unwrap());
        let q = a.projection();
        assert!((0..2).all(|r| ((0..3).map(|j| q[(r, j)] * q[(r, j)]).sum::<f64>() - 1.0).abs() < 1e-12));
    }
}
