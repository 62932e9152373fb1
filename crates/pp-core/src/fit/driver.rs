//! The fit's driver: the settings checked ([`FitParams::check`]), the states whitened, one
//! [`Plan`] made from the checked settings and the data, and one [`Executor`] running it (it
//! owns the evaluation ledger, the caller's observer and the stages' minimiser), the trace
//! written once at the end.
//!
//! The plan, in the order it runs:
//! 1. with a judge ([`Search::judge`]): the paper's fit, its first and reward-led starts with
//!    free rows;
//! 2. with a search: the screen of the planned candidate starts on a subsample, and the
//!    judge's verdict on the paper's answer against them; an uncollapsed answer rejected where
//!    some directions of the next states are set by the action alone is judged once more on
//!    the coordinates without them (the plan's second level);
//! 3. the selection: the paper's answer with the restarts (free rows) where it is kept;
//!    otherwise the search's kept starts (or the first start), the reward-led start and the
//!    restarts with the fit's rows; the lowest objective wins.
use super::echo;
use super::stop::{DirectionRule, direction, direction_change, row_space_change};
use crate::Control;
use crate::error::{CoreError, Result};
use crate::minimize::stiefel::{StiefelParams, StiefelProgress, minimize_stiefel_with_observer};
use crate::minimize::{CgParams, Length, Objective, Progress, StopReason, minimize_with_observer};
use crate::objective::{FlatObjective, ObjectiveParams, PpObjective};
use crate::params::{FitParams, Init, InitKind, Judge, Rows, Search, ValidFitParams};
use crate::state_map::StateMap;
use crate::trace::{
    ActionEchoTrace, FitProgress, FitStart, FitStartSummary, FitStop, FitTrace, ScreenedStart, SearchTrace,
    WarmStartTrace,
};
use crate::vector::norm;
use faer::Mat;
use pp_linalg::{LinalgError, Rows as RowSource, Transitions, TransitionsView, Whitening, gram_schmidt_rows};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use std::borrow::Cow;
use std::cell::Cell;
use std::time::Instant;

/// Fits a predictive projection to `data`; see [`fit_view`] for the steps and the errors.
pub fn fit(data: &Transitions, params: &FitParams) -> Result<StateMap> {
    fit_view(data.view(), params, &mut |_| Control::Continue)
}

/// Fits a predictive projection to `data` (borrowed: states in any layout, a caller's
/// row-major arrays for example, are read in place, so the fit holds only the whitened copy it
/// works on; without whitening, a copy of the states), calling `observer` after each
/// evaluation of the objective; when it returns [`Control::Stop`] the fit ends there (no later
/// stage or start runs) and returns the best map found so far, its trace's `stop`
/// [`FitStop::Stopped`]. This is how an interactive caller shows progress or cancels a long
/// fit (the Python package's Ctrl-C and `callback`). An owned batch fits through
/// [`Transitions::view`], with the same bits.
///
/// Steps (paper §2): whiten the states (fitted on `s`, applied to `s` and `s'`), start from
/// the initial `A`, minimise (again from the reward-led start and from each random restart,
/// keeping the lowest objective), orthonormalise if asked, and fit the unit-box scaling on
/// the projected states.
///
/// Errors: invalid parameters ([`FitParams::check`]), `d` above the (whitened) state width,
/// data that cannot be whitened, an initial matrix of the wrong shape, or an action with a
/// single sample.
pub fn fit_view(
    data: TransitionsView<'_>,
    params: &FitParams,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StateMap> {
    params.check_width(data.n_features())?;
    let params = params.check()?;
    let solver = params.whitening_solver_for(data.n_features());
    let whitening = params.whitening.map(|keep| Whitening::fit_with(data.states(), keep, solver)).transpose()?;
    let white = match &whitening {
        Some(w) => data.try_map_states(|m| w.apply(m))?,
        None => data.to_owned(),
    };
    fit_whitened(&white, whitening, &params, observer)
}

/// [`fit_view`] on states read from [`pp_linalg::Rows`] sources in place: row-major `u8`,
/// `f32` or `f64` arrays wrapped in [`RowMajor`](pp_linalg::RowMajor) (a camera log, a
/// caller's numpy array, a memory-mapped file), read a block of rows at a time, so that
/// nothing is copied whole to `f64`: the whitening is fitted and applied block by block
/// ([`Whitening::fit_rows`], with [`FitParams::whitening_solver`]) and the fit runs on the
/// `n x k` whitened copy. Peak memory is the caller's data, the whitened states and the
/// solver's `O((k + 10) D)` sketch (the exact solver: `O(D^2)`). Without whitening the
/// states are copied to `f64` once. `n_actions` is one above the largest action id, the
/// terminal flags are all false (the fit does not read them).
///
/// The numbers are those of [`fit_view`] on the same values up to rounding (the whitening's
/// sums run over row blocks); the bits depend only on the data and the settings, never on
/// the number of threads.
///
/// ```
/// use pp_core::{Control, FitParams, fit_rows};
/// use pp_linalg::RowMajor;
/// // 300 "frames" of 6 pixels (u8): a drifting bar.
/// let n = 301;
/// let pixels: Vec<u8> = (0..n * 6)
///     .map(|v| { let (i, j) = (v / 6, v % 6); (100.0 + 90.0 * ((i as f64 * 0.2) + j as f64).sin()) as u8 })
///     .collect();
/// let states = RowMajor::new(&pixels[..(n - 1) * 6], n - 1, 6).unwrap();
/// let next_states = RowMajor::new(&pixels[6..], n - 1, 6).unwrap();
/// let actions = vec![0; n - 1];
/// let map = fit_rows(&states, &next_states, &actions, &vec![0.0; n - 1], &FitParams::new(2).max_evals(20), &mut |_| Control::Continue).unwrap();
/// assert_eq!((map.n_features(), map.n_components()), (6, 2));
/// ```
///
/// Errors: those of [`fit_view`], and rows, actions or rewards whose counts differ,
/// or next states of another width ([`pp_linalg::LinalgError::RowMismatch`],
/// [`ColumnMismatch`](pp_linalg::LinalgError::ColumnMismatch)).
pub fn fit_rows<R: RowSource + ?Sized>(
    states: &R,
    next_states: &R,
    actions: &[usize],
    rewards: &[f64],
    params: &FitParams,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StateMap> {
    let (n, width) = (states.n_rows(), states.n_cols());
    if n == 0 || width == 0 {
        return Err(LinalgError::EmptyData { what: "states", rows: n, cols: width }.into());
    }
    for (what, found) in [("next states", next_states.n_rows()), ("actions", actions.len()), ("rewards", rewards.len())]
    {
        if found != n {
            return Err(LinalgError::RowMismatch { what, expected: n, found }.into());
        }
    }
    if next_states.n_cols() != width {
        return Err(
            LinalgError::ColumnMismatch { what: "next states", expected: width, found: next_states.n_cols() }.into()
        );
    }
    params.check_width(width)?;
    let params = params.check()?;
    let n_actions = actions.iter().max().map_or(0, |&m| m + 1);
    let (whitening, s, s2) = match params.whitening {
        Some(keep) => {
            let w = Whitening::fit_rows(states, keep, params.whitening_solver)?;
            let (s, s2) = (w.apply_rows(states)?, w.apply_rows(next_states)?);
            (Some(w), s, s2)
        }
        None => (None, states.to_mat(), next_states.to_mat()),
    };
    let white = Transitions::new(s, actions.to_vec(), rewards.to_vec(), s2, vec![false; n], n_actions)?;
    fit_whitened(&white, whitening, &params, observer)
}

/// The fit on whitened states (the states themselves without whitening): with
/// [`FitParams::action_echo`] on the coordinates without the directions the action alone
/// sets; the plan made and run, the trace written, the map assembled.
fn fit_whitened(
    white: &Transitions,
    whitening: Option<Whitening>,
    params: &ValidFitParams,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StateMap> {
    let started = Instant::now();
    let d = params.n_components;
    let (echo_trace, basis) = match params.action_echo {
        Some(share) => {
            let found = echo::action_echo(white, share, d)?;
            (Some(found.trace), found.basis)
        }
        None => (None, None),
    };
    // The fit on the coordinates `s P` (the rows `A` may have); `A = A_P P^T`.
    let reduced = basis.as_ref().map(|p| echo::reduce(white, p)).transpose()?;
    let work = reduced.as_ref().unwrap_or(white);
    params.check_width(work.n_features())?;
    let a0 = match (&params.init, &basis) {
        (Init::Given(a0), Some(p)) if a0.ncols() == p.nrows() => echo::onto(a0.as_ref(), p),
        _ => initial(&params.init, d, work)?,
    };
    let plan = Plan::new(Cow::Borrowed(work), params, a0);
    let mut executor = Executor::new(&plan, observer);
    let fitted = executor.run(&plan)?;
    let a = basis.as_ref().map_or(fitted.a.clone(), |p| echo::lift(&fitted.a, p));
    let dropped = whitening.as_ref().map_or(0, |w| w.pca().dropped());
    let trace = fitted.trace(params, dropped, echo_trace, started.elapsed().as_secs_f64());
    StateMap::assemble_whitened(whitening, a, white.states(), Some(trace))
}

/// What a fit does, decided before any work from the checked settings and the data
/// ([`Plan::new`]): its batches, its starts, its screen and its judge. The executor only
/// follows it.
struct Plan<'d> {
    /// The (whitened) data the plan fits, and the warm start's subsample of them.
    data: Cow<'d, Transitions>,
    warm: Option<Transitions>,
    d: usize,
    rows: Rows,
    objective: ObjectiveParams,
    max_evals: usize,
    refine_evals: usize,
    seed: u64,
    direction_tol: Option<f64>,
    /// The minimisers' settings ([`FitParams::cg`], [`FitParams::stiefel`]).
    cg: CgParams,
    stiefel: StiefelParams,
    /// The first start and its `A`.
    first: FitStart,
    a0: Mat<f64>,
    reward_led: bool,
    restarts: usize,
    screen: Option<ScreenPlan>,
    judge: Option<Judge>,
    /// The judge's second level, on the coordinates without the directions the action alone
    /// sets (`Err(())`: finding them failed; the fit reports why only where it needs them).
    without_echo: std::result::Result<Option<Box<Echoed<'d>>>, ()>,
}

/// The search's screen as planned: its subsample and its candidates in the order screened.
struct ScreenPlan {
    search: Search,
    sample: Option<Transitions>,
    candidates: Vec<(FitStart, Mat<f64>)>,
}

/// The judge's second level: the directions left out, the basis `P` of the rest, the plan
/// on `s P`.
struct Echoed<'d> {
    trace: ActionEchoTrace,
    basis: Mat<f64>,
    plan: Plan<'d>,
}

impl<'d> Plan<'d> {
    /// The plan of the checked `params` on `data` from the first start's `a0`.
    fn new(data: Cow<'d, Transitions>, params: &ValidFitParams, a0: Mat<f64>) -> Self {
        Self::level(data, params, a0, params.judge(), true)
    }

    /// The plan at one level: `echo_level` plans the judge's second level.
    fn level(
        data: Cow<'d, Transitions>,
        params: &ValidFitParams,
        a0: Mat<f64>,
        judge: Option<Judge>,
        echo_level: bool,
    ) -> Self {
        let d = params.n_components;
        let first = FitStart::Init(params.init.kind());
        let warm = params.warm_start.and_then(|w| subsample(&data, w.samples, &mut seeded(w.seed)));
        let screen = params.search().map(|search| ScreenPlan::new(search, &data, &first, &a0, d));
        let without_echo = match judge.and_then(|j| j.echo_share) {
            Some(share) if echo_level => Echoed::plan(&data, share, params, &a0, judge),
            _ => Ok(None),
        };
        Self {
            warm,
            d,
            rows: params.rows,
            objective: params.objective,
            max_evals: params.max_evals,
            refine_evals: params.warm_start.map_or(0, |w| w.refine_evals),
            seed: params.seed,
            direction_tol: params.direction_tol,
            cg: params.cg.clone(),
            stiefel: params.stiefel.clone(),
            first,
            a0,
            reward_led: params.reward_start && params.objective.rewards_on(),
            restarts: params.restarts,
            screen,
            judge,
            without_echo,
            data,
        }
    }

    /// The width the plan fits on.
    fn k(&self) -> usize {
        self.data.n_features()
    }

    /// The evaluations of one start: the warm start's two stages where it applies.
    fn start_budget(&self) -> usize {
        self.max_evals + if self.warm.is_some() { self.refine_evals } else { 0 }
    }

    /// The lead stage's budget in the reward-led start: a third of a start's, rounded up.
    fn lead_budget(&self) -> usize {
        self.max_evals.div_ceil(3)
    }

    /// The evaluations of the reward-led start (0 without one).
    fn reward_led_budget(&self) -> usize {
        if self.reward_led { self.start_budget() + self.lead_budget() } else { 0 }
    }

    /// The evaluations of the screen (0 without one).
    fn screen_budget(&self) -> usize {
        self.screen.as_ref().map_or(0, |s| s.candidates.len() * s.search.evals)
    }

    /// The evaluations of the starts after the screen: the screen's kept starts (or the
    /// first), the reward-led start and the restarts.
    fn finish_budget(&self) -> usize {
        let firsts = self.screen.as_ref().map_or(1, |s| s.search.keep.min(s.candidates.len()));
        (firsts + self.restarts) * self.start_budget() + self.reward_led_budget()
    }

    /// The evaluation budget of the whole fit: the most evaluations any path through the plan
    /// may use (the paper's fit, the screens and the starts that can run, each to its budget).
    fn budget(&self) -> usize {
        let Some(_) = self.judge else { return self.screen_budget() + self.finish_budget() };
        let paper = self.start_budget() + self.reward_led_budget();
        let second = match &self.without_echo {
            Ok(Some(e)) => e.plan.screen_budget() + e.plan.finish_budget(),
            _ => 0,
        };
        // A kept answer adds only the restarts, fewer than either finish.
        paper + self.screen_budget() + self.finish_budget().max(second)
    }

    /// The starts after the first, in order: the reward-led one, then the restarts.
    fn later_starts(&self) -> impl Iterator<Item = (FitStart, Option<Vec<f64>>)> + use<> {
        self.reward_led.then_some((FitStart::RewardLed, None)).into_iter().chain(self.restarts())
    }

    /// The random restarts.
    fn restarts(&self) -> impl Iterator<Item = (FitStart, Option<Vec<f64>>)> + use<> {
        (1..=self.restarts).map(|index| (FitStart::Restart { index }, None))
    }
}

impl ScreenPlan {
    /// The screened starts: the first, `[I 0]`, the linear predictive projection and TICA
    /// (each where it differs from the first and exists; an action whose whitened states are
    /// rank-deficient has no linear one, for example) and the random candidates, drawn after
    /// the subsample from the search's seed.
    fn new(search: Search, data: &Transitions, first: &FitStart, a0: &Mat<f64>, d: usize) -> Self {
        let k = data.n_features();
        let mut rng = seeded(search.seed);
        let sample = subsample(data, search.samples, &mut rng);
        let mut candidates = vec![(first.clone(), a0.clone())];
        let (identity, linear) = (FitStart::Init(InitKind::Identity), FitStart::Init(InitKind::Linear));
        if *first != identity {
            candidates.push((identity, identity_start(d, k)));
        }
        if *first != linear
            && let Ok(a) = crate::baseline::linear_predictive_projection(data, d)
        {
            candidates.push((linear, a));
        }
        if let Ok(a) = crate::baseline::tica_projection(data, d) {
            candidates.push((FitStart::Tica, a));
        }
        for index in 1..=search.candidates {
            candidates.push((FitStart::Candidate { index }, orthonormal_matrix(&mut rng, d, k)));
        }
        Self { search, sample, candidates }
    }
}

impl<'d> Echoed<'d> {
    /// The second level of `data`'s plan at `share`: `None` where no direction reaches the
    /// share or fewer than `d` would remain.
    fn plan(
        data: &Transitions,
        share: f64,
        params: &ValidFitParams,
        a0: &Mat<f64>,
        judge: Option<Judge>,
    ) -> std::result::Result<Option<Box<Self>>, ()> {
        match echo_basis(data, share, params.n_components) {
            Ok(Some((trace, basis))) => {
                let reduced = echo::reduce(data, &basis).map_err(|_| ())?;
                let a0 = echo::onto(a0.as_ref(), &basis);
                let plan = Plan::level(Cow::Owned(reduced), params, a0, judge, false);
                Ok(Some(Box::new(Self { trace, basis, plan })))
            }
            Ok(None) => Ok(None),
            Err(_) => Err(()),
        }
    }
}

/// The directions of `data`'s next states that the action alone sets, at `share`: the trace
/// and the basis `P` of the rows without them; `None` where no direction reaches the share or
/// fewer than `d` would remain.
fn echo_basis(data: &Transitions, share: f64, d: usize) -> Result<Option<(ActionEchoTrace, Mat<f64>)>> {
    match echo::action_echo(data, share, d) {
        Ok(found) => Ok(found.basis.map(|p| (found.trace, p))),
        Err(CoreError::ActionEchoTooWide { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// The first start's `A` (`d x k`, on the whitened coordinates of `data`).
fn initial(init: &Init, d: usize, data: &Transitions) -> Result<Mat<f64>> {
    let k = data.n_features();
    Ok(match init {
        Init::Linear => crate::baseline::linear_predictive_projection(data, d)?,
        Init::Identity => identity_start(d, k),
        Init::Random { seed } => uniform_matrix(&mut seeded(*seed), d, k),
        Init::Given(a) => {
            if a.nrows() != d || a.ncols() != k {
                return Err(CoreError::MatrixShape { rows: d, cols: k, found_rows: a.nrows(), found_cols: a.ncols() });
            }
            a.clone()
        }
    })
}

fn seeded(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// How much to scale `A` fitted on `from` samples to start on `to`: with `to / from` times
/// more points, neighbourhoods of the same population are `(to / from)^(1/d)` times smaller,
/// so the scaled `A` starts where each point has as many effective neighbours as before (the
/// objective falls as `A` grows, and the state map uses only `A`'s direction).
fn grow(to: usize, from: usize, d: usize) -> f64 {
    (to as f64 / from as f64).powf(1.0 / d as f64)
}

/// One minimiser behind the fit's stages, chosen by [`FitParams::rows`]: conjugate gradients
/// on `A`, or Riemannian conjugate gradients on `A = w Q` with orthonormal `Q`. The direction
/// rule observes both, through the direction each reports.
#[derive(Debug, Clone)]
enum Minimiser {
    Cg(CgParams),
    Riemannian(StiefelParams),
}

/// What a minimiser found, in the fit's terms.
struct Outcome {
    x: Vec<f64>,
    value: f64,
    values: Vec<f64>,
    reason: StopReason,
    /// The learned width `w` of the Riemannian minimiser.
    width: Option<f64>,
}

impl Minimiser {
    /// The minimiser for `rows`, with the plan's settings of it.
    fn of(plan: &Plan<'_>, rows: Rows) -> Self {
        match rows {
            Rows::Orthonormal => Self::Riemannian(plan.stiefel.clone()),
            Rows::Free | Rows::GramSchmidt => Self::Cg(plan.cg.clone()),
        }
    }

    /// Minimises `f` (over `d x k` matrices, row-major) from `x0` for at most `budget`
    /// evaluations; after each accepted line search `stopped` (the caller's stop) or the
    /// direction `rule` may end it. The Riemannian minimiser starts from `x0`'s row space
    /// and the width `||x0||_F / sqrt(d)`, and its direction is the row space of `Q`.
    fn minimise(
        &self,
        f: &mut dyn Objective,
        d: usize,
        x0: &[f64],
        budget: usize,
        rule: &mut DirectionRule,
        stopped: &Cell<bool>,
    ) -> Result<Outcome> {
        let length = Length::Evaluations(budget);
        match self {
            Self::Cg(params) => {
                let found = minimize_with_observer(f, x0, &params.clone().length(length), |p: &Progress<'_>| {
                    if stopped.get() {
                        return Control::Stop;
                    }
                    rule.observe(|| direction(p.x), direction_change)
                })?;
                Ok(Outcome { x: found.x, value: found.value, values: found.trace, reason: found.stop, width: None })
            }
            Self::Riemannian(params) => {
                let k = x0.len() / d;
                let log_width = (norm(x0) / (d as f64).sqrt()).ln();
                let found = minimize_stiefel_with_observer(
                    f,
                    d,
                    x0,
                    log_width,
                    &params.clone().length(length),
                    |p: &StiefelProgress<'_>| {
                        if stopped.get() {
                            return Control::Stop;
                        }
                        rule.observe(|| p.q.to_vec(), |prev, q| row_space_change(prev, q, d, k))
                    },
                )?;
                let w = found.log_width.exp();
                let x = found.q.iter().map(|v| w * v).collect();
                Ok(Outcome { x, value: found.value, values: found.trace, reason: found.stop, width: Some(w) })
            }
        }
    }
}

/// Runs a [`Plan`]: every stage through one minimiser seam ([`Minimiser`]), the evaluations
/// counted against the plan's budget in one ledger, the caller's observer told after each.
struct Executor<'o> {
    observer: &'o mut dyn FnMut(&FitProgress) -> Control,
    /// Set once the observer asked to stop.
    stopped: Cell<bool>,
    used: usize,
    total: usize,
    direction_tol: Option<f64>,
}

/// One start's run, as the trace names it.
type Run = (FitStart, StartRun);

/// What the executor returns: the chosen `A` on the plan's coordinates, every start's run and
/// the best one, the search's trace and, where the judge's second level fitted, the
/// directions its `A` leaves out.
struct Fitted {
    a: Mat<f64>,
    runs: Vec<Run>,
    best: usize,
    search: Option<SearchTrace>,
    action_echo: Option<ActionEchoTrace>,
}

impl Fitted {
    /// The lowest final objective of `runs` (the earliest of equals), orthonormalised with
    /// [`Rows::GramSchmidt`].
    fn select(plan: &Plan<'_>, runs: Vec<Run>, rows: Rows) -> Result<Self> {
        let best = best(&runs);
        let mut a = pp_linalg::from_row_major(plan.d, plan.k(), &runs[best].1.last().x);
        if rows == Rows::GramSchmidt {
            a = gram_schmidt_rows(a.as_ref())?;
        }
        Ok(Self { a, runs, best, search: None, action_echo: None })
    }

    /// The trace, written once.
    fn trace(
        self,
        params: &ValidFitParams,
        dropped: usize,
        action_echo: Option<ActionEchoTrace>,
        seconds: f64,
    ) -> FitTrace {
        let run = &self.runs[self.best].1;
        let stages = &run.stages;
        let last = run.last();
        FitTrace {
            values: stages.iter().flat_map(|(s, _)| s.values.iter().copied()).collect(),
            evaluations: run.evaluations(),
            initial_value: stages[0].0.values[0],
            final_value: last.value,
            seconds,
            stop: last.stop,
            whitening_dropped: dropped,
            truncated_partitions: last.truncated_partitions,
            fast_partitions: last.fast_partitions,
            pairs: last.pairs,
            width: last.width,
            warm_start: (stages.len() > 1).then(|| WarmStartTrace {
                samples: stages[0].1,
                evaluations: stages[0].0.evaluations,
                final_value: stages[0].0.value,
                stop: stages[0].0.stop,
            }),
            starts: self
                .runs
                .iter()
                .map(|(kind, run)| FitStartSummary {
                    init: kind.clone(),
                    evaluations: run.evaluations(),
                    final_value: run.last().value,
                    stop: run.last().stop,
                    seconds: run.seconds,
                })
                .collect(),
            best_start: self.best,
            reward_error: params.objective.rewards_on().then_some(last.reward_error),
            search: self.search,
            action_echo: action_echo.or(self.action_echo),
            params: Some(params.params().clone()),
        }
    }
}

/// The run with the lowest final objective (the earliest of equals).
fn best(runs: &[Run]) -> usize {
    (0..runs.len())
        .min_by(|&i, &j| runs[i].1.last().value.total_cmp(&runs[j].1.last().value).then(i.cmp(&j)))
        .expect("at least one start runs")
}

/// What the search's screen hands on.
struct Screen {
    /// The kept starts, the lowest screened objective first, scaled for the data they are
    /// fitted on next.
    kept: Vec<(FitStart, Vec<f64>)>,
    trace: SearchTrace,
    /// When the caller stopped the fit during the screen: the best screened start as the
    /// fit's result (its values on the subsample).
    stopped: Option<Run>,
}

impl<'o> Executor<'o> {
    fn new(plan: &Plan<'_>, observer: &'o mut dyn FnMut(&FitProgress) -> Control) -> Self {
        Self { observer, stopped: Cell::new(false), used: 0, total: plan.budget(), direction_tol: plan.direction_tol }
    }

    /// Runs `plan` (see the module's steps).
    fn run(&mut self, plan: &Plan<'_>) -> Result<Fitted> {
        let Some(judge) = plan.judge else {
            let screen = plan.screen.as_ref().map(|s| self.screen(plan, s, None)).transpose()?;
            return self.fit_after(plan, screen);
        };
        let screen_plan = plan.screen.as_ref().expect("a judge comes with a search");
        let mut paper = Vec::new();
        let firsts =
            std::iter::once((plan.first.clone(), None)).chain(plan.reward_led.then_some((FitStart::RewardLed, None)));
        self.starts(plan, Rows::Free, firsts, &mut paper)?;
        if self.stopped.get() {
            return Fitted::select(plan, paper, Rows::Free);
        }
        let paper_a = pp_linalg::from_row_major(plan.d, plan.k(), &paper[best(&paper)].1.last().x);
        let screen = self.screen(plan, screen_plan, Some((&judge, &paper_a)))?;
        match screen.trace.paper {
            Some(verdict) if verdict.kept => return self.keep_paper(plan, paper, screen.trace),
            Some(verdict) if judge.uncollapsed(verdict.conditioning) => match &plan.without_echo {
                Ok(Some(echoed)) => {
                    return self.judge_without_echo(plan, echoed, &judge, paper, &paper_a, screen.trace);
                }
                Ok(None) => {}
                Err(()) => {
                    // Planning the second level failed: the same calls say why.
                    let share = judge.echo_share.unwrap_or(1.0);
                    if let Some((_, basis)) = echo_basis(&plan.data, share, plan.d)? {
                        echo::reduce(&plan.data, &basis)?;
                    }
                }
            },
            _ => {}
        }
        self.fit_after(plan, Some(screen))
    }

    /// The paper's answer kept: the restarts run beside its starts (free rows).
    fn keep_paper(&mut self, plan: &Plan<'_>, mut paper: Vec<Run>, search: SearchTrace) -> Result<Fitted> {
        self.starts(plan, Rows::Free, plan.restarts(), &mut paper)?;
        Ok(Fitted { search: Some(search), ..Fitted::select(plan, paper, Rows::Free)? })
    }

    /// The judge's second level: the paper's answer has not collapsed, the screen rejected
    /// it, and some directions of the next states are set by the action alone. A row on such a
    /// direction is predicted exactly within each action, so the multi-action objective
    /// charges it nothing, and a search free to take it can score lower for that alone (a
    /// drawn torque arrow in rendered frames). So the search runs again on the coordinates
    /// without them (`s P`, as [`FitParams::action_echo`] does) and judges the paper's `A P`
    /// there: if that verdict keeps the paper's answer, its `A` is returned whole; otherwise
    /// the search's answer there, `A_P P^T`. The trace's search is the first screen's, with
    /// the second nested in it.
    fn judge_without_echo(
        &mut self,
        plan: &Plan<'_>,
        echoed: &Echoed<'_>,
        judge: &Judge,
        paper: Vec<Run>,
        paper_a: &Mat<f64>,
        first: SearchTrace,
    ) -> Result<Fitted> {
        let reduced = &echoed.plan;
        let screen_plan = reduced.screen.as_ref().expect("a judge comes with a search");
        let onto = echo::onto(paper_a.as_ref(), &echoed.basis);
        let screen = self.screen(reduced, screen_plan, Some((judge, &onto)))?;
        let nested = |second: Option<SearchTrace>| SearchTrace {
            echo: Some(echoed.trace.clone()),
            without_echo: second.map(Box::new),
            ..first.clone()
        };
        if screen.trace.paper.is_some_and(|v| v.kept) {
            return self.keep_paper(plan, paper, nested(Some(screen.trace)));
        }
        let fitted = self.fit_after(reduced, Some(screen))?;
        Ok(Fitted {
            a: echo::lift(&fitted.a, &echoed.basis),
            search: Some(nested(fitted.search)),
            action_echo: Some(echoed.trace.clone()),
            runs: fitted.runs,
            best: fitted.best,
        })
    }

    /// The fit after the screen (or without one): the screen's kept starts in place of the
    /// first, the reward-led start and the restarts, with the plan's rows. A stop during the
    /// screen ends the fit with the screen's best start.
    fn fit_after(&mut self, plan: &Plan<'_>, screen: Option<Screen>) -> Result<Fitted> {
        let mut runs = Vec::new();
        let mut kept = Vec::new();
        let mut search = None;
        if let Some(screen) = screen {
            search = Some(screen.trace);
            match screen.stopped {
                Some(run) => runs.push(run),
                None => kept = screen.kept,
            }
        }
        if runs.is_empty() {
            let first = kept.is_empty().then(|| (plan.first.clone(), None));
            let starts = kept.into_iter().map(|(kind, x)| (kind, Some(x))).chain(first).chain(plan.later_starts());
            self.starts(plan, plan.rows, starts, &mut runs)?;
        }
        Ok(Fitted { search, ..Fitted::select(plan, runs, plan.rows)? })
    }

    /// Runs `starts` in order with `rows` (each from its given `x0`, or from the one its kind
    /// names), pushing each onto `runs`, until they are done or the caller stops the fit.
    fn starts(
        &mut self,
        plan: &Plan<'_>,
        rows: Rows,
        starts: impl Iterator<Item = (FitStart, Option<Vec<f64>>)>,
        runs: &mut Vec<Run>,
    ) -> Result<()> {
        let (d, k) = (plan.d, plan.k());
        let minimiser = Minimiser::of(plan, rows);
        let mut rng = seeded(plan.seed);
        for (kind, x) in starts {
            let started = Instant::now();
            let (x0, lead_evaluations) = match (&kind, x) {
                (_, Some(x)) => (x, 0),
                (FitStart::Restart { .. }, None) => {
                    (pp_linalg::to_row_major(orthonormal_matrix(&mut rng, d, k).as_ref()), 0)
                }
                (FitStart::RewardLed, None) => {
                    let x0 = pp_linalg::to_row_major(plan.a0.as_ref());
                    let heavier = plan.objective.reward_weight(plan.objective.weight() * FitParams::REWARD_LEAD_FACTOR);
                    let lead = plan.warm.as_ref().unwrap_or(&plan.data);
                    let stage = self.stage(lead, &heavier, &minimiser, d, &x0, plan.lead_budget())?;
                    if self.stopped.get() {
                        break;
                    }
                    // The heavier reward term grows A until the neighbourhoods are nearest
                    // neighbours, where the fit's own objective is flat: keep the lead's
                    // direction, not its scale.
                    let rescale = norm(&x0) / norm(&stage.x);
                    (stage.x.iter().map(|v| v * rescale).collect(), stage.evaluations)
                }
                (_, None) => (pp_linalg::to_row_major(plan.a0.as_ref()), 0),
            };
            let lead_seconds = started.elapsed().as_secs_f64();
            let mut run = self.start(plan, &minimiser, x0)?;
            if lead_evaluations > 0 {
                run.lead_evaluations = lead_evaluations;
                run.seconds += lead_seconds;
            }
            runs.push((kind, run));
            if self.stopped.get() {
                break;
            }
        }
        Ok(())
    }

    /// One start from `x0`: the warm start's subsample stage when the plan has one, then all
    /// the data.
    fn start(&mut self, plan: &Plan<'_>, minimiser: &Minimiser, x0: Vec<f64>) -> Result<StartRun> {
        let started = Instant::now();
        let mut stages = Vec::new();
        let mut x = x0;
        let mut budget = plan.max_evals;
        if let Some(warm) = &plan.warm {
            let stage = self.stage(warm, &plan.objective, minimiser, plan.d, &x, plan.max_evals)?;
            let grow = grow(plan.data.len(), warm.len(), plan.d);
            x = stage.x.iter().map(|v| v * grow).collect();
            stages.push((stage, warm.len()));
            budget = plan.refine_evals;
        }
        if budget > 0 && !self.stopped.get() {
            let stage = self.stage(&plan.data, &plan.objective, minimiser, plan.d, &x, budget)?;
            stages.push((stage, plan.data.len()));
        }
        Ok(StartRun { stages, lead_evaluations: 0, seconds: started.elapsed().as_secs_f64() })
    }

    /// The search's screen: every planned candidate minimised for the search's evaluations on
    /// its subsample, ranked by the objective there; the best `keep` are returned, scaled
    /// ([`grow`]) from the subsample to the batch they are fitted on next (the warm start's
    /// subsample or all the data). With `judged` (the judge and the paper's `A`) the trace
    /// carries the verdict ([`row_space_value`] against the best screened value).
    fn screen(&mut self, plan: &Plan<'_>, screen: &ScreenPlan, judged: Option<(&Judge, &Mat<f64>)>) -> Result<Screen> {
        let started = Instant::now();
        let data = screen.sample.as_ref().unwrap_or(&plan.data);
        let minimiser = Minimiser::of(plan, plan.rows);
        let mut screened = Vec::with_capacity(screen.candidates.len());
        let mut stages = Vec::with_capacity(screen.candidates.len());
        for (kind, a) in &screen.candidates {
            let x0 = pp_linalg::to_row_major(a.as_ref());
            let stage = self.stage(data, &plan.objective, &minimiser, plan.d, &x0, screen.search.evals)?;
            screened.push(ScreenedStart { init: kind.clone(), evaluations: stage.evaluations, value: stage.value });
            stages.push((kind.clone(), stage));
            if self.stopped.get() {
                break;
            }
        }
        let mut order: Vec<usize> = (0..stages.len()).collect();
        order.sort_by(|&i, &j| stages[i].1.value.total_cmp(&stages[j].1.value).then(i.cmp(&j)));
        let stopped = self.stopped.get();
        let paper = match judged {
            Some((judge, a)) if !stopped => {
                let value = row_space_value(data, plan.data.len(), &plan.objective, plan.d, judge, a)?;
                Some(judge.verdict(value, stages[order[0]].1.value, conditioning(a)))
            }
            _ => None,
        };
        let trace = SearchTrace {
            samples: data.len(),
            screened,
            seconds: started.elapsed().as_secs_f64(),
            paper,
            echo: None,
            without_echo: None,
        };
        if stopped {
            let (kind, mut stage) = stages.swap_remove(order[0]);
            stage.stop = FitStop::Stopped;
            let run = StartRun { stages: vec![(stage, data.len())], lead_evaluations: 0, seconds: trace.seconds };
            return Ok(Screen { kept: Vec::new(), trace, stopped: Some((kind, run)) });
        }
        let next = plan.warm.as_ref().map_or(plan.data.len(), Transitions::len);
        let grow = grow(next, data.len(), plan.d);
        let kept = order
            .into_iter()
            .take(screen.search.keep)
            .map(|i| (stages[i].0.clone(), stages[i].1.x.iter().map(|v| v * grow).collect()))
            .collect();
        Ok(Screen { kept, trace, stopped: None })
    }

    /// One minimisation on `data` from `x0` with the fit's rules: the minimiser, the direction
    /// rule, the caller's observer, the ledger.
    fn stage(
        &mut self,
        data: &Transitions,
        objective: &ObjectiveParams,
        minimiser: &Minimiser,
        d: usize,
        x0: &[f64],
        budget: usize,
    ) -> Result<Stage> {
        let pp = PpObjective::new(data, objective)?;
        let mut flat = pp.flat(d);
        let mut rule = DirectionRule::new(self.direction_tol);
        let mut watched = Watched::new(&mut flat, &mut *self.observer, &self.stopped, (self.used, self.total));
        let outcome = minimiser.minimise(&mut watched, d, x0, budget, &mut rule, &self.stopped)?;
        let evaluations = watched.evaluations;
        self.used += evaluations;
        if !outcome.value.is_finite() {
            // The objective rejects only a zero or non-finite A, which the start is not.
            return Err(CoreError::DegenerateMatrix { norm: norm(x0) });
        }
        let stop = fit_stop(self.stopped.get(), &rule, outcome.reason);
        Ok(Stage {
            stop,
            width: outcome.width,
            ..Stage::new(&flat, outcome.x, outcome.value, outcome.values, evaluations)
        })
    }
}

/// The orthonormal objective on `data` at the row space of `a` (Gram-Schmidt of its rows,
/// fitted on `n` samples) and its best single width: a golden-section search on `ln w` over
/// the judge's span either side of `a`'s own width scaled to `data` as the search scales its
/// starts, to within its tolerance. Infinite when `a` lost a direction.
fn row_space_value(
    data: &Transitions,
    n: usize,
    objective: &ObjectiveParams,
    d: usize,
    judge: &Judge,
    a: &Mat<f64>,
) -> Result<f64> {
    let Ok(q) = gram_schmidt_rows(a.as_ref()) else {
        return Ok(f64::INFINITY);
    };
    let q = pp_linalg::to_row_major(q.as_ref());
    let objective = PpObjective::new(data, objective)?;
    let mut flat = objective.flat(d);
    let mut grad = vec![0.0; q.len()];
    let mut x = vec![0.0; q.len()];
    let mut f = |t: f64| {
        x.iter_mut().zip(&q).for_each(|(x, q)| *x = q * t.exp());
        flat.value_and_gradient(&x, &mut grad)
    };
    let a_width = a.norm_l2() / (d as f64).sqrt();
    let centre = a_width.ln() - (n as f64 / data.len() as f64).ln() / d as f64;
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (centre - judge.width_span, centre + judge.width_span);
    let (mut c, mut e) = (hi - ratio * (hi - lo), lo + ratio * (hi - lo));
    let (mut fc, mut fe) = (f(c), f(e));
    while hi - lo > judge.width_tol {
        // A NaN (or infinite) value counts as the worse side.
        if fc < fe || fe.is_nan() {
            (hi, e, fe) = (e, c, fc);
            c = hi - ratio * (hi - lo);
            fc = f(c);
        } else {
            (lo, c, fc) = (c, e, fe);
            e = lo + ratio * (hi - lo);
            fe = f(e);
        }
    }
    let best = fc.min(fe);
    Ok(if best.is_finite() { best } else { f64::INFINITY })
}

/// The ratio of the smallest to the largest singular value of `a` (0 where the SVD fails or
/// `a` is zero).
fn conditioning(a: &Mat<f64>) -> f64 {
    match a.singular_values() {
        Ok(sv) if sv.first().is_some_and(|&s| s > 0.0) => sv.last().copied().unwrap_or(0.0) / sv[0],
        _ => 0.0,
    }
}

/// `[I_d 0]`, `d x k`: the first `d` whitened coordinates.
fn identity_start(d: usize, k: usize) -> Mat<f64> {
    Mat::from_fn(d, k, |i, j| if i == j { 1.0 } else { 0.0 })
}

/// A `d x k` matrix of entries uniform in `[-1, 1]`, drawn row by row.
fn uniform_matrix(rng: &mut Xoshiro256PlusPlus, d: usize, k: usize) -> Mat<f64> {
    let mut a = Mat::zeros(d, k);
    for i in 0..d {
        for j in 0..k {
            a[(i, j)] = rng.random_range(-1.0..=1.0);
        }
    }
    a
}

/// A random `d x k` matrix with orthonormal rows (uniform entries, then Gram-Schmidt; drawn
/// again in the measure-zero case of dependent rows).
fn orthonormal_matrix(rng: &mut Xoshiro256PlusPlus, d: usize, k: usize) -> Mat<f64> {
    loop {
        if let Ok(q) = gram_schmidt_rows(uniform_matrix(rng, d, k).as_ref()) {
            return q;
        }
    }
}

/// One minimisation on one batch.
struct Stage {
    x: Vec<f64>,
    value: f64,
    values: Vec<f64>,
    evaluations: usize,
    stop: FitStop,
    truncated_partitions: usize,
    fast_partitions: usize,
    pairs: usize,
    width: Option<f64>,
    reward_error: f64,
}

impl Stage {
    /// The stage's outcome with what the objective's last evaluation reported.
    fn new(flat: &FlatObjective<'_, '_>, x: Vec<f64>, value: f64, values: Vec<f64>, evaluations: usize) -> Self {
        Self {
            truncated_partitions: flat.last().map_or(0, |e| e.truncated_partitions),
            fast_partitions: flat.last().map_or(0, |e| e.fast_partitions),
            pairs: flat.last().map_or(0, |e| e.pairs),
            reward_error: flat.last().map_or(0.0, |e| e.reward_error),
            x,
            value,
            values,
            evaluations,
            stop: FitStop::Budget,
            width: None,
        }
    }
}

/// The objective as the minimisers see it during a fit: it reports every evaluation to the
/// caller's observer ([`fit_view`]) and, once the observer has asked to stop, answers
/// every further evaluation with NaN at once, so the minimiser backs off to its best point and
/// ends within microseconds (its stage then reports [`FitStop::Stopped`]).
struct Watched<'f, O: ?Sized> {
    inner: &'f mut O,
    observer: &'f mut dyn FnMut(&FitProgress) -> Control,
    stopped: &'f Cell<bool>,
    /// Evaluations before this stage, and the budget of every stage together.
    offset: usize,
    total: usize,
    /// Evaluations computed in this stage (those answered with NaN after a stop not counted).
    evaluations: usize,
    lowest: f64,
}

impl<'f, O: Objective + ?Sized> Watched<'f, O> {
    fn new(
        inner: &'f mut O,
        observer: &'f mut dyn FnMut(&FitProgress) -> Control,
        stopped: &'f Cell<bool>,
        (offset, total): (usize, usize),
    ) -> Self {
        Self { inner, observer, stopped, offset, total, evaluations: 0, lowest: f64::INFINITY }
    }
}

impl<O: Objective + ?Sized> Objective for Watched<'_, O> {
    fn n_params(&self) -> usize {
        self.inner.n_params()
    }
    fn value_and_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        if self.stopped.get() {
            grad.fill(f64::NAN);
            return f64::NAN;
        }
        let value = self.inner.value_and_gradient(x, grad);
        self.evaluations += 1;
        self.lowest = self.lowest.min(value);
        let progress =
            FitProgress { evaluations: self.offset + self.evaluations, max_evals: self.total, value: self.lowest };
        if (self.observer)(&progress) == Control::Stop {
            self.stopped.set(true);
        }
        value
    }
}

/// The fit's stop reason: the caller's stop, the direction rule's, or the minimiser's own.
fn fit_stop(stopped: bool, rule: &DirectionRule, reason: StopReason) -> FitStop {
    if stopped {
        return FitStop::Stopped;
    }
    match reason {
        StopReason::Budget => FitStop::Budget,
        StopReason::Converged => FitStop::Converged,
        StopReason::LineSearchFailed => FitStop::LineSearchFailed,
        StopReason::Observer => {
            let tol = rule.settled();
            debug_assert!(tol.is_some(), "without a caller's stop the direction rule is the only observer");
            FitStop::DirectionSettled { tol: tol.unwrap_or(0.0) }
        }
    }
}

/// `samples` transitions drawn without replacement by `rng` (in the data's order), or `None`
/// when the data have at most `2 * samples` or the subsample would leave an action with one
/// sample.
fn subsample(data: &Transitions, samples: usize, rng: &mut Xoshiro256PlusPlus) -> Option<Transitions> {
    let n = data.len();
    if n <= 2 * samples {
        return None;
    }
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..samples {
        let j = rng.random_range(i..n);
        idx.swap(i, j);
    }
    let mut keep = idx[..samples].to_vec();
    keep.sort_unstable();
    let sub = data.select(&keep).ok()?;
    let usable = PpObjective::new(&sub, &ObjectiveParams::default().mass(1.0)).is_ok();
    usable.then_some(sub)
}

/// One start of the fit (one or two stages) on the whitened data.
struct StartRun {
    /// The stages with the number of samples each ran on.
    stages: Vec<(Stage, usize)>,
    /// Evaluations of the reward-led start's lead stage (on its heavier objective, so not
    /// among `stages`); 0 for every other start.
    lead_evaluations: usize,
    seconds: f64,
}

impl StartRun {
    fn last(&self) -> &Stage {
        &self.stages.last().expect("at least one stage runs").0
    }
    fn evaluations(&self) -> usize {
        self.lead_evaluations + self.stages.iter().map(|(s, _)| s.evaluations).sum::<usize>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_restart_starts_have_orthonormal_rows() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let q = orthonormal_matrix(&mut rng, 3, 7);
        let g = &q * q.transpose();
        for i in 0..3 {
            for j in 0..3 {
                assert!((g[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }
}
