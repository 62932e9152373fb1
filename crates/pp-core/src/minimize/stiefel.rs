//! Minimisation over orthonormal rows and one width: `A = w Q` with `Q Q^T = I_d`, `w > 0`.
//!
//! The paper (§2) notes that the plain objective can be minimised by an `A` that is not of full
//! rank, and that constraining `A` to be orthonormal with a width parameter in the kernel
//! addresses it. [`minimize_stiefel`] minimises any function of `A` (an [`Objective`] over the
//! `d x D` entries of `A`, row-major, such as [`PpObjective::flat`](crate::PpObjective::flat))
//! over the set of matrices `w Q` whose rows `Q` are orthonormal (the Stiefel manifold
//! `St(d, D)`) and whose common width `w` is positive. The width is handled through its
//! logarithm `l = ln w`, a free real parameter, so that it stays positive.
//!
//! * **Gradient.** With `G = df/dA` at `A = w Q`, the Euclidean gradient in `Q` is `w G`. Its
//!   Riemannian gradient (the embedded metric `<X, Y> = tr(X Y^T)`) is the projection onto the
//!   tangent space `{xi : xi Q^T + Q xi^T = 0}`: `grad_Q = w G - sym(w G Q^T) Q` with
//!   `sym(M) = (M + M^T) / 2`. In `l` it is `df/dl = w <G, Q>`.
//! * **Retraction.** A step `(xi, eta)` moves to `(qf(Q + xi), l + eta)`, where `qf` takes the
//!   orthonormal factor of a QR decomposition of the rows (Gram-Schmidt on the rows, with a
//!   second pass for accuracy: "twice is enough").
//! * **Directions.** Riemannian conjugate gradients (Polak-Ribiere, clipped at zero, "PR+"):
//!   the previous direction and gradient are carried to the new point by projecting them onto
//!   its tangent space (a vector transport), and the new direction is
//!   `s <- beta T(s) - g` with `beta = max(0, <g, g - T(g_old)> / <g_old, g_old>)`. A direction
//!   that is not a descent direction is replaced by steepest descent.
//! * **Line search.** Along the retraction curve `t -> (qf(Q + t xi), l + t eta)`, backtracking
//!   to the sufficient-decrease (Armijo) condition `f(t) <= f(0) + RHO t f'(0)` with a safeguarded
//!   quadratic, extrapolating by `EXT` while the slope (the new gradient against the transported
//!   direction) is still steeper than `SIG f'(0)`. Every trial step is bounded so that the
//!   width changes by at most [`StiefelParams::max_log_step`] in `l` and `Q` by at most
//!   [`StiefelParams::max_step`] (Frobenius): an unbounded first step can take the width far
//!   enough for the objective to overflow. Each search starts from the previous step scaled by
//!   the ratio of the old and new slopes (at most `RATIO`), as Rasmussen's `minimize` does.
//! * **Failures.** A search that finds no sufficient decrease restarts from steepest descent; a
//!   second failure in a row ends the run ([`StopReason::LineSearchFailed`]).
//!
//! ## References
//!
//! * P.-A. Absil, R. Mahony and R. Sepulchre, *Optimization Algorithms on Matrix Manifolds*,
//!   Princeton University Press (2008): the Stiefel manifold's tangent spaces, the projection,
//!   the QR retraction (§4.1.1), vector transport by projection (§8.1) and Riemannian CG.
//! * R. W. Brockett, "Dynamical systems that sort lists, diagonalize matrices, and solve linear
//!   programming problems", Linear Algebra and its Applications 146, 79-91 (1991): the cost
//!   `tr(Q M Q^T N)` the tests minimise.
//!
//! ## Example
//!
//! ```
//! use pp_core::minimize::stiefel::{StiefelParams, minimize_stiefel};
//! use pp_core::minimize::{Objective, StopReason};
//!
//! /// f(A) = -(A_00 + A_11) / ||A||_F + (||A||_F - 2)^2 for 2 x 3 matrices A: at A = w Q its
//! /// minimum puts Q's rows on the first two coordinate axes and w = sqrt(2).
//! struct Align;
//!
//! impl Objective for Align {
//!     fn n_params(&self) -> usize {
//!         6
//!     }
//!     fn value_and_gradient(&mut self, a: &[f64], g: &mut [f64]) -> f64 {
//!         let n = a.iter().map(|v| v * v).sum::<f64>().sqrt();
//!         let t = a[0] + a[4];
//!         for (i, gi) in g.iter_mut().enumerate() {
//!             let e = if i == 0 || i == 4 { 1.0 } else { 0.0 };
//!             *gi = -e / n + t * a[i] / (n * n * n) + 2.0 * (n - 2.0) * a[i] / n;
//!         }
//!         -t / n + (n - 2.0).powi(2)
//!     }
//! }
//!
//! // Start from rows spanning a tilted plane, width 1.
//! let q0 = [1.0, 0.3, 0.2, 0.0, 1.0, -0.4];
//! let min = minimize_stiefel(&mut Align, 2, &q0, 0.0, &StiefelParams::default()).unwrap();
//! assert!((min.q[0] - 1.0).abs() < 1e-6 && (min.q[4] - 1.0).abs() < 1e-6);
//! assert!((min.log_width.exp() - 2f64.sqrt()).abs() < 1e-6);
//! assert_ne!(min.stop, StopReason::Budget);
//! ```
use super::{DEFAULT_TOL, Length, Objective, StopReason, check_length, check_tolerances};
use crate::Control;
use crate::error::{CoreError, Result};
use crate::vector::{dot, norm};
use serde::{Deserialize, Serialize};

/// Sufficient decrease: `f(t) <= f(0) + RHO t f'(0)`.
const RHO: f64 = 1e-4;
/// Extrapolate while the slope is steeper than `SIG f'(0)`.
const SIG: f64 = 0.1;
/// Extrapolation: each new trial step is this many times the last.
const EXT: f64 = 3.0;
/// The initial step of a search is at most this many times the last accepted one.
const RATIO: f64 = 10.0;
/// At most this many evaluations per line search.
const MAX: usize = 20;

/// Default evaluation budget of [`minimize_stiefel`].
pub const DEFAULT_STIEFEL_EVALS: usize = 500;
/// Default bound on the change of `ln w` in one trial step (a factor of about 1.105).
///
/// Small on purpose: in the predictive-projections objective a larger width sharpens the
/// kernel and lowers the value along whatever directions `Q` holds at the moment, so a width
/// that grows faster than the directions settle can lock a row onto a noise direction (a
/// local minimum); see docs/reproducing.md, "Orthonormal fit".
pub const DEFAULT_MAX_LOG_STEP: f64 = 0.1;
/// Default bound on the change of `Q` (Frobenius norm of `t xi`) in one trial step.
pub const DEFAULT_MAX_STEP: f64 = 0.5;

/// Parameters of [`minimize_stiefel`]. Build with [`StiefelParams::default`] and the consuming
/// setters; [`minimize_stiefel`] checks them first.
///
/// ```
/// use pp_core::minimize::Length;
/// use pp_core::minimize::stiefel::StiefelParams;
/// assert!(StiefelParams::default().length(Length::Evaluations(200)).max_log_step(0.5).check().is_ok());
/// assert!(StiefelParams::default().max_log_step(0.0).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct StiefelParams {
    #[serde(default = "default_length")]
    length: Length,
    #[serde(default = "default_tol")]
    value_tol: f64,
    #[serde(default = "default_tol")]
    gradient_tol: f64,
    #[serde(default = "default_max_log_step")]
    max_log_step: f64,
    #[serde(default = "default_max_step")]
    max_step: f64,
}
crate::checked_serde!(StiefelParams);

fn default_length() -> Length {
    Length::Evaluations(DEFAULT_STIEFEL_EVALS)
}
fn default_tol() -> f64 {
    DEFAULT_TOL
}
fn default_max_log_step() -> f64 {
    DEFAULT_MAX_LOG_STEP
}
fn default_max_step() -> f64 {
    DEFAULT_MAX_STEP
}

impl Default for StiefelParams {
    fn default() -> Self {
        Self {
            length: default_length(),
            value_tol: DEFAULT_TOL,
            gradient_tol: DEFAULT_TOL,
            max_log_step: DEFAULT_MAX_LOG_STEP,
            max_step: DEFAULT_MAX_STEP,
        }
    }
}

impl StiefelParams {
    /// The budget (default `Length::Evaluations(`[`DEFAULT_STIEFEL_EVALS`]`)`), as for
    /// [`CgParams::length`](crate::minimize::CgParams::length): evaluations (the one at the start
    /// included) or line searches (each of at most 20 evaluations); not zero.
    #[must_use]
    pub fn length(mut self, length: Length) -> Self {
        self.length = length;
        self
    }
    /// Relative decrease of an accepted line search at or below which the run counts as
    /// converged, `f_old - f_new <= tol * max(|f_old|, |f_new|)`; as for
    /// [`CgParams::value_tol`](crate::minimize::CgParams::value_tol): at least 0, and 0 switches the test
    /// off (default `1e-12`).
    #[must_use]
    pub fn value_tol(mut self, v: f64) -> Self {
        self.value_tol = v;
        self
    }
    /// Largest absolute entry of the Riemannian gradient (in `Q` and `ln w`) at or below which
    /// the run counts as converged; as for [`CgParams::gradient_tol`](crate::minimize::CgParams::gradient_tol):
    /// at least 0, and 0 keeps only the test for an exactly zero gradient (default `1e-12`).
    #[must_use]
    pub fn gradient_tol(mut self, v: f64) -> Self {
        self.gradient_tol = v;
        self
    }
    /// The most one trial step may change `ln w` (default [`DEFAULT_MAX_LOG_STEP`]; positive
    /// and finite).
    #[must_use]
    pub fn max_log_step(mut self, v: f64) -> Self {
        self.max_log_step = v;
        self
    }
    /// The most one trial step may move `Q` before the retraction, `||t xi||_F` (default
    /// [`DEFAULT_MAX_STEP`]; positive and finite).
    #[must_use]
    pub fn max_step(mut self, v: f64) -> Self {
        self.max_step = v;
        self
    }
    /// Checks the parameters.
    ///
    /// Errors: [`CoreError::InvalidBudget`] for a zero budget, [`CoreError::InvalidParameter`]
    /// for a tolerance that is negative or not finite (the rule of
    /// [`CgParams::value_tol`](crate::minimize::CgParams::value_tol)), or a step bound that is not
    /// positive and finite.
    pub fn check(&self) -> Result<()> {
        check_length(self.length)?;
        check_tolerances(self.value_tol, self.gradient_tol)?;
        let bound = "a finite number > 0";
        for (name, value) in [("max_log_step", self.max_log_step), ("max_step", self.max_step)] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(CoreError::InvalidParameter { name, value: value.to_string(), expected: bound });
            }
        }
        Ok(())
    }
}

/// The result of [`minimize_stiefel`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StiefelMinimum {
    /// The best `Q` seen (`d x D`, row-major, orthonormal rows).
    pub q: Vec<f64>,
    /// Its `ln w`.
    pub log_width: f64,
    /// `f(w Q)` there; at most the last entry of `trace`.
    pub value: f64,
    /// The value at the start, then after each accepted line search (non-increasing).
    pub trace: Vec<f64>,
    /// The width `w` at the start, then after each accepted line search.
    pub widths: Vec<f64>,
    /// Function evaluations used, the one at the start included.
    pub evaluations: usize,
    /// Line searches started.
    pub line_searches: usize,
    /// Why it stopped.
    pub stop: StopReason,
}

/// What the observer of [`minimize_stiefel_with_observer`] sees after each accepted line search.
#[derive(Debug, Clone, Copy)]
pub struct StiefelProgress<'a> {
    /// Line searches started so far.
    pub line_search: usize,
    /// Function evaluations so far.
    pub evaluations: usize,
    /// The current `Q` (row-major, `d x D`).
    pub q: &'a [f64],
    /// The current `ln w`.
    pub log_width: f64,
    /// `f(w Q)`.
    pub value: f64,
}

/// Minimises `f(w Q)` over `Q` with orthonormal rows and `w > 0` (see the
/// [module documentation](self)), starting from the row-orthonormalised `q0` (`d x D`,
/// row-major; Gram-Schmidt on its rows, so an orthonormal `q0` is kept as it is) and `ln w =
/// log_width0`.
///
/// Errors: invalid `params` ([`StiefelParams::check`]); `q0` without `d * f.n_params() / d` entries
/// or `d` not dividing `f.n_params()` or `d > D` ([`CoreError::MatrixShape`]); `q0` of rank below `d`
/// or not finite, or `log_width0` not finite ([`CoreError::DegenerateMatrix`]).
pub fn minimize_stiefel<O: Objective + ?Sized>(
    f: &mut O,
    d: usize,
    q0: &[f64],
    log_width0: f64,
    params: &StiefelParams,
) -> Result<StiefelMinimum> {
    minimize_stiefel_with_observer(f, d, q0, log_width0, params, |_: &StiefelProgress<'_>| Control::Continue)
}

/// [`minimize_stiefel`] with an observer, called after each accepted line search; returning
/// [`Control::Stop`] ends the run at once ([`StopReason::Observer`]).
pub fn minimize_stiefel_with_observer<O, F>(
    f: &mut O,
    d: usize,
    q0: &[f64],
    log_width0: f64,
    params: &StiefelParams,
    observer: F,
) -> Result<StiefelMinimum>
where
    O: Objective + ?Sized,
    F: FnMut(&StiefelProgress<'_>) -> Control,
{
    params.check()?;
    let total = f.n_params();
    if d == 0 || !total.is_multiple_of(d) || total / d < d || q0.len() != total {
        let cols = total.checked_div(d).unwrap_or(0);
        return Err(CoreError::MatrixShape {
            rows: d,
            cols,
            found_rows: d,
            found_cols: q0.len().checked_div(d).unwrap_or(0),
        });
    }
    let n = total / d;
    let mut q = q0.to_vec();
    if !log_width0.is_finite() || !orthonormalise_rows(&mut q, d, n) {
        return Err(CoreError::DegenerateMatrix { norm: norm(q0) });
    }
    Ok(Rcg::new(f, d, n, params).run(q, log_width0, observer))
}

/// Gram-Schmidt on the rows of `q` (`d x n`, row-major); `false` if a row has no part left
/// outside the span of the earlier ones (relative to its own norm) or is not finite.
fn orthonormalise_rows(q: &mut [f64], d: usize, n: usize) -> bool {
    pp_linalg::gram_schmidt_rows_in_place(q, d, n).is_ok()
}

/// Projects `x` (`d x n`) onto the tangent space at `q` in place: `x - sym(x Q^T) Q`.
fn project_tangent(q: &[f64], x: &mut [f64], d: usize, n: usize) {
    let mut m = vec![0.0; d * d];
    for i in 0..d {
        for k in 0..d {
            m[i * d + k] = (0..n).map(|j| x[i * n + j] * q[k * n + j]).sum();
        }
    }
    for i in 0..d {
        for k in 0..d {
            let s = 0.5 * (m[i * d + k] + m[k * d + i]);
            for j in 0..n {
                x[i * n + j] -= s * q[k * n + j];
            }
        }
    }
}

/// A point of the search: `Q`, `ln w`, the value and the Riemannian gradient (`Q` part, then
/// the `ln w` part).
#[derive(Clone)]
struct Point {
    q: Vec<f64>,
    l: f64,
    f: f64,
    gq: Vec<f64>,
    gl: f64,
}

impl Point {
    fn grad_dot(&self, sq: &[f64], sl: f64) -> f64 {
        dot(&self.gq, sq) + self.gl * sl
    }
    fn grad_norm2(&self) -> f64 {
        dot(&self.gq, &self.gq) + self.gl * self.gl
    }
    fn grad_max(&self) -> f64 {
        self.gq.iter().fold(self.gl.abs(), |m, v| m.max(v.abs()))
    }
}

/// The state of one run.
struct Rcg<'f, O: ?Sized> {
    f: &'f mut O,
    d: usize,
    n: usize,
    params: StiefelParams,
    evaluations: usize,
    line_searches: usize,
    a: Vec<f64>,
    g: Vec<f64>,
}

enum Search {
    Accepted(Point, f64),
    Failed,
}

impl<'f, O: Objective + ?Sized> Rcg<'f, O> {
    fn new(f: &'f mut O, d: usize, n: usize, params: &StiefelParams) -> Self {
        Self {
            f,
            d,
            n,
            params: params.clone(),
            evaluations: 0,
            line_searches: 0,
            a: vec![0.0; d * n],
            g: vec![0.0; d * n],
        }
    }

    /// Evaluates `f(w Q)` and its Riemannian gradient; a non-finite value or gradient gives
    /// `f = +inf`.
    fn eval(&mut self, q: Vec<f64>, l: f64) -> Point {
        self.evaluations += 1;
        let w = l.exp();
        for (a, &qv) in self.a.iter_mut().zip(&q) {
            *a = w * qv;
        }
        let value = self.f.value_and_gradient(&self.a, &mut self.g);
        let gl = w * dot(&self.g, &q);
        let mut gq: Vec<f64> = self.g.iter().map(|v| w * v).collect();
        project_tangent(&q, &mut gq, self.d, self.n);
        let finite = value.is_finite() && gl.is_finite() && gq.iter().all(|v| v.is_finite());
        let f = if finite { value } else { f64::INFINITY };
        Point { q, l, f, gq, gl }
    }

    fn retract(&self, p: &Point, sq: &[f64], sl: f64, t: f64) -> Option<(Vec<f64>, f64)> {
        let mut q: Vec<f64> = p.q.iter().zip(sq).map(|(a, b)| a + t * b).collect();
        orthonormalise_rows(&mut q, self.d, self.n).then_some((q, p.l + t * sl))
    }

    /// Whether another line search may start.
    fn budget_left(&self) -> bool {
        match self.params.length {
            Length::Evaluations(n) => self.evaluations < n,
            Length::LineSearches(n) => self.line_searches < n,
        }
    }

    /// Whether another evaluation fits the budget (a budget of line searches bounds each
    /// search by its own limit only).
    fn evaluation_left(&self) -> bool {
        match self.params.length {
            Length::Evaluations(n) => self.evaluations < n,
            Length::LineSearches(_) => true,
        }
    }

    /// One line search from `p` along `(sq, sl)` with slope `d0 < 0`, first trial `t0`.
    fn search(&mut self, p: &Point, sq: &[f64], sl: f64, d0: f64, t0: f64) -> Search {
        self.line_searches += 1;
        let snorm = norm(sq);
        let cap = (self.params.max_step / snorm.max(f64::MIN_POSITIVE)).min(if sl == 0.0 {
            f64::INFINITY
        } else {
            self.params.max_log_step / sl.abs()
        });
        let mut t = t0.min(cap);
        let mut best: Option<(Point, f64)> = None;
        let mut hi = f64::INFINITY;
        let mut evals = 0;
        while evals < MAX && self.evaluation_left() && t > 0.0 {
            evals += 1;
            let trial = match self.retract(p, sq, sl, t) {
                Some((q, l)) => self.eval(q, l),
                None => {
                    hi = t;
                    t *= 0.5;
                    continue;
                }
            };
            if trial.f <= p.f + RHO * t * d0 {
                // The slope along the transported direction.
                let mut tq = sq.to_vec();
                project_tangent(&trial.q, &mut tq, self.d, self.n);
                let slope = trial.grad_dot(&tq, sl);
                let improves = best.as_ref().is_none_or(|(b, _)| trial.f < b.f);
                if !improves {
                    break;
                }
                best = Some((trial, t));
                if slope >= SIG * d0 || t >= cap {
                    break;
                }
                t = if hi.is_finite() { 0.5 * (t + hi) } else { (t * EXT).min(cap) };
            } else {
                hi = t;
                if best.is_some() {
                    break;
                }
                // Minimum of the quadratic through f(0), f'(0) and f(t), kept in [0.1 t, 0.5 t].
                let tq = if trial.f.is_finite() { -d0 * t * t / (2.0 * (trial.f - p.f - d0 * t)) } else { 0.25 * t };
                t = if tq.is_finite() { tq.clamp(0.1 * t, 0.5 * t) } else { 0.5 * t };
            }
        }
        match best {
            Some((point, t)) => Search::Accepted(point, t),
            None => Search::Failed,
        }
    }

    fn run<F: FnMut(&StiefelProgress<'_>) -> Control>(
        mut self,
        q0: Vec<f64>,
        l0: f64,
        mut observer: F,
    ) -> StiefelMinimum {
        let mut p = self.eval(q0, l0);
        let mut trace = vec![p.f];
        let mut widths = vec![p.l.exp()];
        let finish = |s: &Self, p: Point, trace: Vec<f64>, widths: Vec<f64>, stop| StiefelMinimum {
            value: p.f,
            q: p.q,
            log_width: p.l,
            trace,
            widths,
            evaluations: s.evaluations,
            line_searches: s.line_searches,
            stop,
        };
        if !p.f.is_finite() {
            return finish(&self, p, trace, widths, StopReason::LineSearchFailed);
        }
        if p.grad_max() <= self.params.gradient_tol {
            return finish(&self, p, trace, widths, StopReason::Converged);
        }
        let mut sq: Vec<f64> = p.gq.iter().map(|v| -v).collect();
        let mut sl = -p.gl;
        let mut d0 = -p.grad_norm2();
        // A first step of length 0.1 in (Q, ln w), then the previous step scaled by slopes.
        let mut t0 = 0.1 / (-d0).sqrt();
        let mut failed_before = false;
        loop {
            if !self.budget_left() {
                return finish(&self, p, trace, widths, StopReason::Budget);
            }
            match self.search(&p, &sq, sl, d0, t0) {
                Search::Accepted(new, t) => {
                    failed_before = false;
                    let (f_old, f_new) = (p.f, new.f);
                    // Carry the old gradient and direction to the new point.
                    let mut old_g = p.gq.clone();
                    project_tangent(&new.q, &mut old_g, self.d, self.n);
                    project_tangent(&new.q, &mut sq, self.d, self.n);
                    let gg_old = p.grad_norm2();
                    let num = new.grad_norm2() - dot(&new.gq, &old_g) - new.gl * p.gl;
                    let beta = (num / gg_old).max(0.0);
                    let beta = if beta.is_finite() { beta } else { 0.0 };
                    for (s, g) in sq.iter_mut().zip(&new.gq) {
                        *s = beta * *s - g;
                    }
                    sl = beta * sl - new.gl;
                    let mut d_new = new.grad_dot(&sq, sl);
                    if d_new >= 0.0 {
                        sq = new.gq.iter().map(|v| -v).collect();
                        sl = -new.gl;
                        d_new = -new.grad_norm2();
                    }
                    t0 = t * (d0 / d_new).min(RATIO);
                    if !(t0.is_finite() && t0 > 0.0) {
                        t0 = 0.1 / (-d_new).sqrt();
                    }
                    d0 = d_new;
                    p = new;
                    trace.push(p.f);
                    widths.push(p.l.exp());
                    let progress = StiefelProgress {
                        line_search: self.line_searches,
                        evaluations: self.evaluations,
                        q: &p.q,
                        log_width: p.l,
                        value: p.f,
                    };
                    if observer(&progress) == Control::Stop {
                        return finish(&self, p, trace, widths, StopReason::Observer);
                    }
                    let tol = self.params.value_tol;
                    if p.grad_max() <= self.params.gradient_tol
                        || (tol > 0.0 && f_old - f_new <= tol * f_old.abs().max(f_new.abs()))
                    {
                        return finish(&self, p, trace, widths, StopReason::Converged);
                    }
                }
                Search::Failed => {
                    if failed_before || !self.budget_left() {
                        let stop = if self.budget_left() { StopReason::LineSearchFailed } else { StopReason::Budget };
                        return finish(&self, p, trace, widths, stop);
                    }
                    failed_before = true;
                    sq = p.gq.iter().map(|v| -v).collect();
                    sl = -p.gl;
                    d0 = -p.grad_norm2();
                    t0 = 0.1 / (-d0).sqrt();
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objective::PpObjective;
    use faer::Mat;
    use pp_linalg::Transitions;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};

    /// `f(A) = d tr(A M A^T N) / ||A||_F^2 + (||A||_F^2 / d - w*^2)^2`: at `A = w Q` the Brockett
    /// cost `tr(Q M Q^T N)` plus `(w^2 - w*^2)^2`.
    struct Brockett {
        d: usize,
        n: usize,
        m: Vec<f64>,
        nu: Vec<f64>,
        w2: f64,
        calls: usize,
    }

    impl Objective for Brockett {
        fn n_params(&self) -> usize {
            self.d * self.n
        }
        fn value_and_gradient(&mut self, a: &[f64], g: &mut [f64]) -> f64 {
            self.calls += 1;
            let (d, n) = (self.d, self.n);
            let f: f64 = dot(a, a);
            // AM (d x n), tr = sum_i nu_i (A M A^T)_ii.
            let mut am = vec![0.0; d * n];
            for i in 0..d {
                for j in 0..n {
                    am[i * n + j] = (0..n).map(|k| a[i * n + k] * self.m[k * n + j]).sum();
                }
            }
            let tr: f64 = (0..d).map(|i| self.nu[i] * dot(&a[i * n..(i + 1) * n], &am[i * n..(i + 1) * n])).sum();
            let c = f / d as f64 - self.w2;
            for i in 0..d {
                for j in 0..n {
                    let k = i * n + j;
                    g[k] = d as f64 * (2.0 * self.nu[i] * am[k] / f - 2.0 * tr * a[k] / (f * f))
                        + 2.0 * c * 2.0 * a[k] / d as f64;
                }
            }
            d as f64 * tr / f + c * c
        }
    }

    fn random_orthonormal(d: usize, n: usize, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        loop {
            let mut q: Vec<f64> = (0..d * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            if orthonormalise_rows(&mut q, d, n) {
                return q;
            }
        }
    }

    /// A Brockett problem with `M = R diag(1..n) R^T` for a random orthogonal `R`; returns the
    /// problem and `R`'s columns (as rows, the eigenvectors in ascending order).
    fn brockett(d: usize, n: usize, seed: u64) -> (Brockett, Vec<f64>) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let r = random_orthonormal(n, n, &mut rng);
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                m[i * n + j] = (0..n).map(|k| r[k * n + i] * (k + 1) as f64 * r[k * n + j]).sum();
            }
        }
        let nu = (0..d).map(|i| (d - i) as f64).collect();
        (Brockett { d, n, m, nu, w2: 2.0, calls: 0 }, r)
    }

    fn check_result(min: &StiefelMinimum, d: usize, n: usize, budget: usize) {
        assert!(min.evaluations <= budget);
        assert_eq!(min.trace.len(), min.widths.len());
        assert!(min.trace.windows(2).all(|w| w[1] <= w[0]), "{:?}", min.trace);
        assert_eq!(min.value, *min.trace.last().unwrap());
        assert!((min.log_width.exp() - min.widths.last().unwrap()).abs() <= 1e-12 * min.widths.last().unwrap());
        for i in 0..d {
            for k in 0..d {
                let g = dot(&min.q[i * n..(i + 1) * n], &min.q[k * n..(k + 1) * n]);
                assert!((g - if i == k { 1.0 } else { 0.0 }).abs() < 1e-12, "Q Q^T off by {g} at ({i},{k})");
            }
        }
    }

    #[test]
    fn brockett_minimum_is_found() {
        for (d, n, seed) in [(1, 3, 1), (2, 4, 2), (3, 6, 3), (2, 10, 4), (4, 8, 5)] {
            let (mut f, r) = brockett(d, n, seed);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed + 100);
            let q0 = random_orthonormal(d, n, &mut rng);
            let params = StiefelParams::default().length(Length::Evaluations(3000));
            let min = minimize_stiefel(&mut f, d, &q0, 0.7, &params).unwrap();
            check_result(&min, d, n, 3000);
            assert_eq!(f.calls, min.evaluations);
            // The minimum pairs the largest weight with the smallest eigenvalue.
            let best: f64 = (0..d).map(|i| (d - i) as f64 * (i + 1) as f64).sum();
            assert!((min.value - best).abs() < 1e-8, "d={d} n={n}: {} against {best}, {min:?}", min.value);
            for i in 0..d {
                let c = dot(&min.q[i * n..(i + 1) * n], &r[i * n..(i + 1) * n]).abs();
                assert!((c - 1.0).abs() < 1e-6, "row {i}: |<q, r>| = {c}");
            }
            assert!((min.log_width.exp() - 2f64.sqrt()).abs() < 1e-5, "{}", min.log_width.exp());
            assert_ne!(min.stop, StopReason::Budget);
            eprintln!(
                "brockett d={d} n={n}: {} evaluations, {} line searches, {}",
                min.evaluations, min.line_searches, min.stop
            );
        }
    }

    fn random_data(parts: &[usize], dim: usize, seed: u64) -> Transitions {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let n: usize = parts.iter().sum();
        let actions: Vec<usize> = parts.iter().enumerate().flat_map(|(a, &m)| std::iter::repeat_n(a, m)).collect();
        let s = Mat::from_fn(n, dim, |_, _| rng.random_range(-1.0..1.0));
        let s2 = Mat::from_fn(n, dim, |i, j| s[(i, j)] * 0.9 + rng.random_range(-0.3..0.3));
        Transitions::new(s, actions, vec![0.0; n], s2, vec![false; n], parts.len()).unwrap()
    }

    /// The largest error of the Riemannian gradient against central differences along the
    /// retraction curve `t -> qf(Q + t xi)` for a few tangent `xi`, and along `ln w`, relative
    /// to the gradient's norm.
    fn manifold_fd_error<O: Objective>(f: &mut O, d: usize, q: &[f64], l: f64, seed: u64) -> f64 {
        let n = q.len() / d;
        let mut rcg = Rcg::new(f, d, n, &StiefelParams::default());
        let p = rcg.eval(q.to_vec(), l);
        let scale = p.grad_norm2().sqrt().max(1e-12);
        let h = 1e-5;
        let mut worst: f64 = 0.0;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        for _ in 0..4 {
            let mut xi: Vec<f64> = (0..d * n).map(|_| rng.random_range(-1.0..1.0)).collect();
            project_tangent(q, &mut xi, d, n);
            let norm = dot(&xi, &xi).sqrt();
            xi.iter_mut().for_each(|v| *v /= norm);
            let (qp, _) = rcg.retract(&p, &xi, 0.0, h).unwrap();
            let (qm, _) = rcg.retract(&p, &xi, 0.0, -h).unwrap();
            let fd = (rcg.eval(qp, l).f - rcg.eval(qm, l).f) / (2.0 * h);
            worst = worst.max((fd - dot(&p.gq, &xi)).abs() / scale);
        }
        let fd = (rcg.eval(q.to_vec(), l + h).f - rcg.eval(q.to_vec(), l - h).f) / (2.0 * h);
        worst.max((fd - p.gl).abs() / scale)
    }

    proptest! {
        // Seeded and without a regressions file, as the objective's own check is.
        #![proptest_config(ProptestConfig {
            cases: 48,
            rng_seed: proptest::test_runner::RngSeed::Fixed(2009),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        #[test]
        fn gradient_matches_differences_on_the_manifold(
            dim in 2usize..=8,
            dfrac in 0.0f64..1.0,
            parts in proptest::collection::vec(3usize..=30, 1..=3),
            l in -1.0f64..1.5,
            seed in any::<u64>(),
        ) {
            let d = 1 + ((dfrac * dim as f64) as usize).min(dim - 1);
            let data = random_data(&parts, dim, seed);
            let obj = PpObjective::new(&data, &crate::ObjectiveParams::default().mass(1.0)).unwrap();
            let mut flat = obj.flat(d);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x51);
            let q = random_orthonormal(d, dim, &mut rng);
            let err = manifold_fd_error(&mut flat, d, &q, l, seed);
            prop_assert!(err <= 1e-6, "relative error {err} (D={dim}, d={d}, parts={parts:?})");
            let (mut b, _) = brockett(d, dim, seed);
            let err = manifold_fd_error(&mut b, d, &q, l, seed);
            prop_assert!(err <= 1e-6, "Brockett: relative error {err} (D={dim}, d={d})");
        }
    }

    #[test]
    fn the_pp_objective_falls_and_the_width_steps_are_bounded() {
        let data = random_data(&[120, 110], 5, 9);
        let obj = PpObjective::new(&data, &crate::ObjectiveParams::default().mass(1.0)).unwrap();
        let mut flat = obj.flat(2);
        let q0 = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let params = StiefelParams::default().length(Length::Evaluations(80)).max_log_step(0.25);
        let mut seen = 0;
        let min = minimize_stiefel_with_observer(&mut flat, 2, &q0, 0.0, &params, |p: &StiefelProgress<'_>| {
            seen += 1;
            assert_eq!(p.q.len(), 10);
            assert!(p.value.is_finite() && p.log_width.is_finite());
            Control::Continue
        })
        .unwrap();
        check_result(&min, 2, 5, 80);
        assert_eq!(seen, min.trace.len() - 1);
        assert!(min.value < min.trace[0]);
        for w in min.widths.windows(2) {
            assert!((w[1] / w[0]).ln().abs() <= 0.25 + 1e-12, "{:?}", min.widths);
        }
    }

    #[test]
    fn observer_can_stop() {
        let (mut f, _) = brockett(2, 4, 7);
        let q0 = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        let min = minimize_stiefel_with_observer(
            &mut f,
            2,
            &q0,
            0.0,
            &StiefelParams::default(),
            |_: &StiefelProgress<'_>| Control::Stop,
        )
        .unwrap();
        assert_eq!((min.stop, min.line_searches, min.trace.len()), (StopReason::Observer, 1, 2));
    }

    #[test]
    fn budget_is_kept() {
        for budget in 1..40 {
            let (mut f, _) = brockett(2, 5, 8);
            let q0 = [0.6, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
            let min =
                minimize_stiefel(&mut f, 2, &q0, 0.0, &StiefelParams::default().length(Length::Evaluations(budget)))
                    .unwrap();
            check_result(&min, 2, 5, budget);
            assert_eq!(f.calls, min.evaluations);
            if min.stop == StopReason::Budget {
                assert_eq!(min.evaluations, budget);
            }
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (mut f, _) = brockett(2, 3, 1);
        let ok = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let p = StiefelParams::default();
        assert!(matches!(minimize_stiefel(&mut f, 2, &ok[..5], 0.0, &p), Err(CoreError::MatrixShape { .. })));
        assert!(matches!(minimize_stiefel(&mut f, 4, &ok, 0.0, &p), Err(CoreError::MatrixShape { .. })));
        assert!(matches!(minimize_stiefel(&mut f, 0, &ok, 0.0, &p), Err(CoreError::MatrixShape { .. })));
        let rank_one = [1.0, 2.0, 0.0, 2.0, 4.0, 0.0];
        assert!(matches!(minimize_stiefel(&mut f, 2, &rank_one, 0.0, &p), Err(CoreError::DegenerateMatrix { .. })));
        assert!(matches!(minimize_stiefel(&mut f, 2, &ok, f64::NAN, &p), Err(CoreError::DegenerateMatrix { .. })));
        for bad in [p.clone().max_log_step(0.0), p.clone().max_step(f64::INFINITY), p.clone().value_tol(-1.0)] {
            assert!(matches!(minimize_stiefel(&mut f, 2, &ok, 0.0, &bad), Err(CoreError::InvalidParameter { .. })));
        }
        assert!(matches!(p.clone().length(Length::Evaluations(0)).check(), Err(CoreError::InvalidBudget(0))));
        // A start where the function cannot be evaluated is reported, not searched from.
        struct Nan;
        impl Objective for Nan {
            fn n_params(&self) -> usize {
                2
            }
            fn value_and_gradient(&mut self, _: &[f64], _: &mut [f64]) -> f64 {
                f64::NAN
            }
        }
        let min = minimize_stiefel(&mut Nan, 1, &[3.0, 4.0], 0.0, &p).unwrap();
        assert_eq!((min.stop, min.evaluations), (StopReason::LineSearchFailed, 1));
        assert_eq!(min.q, [0.6, 0.8]);
    }
}
