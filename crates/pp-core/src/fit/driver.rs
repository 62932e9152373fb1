//! The fit's driver: whiten, plan the starts, run each (a warm start's subsample stage, then
//! all the data; the reward-led start's lead stage first), keep the lowest objective, and
//! assemble the state map.
use super::params::{FitParams, Init, PAPER_CONDITIONING, PAPER_ECHO_SHARE, Rows, WarmStart};
use super::trace::{
    ActionEchoTrace, FitProgress, FitStart, FitStartSummary, FitStop, FitTrace, PaperVerdict, ScreenedStart,
    SearchTrace, WarmStartTrace,
};
use crate::error::{CoreError, Result};
use crate::minimize::{CgParams, Control, Length, Objective, Progress, StopReason, minimize_with_observer, norm};
use crate::objective::{FlatObjective, ObjectiveParams, PpObjective};
use crate::state_map::StateMap;
use crate::stiefel::{StiefelParams, StiefelProgress, minimize_stiefel_with_observer};
use crate::stop::{DirectionRule, direction, direction_change, row_space_change};
use faer::Mat;
use pp_linalg::{LinalgError, Rows as RowSource, Transitions, TransitionsView, Whitening, gram_schmidt_rows};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use std::cell::Cell;
use std::time::Instant;

/// Fits a predictive projection; see [`fit_with_observer`].
pub fn fit(data: &Transitions, params: &FitParams) -> Result<StateMap> {
    fit_with_observer(data, params, &mut |_| Control::Continue)
}

/// Fits a predictive projection to `data`, calling `progress` after each evaluation of the
/// objective; see [`fit_with_observer`] for the steps and the errors.
pub fn fit_with_progress(
    data: &Transitions,
    params: &FitParams,
    progress: &mut dyn FnMut(&FitProgress),
) -> Result<StateMap> {
    fit_with_observer(data, params, &mut |p| {
        progress(p);
        Control::Continue
    })
}

/// Fits a predictive projection to `data`, calling `observer` after each evaluation of the
/// objective; when it returns [`Control::Stop`] the fit ends there (no later stage or start
/// runs) and returns the best map found so far, its trace's `stop` [`FitStop::Stopped`]. This
/// is how an interactive caller cancels a long fit (the Python package's Ctrl-C and
/// `callback`).
///
/// Steps (paper §2): whiten the states (fitted on `s`, applied to `s` and `s'`), start from
/// the initial `A`, minimise (again from the reward-led start and from each random restart,
/// keeping the lowest objective), orthonormalise if asked, and fit the unit-box scaling on
/// the projected states.
///
/// Errors: invalid parameters ([`FitParams::check`]), `d` above the (whitened) state width,
/// data that cannot be whitened, an initial matrix of the wrong shape, or an action with a
/// single sample.
pub fn fit_with_observer(
    data: &Transitions,
    params: &FitParams,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StateMap> {
    fit_view(data.view(), params, observer)
}

/// [`fit_with_observer`] on borrowed data: states in any layout (a caller's row-major arrays,
/// for example) are read in place, so the fit holds only the whitened copy it works on
/// (without whitening, a copy of the states). The same bits as the owned batch's fit.
pub fn fit_view(
    data: TransitionsView<'_>,
    params: &FitParams,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StateMap> {
    params.check_width(data.n_features())?;
    params.check()?;
    let solver = params.whitening_solver_for(data.n_features());
    let whitening = params.whitening.map(|keep| Whitening::fit_with(data.states(), keep, solver)).transpose()?;
    let white = match &whitening {
        Some(w) => data.try_map_states(|m| w.apply(m))?,
        None => data.to_owned(),
    };
    fit_whitened(&white, whitening, params, observer)
}

/// [`fit_with_observer`] on states read from [`pp_linalg::Rows`] sources in place: row-major `u8`,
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
/// Errors: those of [`fit_with_observer`], and rows, actions or rewards whose counts differ,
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
    params.check()?;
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
    fit_whitened(&white, whitening, params, observer)
}

/// The fit on whitened states (the states themselves without whitening): the plan of starts,
/// each start's run, the lowest objective kept, the map assembled.
fn fit_whitened(
    white: &Transitions,
    whitening: Option<Whitening>,
    params: &FitParams,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StateMap> {
    let dropped = whitening.as_ref().map_or(0, |w| w.pca().dropped());
    let Some(share) = params.action_echo else {
        let (a, trace) = fit_projection(white, dropped, params, observer)?;
        return StateMap::assemble_whitened(whitening, a, white.states(), Some(trace));
    };
    params.check_width(white.n_features())?;
    let echo = super::echo::action_echo(white, share, params.n_components)?;
    let (a, mut trace) = match &echo.basis {
        None => fit_projection(white, dropped, params, observer)?,
        Some(p) => {
            // The fit on the coordinates `s P` (the rows `A` may have); `A = A_P P^T`.
            let reduced = super::echo::reduce(white, p)?;
            let (a_p, mut trace) =
                fit_projection(&reduced, dropped, &super::echo::reduced_params(params, p), observer)?;
            trace.params = Some(params.clone());
            (super::echo::lift(&a_p, p), trace)
        }
    };
    trace.action_echo = Some(echo.trace);
    StateMap::assemble_whitened(whitening, a, white.states(), Some(trace))
}

/// The evaluation budget of a whole fit (every start, the screen and, with
/// [`Search::paper_first`](super::Search::paper_first), the paper's fit), for the progress
/// reports.
fn total_budget(params: &FitParams) -> usize {
    let lead_budget = lead_budget(params);
    let finishes = params.search.map_or(0, |s| s.keep.min(s.screened()).saturating_sub(1));
    // With the paper's fit first: its fit, and the second screen that may judge it without
    // the action's echo.
    let paper = match params.search {
        Some(s) if s.paper_first => total_budget(&paper_params(params)) + s.screened() * s.evals,
        _ => 0,
    };
    paper
        + params.search.map_or(0, |s| s.screened() * s.evals)
        + finishes * params.start_budget()
        + plan(params)
            .iter()
            .map(|s| params.start_budget() + if *s == FitStart::RewardLed { lead_budget } else { 0 })
            .sum::<usize>()
}

/// The paper's fit of [`Search::paper_first`](super::Search::paper_first): the same settings
/// with free rows and no search.
fn paper_params(params: &FitParams) -> FitParams {
    params.clone().rows(Rows::Free).search(None)
}

/// The fit on whitened data: `A` (`d x k`) and its trace (`dropped`: the components the
/// whitening dropped, for the trace).
fn fit_projection(
    white: &Transitions,
    dropped: usize,
    params: &FitParams,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<(Mat<f64>, FitTrace)> {
    params.check_width(white.n_features())?;
    let a0 = initial(params, white)?;
    fit_from(white, dropped, params, a0, observer)
}

/// [`fit_projection`] from the first start's `A`, `a0` ([`initial`]).
fn fit_from(
    white: &Transitions,
    dropped: usize,
    params: &FitParams,
    a0: Mat<f64>,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<(Mat<f64>, FitTrace)> {
    let total = total_budget(params);
    // Search::paper_first: the paper's fit runs first, reporting progress on this fit's scale.
    let mut paper = None;
    let mut used = 0;
    if params.search.is_some_and(|s| s.paper_first) {
        // The paper's settings keep `init`, so its first start is `a0` too.
        let (a, mut trace) = fit_from(white, dropped, &paper_params(params), a0.clone(), &mut |p: &FitProgress| {
            observer(&FitProgress { max_evals: total, ..*p })
        })?;
        used = trace.starts.iter().map(|s| s.evaluations).sum();
        trace.params = Some(params.clone());
        if trace.stop == FitStop::Stopped {
            return Ok((a, trace));
        }
        paper = Some((a, trace));
    }
    fit_after_paper(white, dropped, params, a0, paper, (used, total), true, observer)
}

/// The rest of [`fit_from`] once the paper's fit (with
/// [`Search::paper_first`](super::Search::paper_first)) has run: the search's screen and its
/// verdict, then the plan's starts. `progress`: the evaluations used and the whole budget.
/// With `echo_judge`, an uncollapsed paper's answer that the screen rejected is judged again
/// without the directions the action alone sets ([`judge_without_echo`]).
#[allow(clippy::too_many_arguments)]
fn fit_after_paper(
    white: &Transitions,
    dropped: usize,
    params: &FitParams,
    a0: Mat<f64>,
    paper: Option<(Mat<f64>, FitTrace)>,
    (mut used, total): (usize, usize),
    echo_judge: bool,
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<(Mat<f64>, FitTrace)> {
    let k = white.n_features();
    let sub = params.warm_start.and_then(|w| warm_start_sample(white, w));
    let plan = plan(params);
    let mut runs: Vec<(FitStart, StartRun)> = Vec::with_capacity(plan.len());
    // The search's kept starts replace the first start of the plan.
    let mut given: Vec<(FitStart, Vec<f64>)> = Vec::new();
    let mut search = None;
    let paper_seconds = paper.as_ref().map_or(0.0, |(_, t): &(Mat<f64>, FitTrace)| t.seconds);
    if params.search.is_some() {
        let judged = paper.as_ref().map(|(a, _)| a);
        let screen = screen(white, sub.as_ref(), &a0, params, (used, total), observer, judged)?;
        used += screen.evaluations;
        match (paper, screen.trace.paper) {
            (Some((a, mut trace)), Some(verdict)) if verdict.kept => {
                trace.seconds += screen.trace.seconds;
                trace.search = Some(screen.trace);
                return Ok((a, trace));
            }
            (Some(paper), Some(verdict)) if echo_judge && verdict.conditioning >= PAPER_CONDITIONING => {
                if let Some(echo) = echo_basis(white, params.n_components)? {
                    return judge_without_echo(
                        white,
                        dropped,
                        params,
                        &a0,
                        paper,
                        echo,
                        screen.trace,
                        (used, total),
                        observer,
                    );
                }
            }
            _ => {}
        }
        search = Some(screen.trace);
        if let Some(run) = screen.stopped {
            runs.push(run);
        }
        given = screen.kept;
    }
    // A stop during the screen ends the fit with the screen's best start (and no kept ones).
    let mut plan = if runs.is_empty() { plan } else { Vec::new() }.into_iter();
    if !given.is_empty() {
        plan.next();
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(params.seed);
    let starts = given.into_iter().map(|(kind, x)| (kind, Some(x))).chain(plan.map(|kind| (kind, None)));
    for (kind, x) in starts {
        let started = Instant::now();
        let (x0, lead_evaluations) = match (&kind, x) {
            (_, Some(x)) => (x, 0),
            (FitStart::Orthonormal { .. }, None) => {
                (pp_linalg::to_row_major(orthonormal_matrix(&mut rng, params.n_components, k).as_ref()), 0)
            }
            (FitStart::RewardLed, None) => {
                let x0 = pp_linalg::to_row_major(a0.as_ref());
                let heavier = params.objective.reward_weight(params.objective.weight() * crate::REWARD_LEAD_FACTOR);
                let lead_params = params.clone().objective(heavier);
                let lead = sub.as_ref().unwrap_or(white);
                let stage = run_stage(lead, &lead_params, &x0, lead_budget(params), (used, total), observer)?;
                used += stage.evaluations;
                if stage.stop == FitStop::Stopped {
                    break;
                }
                // The heavier reward term grows A until the neighbourhoods are nearest
                // neighbours, where the fit's own objective is flat: keep the lead's direction,
                // not its scale.
                let rescale = norm(&x0) / norm(&stage.x);
                (stage.x.iter().map(|v| v * rescale).collect(), stage.evaluations)
            }
            (_, None) => (pp_linalg::to_row_major(a0.as_ref()), 0),
        };
        let lead_seconds = started.elapsed().as_secs_f64();
        let mut run = run_start(white, sub.as_ref(), params, x0, (used, total), observer)?;
        used += run.evaluations();
        if lead_evaluations > 0 {
            run.lead_evaluations = lead_evaluations;
            run.seconds += lead_seconds;
        }
        let stopped = run.last().stop == FitStop::Stopped;
        runs.push((kind, run));
        if stopped {
            break;
        }
    }
    let best = (0..runs.len())
        .min_by(|&i, &j| runs[i].1.last().value.total_cmp(&runs[j].1.last().value).then(i.cmp(&j)))
        .expect("at least one start runs");
    let starts: Vec<FitStartSummary> = runs
        .iter()
        .map(|(kind, run)| FitStartSummary {
            init: kind.clone(),
            evaluations: run.evaluations(),
            final_value: run.last().value,
            stop: run.last().stop,
            seconds: run.seconds,
        })
        .collect();
    let seconds =
        paper_seconds + runs.iter().map(|(_, r)| r.seconds).sum::<f64>() + search.as_ref().map_or(0.0, |s| s.seconds);
    let run = &runs[best].1;
    let stages = &run.stages;
    let last = run.last();
    let mut a = pp_linalg::from_row_major(params.n_components, k, &last.x);
    if params.rows == Rows::GramSchmidt {
        a = gram_schmidt_rows(a.as_ref())?;
    }
    let trace = FitTrace {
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
        starts,
        best_start: best,
        reward_error: params.objective.rewards_on().then_some(last.reward_error),
        search,
        action_echo: None,
        params: Some(params.clone()),
    };
    Ok((a, trace))
}

/// The starts of a fit, in the order they run: the one [`FitParams::init`] asks for, the
/// reward-led one ([`FitParams::reward_start`], with the reward term on), then the random
/// restarts ([`FitParams::restarts`]).
fn plan(params: &FitParams) -> Vec<FitStart> {
    let first = first_start(&params.init);
    let led = params.reward_start && params.objective.rewards_on();
    std::iter::once(first)
        .chain(led.then_some(FitStart::RewardLed))
        .chain((1..=params.restarts).map(|restart| FitStart::Orthonormal { restart }))
        .collect()
}

/// How the trace names the start of [`FitParams::init`].
fn first_start(init: &Init) -> FitStart {
    match init {
        Init::Identity => FitStart::Identity,
        Init::Random { seed } => FitStart::Random { seed: *seed },
        Init::Given(_) => FitStart::Given,
        Init::Linear => FitStart::Linear,
    }
}

/// What the search's screen hands to the fit.
struct Screen {
    /// The kept starts, the lowest screened objective first, scaled for the data they are
    /// fitted on next.
    kept: Vec<(FitStart, Vec<f64>)>,
    trace: SearchTrace,
    evaluations: usize,
    /// When the caller stopped the fit during the screen: the best screened start as the
    /// fit's result (its values on the subsample).
    stopped: Option<(FitStart, StartRun)>,
}

/// The search ([`FitParams::search`]): every candidate start minimised for `s.evals`
/// evaluations on a seeded subsample of `s.samples`, ranked by the objective there; the best
/// `s.keep` are returned, scaled by `(n / m)^(1/d)` from the subsample's `m` samples to the
/// `n` the next stage runs on (the warm start's subsample or all the data), as the warm start
/// scales its result. With `judged` (the paper's `A`,
/// [`Search::paper_first`](super::Search::paper_first)) the trace carries its verdict
/// ([`paper_value`] against the best screened value).
fn screen(
    white: &Transitions,
    warm: Option<&Transitions>,
    a0: &Mat<f64>,
    params: &FitParams,
    (offset, total): (usize, usize),
    observer: &mut dyn FnMut(&FitProgress) -> Control,
    judged: Option<&Mat<f64>>,
) -> Result<Screen> {
    // Called only with a search set.
    let s = params.search.unwrap_or_default();
    let started = Instant::now();
    let (d, k) = (params.n_components, white.n_features());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(s.seed);
    let sample = subsample(white, s.samples, &mut rng);
    let data = sample.as_ref().unwrap_or(white);
    let mut candidates = vec![(first_start(&params.init), a0.clone())];
    if params.init != Init::Identity {
        candidates.push((FitStart::Identity, identity_start(d, k)));
    }
    // The closed-form starts are skipped where they do not exist (an action whose whitened
    // states are rank-deficient, for example).
    if params.init != Init::Linear
        && let Ok(a) = crate::baseline::linear_predictive_projection(white, d)
    {
        candidates.push((FitStart::Linear, a));
    }
    if let Ok(a) = crate::baseline::tica_projection(white, d) {
        candidates.push((FitStart::Tica, a));
    }
    for index in 1..=s.candidates {
        candidates.push((FitStart::Candidate { index }, orthonormal_matrix(&mut rng, d, k)));
    }
    let mut screened = Vec::with_capacity(candidates.len());
    let mut stages = Vec::with_capacity(candidates.len());
    let mut used = 0;
    for (kind, a) in candidates {
        let x0 = pp_linalg::to_row_major(a.as_ref());
        let stage = run_stage(data, params, &x0, s.evals, (offset + used, total), observer)?;
        used += stage.evaluations;
        screened.push(ScreenedStart { init: kind.clone(), evaluations: stage.evaluations, value: stage.value });
        let stopped = stage.stop == FitStop::Stopped;
        stages.push((kind, stage));
        if stopped {
            break;
        }
    }
    let mut order: Vec<usize> = (0..stages.len()).collect();
    order.sort_by(|&i, &j| stages[i].1.value.total_cmp(&stages[j].1.value).then(i.cmp(&j)));
    let stopped = stages.last().is_some_and(|(_, st)| st.stop == FitStop::Stopped);
    let paper = match judged {
        Some(a) if !stopped => {
            let value = paper_value(data, white.len(), params, a)?;
            Some(PaperVerdict::judge(value, stages[order[0]].1.value, conditioning(a)))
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
        return Ok(Screen { kept: Vec::new(), trace, evaluations: used, stopped: Some((kind, run)) });
    }
    let next = warm.map_or(white.len(), Transitions::len);
    let grow = (next as f64 / data.len() as f64).powf(1.0 / d as f64);
    let kept = order
        .into_iter()
        .take(s.keep)
        .map(|i| (stages[i].0.clone(), stages[i].1.x.iter().map(|v| v * grow).collect()))
        .collect();
    Ok(Screen { kept, trace, evaluations: used, stopped: None })
}

/// The directions of `white`'s next states that the action alone sets, at
/// [`PAPER_ECHO_SHARE`]: the trace and the basis `P` of the rows without them; `None` where no
/// direction reaches the share or fewer than `d` would remain.
fn echo_basis(white: &Transitions, d: usize) -> Result<Option<(ActionEchoTrace, Mat<f64>)>> {
    match super::echo::action_echo(white, PAPER_ECHO_SHARE, d) {
        Ok(echo) => Ok(echo.basis.map(|p| (echo.trace, p))),
        Err(CoreError::ActionEchoTooWide { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// The second judgement of [`Search::paper_first`](super::Search::paper_first): the paper's
/// answer has not collapsed, the screen rejected it, and some directions of the next states
/// are set by the action alone ([`echo_basis`]). A row on such a direction is predicted
/// exactly within each action, so the multi-action objective charges it nothing, and a search
/// free to take it can score lower for that alone (a drawn torque arrow in rendered frames).
/// So the search runs again on the coordinates without them (`s P`, as
/// [`FitParams::action_echo`] does) and judges the paper's `A P` there: if that verdict keeps
/// the paper's answer, its `A` is returned whole; otherwise the search's answer there,
/// `A_P P^T`. The trace's search is the first screen's, with the second search nested in it.
#[allow(clippy::too_many_arguments)]
fn judge_without_echo(
    white: &Transitions,
    dropped: usize,
    params: &FitParams,
    a0: &Mat<f64>,
    (paper_a, paper_trace): (Mat<f64>, FitTrace),
    (echo, p): (ActionEchoTrace, Mat<f64>),
    first: SearchTrace,
    progress: (usize, usize),
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<(Mat<f64>, FitTrace)> {
    use super::echo::{onto, reduce, reduced_params};
    let paper = Some((onto(paper_a.as_ref(), &p), paper_trace));
    let (a_p, mut trace) = fit_after_paper(
        &reduce(white, &p)?,
        dropped,
        &reduced_params(params, &p),
        onto(a0.as_ref(), &p),
        paper,
        progress,
        false,
        observer,
    )?;
    let second = trace.search.take();
    let kept = second.as_ref().and_then(|s| s.paper).is_some_and(|v| v.kept);
    trace.seconds += first.seconds;
    trace.search = Some(SearchTrace { echo: Some(echo.clone()), without_echo: second.map(Box::new), ..first });
    trace.params = Some(params.clone());
    if kept {
        return Ok((paper_a, trace));
    }
    trace.action_echo = Some(echo);
    Ok((super::echo::lift(&a_p, &p), trace))
}

/// The orthonormal objective on `data` at the row space of `a` (Gram-Schmidt of its rows,
/// fitted on `n` samples) and its best single width: a golden-section search on `ln w` over
/// a factor of `e^4` either side of `a`'s own width scaled to `data` as the search scales its
/// starts, to within 2%. Infinite when `a` lost a direction.
fn paper_value(data: &Transitions, n: usize, params: &FitParams, a: &Mat<f64>) -> Result<f64> {
    let d = params.n_components;
    let Ok(q) = gram_schmidt_rows(a.as_ref()) else {
        return Ok(f64::INFINITY);
    };
    let q = pp_linalg::to_row_major(q.as_ref());
    let objective = PpObjective::new(data, &params.objective)?;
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
    let (mut lo, mut hi) = (centre - 4.0, centre + 4.0);
    let (mut c, mut e) = (hi - ratio * (hi - lo), lo + ratio * (hi - lo));
    let (mut fc, mut fe) = (f(c), f(e));
    while hi - lo > 0.02 {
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

/// The lead stage's budget in the reward-led start: a third of a start's, rounded up.
fn lead_budget(params: &FitParams) -> usize {
    params.max_evals.div_ceil(3)
}

/// The first start's `A` (`d x k`, on the whitened coordinates).
fn initial(params: &FitParams, white: &Transitions) -> Result<Mat<f64>> {
    let (d, k) = (params.n_components, white.n_features());
    Ok(match &params.init {
        Init::Linear => crate::baseline::linear_predictive_projection(white, d)?,
        Init::Identity => identity_start(d, k),
        Init::Random { seed } => uniform_matrix(&mut Xoshiro256PlusPlus::seed_from_u64(*seed), d, k),
        Init::Given(a) => {
            if a.nrows() != d || a.ncols() != k {
                return Err(CoreError::MatrixShape { rows: d, cols: k, found_rows: a.nrows(), found_cols: a.ncols() });
            }
            a.clone()
        }
    })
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
/// caller's observer ([`fit_with_observer`]) and, once the observer has asked to stop, answers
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

/// Minimises from `x0` with the fit's rules (the minimiser [`FitParams::rows`] asks for, the
/// direction rule, the caller's observer); `offset` evaluations were used before, of `total`
/// in all.
fn run_stage(
    data: &Transitions,
    params: &FitParams,
    x0: &[f64],
    budget: usize,
    offsets: (usize, usize),
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<Stage> {
    let objective = PpObjective::new(data, &params.objective)?;
    let mut flat = objective.flat(params.n_components);
    if params.rows == Rows::Orthonormal {
        return run_orthonormal_stage(&mut flat, params, x0, budget, offsets, observer);
    }
    let cg = CgParams::default().length(Length::Evaluations(budget));
    let mut rule = DirectionRule::new(params.direction_tol);
    let stopped = Cell::new(false);
    let mut watched = Watched::new(&mut flat, observer, &stopped, offsets);
    let result = minimize_with_observer(&mut watched, x0, &cg, |p: &Progress<'_>| {
        if stopped.get() {
            return Control::Stop;
        }
        rule.observe(|| direction(p.x), direction_change)
    })?;
    let evaluations = watched.evaluations;
    if !result.value.is_finite() {
        // The objective rejects only a zero or non-finite A, which the start is not.
        return Err(CoreError::DegenerateMatrix { norm: norm(x0) });
    }
    let stop = fit_stop(stopped.get(), &rule, result.stop);
    Ok(Stage { stop, ..Stage::new(&flat, result.x, result.value, result.trace, evaluations) })
}

/// [`run_stage`] for [`Rows::Orthonormal`]: `x0` is taken apart into its row space and the
/// width `||x0||_F / sqrt(d)`, and the result is put back together as `w Q`.
fn run_orthonormal_stage(
    flat: &mut FlatObjective<'_, '_>,
    params: &FitParams,
    x0: &[f64],
    budget: usize,
    offsets: (usize, usize),
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<Stage> {
    let d = params.n_components;
    let k = x0.len() / d;
    let norm = norm(x0);
    let log_width = (norm / (d as f64).sqrt()).ln();
    let mut rule = DirectionRule::new(params.direction_tol);
    let stopped = Cell::new(false);
    let mut watched = Watched::new(flat, observer, &stopped, offsets);
    let result = minimize_stiefel_with_observer(
        &mut watched,
        d,
        x0,
        log_width,
        &StiefelParams::default().length(Length::Evaluations(budget)),
        |p: &StiefelProgress<'_>| {
            if stopped.get() {
                return Control::Stop;
            }
            // The direction is the row space of Q.
            rule.observe(|| p.q.to_vec(), |prev, q| row_space_change(prev, q, d, k))
        },
    )?;
    let evaluations = watched.evaluations;
    if !result.value.is_finite() {
        return Err(CoreError::DegenerateMatrix { norm });
    }
    let stop = fit_stop(stopped.get(), &rule, result.stop);
    let w = result.log_width.exp();
    let x = result.q.iter().map(|v| w * v).collect();
    Ok(Stage { stop, width: Some(w), ..Stage::new(flat, x, result.value, result.trace, evaluations) })
}

/// A seeded random subsample for the warm start, or `None` when the data are small enough
/// (at most twice the subsample) or the subsample would leave an action with one sample.
fn warm_start_sample(data: &Transitions, w: WarmStart) -> Option<Transitions> {
    subsample(data, w.samples, &mut Xoshiro256PlusPlus::seed_from_u64(w.seed))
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

/// Runs one start from `x0`: the warm start's subsample stage when it applies, then all the
/// data. `used` evaluations were spent by earlier starts, of `total`.
fn run_start(
    white: &Transitions,
    sub: Option<&Transitions>,
    params: &FitParams,
    x0: Vec<f64>,
    (used, total): (usize, usize),
    observer: &mut dyn FnMut(&FitProgress) -> Control,
) -> Result<StartRun> {
    let started = Instant::now();
    let mut stages = Vec::new();
    let mut x = x0;
    let mut offset = used;
    if let Some(sub) = sub {
        let stage = run_stage(sub, params, &x, params.max_evals, (offset, total), observer)?;
        offset += stage.evaluations;
        // With n / m times more points, neighbourhoods of the same population are
        // (n / m)^(1/d) times smaller: scale A up so that the refinement starts where each
        // point has as many effective neighbours as it had in the subsample (the objective
        // falls as A grows, and the state map uses only A's direction).
        let grow = (white.len() as f64 / sub.len() as f64).powf(1.0 / params.n_components as f64);
        x = stage.x.iter().map(|v| v * grow).collect();
        stages.push((stage, sub.len()));
    }
    let budget = if stages.is_empty() { params.max_evals } else { params.warm_start.map_or(0, |w| w.refine_evals) };
    let stopped = stages.last().is_some_and(|(s, _)| s.stop == FitStop::Stopped);
    if budget > 0 && !stopped {
        let stage = run_stage(white, params, &x, budget, (offset, total), observer)?;
        stages.push((stage, white.len()));
    }
    Ok(StartRun { stages, lead_evaluations: 0, seconds: started.elapsed().as_secs_f64() })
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
