//! Nonlinear conjugate gradients (Polak-Ribiere) with a Wolfe-Powell line search, in the style
//! of Carl Rasmussen's `minimize`.
//!
//! [`minimize`] looks for a local minimum of a smooth function of many variables from its value
//! and gradient (an [`Objective`]). It is the minimiser the predictive-projections paper uses,
//! C. E. Rasmussen's `minimize.m` (2006), written anew from the description of the algorithm:
//!
//! * **Directions.** The first direction is steepest descent, `s = -g`. After each successful
//!   line search the new direction is the Polak-Ribiere conjugate direction
//!   `s <- beta s - g_new` with `beta = g_new . (g_new - g_old) / (g_old . g_old)`. If that is not
//!   a descent direction (`g_new . s >= 0`) the search restarts with steepest descent.
//! * **Line search.** Along `x + t s` the search looks for a step `t` that satisfies the strong
//!   Wolfe-Powell conditions: sufficient decrease `f(t) <= f(0) + RHO t f'(0)` and a small slope
//!   `|f'(t)| <= -SIG f'(0)`. It first *extrapolates*: while the slope is still steep and the
//!   decrease sufficient, it fits a cubic through the last two points and jumps to its minimum,
//!   at least `INT` of the last interval further and at most `EXT` times the current step. Once
//!   the minimum is bracketed it *interpolates* inside the bracket (a quadratic when the far end
//!   is higher than the start, a cubic otherwise, never closer than `INT` of the bracket to
//!   either end) until the conditions hold. One line search uses at most `MAX` evaluations.
//! * **Step sizes.** The first trial step is `red / (1 + |g|^2)`, where `red` is the expected
//!   decrease of the first line search ([`CgParams::red`], 1 by default). Each
//!   later line search starts from the previous step scaled by the ratio of the slopes at the
//!   start of the old and the new search, at most by `RATIO`.
//! * **Failures.** If a line search cannot satisfy the conditions, the minimiser moves to the
//!   lowest point that search found and restarts from there with steepest descent and the step
//!   `1 / (1 + |g|^2)`. A second failure in a row ends the run
//!   ([`StopReason::LineSearchFailed`]); a search that fails twice along steepest descent has
//!   nowhere left to go (the minimum is found to machine precision, or the gradient is wrong).
//!
//! The constants are those of the 2006 version: `INT = 0.1`, `EXT = 3.0`, `MAX = 20`,
//! `RATIO = 10`, `SIG = 0.1`, `RHO = SIG / 2`.
//!
//! The budget ([`Length`]) counts either line searches or function evaluations, like the
//! positive and negative `length` of the original. On top of the original's rules the run also
//! ends when it has converged ([`CgParams::value_tol`], [`CgParams::gradient_tol`])
//! or when an observer says so ([`minimize_with_observer`]).
//!
//! ## Requirements on the objective
//!
//! * The function should be continuously differentiable and `value_and_gradient` must write
//!   the exact gradient (check it against finite differences); a wrong gradient shows up as
//!   line searches that fail, and the run stops with [`StopReason::LineSearchFailed`].
//! * Where the function cannot be evaluated (outside its domain, overflow), return a non-finite
//!   value (`NaN` or `inf`) or a non-finite gradient. During extrapolation the line search then
//!   bisects back towards the last point that could be evaluated, as the original does with
//!   errors, and extrapolates no further than the nearest step known to fail; during
//!   interpolation such a point becomes the far end of the bracket. Non-finite values never
//!   reach the returned [`Minimum`] (unless the starting point itself is one).
//! * A non-finite region is not a constraint the algorithm knows about: where the minimum along
//!   a search line lies beyond it, the line search can fail, and a minimum on or near its border
//!   may not be reached.
//! * It is evaluated only at points that the minimiser chooses, in order, so it may keep state
//!   (caches, counters, a progress bar).
//!
//! ## Reference
//!
//! * C. E. Rasmussen, `minimize.m` (2006): conjugate gradients with Polak-Ribiere directions and
//!   a line search using quadratic and cubic polynomial approximations under the Wolfe-Powell
//!   stopping criteria. <http://learning.eng.cam.ac.uk/carl/code/minimize/>
//! * E. Polak and G. Ribiere, "Note sur la convergence de methodes de directions conjuguees",
//!   Revue francaise d'informatique et de recherche operationnelle 3(16), 35-43 (1969).
//! * J. Nocedal and S. J. Wright, *Numerical Optimization*, Springer (2006), chapters 3 and 5.
//!
//! ## Example
//!
//! ```
//! use pp_core::minimize::{CgParams, Length, Objective, StopReason, minimize};
//!
//! /// f(x) = (x0 - 1)^2 + 10 (x1 + 2)^2, minimum 0 at (1, -2).
//! struct Bowl;
//!
//! impl Objective for Bowl {
//!     fn n_params(&self) -> usize {
//!         2
//!     }
//!     fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
//!         grad[0] = 2.0 * (x[0] - 1.0);
//!         grad[1] = 20.0 * (x[1] + 2.0);
//!         (x[0] - 1.0).powi(2) + 10.0 * (x[1] + 2.0).powi(2)
//!     }
//! }
//!
//! let params = CgParams::default().length(Length::Evaluations(100));
//! let min = minimize(&mut Bowl, &[0.0, 0.0], &params).unwrap();
//! assert!((min.x[0] - 1.0).abs() < 1e-8 && (min.x[1] + 2.0).abs() < 1e-8);
//! assert!(min.value < 1e-12);
//! assert!(min.evaluations <= 100);
//! assert_ne!(min.stop, StopReason::Budget);
//! ```
pub mod stiefel;

use crate::Control;
use crate::error::{CoreError, Result};
use crate::vector::dot;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Interpolation: a new point is never closer than this fraction of the bracket to its ends.
const INT: f64 = 0.1;
/// Extrapolation: a new step is at most this many times the current one.
const EXT: f64 = 3.0;
/// At most this many evaluations per line search.
const MAX: usize = 20;
/// The initial step of a line search is at most this many times the last one.
const RATIO: f64 = 10.0;
/// Curvature condition: `|f'(t)| <= -SIG f'(0)`.
const SIG: f64 = 0.1;
/// Sufficient decrease: `f(t) <= f(0) + RHO t f'(0)`.
const RHO: f64 = SIG / 2.0;

/// A differentiable function of a parameter vector, the problem side of [`minimize`].
///
/// # Example
///
/// ```
/// use pp_core::minimize::Objective;
///
/// /// f(x) = |x|^2 / 2 in any dimension.
/// struct HalfSquaredNorm(usize);
///
/// impl Objective for HalfSquaredNorm {
///     fn n_params(&self) -> usize {
///         self.0
///     }
///     fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
///         grad.copy_from_slice(x);
///         0.5 * x.iter().map(|v| v * v).sum::<f64>()
///     }
/// }
///
/// let mut g = [0.0; 3];
/// assert_eq!(HalfSquaredNorm(3).value_and_gradient(&[1.0, 2.0, 2.0], &mut g), 4.5);
/// assert_eq!(g, [1.0, 2.0, 2.0]);
/// ```
pub trait Objective {
    /// Number of parameters.
    fn n_params(&self) -> usize;
    /// Writes the gradient at `x` into `grad` (same length as `x`) and returns the value.
    ///
    /// Return a non-finite value (or gradient) where the function cannot be evaluated; see the
    /// [module documentation](self#requirements-on-the-objective).
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64;
}

/// The minimiser's budget: the positive (line searches) or negative (evaluations) `length` of
/// Rasmussen's `minimize`.
///
/// # Example
///
/// ```
/// use pp_core::minimize::{CgParams, Length};
///
/// let by_evaluations = CgParams::default().length(Length::Evaluations(500));
/// let by_line_searches = CgParams::default().length(Length::LineSearches(50));
/// assert_ne!(by_evaluations, by_line_searches);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Length {
    /// At most this many line searches (each uses at most 20 evaluations).
    LineSearches(usize),
    /// At most this many function evaluations, the one at the starting point included. The
    /// starting point is always evaluated, so `Evaluations(0)` behaves like `Evaluations(1)`.
    Evaluations(usize),
}

/// Parameters of [`minimize`]. Build with [`Default`] and the consuming setters; the
/// minimiser checks them ([`CgParams::check`]) before any work.
///
/// # Example
///
/// ```
/// use pp_core::minimize::{CgParams, Length};
///
/// let params = CgParams::default().length(Length::Evaluations(1000)).gradient_tol(1e-8);
/// assert!(params.check().is_ok());
/// assert!(CgParams::default().red(0.0).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct CgParams {
    #[serde(default = "default_length")]
    length: Length,
    #[serde(default = "default_red")]
    red: f64,
    #[serde(default = "default_tol")]
    value_tol: f64,
    #[serde(default = "default_tol")]
    gradient_tol: f64,
}
crate::checked_serde!(CgParams);

/// The default of both tolerances of both minimisers (`value_tol`, `gradient_tol` of
/// [`CgParams`] and [`StiefelParams`](crate::minimize::stiefel::StiefelParams)): `1e-12`.
pub const DEFAULT_TOL: f64 = 1e-12;

/// The default budget of [`minimize`]: 500 evaluations.
pub const DEFAULT_CG_EVALS: usize = 500;

fn default_length() -> Length {
    Length::Evaluations(DEFAULT_CG_EVALS)
}
fn default_red() -> f64 {
    1.0
}
fn default_tol() -> f64 {
    DEFAULT_TOL
}

impl Default for CgParams {
    fn default() -> Self {
        Self { length: default_length(), red: default_red(), value_tol: DEFAULT_TOL, gradient_tol: DEFAULT_TOL }
    }
}

impl CgParams {
    /// The budget (default `Length::Evaluations(`[`DEFAULT_CG_EVALS`]`)`); not zero.
    #[must_use]
    pub fn length(mut self, length: Length) -> Self {
        self.length = length;
        self
    }

    /// Expected decrease of the function in the first line search (`red` in the original),
    /// which sets the first trial step `red / (1 + |g|^2)`; finite and positive (default 1).
    #[must_use]
    pub fn red(mut self, red: f64) -> Self {
        self.red = red;
        self
    }

    /// Relative decrease below which an accepted line search counts as convergence: the run
    /// stops with [`StopReason::Converged`] when `f_old - f_new <= value_tol * max(|f_old|,
    /// |f_new|)`. At least 0 (default [`DEFAULT_TOL`]); 0 switches the test off. Both
    /// minimisers read their tolerances the same way.
    #[must_use]
    pub fn value_tol(mut self, value_tol: f64) -> Self {
        self.value_tol = value_tol;
        self
    }

    /// Gradient size at which the run counts as converged: it stops with
    /// [`StopReason::Converged`] when the largest absolute gradient entry at the current point
    /// is at most `gradient_tol` (checked at the start, after every accepted line search and
    /// after every restart). At least 0 (default [`DEFAULT_TOL`], which is "the gradient is
    /// zero" for most problems); 0 keeps only the test for an exactly zero gradient.
    #[must_use]
    pub fn gradient_tol(mut self, gradient_tol: f64) -> Self {
        self.gradient_tol = gradient_tol;
        self
    }

    /// Checks every setting.
    ///
    /// Errors: [`CoreError::InvalidBudget`] for a zero budget, [`CoreError::InvalidParameter`]
    /// for a `red` that is not finite and positive or a tolerance that is negative or not
    /// finite.
    pub fn check(&self) -> Result<()> {
        check_length(self.length)?;
        if !(self.red.is_finite() && self.red > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "red",
                value: self.red.to_string(),
                expected: "finite and positive",
            });
        }
        check_tolerances(self.value_tol, self.gradient_tol)
    }
}

/// The budget rule of both minimisers: at least one evaluation or line search.
///
/// Errors: [`CoreError::InvalidBudget`] for `Evaluations(0)` or `LineSearches(0)`.
pub(crate) fn check_length(length: Length) -> Result<()> {
    match length {
        Length::Evaluations(0) | Length::LineSearches(0) => Err(CoreError::InvalidBudget(0)),
        _ => Ok(()),
    }
}

/// The tolerance rule of both minimisers ([`CgParams`], [`StiefelParams`](crate::minimize::stiefel::StiefelParams)):
/// `value_tol` and `gradient_tol` finite and at least 0 (0 switches the value test off and
/// keeps only the exact-zero gradient test).
///
/// Errors: [`CoreError::InvalidParameter`] naming the tolerance.
pub(crate) fn check_tolerances(value_tol: f64, gradient_tol: f64) -> Result<()> {
    for (name, v) in [("value_tol", value_tol), ("gradient_tol", gradient_tol)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name,
                value: v.to_string(),
                expected: "a finite number >= 0 (0 switches the test off)",
            });
        }
    }
    Ok(())
}

/// Why [`minimize`] stopped.
///
/// # Example
///
/// ```
/// use pp_core::minimize::StopReason;
///
/// assert_eq!(StopReason::Budget.to_string(), "the budget is used up");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum StopReason {
    /// The budget ([`Length`]) is used up.
    Budget,
    /// The relative decrease or the gradient fell below its tolerance.
    Converged,
    /// Two line searches in a row failed (the second along steepest descent), or the starting
    /// point has a non-finite value or gradient: no further progress is possible.
    LineSearchFailed,
    /// The observer of [`minimize_with_observer`] returned [`Control::Stop`].
    Observer,
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Budget => "the budget is used up",
            Self::Converged => "converged",
            Self::LineSearchFailed => "the line search failed twice in a row",
            Self::Observer => "stopped by the observer",
        })
    }
}

/// The result of [`minimize`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Minimum {
    /// The best point seen (the lowest value of all evaluations).
    pub x: Vec<f64>,
    /// Its value; at most the last entry of `trace`. Finite unless the value at the start is
    /// not (then the run stops at once with [`StopReason::LineSearchFailed`]).
    pub value: f64,
    /// The value at the start, then the value after each accepted line search (non-increasing;
    /// a failed search that moved to a lower point adds nothing).
    pub trace: Vec<f64>,
    /// Function evaluations used, the one at the start included.
    pub evaluations: usize,
    /// Line searches started.
    pub line_searches: usize,
    /// Why it stopped.
    pub stop: StopReason,
}

/// What the observer of [`minimize_with_observer`] sees after each accepted line search.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Line searches started so far (the one just accepted included).
    pub line_search: usize,
    /// Function evaluations so far.
    pub evaluations: usize,
    /// The current point, where the accepted line search ended.
    pub x: &'a [f64],
    /// The value at `x`.
    pub value: f64,
    /// The gradient at `x`.
    pub gradient: &'a [f64],
}

/// Minimises `f` from `x0` with nonlinear conjugate gradients (see the
/// [module documentation](self)).
///
/// Returns the best point seen and its value, whatever the reason for stopping.
///
/// # Panics
///
/// If `x0.len() != f.n_params()`, a programming error. Nothing else panics (unless `f` does).
///
/// # Example
///
/// ```
/// use pp_core::minimize::{CgParams, Objective, minimize};
///
/// /// f(x) = sum_i i (x_i - 1)^2.
/// struct Weighted;
///
/// impl Objective for Weighted {
///     fn n_params(&self) -> usize {
///         4
///     }
///     fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
///         let mut value = 0.0;
///         for (i, (xi, gi)) in x.iter().zip(grad.iter_mut()).enumerate() {
///             let w = (i + 1) as f64;
///             *gi = 2.0 * w * (xi - 1.0);
///             value += w * (xi - 1.0).powi(2);
///         }
///         value
///     }
/// }
///
/// let min = minimize(&mut Weighted, &[0.0; 4], &CgParams::default()).unwrap();
/// assert!(min.x.iter().all(|xi| (xi - 1.0).abs() < 1e-8));
/// ```
pub fn minimize<O: Objective + ?Sized>(f: &mut O, x0: &[f64], params: &CgParams) -> Result<Minimum> {
    minimize_with_observer(f, x0, params, |_: &Progress<'_>| Control::Continue)
}

/// [`minimize`] with an observer, called after each accepted line search with the
/// [`Progress`]; returning [`Control::Stop`] ends the run at once ([`StopReason::Observer`]).
///
/// The observer is the place for progress bars, logging and stopping rules of the caller's own
/// (for example on the direction of a projection matrix rather than on the value).
///
/// Errors: invalid parameters ([`CgParams::check`]) or a starting point whose length is not
/// `f.n_params()` ([`CoreError::InvalidParameter`]); nothing panics unless `f` or the observer
/// does.
///
/// # Example
///
/// ```
/// use pp_core::Control;
/// use pp_core::minimize::{CgParams, Objective, Progress, StopReason, minimize_with_observer};
///
/// struct Bowl;
///
/// impl Objective for Bowl {
///     fn n_params(&self) -> usize {
///         2
///     }
///     fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
///         grad[0] = 2.0 * x[0];
///         grad[1] = 200.0 * x[1];
///         x[0] * x[0] + 100.0 * x[1] * x[1]
///     }
/// }
///
/// // Stop as soon as the value is below 1e-3.
/// let mut seen = Vec::new();
/// let min = minimize_with_observer(&mut Bowl, &[1.0, 1.0], &CgParams::default(), |p: &Progress<'_>| {
///     seen.push(p.value);
///     if p.value < 1e-3 { Control::Stop } else { Control::Continue }
/// }).unwrap();
/// assert_eq!(min.stop, StopReason::Observer);
/// assert!(min.value < 1e-3);
/// assert_eq!(seen.len(), min.trace.len() - 1);
/// ```
pub fn minimize_with_observer<O, F>(f: &mut O, x0: &[f64], params: &CgParams, observer: F) -> Result<Minimum>
where
    O: Objective + ?Sized,
    F: FnMut(&Progress<'_>) -> Control,
{
    params.check()?;
    if x0.len() != f.n_params() {
        return Err(CoreError::InvalidParameter {
            name: "x0",
            value: format!("a vector of {} entries (the objective's n_params() is {})", x0.len(), f.n_params()),
            expected: "a starting point of the objective's dimension",
        });
    }
    Ok(Cg::new(f, x0, params).run(observer))
}

/// The state of one run: the current point, its gradient, the direction and the best point.
struct Cg<'f, O: ?Sized> {
    f: &'f mut O,
    length: Length,
    red: f64,
    value_tol: f64,
    gradient_tol: f64,
    evaluations: usize,
    line_searches: usize,
    /// Current point, value, gradient.
    x: Vec<f64>,
    fx: f64,
    g: Vec<f64>,
    /// Search direction and the slope `g . s` along it.
    s: Vec<f64>,
    d0: f64,
    /// Lowest point of the current line search (its start included), value, gradient.
    ls_x: Vec<f64>,
    ls_f: f64,
    ls_g: Vec<f64>,
    /// Lowest point of the whole run and its value.
    best_x: Vec<f64>,
    best_f: f64,
    /// Trial point and its gradient.
    xt: Vec<f64>,
    gt: Vec<f64>,
    trace: Vec<f64>,
}

/// How a line search ended.
enum Search {
    /// The Wolfe-Powell conditions hold at step `t` (the trial buffers hold that point).
    Accepted { t: f64, value: f64 },
    /// They could not be met within the evaluations allowed.
    Failed,
}

impl<'f, O: Objective + ?Sized> Cg<'f, O> {
    fn new(f: &'f mut O, x0: &[f64], params: &CgParams) -> Self {
        let n = x0.len();
        let red = params.red;
        Self {
            f,
            length: params.length,
            red,
            value_tol: params.value_tol,
            gradient_tol: params.gradient_tol,
            evaluations: 0,
            line_searches: 0,
            x: x0.to_vec(),
            fx: f64::NAN,
            g: vec![0.0; n],
            s: vec![0.0; n],
            d0: 0.0,
            ls_x: x0.to_vec(),
            ls_f: f64::NAN,
            ls_g: vec![0.0; n],
            best_x: x0.to_vec(),
            best_f: f64::NAN,
            xt: vec![0.0; n],
            gt: vec![0.0; n],
            trace: Vec::new(),
        }
    }

    /// Whether the budget allows another line search.
    fn budget_left(&self) -> bool {
        match self.length {
            Length::LineSearches(n) => self.line_searches < n,
            Length::Evaluations(n) => self.evaluations < n,
        }
    }

    /// Evaluations the next line search may use.
    fn search_evaluations(&self) -> usize {
        match self.length {
            Length::LineSearches(_) => MAX,
            Length::Evaluations(n) => MAX.min(n.saturating_sub(self.evaluations)),
        }
    }

    fn gradient_small(&self, g: &[f64]) -> bool {
        g.iter().all(|gi| gi.abs() <= self.gradient_tol)
    }

    fn finish(self, stop: StopReason) -> Minimum {
        Minimum {
            x: self.best_x,
            value: self.best_f,
            trace: self.trace,
            evaluations: self.evaluations,
            line_searches: self.line_searches,
            stop,
        }
    }

    /// Sets the direction to steepest descent.
    fn steepest_descent(&mut self) {
        for (si, gi) in self.s.iter_mut().zip(&self.g) {
            *si = -gi;
        }
        self.d0 = -dot(&self.s, &self.s);
    }

    fn run<F: FnMut(&Progress<'_>) -> Control>(mut self, mut observer: F) -> Minimum {
        self.fx = self.f.value_and_gradient(&self.x, &mut self.g);
        self.evaluations = 1;
        self.best_f = self.fx;
        self.trace.push(self.fx);
        if !is_finite(self.fx, &self.g) {
            return self.finish(StopReason::LineSearchFailed);
        }
        if self.gradient_small(&self.g) {
            return self.finish(StopReason::Converged);
        }
        self.steepest_descent();
        let mut step = self.red / (1.0 - self.d0);
        let mut failed_before = false;
        while self.budget_left() {
            self.line_searches += 1;
            let search = self.line_search(step);
            // The lowest point of the search need not be where it ended.
            if self.ls_f < self.best_f {
                self.best_f = self.ls_f;
                self.best_x.copy_from_slice(&self.ls_x);
            }
            match search {
                Search::Accepted { t, value } => {
                    failed_before = false;
                    let f_old = self.fx;
                    std::mem::swap(&mut self.x, &mut self.xt);
                    self.fx = value;
                    self.trace.push(value);
                    // Polak-Ribiere: beta = g_new . (g_new - g_old) / g_old . g_old.
                    let beta = (dot(&self.gt, &self.gt) - dot(&self.g, &self.gt)) / dot(&self.g, &self.g);
                    std::mem::swap(&mut self.g, &mut self.gt);
                    let progress = Progress {
                        line_search: self.line_searches,
                        evaluations: self.evaluations,
                        x: &self.x,
                        value: self.fx,
                        gradient: &self.g,
                    };
                    if observer(&progress) == Control::Stop {
                        return self.finish(StopReason::Observer);
                    }
                    let scale = f_old.abs().max(value.abs());
                    if (self.value_tol > 0.0 && f_old - value <= self.value_tol * scale) || self.gradient_small(&self.g)
                    {
                        return self.finish(StopReason::Converged);
                    }
                    let d_old = self.d0;
                    if beta.is_finite() {
                        for (si, gi) in self.s.iter_mut().zip(&self.g) {
                            *si = beta * *si - gi;
                        }
                        self.d0 = dot(&self.g, &self.s);
                    } else {
                        self.d0 = f64::NAN;
                    }
                    // Not a descent direction (or NaN): restart with steepest descent.
                    if self.d0.is_nan() || self.d0 >= 0.0 {
                        self.steepest_descent();
                    }
                    step = t * RATIO.min(d_old / (self.d0 - f64::MIN_POSITIVE));
                }
                Search::Failed => {
                    // Move to the lowest point of the search and restart along steepest descent.
                    let moved = self.ls_f < self.fx;
                    if moved {
                        std::mem::swap(&mut self.x, &mut self.ls_x);
                        std::mem::swap(&mut self.g, &mut self.ls_g);
                        self.fx = self.ls_f;
                    }
                    if !self.budget_left() {
                        break;
                    }
                    if failed_before {
                        return self.finish(StopReason::LineSearchFailed);
                    }
                    if self.gradient_small(&self.g) {
                        return self.finish(StopReason::Converged);
                    }
                    failed_before = true;
                    self.steepest_descent();
                    step = 1.0 / (1.0 - self.d0);
                }
            }
        }
        self.finish(StopReason::Budget)
    }

    /// Evaluates at `x + t s` into the trial buffers; returns the value and the slope `g . s`,
    /// both `inf` when the value or the gradient is not finite. Also keeps the lowest point of
    /// the line search.
    fn probe(&mut self, t: f64) -> (f64, f64) {
        for ((xt, x), s) in self.xt.iter_mut().zip(&self.x).zip(&self.s) {
            *xt = x + t * s;
        }
        let value = self.f.value_and_gradient(&self.xt, &mut self.gt);
        self.evaluations += 1;
        if !is_finite(value, &self.gt) {
            return (f64::INFINITY, f64::INFINITY);
        }
        let slope = dot(&self.gt, &self.s);
        if !slope.is_finite() {
            return (f64::INFINITY, f64::INFINITY);
        }
        if value < self.ls_f {
            self.ls_f = value;
            self.ls_x.copy_from_slice(&self.xt);
            self.ls_g.copy_from_slice(&self.gt);
        }
        (value, slope)
    }

    /// One line search along `s` from the current point, first trial step `x3`.
    ///
    /// Notation as in the original: the start is point 0 (`f0`, slope `d0`); points 1 and 2 are
    /// the last two of the extrapolation, point 2 the lower end of the bracket and point 4 its
    /// upper end; point 3 is the newest trial.
    fn line_search(&mut self, mut x3: f64) -> Search {
        let (f0, d0) = (self.fx, self.d0);
        self.ls_f = f0;
        self.ls_x.copy_from_slice(&self.x);
        self.ls_g.copy_from_slice(&self.g);
        let mut m = self.search_evaluations();
        let sufficient = |t: f64, ft: f64| ft <= f0 + t * RHO * d0;

        // Extrapolation.
        let (mut x2, mut f2, mut d2) = (0.0, f0, d0);
        // The smallest step known to give a non-finite value: extrapolation stays below it.
        let mut x_bad = f64::INFINITY;
        let (mut f3, mut d3);
        loop {
            // Try x3, bisecting back towards point 2 while the function cannot be evaluated.
            loop {
                m -= 1;
                (f3, d3) = self.probe(x3);
                if f3.is_finite() || m == 0 {
                    break;
                }
                x_bad = x_bad.min(x3);
                x3 = 0.5 * (x2 + x3);
            }
            if d3 > SIG * d0 || !sufficient(x3, f3) || m == 0 {
                break;
            }
            // Still descending steeply: jump to the minimum of the cubic through points 1, 2.
            let (x1, f1, d1) = (x2, f2, d2);
            (x2, f2, d2) = (x3, f3, d3);
            let h = x2 - x1;
            let a = 6.0 * (f1 - f2) + 3.0 * (d2 + d1) * h;
            let b = 3.0 * (f2 - f1) - (2.0 * d1 + d2) * h;
            x3 = x1 - d1 * h * h / (b + (b * b - a * d1 * h).sqrt());
            if !x3.is_finite() || x3 < 0.0 || x3 > x2 * EXT {
                x3 = x2 * EXT;
            } else if x3 < x2 + INT * h {
                x3 = x2 + INT * h;
            }
            if x3 >= x_bad {
                x3 = 0.5 * (x2 + x_bad);
            }
        }

        // Interpolation inside the bracket [point 2, point 4].
        let (mut x4, mut f4, mut d4) = (x3, f3, d3);
        while (d3.abs() > -SIG * d0 || !sufficient(x3, f3)) && m > 0 {
            if d3 > 0.0 || !sufficient(x3, f3) {
                (x4, f4, d4) = (x3, f3, d3);
            } else {
                (x2, f2, d2) = (x3, f3, d3);
            }
            let h = x4 - x2;
            x3 = if !f4.is_finite() {
                0.5 * (x2 + x4)
            } else if f4 > f0 {
                // Quadratic through f2, d2 and f4.
                x2 - 0.5 * d2 * h * h / (f4 - f2 - d2 * h)
            } else {
                // Cubic through f2, d2, f4, d4.
                let a = 6.0 * (f2 - f4) / h + 3.0 * (d4 + d2);
                let b = 3.0 * (f4 - f2) - (2.0 * d2 + d4) * h;
                x2 + ((b * b - a * d2 * h * h).sqrt() - b) / a
            };
            if !x3.is_finite() {
                x3 = 0.5 * (x2 + x4);
            }
            x3 = x3.min(x4 - INT * h).max(x2 + INT * h);
            m -= 1;
            (f3, d3) = self.probe(x3);
        }

        if d3.abs() < -SIG * d0 && f3 < f0 + x3 * RHO * d0 {
            Search::Accepted { t: x3, value: f3 }
        } else {
            Search::Failed
        }
    }
}

fn is_finite(value: f64, grad: &[f64]) -> bool {
    value.is_finite() && grad.iter().all(|g| g.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Wraps an objective, counting calls and recording every finite value.
    struct Counted<O> {
        inner: O,
        calls: usize,
        values: Vec<f64>,
    }

    impl<O> Counted<O> {
        fn new(inner: O) -> Self {
            Self { inner, calls: 0, values: Vec::new() }
        }
    }

    impl<O: Objective> Objective for Counted<O> {
        fn n_params(&self) -> usize {
            self.inner.n_params()
        }
        fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
            self.calls += 1;
            let v = self.inner.value_and_gradient(x, grad);
            if v.is_finite() && grad.iter().all(|g| g.is_finite()) {
                self.values.push(v);
            }
            v
        }
    }

    /// Chained Rosenbrock, `sum_i 100 (x_{i+1} - x_i^2)^2 + (1 - x_i)^2`, minimum 0 at ones.
    struct Rosenbrock(usize);

    impl Objective for Rosenbrock {
        fn n_params(&self) -> usize {
            self.0
        }
        fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
            grad.fill(0.0);
            let mut value = 0.0;
            for i in 0..x.len() - 1 {
                let r = x[i + 1] - x[i] * x[i];
                let q = 1.0 - x[i];
                value += 100.0 * r * r + q * q;
                grad[i] += -400.0 * x[i] * r - 2.0 * q;
                grad[i + 1] += 200.0 * r;
            }
            value
        }
    }

    /// `0.5 (x - c)^T Q (x - c)` with a dense symmetric positive-definite `Q`.
    struct Quadratic {
        q: Vec<Vec<f64>>,
        c: Vec<f64>,
    }

    impl Quadratic {
        /// Eigenvalues from 1 to `cond`, log-spaced; `rotate` turns the axes by two Householder
        /// reflections.
        fn ill_conditioned(n: usize, cond: f64, rotate: bool) -> Self {
            let lambda: Vec<f64> = (0..n).map(|i| cond.powf(i as f64 / (n - 1) as f64)).collect();
            let mut r: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect()).collect();
            if rotate {
                for k in 0..2 {
                    let v: Vec<f64> = (0..n).map(|i| ((i * (k + 2) + 1) as f64).sin() + 0.1).collect();
                    let vv = dot(&v, &v);
                    let h: Vec<Vec<f64>> = (0..n)
                        .map(|i| (0..n).map(|j| f64::from(u8::from(i == j)) - 2.0 * v[i] * v[j] / vv).collect())
                        .collect();
                    r = (0..n).map(|i| (0..n).map(|j| (0..n).map(|l| h[i][l] * r[l][j]).sum()).collect()).collect();
                }
            }
            // Q = R^T diag(lambda) R.
            let q =
                (0..n).map(|i| (0..n).map(|j| (0..n).map(|l| r[l][i] * lambda[l] * r[l][j]).sum()).collect()).collect();
            let c = (0..n).map(|i| 1.0 + 0.5 * (i as f64).cos()).collect();
            Self { q, c }
        }
    }

    impl Objective for Quadratic {
        fn n_params(&self) -> usize {
            self.c.len()
        }
        fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
            let r: Vec<f64> = x.iter().zip(&self.c).map(|(x, c)| x - c).collect();
            for (g, row) in grad.iter_mut().zip(&self.q) {
                *g = dot(row, &r);
            }
            0.5 * dot(&r, grad)
        }
    }

    /// Rosenbrock in 2 dims, or `(x0 - c0)^2 + 10 (x1 - c1)^2` with a `center`, inside the disc
    /// of `radius`; `bad` (NaN or inf) outside.
    struct Fenced {
        bad: f64,
        radius: f64,
        center: Option<[f64; 2]>,
    }

    impl Objective for Fenced {
        fn n_params(&self) -> usize {
            2
        }
        fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
            if dot(x, x) > self.radius * self.radius {
                grad.fill(self.bad);
                return self.bad;
            }
            match self.center {
                None => Rosenbrock(2).value_and_gradient(x, grad),
                Some(c) => {
                    let (a, b) = (x[0] - c[0], x[1] - c[1]);
                    grad[0] = 2.0 * a;
                    grad[1] = 20.0 * b;
                    a * a + 10.0 * b * b
                }
            }
        }
    }

    fn max_dist(x: &[f64], y: &[f64]) -> f64 {
        x.iter().zip(y).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
    }

    /// Checks the invariants of any run: the value is the lowest value evaluated and is
    /// `f(x)`, the trace falls, and the counts are right.
    fn check_invariants<O: Objective>(f: &mut Counted<O>, min: &Minimum) {
        assert_eq!(min.evaluations, f.calls);
        let lowest = f.values.iter().copied().fold(f64::INFINITY, f64::min);
        assert_eq!(min.value, lowest, "the returned value is the lowest seen");
        let mut g = vec![0.0; f.n_params()];
        assert_eq!(f.inner.value_and_gradient(&min.x, &mut g), min.value);
        assert!(min.trace.windows(2).all(|w| w[1] <= w[0]), "trace {:?} rises", min.trace);
        assert!(min.value <= *min.trace.last().unwrap());
        assert!(min.trace.len() <= min.line_searches + 1);
    }

    #[test]
    fn rosenbrock_2() {
        let mut f = Counted::new(Rosenbrock(2));
        let min = minimize(&mut f, &[-1.2, 1.0], &CgParams::default().length(Length::Evaluations(2000))).unwrap();
        check_invariants(&mut f, &min);
        assert!(max_dist(&min.x, &[1.0; 2]) < 1e-6, "{min:?}");
        assert!(min.value < 1e-12, "{min:?}");
        assert_ne!(min.stop, StopReason::Budget, "{min:?}");
        eprintln!("rosenbrock 2: {} evaluations, {} line searches, {}", min.evaluations, min.line_searches, min.stop);
    }

    #[test]
    fn rosenbrock_10() {
        let mut f = Counted::new(Rosenbrock(10));
        let x0: Vec<f64> = (0..10).map(|i| if i % 2 == 0 { -1.2 } else { 1.0 }).collect();
        let min = minimize(&mut f, &x0, &CgParams::default().length(Length::Evaluations(2000))).unwrap();
        check_invariants(&mut f, &min);
        assert!(max_dist(&min.x, &[1.0; 10]) < 1e-6, "{min:?}");
        assert!(min.value < 1e-12, "{min:?}");
        assert_ne!(min.stop, StopReason::Budget, "{min:?}");
        eprintln!("rosenbrock 10: {} evaluations, {} line searches, {}", min.evaluations, min.line_searches, min.stop);
    }

    /// Condition number 1e6 in 20 dimensions. The inexact line search (`SIG = 0.1`) costs
    /// conjugacy, so this takes Rasmussen's algorithm thousands of line searches (a
    /// straight port of `minimize.m` behaves the same); the budget is sized for it.
    #[test]
    fn ill_conditioned_quadratics() {
        for rotate in [false, true] {
            let mut f = Counted::new(Quadratic::ill_conditioned(20, 1e6, rotate));
            let c = f.inner.c.clone();
            let min = minimize(&mut f, &[0.0; 20], &CgParams::default().length(Length::Evaluations(40_000))).unwrap();
            check_invariants(&mut f, &min);
            assert!(max_dist(&min.x, &c) < 1e-6, "rotate {rotate}: {min:?}");
            assert!(min.value < 1e-12, "rotate {rotate}: {min:?}");
            eprintln!("quadratic cond 1e6 rotate={rotate}: {} evaluations, {}", min.evaluations, min.stop);
        }
    }

    #[test]
    fn moderately_conditioned_quadratic_within_2000_evaluations() {
        let mut f = Counted::new(Quadratic::ill_conditioned(20, 1e3, true));
        let c = f.inner.c.clone();
        let min = minimize(&mut f, &[0.0; 20], &CgParams::default().length(Length::Evaluations(2000))).unwrap();
        check_invariants(&mut f, &min);
        assert!(max_dist(&min.x, &c) < 1e-6, "{min:?}");
        eprintln!("quadratic cond 1e3 rotated: {} evaluations, {}", min.evaluations, min.stop);
    }

    #[test]
    fn evaluation_budget_is_exact() {
        for n in 1..=80 {
            let mut f = Counted::new(Rosenbrock(4));
            let min =
                minimize(&mut f, &[-1.2, 1.0, -1.2, 1.0], &CgParams::default().length(Length::Evaluations(n))).unwrap();
            check_invariants(&mut f, &min);
            assert!(f.calls <= n, "budget {n}: {} calls", f.calls);
            if min.stop == StopReason::Budget {
                assert_eq!(f.calls, n, "budget {n} ended early");
            }
        }
    }

    #[test]
    fn a_zero_budget_is_an_error_and_one_evaluation_evaluates_the_start() {
        for zero in [Length::Evaluations(0), Length::LineSearches(0)] {
            let params = CgParams::default().length(zero);
            assert!(matches!(minimize(&mut Rosenbrock(2), &[-1.2, 1.0], &params), Err(CoreError::InvalidBudget(0))));
        }
        let mut f = Counted::new(Rosenbrock(2));
        let min = minimize(&mut f, &[-1.2, 1.0], &CgParams::default().length(Length::Evaluations(1))).unwrap();
        assert_eq!((f.calls, min.line_searches, min.stop), (1, 0, StopReason::Budget));
        assert_eq!(min.x, [-1.2, 1.0]);
        assert_eq!(min.trace, [min.value]);
    }

    #[test]
    fn line_search_budget() {
        for n in 1..=30 {
            let mut f = Counted::new(Rosenbrock(4));
            let min = minimize(&mut f, &[-1.2, 1.0, -1.2, 1.0], &CgParams::default().length(Length::LineSearches(n)))
                .unwrap();
            check_invariants(&mut f, &min);
            assert!(min.line_searches <= n);
            assert!(f.calls <= 1 + MAX * n);
            if min.stop == StopReason::Budget {
                assert_eq!(min.line_searches, n);
            }
        }
    }

    #[test]
    fn observer_stop_is_immediate() {
        let mut f = Counted::new(Rosenbrock(2));
        let mut calls = 0;
        let min = minimize_with_observer(&mut f, &[-1.2, 1.0], &CgParams::default(), |_: &Progress<'_>| {
            calls += 1;
            Control::Stop
        })
        .unwrap();
        check_invariants(&mut f, &min);
        assert_eq!(calls, 1);
        assert_eq!(min.stop, StopReason::Observer);
        assert_eq!(min.line_searches, 1);
        assert_eq!(min.trace.len(), 2);
    }

    #[test]
    fn observer_sees_progress() {
        let mut f = Rosenbrock(3);
        let mut last = (0, 0, f64::INFINITY);
        let min = minimize_with_observer(&mut f, &[0.0; 3], &CgParams::default(), |p: &Progress<'_>| {
            assert!(p.line_search > last.0 && p.evaluations > last.1 && p.value < last.2);
            assert_eq!((p.x.len(), p.gradient.len()), (3, 3));
            let mut g = [0.0; 3];
            assert_eq!(Rosenbrock(3).value_and_gradient(p.x, &mut g), p.value);
            assert_eq!(g, p.gradient);
            last = (p.line_search, p.evaluations, p.value);
            Control::Continue
        })
        .unwrap();
        assert_eq!(last.2, *min.trace.last().unwrap());
    }

    #[test]
    fn non_finite_region_is_avoided() {
        for bad in [f64::INFINITY, f64::NAN] {
            // Rosenbrock with a large first step, which lands beyond the fence.
            let mut f = Counted::new(Fenced { bad, radius: 2.0, center: None });
            let params = CgParams::default().length(Length::Evaluations(2000)).red(1e3);
            let min = minimize(&mut f, &[-1.2, 1.0], &params).unwrap();
            check_invariants(&mut f, &min);
            assert!(f.values.len() < f.calls, "the fence was never hit");
            assert!(min.value.is_finite() && min.x.iter().all(|x| x.is_finite()));
            assert!(max_dist(&min.x, &[1.0; 2]) < 1e-6, "bad {bad}: {min:?}");
            // A quadratic whose minimum is close to the fence.
            let mut f = Counted::new(Fenced { bad, radius: 2.0, center: Some([1.4, 1.4]) });
            let min = minimize(&mut f, &[-1.0, 0.0], &params).unwrap();
            check_invariants(&mut f, &min);
            assert!(f.values.len() < f.calls, "the fence was never hit");
            assert!(max_dist(&min.x, &[1.4; 2]) < 1e-6, "bad {bad}: {min:?}");
        }
    }

    #[test]
    fn extrapolation_bisects_back_from_non_finite_values() {
        // f = x^2 on |x| < 1, NaN beyond: a large first step lands in the NaN region.
        struct Cliff;
        impl Objective for Cliff {
            fn n_params(&self) -> usize {
                1
            }
            fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
                if x[0].abs() >= 1.0 {
                    grad[0] = f64::NAN;
                    return f64::NAN;
                }
                grad[0] = 2.0 * (x[0] - 0.9);
                (x[0] - 0.9).powi(2)
            }
        }
        let mut f = Counted::new(Cliff);
        let min = minimize(&mut f, &[-0.5], &CgParams::default().red(1e6)).unwrap();
        check_invariants(&mut f, &min);
        assert!(f.values.len() < f.calls, "the first step should overshoot");
        assert!((min.x[0] - 0.9).abs() < 1e-8, "{min:?}");
    }

    #[test]
    fn non_finite_start_is_reported() {
        let mut f = Fenced { bad: f64::NAN, radius: 2.0, center: None };
        let min = minimize(&mut f, &[3.0, 0.0], &CgParams::default()).unwrap();
        assert_eq!((min.stop, min.evaluations, min.line_searches), (StopReason::LineSearchFailed, 1, 0));
        assert_eq!(min.x, [3.0, 0.0]);
    }

    #[test]
    fn wrong_gradient_fails_twice_and_returns_the_start() {
        // The gradient has the wrong sign, so every "descent" direction goes uphill.
        struct Uphill;
        impl Objective for Uphill {
            fn n_params(&self) -> usize {
                2
            }
            fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
                grad[0] = -2.0 * x[0];
                grad[1] = -2.0 * x[1];
                dot(x, x)
            }
        }
        let mut f = Counted::new(Uphill);
        let min = minimize(&mut f, &[1.0, -2.0], &CgParams::default().length(Length::Evaluations(1000))).unwrap();
        check_invariants(&mut f, &min);
        assert_eq!(min.stop, StopReason::LineSearchFailed);
        assert_eq!(min.line_searches, 2);
        assert_eq!(min.x, [1.0, -2.0]);
        assert_eq!(min.trace, [5.0]);
        assert!(min.evaluations <= 1 + 2 * MAX);
    }

    #[test]
    fn zero_gradient_converges_at_once() {
        let mut f = Counted::new(Rosenbrock(3));
        let min = minimize(&mut f, &[1.0; 3], &CgParams::default()).unwrap();
        assert_eq!((min.stop, min.evaluations, min.line_searches), (StopReason::Converged, 1, 0));
        assert_eq!(min.value, 0.0);
    }

    #[test]
    fn empty_problem_converges_at_once() {
        let mut f = Rosenbrock(1);
        let min = minimize(&mut f, &[1.0], &CgParams::default()).unwrap();
        assert_eq!(min.stop, StopReason::Converged);
        struct Empty;
        impl Objective for Empty {
            fn n_params(&self) -> usize {
                0
            }
            fn value_and_gradient(&mut self, _: &[f64], _: &mut [f64]) -> f64 {
                7.0
            }
        }
        let min = minimize(&mut Empty, &[], &CgParams::default()).unwrap();
        assert_eq!((min.stop, min.value, min.evaluations), (StopReason::Converged, 7.0, 1));
    }

    #[test]
    fn a_start_of_the_wrong_length_is_an_error() {
        let err = minimize(&mut Rosenbrock(2), &[0.0; 3], &CgParams::default()).unwrap_err();
        assert!(matches!(err, CoreError::InvalidParameter { name: "x0", .. }), "{err}");
        assert!(err.to_string().contains("n_params() is 2"), "{err}");
    }

    #[test]
    fn invalid_parameters_are_errors() {
        for red in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let params = CgParams::default().red(red);
            assert!(matches!(params.check(), Err(CoreError::InvalidParameter { name: "red", .. })));
            assert!(minimize(&mut Rosenbrock(2), &[-1.2, 1.0], &params).is_err());
        }
        for bad in [f64::NAN, -1.0, f64::INFINITY] {
            for params in [CgParams::default().value_tol(bad), CgParams::default().gradient_tol(bad)] {
                assert!(matches!(
                    minimize(&mut Rosenbrock(2), &[-1.2, 1.0], &params),
                    Err(CoreError::InvalidParameter { name: "value_tol" | "gradient_tol", .. })
                ));
            }
        }
        // Zero tolerances switch the value test off and keep only an exactly zero gradient.
        let params = CgParams::default().length(Length::Evaluations(2000)).value_tol(0.0).gradient_tol(0.0);
        let mut f = Counted::new(Rosenbrock(2));
        let min = minimize(&mut f, &[-1.2, 1.0], &params).unwrap();
        check_invariants(&mut f, &min);
        assert!(max_dist(&min.x, &[1.0; 2]) < 1e-6, "{min:?}");
    }

    #[test]
    fn loose_tolerances_stop_early() {
        let params = CgParams::default().length(Length::Evaluations(2000)).gradient_tol(1e-2);
        let mut f = Counted::new(Rosenbrock(2));
        let min = minimize(&mut f, &[-1.2, 1.0], &params).unwrap();
        check_invariants(&mut f, &min);
        assert_eq!(min.stop, StopReason::Converged);
        let mut g = [0.0; 2];
        f.inner.value_and_gradient(&min.x, &mut g);
        assert!(g.iter().all(|g| g.abs() <= 1e-2));
    }

    #[test]
    fn serde_and_display() {
        for stop in [StopReason::Budget, StopReason::Converged, StopReason::LineSearchFailed, StopReason::Observer] {
            let json = serde_json::to_string(&stop).unwrap();
            assert_eq!(serde_json::from_str::<StopReason>(&json).unwrap(), stop);
            assert!(!stop.to_string().is_empty());
        }
        let params = CgParams::default().length(Length::LineSearches(7));
        let json = serde_json::to_string(&params).unwrap();
        assert_eq!(serde_json::from_str::<CgParams>(&json).unwrap(), params);
    }

    proptest! {
        // Seeded and without a regressions file, so that every run checks the same cases.
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: proptest::test_runner::RngSeed::Fixed(2009),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// On random convex quadratics the invariants hold, the budget is kept and the minimum
        /// is found.
        #[test]
        fn random_diagonal_quadratics(
            diag in proptest::collection::vec(1e-2f64..1e2, 1..8),
            start in proptest::collection::vec(-10.0f64..10.0, 8),
            budget in 1usize..300,
        ) {
            struct Diag(Vec<f64>);
            impl Objective for Diag {
                fn n_params(&self) -> usize {
                    self.0.len()
                }
                fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
                    let mut v = 0.0;
                    for ((g, x), d) in grad.iter_mut().zip(x).zip(&self.0) {
                        *g = d * (x - 1.0);
                        v += 0.5 * d * (x - 1.0) * (x - 1.0);
                    }
                    v
                }
            }
            let n = diag.len();
            let mut f = Counted::new(Diag(diag));
            let min = minimize(&mut f, &start[..n], &CgParams::default().length(Length::Evaluations(budget))).unwrap();
            check_invariants(&mut f, &min);
            prop_assert!(f.calls <= budget.max(1));
            if min.stop != StopReason::Budget {
                prop_assert!(max_dist(&min.x, &vec![1.0; n]) < 1e-5, "{:?}", min);
            }
        }

        /// A fence of non-finite values around a convex bowl never leaks into the result, and
        /// when the sublevel set of the start lies inside the fence the minimum is found, however
        /// far the first steps overshoot.
        #[test]
        fn fenced_quadratics(
            center in proptest::array::uniform2(-0.35f64..0.35),
            x0 in proptest::array::uniform2(-0.35f64..0.35),
            red in 1e-2f64..1e6,
            nan in any::<bool>(),
        ) {
            // |x0 - center| <= 1 and the bowl has condition number 10, so every point below
            // f(x0) lies within 0.5 + sqrt(10) < 4 of the origin.
            let bad = if nan { f64::NAN } else { f64::INFINITY };
            let mut f = Counted::new(Fenced { bad, radius: 4.0, center: Some(center) });
            let params = CgParams::default().length(Length::Evaluations(2000)).red(red);
            let min = minimize(&mut f, &x0, &params).unwrap();
            check_invariants(&mut f, &min);
            prop_assert!(max_dist(&min.x, &center) < 1e-6, "{:?}", min);
        }

        /// Where the minimum along a line lies beyond the fence the line search can fail (the
        /// non-finite region is not a constraint the algorithm knows about), but the result is
        /// still finite and no worse than the start.
        #[test]
        fn fenced_quadratics_near_the_wall(
            angle in 0.0f64..std::f64::consts::TAU,
            depth in 0.0f64..0.99,
            start_angle in 0.0f64..std::f64::consts::TAU,
            start_depth in 0.0f64..0.99,
            red in 1e-2f64..1e4,
            nan in any::<bool>(),
        ) {
            let center = [2.0 * depth * angle.cos(), 2.0 * depth * angle.sin()];
            let x0 = [2.0 * start_depth * start_angle.cos(), 2.0 * start_depth * start_angle.sin()];
            let bad = if nan { f64::NAN } else { f64::INFINITY };
            let mut f = Counted::new(Fenced { bad, radius: 2.0, center: Some(center) });
            let params = CgParams::default().length(Length::Evaluations(500)).red(red);
            let min = minimize(&mut f, &x0, &params).unwrap();
            check_invariants(&mut f, &min);
            prop_assert!(min.value.is_finite() && min.x.iter().all(|x| x.is_finite()));
            prop_assert!(min.value <= min.trace[0]);
        }
    }
}
