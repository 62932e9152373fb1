//! One run of the §3.1 protocol: data, fit, and the five methods learned and evaluated on it.
use crate::common::args::OrthonormalStart;
use crate::common::seeds::{hashed_random_action, sub_seed};
use crate::common::stats::canonical_correlations;
use pp::core::{AffineMap, FitParams, Rows, StateMap, WarmStart, baseline, fit};
use pp::envs::{Env, EpisodeStats, NoisyMixed, Pendulum, collect_episodes, evaluate_policy, uniform_random};
use pp::linalg::{Mat, Transitions};
use pp::lspi::{
    Basis, InitialPolicy, LspiParams, LspiResult, ProtoValueBasis, ProtoValueParams, RbfBasis, Termination, lspi,
    lstdq, random_cover,
};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use serde::Serialize;
use std::f64::consts::FRAC_PI_4;
use std::time::Instant;

pub type Error = Box<dyn std::error::Error + Send + Sync>;

/// The methods compared, in the order of the table and of Figure 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Predictive projections with the working RBF width.
    Pp,
    /// Predictive projections with the paper's literal width, sigma = .02.
    PpPaperSigma,
    /// The library's default fit (`FitParams::new(2)`: the paper's fit first, kept unless a
    /// screened start beats it clearly), the working RBF width.
    PpDefault,
    /// Predictive projections with proto-value functions instead of RBFs (docs/extensions.md).
    PpPvf,
    /// Predictive projections fitted with orthonormal rows and a learned width
    /// (`FitParams::rows(Rows::Orthonormal)`), the working RBF width.
    PpOrthonormal,
    /// LSPI on the true (theta, theta') with L&P's 3 x 3 grid (the upper reference).
    TrueState,
    /// The first two whitened principal components (`A = [I 0]` without the fit).
    Pca,
    /// A seeded random 2 x 8 projection of the whitened observations.
    RandomProjection,
    /// The linear predictive projection (closed form; docs/results.md).
    Linear,
    /// TICA, the linear slow features (closed form).
    Tica,
}

impl Method {
    pub const ALL: [Method; 10] = [
        Method::Pp,
        Method::PpPaperSigma,
        Method::PpDefault,
        Method::PpPvf,
        Method::PpOrthonormal,
        Method::TrueState,
        Method::Pca,
        Method::RandomProjection,
        Method::Linear,
        Method::Tica,
    ];

    /// The key in `results.json`.
    pub fn key(self) -> &'static str {
        match self {
            Method::Pp => "pp",
            Method::PpPaperSigma => "pp_paper_sigma",
            Method::PpDefault => "pp_default",
            Method::PpPvf => "pp_pvf",
            Method::PpOrthonormal => "pp_orthonormal",
            Method::TrueState => "true_state",
            Method::Pca => "pca",
            Method::RandomProjection => "random_projection",
            Method::Linear => "linear",
            Method::Tica => "tica",
        }
    }
}

/// LSPI's initial policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LspiStart {
    /// Zero weights (every action ties; the lowest wins: "always push left").
    Zero,
    /// The weights of LSTDQ for the uniformly random policy.
    Random,
}

/// The protocol's constants and the knobs the flags set.
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    pub seed: u64,
    pub train_trials: usize,
    pub train_max_steps: usize,
    pub eval_trials: usize,
    pub eval_max_steps: usize,
    pub gamma: f64,
    pub cover_radius: f64,
    pub sigma: f64,
    pub paper_sigma: f64,
    pub ridge: f64,
    pub true_state_ridge: f64,
    pub lspi_init: LspiStart,
    pub lspi_max_iterations: usize,
    pub lspi_epsilon: f64,
    /// `None`: `FitParams`'s default.
    pub fit_max_evals: Option<usize>,
    /// `None`: `FitParams`'s default; `Some(None)`: the direction rule off.
    pub fit_direction_tol: Option<Option<f64>>,
    /// `None`: `FitParams`'s default; `Some(0)`: no subsample stage; `Some(m)`: a warm start
    /// on `m` transitions.
    pub fit_subsample: Option<usize>,
    /// Random restarts of the fit (`FitParams::restarts`; default: the library's).
    pub fit_restarts: Option<usize>,
    /// Where the orthonormal fit starts.
    pub orthonormal_start: OrthonormalStart,
    /// Run every method, not only the paper's five and the default fit (PP at both widths, the
    /// default fit, the true state, PCA,
    /// the random projection).
    pub all_methods: bool,
    pub true_state_sigma: f64,
    /// The proto-value basis of `pp_pvf` (its seed is replaced by the run's cover seed).
    pub pvf: ProtoValueParams,
}

impl Settings {
    /// LSPI's parameters for `basis` on `data` (the random start runs one LSTDQ solve).
    fn lspi<B: Basis + Sync>(&self, data: &Transitions, basis: &B, ridge: f64, seed: u64) -> Result<LspiParams, Error> {
        let params = LspiParams::new(self.gamma)
            .ridge(ridge)
            .epsilon(self.lspi_epsilon)
            .max_iterations(self.lspi_max_iterations);
        Ok(match self.lspi_init {
            LspiStart::Zero => params,
            LspiStart::Random => {
                let n_actions = data.n_actions();
                let random = |s: &[f64]| hashed_random_action(s, seed, n_actions);
                let weights = lstdq(data, basis, random, &params.lstdq())?.weights;
                params.init(InitialPolicy::Weights(weights))
            }
        })
    }
}

/// What one method did in one run.
#[derive(Debug, Clone, Serialize)]
pub struct MethodRun {
    /// The method's key in `results.json`.
    pub method: &'static str,
    /// Mean balancing steps over the evaluation trials (the run's score).
    pub mean_steps: f64,
    /// Evaluation trials.
    pub trials: usize,
    /// Trials that reached the step cap.
    pub balanced_trials: usize,
    /// RBF centres (9 for the true-state grid), or proto-value functions (`pp_pvf`).
    pub centres: usize,
    /// LSTDQ solves LSPI ran.
    pub lspi_iterations: usize,
    /// Why LSPI stopped.
    pub lspi_stop: String,
    /// Seconds of LSPI (features, solves).
    pub lspi_seconds: f64,
    /// Seconds of the evaluation.
    pub eval_seconds: f64,
}

impl MethodRun {
    /// Whether every evaluation trial reached the step cap.
    pub fn all_balanced(&self) -> bool {
        self.balanced_trials == self.trials
    }
}

/// Everything one run produced.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub run: usize,
    pub mixing_seed: u64,
    pub samples: usize,
    pub collect_seconds: f64,
    /// Wall-clock seconds of `pp_core::fit` (whitening, minimisation, scaling).
    pub fit_seconds: f64,
    pub fit_evaluations: usize,
    pub fit_stop: String,
    /// The final objective of every start of the fit (the first from `[I 0]`).
    pub fit_starts: Vec<f64>,
    pub fit_initial_value: f64,
    pub fit_final_value: f64,
    /// Frobenius norm of the learned `A`.
    pub fit_norm: f64,
    /// Both canonical correlations between the PP projection of the training states and
    /// their true (theta, theta'), largest first.
    pub pp_canonical_correlations: Vec<f64>,
    /// The library's default fit.
    pub default_fit: DefaultFit,
    /// The orthonormal fit (with `--all-methods`).
    pub orthonormal_fit: Option<OrthonormalFit>,
    /// The same for the first two principal components.
    pub pca_canonical_correlations: Vec<f64>,
    /// The same for the random projection.
    pub random_canonical_correlations: Vec<f64>,
    /// The same for the linear predictive projection (with `--all-methods`).
    pub linear_canonical_correlations: Option<Vec<f64>>,
    /// The same for TICA (with `--all-methods`).
    pub tica_canonical_correlations: Option<Vec<f64>>,
    /// The proto-value graph of `pp_pvf` (with `--all-methods`): its Gaussian width and its
    /// number of connected components (Laplacian eigenvalues below 1e-9 among those kept).
    pub pvf_sigma: Option<f64>,
    pub pvf_components: Option<usize>,
    pub methods: Vec<MethodRun>,
    #[serde(skip)]
    pub figure: Option<FigureData>,
}

/// The orthonormal fit of one run: its canonical correlations with the true state (largest
/// first), evaluations, seconds, stop and learned width.
#[derive(Debug, Clone, Serialize)]
pub struct OrthonormalFit {
    pub canonical_correlations: Vec<f64>,
    pub evaluations: usize,
    pub seconds: f64,
    pub stop: String,
    pub width: f64,
}

/// The library's default fit of one run: its seconds (the paper's fit and the screen that
/// judges it) and whether it kept the paper's answer, bit for bit (then the `pp_default` row
/// is the `pp` row's, learned and evaluated once).
#[derive(Debug, Clone, Serialize)]
pub struct DefaultFit {
    pub seconds: f64,
    pub kept_paper: bool,
    pub canonical_correlations: Vec<f64>,
}

/// The first run's samples for Figure 1: the true states and the two projections (scaled).
#[derive(Debug, Clone)]
pub struct FigureData {
    pub truth: Mat<f64>,
    pub initial: Mat<f64>,
    pub learned: Mat<f64>,
}

/// The trace a baseline map carries: nothing was fitted.
fn termination(t: &Termination) -> String {
    match t {
        Termination::Converged { .. } => "converged".into(),
        Termination::MaxIterations => "max_iterations".into(),
        Termination::PolicyCycle { period, .. } => format!("cycle_{period}"),
    }
}

/// Per-run seeds, each from its own stream of (experiment seed, run).
#[derive(Debug, Clone, Copy)]
struct RunSeeds {
    mixing: u64,
    collect: u64,
    cover: u64,
    random_a: u64,
    evaluate: u64,
    lspi_start: u64,
    restarts: u64,
}

impl RunSeeds {
    fn new(seed: u64, run: usize) -> Self {
        let s = |stream| sub_seed(seed, run, stream);
        Self {
            mixing: s(1),
            collect: s(2),
            cover: s(3),
            random_a: s(4),
            evaluate: s(5),
            lspi_start: s(6),
            restarts: s(7),
        }
    }
}

/// A method's record: its LSPI run, and its evaluation `stats` (trials of at most `cap` steps)
/// that started at `eval_started`.
fn method_run<B>(
    result: &LspiResult<B>,
    stats: &EpisodeStats,
    cap: usize,
    centres: usize,
    lspi_seconds: f64,
    eval_started: Instant,
) -> MethodRun {
    MethodRun {
        method: "",
        mean_steps: stats.mean_steps(),
        trials: stats.episodes.len(),
        balanced_trials: stats.episodes.iter().filter(|e| e.steps == cap).count(),
        centres,
        lspi_iterations: result.iterations.len(),
        lspi_stop: termination(&result.termination),
        lspi_seconds,
        eval_seconds: eval_started.elapsed().as_secs_f64(),
    }
}

/// LSPI in a projected space with `basis` (built in `basis_seconds`) and the evaluation of
/// its policy, acting on the mixed observations of the noisy-mixed pendulum with this run's
/// mixing matrix through the state map (`map`, its affine form: no allocation per step).
fn projected_method<B: Basis + Sync>(
    settings: &Settings,
    seeds: RunSeeds,
    map: &AffineMap,
    projected: &Transitions,
    basis: B,
    basis_seconds: f64,
) -> Result<MethodRun, Error> {
    let started = Instant::now();
    let functions = basis.block_len() - 1;
    let params = settings.lspi(projected, &basis, settings.ridge, seeds.lspi_start)?;
    let result = lspi(projected, basis, &params)?;
    let lspi_seconds = basis_seconds + started.elapsed().as_secs_f64();

    let started = Instant::now();
    let mut env = NoisyMixed::pendulum(seeds.mixing);
    let (mut z, mut psi) = ([0.0; 2], Vec::new());
    let (trials, cap) = (settings.eval_trials, settings.eval_max_steps);
    let stats = evaluate_policy(&mut env, trials, cap, seeds.evaluate, |obs: &[f64], _: &mut _| {
        map.apply(obs, &mut z).expect("the state map takes the pendulum's observations");
        result.policy.act_with(&z, &mut psi).expect("the basis takes the 2-D projected state")
    })?;
    Ok(method_run(&result, &stats, cap, functions, lspi_seconds, started))
}

/// L&P's true-state LSPI: a 3 x 3 grid over {-pi/4, 0, pi/4} x {-1, 0, 1}, sigma^2 = 1, on the
/// same trials' true states, evaluated on the plain pendulum with the same evaluation seed as
/// the other methods (so the same force noise, as long as the trajectories agree).
fn true_state(settings: &Settings, seeds: RunSeeds, truth: &Transitions) -> Result<MethodRun, Error> {
    let started = Instant::now();
    let levels = [vec![-FRAC_PI_4, 0.0, FRAC_PI_4], vec![-1.0, 0.0, 1.0]];
    let basis = RbfBasis::grid(&levels, settings.true_state_sigma, truth.n_actions())?;
    let centres = basis.n_centres();
    let params = settings.lspi(truth, &basis, settings.true_state_ridge, seeds.lspi_start)?;
    let result = lspi(truth, basis, &params)?;
    let lspi_seconds = started.elapsed().as_secs_f64();

    let started = Instant::now();
    let mut psi = Vec::new();
    let (trials, cap) = (settings.eval_trials, settings.eval_max_steps);
    let stats = evaluate_policy(&mut Pendulum::new(), trials, cap, seeds.evaluate, |obs: &[f64], _: &mut _| {
        result.policy.act_with(obs, &mut psi).expect("the basis takes the pendulum's 2-D state")
    })?;
    Ok(method_run(&result, &stats, cap, centres, lspi_seconds, started))
}

/// `base` (`FitParams::paper(2)`: whitening, `A = [I 0]`, free rows; or the default) with the
/// overrides the flags ask for.
fn fit_params(settings: &Settings, seeds: RunSeeds, base: FitParams) -> FitParams {
    let mut params = base.seed(seeds.restarts);
    if let Some(n) = settings.fit_restarts {
        params = params.restarts(n);
    }
    if let Some(n) = settings.fit_max_evals {
        params = params.max_evals(n);
    }
    if let Some(tol) = settings.fit_direction_tol {
        params = params.direction_tol(tol);
    }
    if let Some(m) = settings.fit_subsample {
        params = params.warm_start((m > 0).then(|| WarmStart::default().samples(m)));
    }
    params
}

/// A map and the methods run on it: (method, RBF width), no width for the proto-value basis.
type MapRuns<'a> = (&'a StateMap, Vec<(Method, Option<f64>)>);

/// One run of the protocol.
pub fn run(settings: &Settings, r: usize, keep_figure: bool) -> Result<RunResult, Error> {
    let seeds = RunSeeds::new(settings.seed, r);

    // 1-2. A new noisy-mixed pendulum and 500 random trials from upright. The true states are
    // the same trials replayed on the plain pendulum: `NoisyMixed` hands its reset seed to the
    // inner pendulum unchanged and the random policy ignores observations, so the same seed
    // gives the same actions, force noise and hidden trajectory (checked below).
    let started = Instant::now();
    let mut env = NoisyMixed::pendulum(seeds.mixing);
    let n_actions = env.n_actions();
    let (trials, steps) = (settings.train_trials, settings.train_max_steps);
    let data = collect_episodes(&mut env, trials, steps, seeds.collect, uniform_random(n_actions)?)?;
    let truth = collect_episodes(&mut Pendulum::new(), trials, steps, seeds.collect, uniform_random(n_actions)?)?;
    if data.actions() != truth.actions() || data.terminal() != truth.terminal() {
        return Err("the replay on the plain pendulum does not match the noisy-mixed trials".into());
    }
    let collect_seconds = started.elapsed().as_secs_f64();

    // 3. Predictive projections: whitening, A = [I 0], d = 2; and the library's default fit,
    // which runs that fit first and keeps its answer, bit for bit, unless a screened start
    // beats it clearly. Where it keeps it, that answer is the paper's fit (and its trace the
    // paper's, with the screen's seconds added), so the paper's fit runs once.
    let started = Instant::now();
    let default = fit(&data, &fit_params(settings, seeds, FitParams::new(2)))?;
    let default_seconds = started.elapsed().as_secs_f64();
    let screen = default.trace().and_then(|t| t.search.as_ref()).expect("the default fit searches");
    let kept_paper = screen.paper.is_some_and(|v| v.kept);
    let (map, fit_seconds) = if kept_paper {
        (default.clone(), default_seconds - screen.seconds)
    } else {
        let started = Instant::now();
        let map = fit(&data, &fit_params(settings, seeds, FitParams::paper(2)))?;
        (map, started.elapsed().as_secs_f64())
    };
    let trace = map.trace().expect("a fitted map has a trace");
    let a = map.projection();
    let fit_norm = (0..a.nrows()).flat_map(|i| (0..a.ncols()).map(move |j| a[(i, j)] * a[(i, j)])).sum::<f64>().sqrt();
    let extended = settings.all_methods;
    let ortho = if extended {
        let started = Instant::now();
        let params =
            settings.orthonormal_start.apply(fit_params(settings, seeds, FitParams::paper(2)).rows(Rows::Orthonormal));
        let map = fit(&data, &params)?;
        Some((map, started.elapsed().as_secs_f64()))
    } else {
        None
    };

    // The baselines: the first two principal components (PP's initial A, without the fit),
    // and a seeded random 2 x 8 A on PP's whitening.
    let pca = StateMap::principal_components(&data, 2)?;
    let whitening = map.whitening().cloned();
    let k = whitening.as_ref().map_or(data.n_features(), |w| w.n_components());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seeds.random_a);
    let random_a = Mat::from_fn(2, k, |_, _| rng.random_range(-1.0..=1.0));
    let random = StateMap::from_projection(whitening.clone(), random_a, data.states())?;
    // The closed-form linear baselines, in the same whitened coordinates.
    let closed_form = if extended {
        let white = match &whitening {
            Some(w) => data.try_map_states(|m| w.apply(m))?,
            None => data.clone(),
        };
        let linear_a = baseline::linear_predictive_projection(&white, 2)?;
        let linear = StateMap::from_projection(whitening.clone(), linear_a, data.states())?;
        let tica_a = baseline::tica_projection(&white, 2)?;
        let tica = StateMap::from_projection(whitening, tica_a, data.states())?;
        Some((linear, tica))
    } else {
        None
    };

    // 4-5. For each map: project and scale to the unit square, cover the projected training
    // states with RBF centres (the same cover seed for every map), LSPI, evaluate. Each map
    // lists the methods it runs: (method, RBF width), or no width for the proto-value basis.
    let mut maps: Vec<MapRuns<'_>> = vec![(
        &map,
        [(Method::Pp, Some(settings.sigma)), (Method::PpPaperSigma, Some(settings.paper_sigma))]
            .into_iter()
            .chain(extended.then_some((Method::PpPvf, None)))
            .collect(),
    )];
    if !kept_paper {
        maps.push((&default, vec![(Method::PpDefault, Some(settings.sigma))]));
    }
    if let Some((ortho, _)) = &ortho {
        maps.push((ortho, vec![(Method::PpOrthonormal, Some(settings.sigma))]));
    }
    maps.push((&pca, vec![(Method::Pca, Some(settings.sigma))]));
    maps.push((&random, vec![(Method::RandomProjection, Some(settings.sigma))]));
    if let Some((linear, tica)) = &closed_form {
        maps.push((linear, vec![(Method::Linear, Some(settings.sigma))]));
        maps.push((tica, vec![(Method::Tica, Some(settings.sigma))]));
    }
    let mut methods = Vec::with_capacity(Method::ALL.len());
    let mut correlations = Vec::with_capacity(maps.len());
    let mut figure = None;
    let mut pvf_graph = None;
    for (state_map, runs) in maps {
        let fast_map = state_map.affine();
        let projected = state_map.transform_transitions(&data)?;
        let mut cover_rng = Xoshiro256PlusPlus::seed_from_u64(seeds.cover);
        let centres = random_cover(projected.states(), settings.cover_radius, &mut cover_rng)?;
        correlations.push((runs[0].0, canonical_correlations(projected.states(), truth.states())));
        for (method, sigma) in runs {
            let mut run = match sigma {
                Some(sigma) => {
                    let basis = RbfBasis::new(centres.clone(), sigma, projected.n_actions())?;
                    projected_method(settings, seeds, &fast_map, &projected, basis, 0.0)?
                }
                None => {
                    // The proto-value functions on the same projected samples, subsampled
                    // with the cover's seed.
                    let started = Instant::now();
                    let basis = ProtoValueBasis::from_transitions(&projected, &settings.pvf.seed(seeds.cover))?;
                    let components = basis.eigenvalues().iter().filter(|&&l| l < 1e-9).count();
                    pvf_graph = Some((basis.sigma(), components));
                    let seconds = started.elapsed().as_secs_f64();
                    projected_method(settings, seeds, &fast_map, &projected, basis, seconds)?
                }
            };
            run.method = method.key();
            methods.push((method, run));
        }
        if keep_figure && figure.is_none() {
            let initial = pca.transform(data.states())?;
            figure =
                Some(FigureData { truth: truth.states().to_owned(), initial, learned: projected.states().to_owned() });
        }
    }
    let mut true_run = true_state(settings, seeds, &truth)?;
    true_run.method = Method::TrueState.key();
    methods.push((Method::TrueState, true_run));
    if kept_paper {
        // The same map, cover and seeds as `pp`: the same run, learned and evaluated once (no
        // seconds of its own).
        let (_, pp_run) = methods.iter().find(|(m, _)| *m == Method::Pp).expect("pp runs on every run");
        let run = MethodRun { method: Method::PpDefault.key(), lspi_seconds: 0.0, eval_seconds: 0.0, ..pp_run.clone() };
        methods.push((Method::PpDefault, run));
        let pp_cc = correlations.iter().find(|(m, _)| *m == Method::Pp).map(|(_, c)| c.clone());
        correlations.push((Method::PpDefault, pp_cc.expect("pp's map is measured")));
    }
    // The table's order.
    methods.sort_by_key(|(m, _)| Method::ALL.iter().position(|x| x == m));
    let methods: Vec<MethodRun> = methods.into_iter().map(|(_, run)| run).collect();
    let cc = |method: Method| correlations.iter().find(|(m, _)| *m == method).map(|(_, c)| c.clone());
    let orthonormal_fit = ortho.as_ref().map(|(o, seconds)| {
        let t = o.trace().expect("a fitted map has a trace");
        OrthonormalFit {
            canonical_correlations: cc(Method::PpOrthonormal).unwrap_or_default(),
            evaluations: t.evaluations,
            seconds: *seconds,
            stop: t.stop.to_string(),
            width: t.width.unwrap_or(f64::NAN),
        }
    });

    Ok(RunResult {
        run: r,
        mixing_seed: seeds.mixing,
        samples: data.len(),
        collect_seconds,
        fit_seconds,
        fit_evaluations: trace.evaluations,
        fit_stop: trace.stop.to_string(),
        fit_initial_value: trace.initial_value,
        fit_final_value: trace.final_value,
        fit_starts: trace.starts.iter().map(|s| s.final_value).collect(),
        fit_norm,
        pp_canonical_correlations: cc(Method::Pp).unwrap_or_default(),
        default_fit: DefaultFit {
            seconds: default_seconds,
            kept_paper,
            canonical_correlations: cc(Method::PpDefault).unwrap_or_default(),
        },
        orthonormal_fit,
        pca_canonical_correlations: cc(Method::Pca).unwrap_or_default(),
        random_canonical_correlations: cc(Method::RandomProjection).unwrap_or_default(),
        linear_canonical_correlations: cc(Method::Linear),
        tica_canonical_correlations: cc(Method::Tica),
        pvf_sigma: pvf_graph.map(|g| g.0),
        pvf_components: pvf_graph.map(|g| g.1),
        methods,
        figure,
    })
}
