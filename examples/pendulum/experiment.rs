//! One run of the §3.1 protocol: data, fit, and the five methods learned and evaluated on it.
use crate::common::seeds::{hashed_random_action, sub_seed};
use crate::common::stats::canonical_correlations;
use pp::core::{AffineMap, FitParams, Init, Rows, StateMap, WarmStart, baseline, fit};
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
    /// Predictive projections with proto-value functions instead of RBFs (docs/extensions.md).
    PpPvf,
    /// Predictive projections fitted with orthonormal rows and a learned width
    /// (`FitParams::orthonormal`), the working RBF width.
    PpOrthonormal,
    /// LSPI on the true (theta, theta') with L&P's 3 x 3 grid (the upper reference).
    TrueState,
    /// The first two whitened principal components (`A = [I 0]` without the fit).
    Pca,
    /// A seeded random 2 x 8 projection of the whitened observations.
    RandomProjection,
    /// The linear predictive projection (closed form; docs/linear-baselines.md).
    Linear,
    /// TICA, the linear slow features (closed form).
    Tica,
}

impl Method {
    pub const ALL: [Method; 9] = [
        Method::Pp,
        Method::PpPaperSigma,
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
    /// Start the orthonormal fit from the linear predictive projection (else from `[I 0]`).
    pub orthonormal_linear_start: bool,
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
    /// The same for the orthonormal fit.
    pub pp_orthonormal_canonical_correlations: Vec<f64>,
    /// The orthonormal fit's evaluations, seconds, stop and learned width.
    pub orthonormal_fit_evaluations: usize,
    pub orthonormal_fit_seconds: f64,
    pub orthonormal_fit_stop: String,
    pub orthonormal_width: f64,
    /// The same for the first two principal components.
    pub pca_canonical_correlations: Vec<f64>,
    /// The same for the random projection.
    pub random_canonical_correlations: Vec<f64>,
    /// The same for the linear predictive projection.
    pub linear_canonical_correlations: Vec<f64>,
    /// The same for TICA.
    pub tica_canonical_correlations: Vec<f64>,
    /// The proto-value graph of `pp_pvf`: its Gaussian width and its number of connected
    /// components (Laplacian eigenvalues below 1e-9 among those kept).
    pub pvf_sigma: f64,
    pub pvf_components: usize,
    pub methods: Vec<MethodRun>,
    #[serde(skip)]
    pub figure: Option<FigureData>,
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

/// The fit's parameters: `FitParams::new(2)` (whitening, `A = [I 0]`) with the overrides the
/// flags ask for.
fn fit_params(settings: &Settings, seeds: RunSeeds) -> FitParams {
    let mut params = FitParams::new(2).rows(Rows::Free).seed(seeds.restarts);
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

    // 3. Predictive projections: whitening, A = [I 0], d = 2.
    let started = Instant::now();
    let map = fit(&data, &fit_params(settings, seeds))?;
    let trace = map.trace().expect("a fitted map has a trace");
    let fit_seconds = started.elapsed().as_secs_f64();
    let a = map.projection();
    let fit_norm = (0..a.nrows()).flat_map(|i| (0..a.ncols()).map(move |j| a[(i, j)] * a[(i, j)])).sum::<f64>().sqrt();
    let started = Instant::now();
    let mut ortho_params = fit_params(settings, seeds).rows(Rows::Orthonormal);
    if settings.orthonormal_linear_start {
        ortho_params = ortho_params.init(Init::Linear);
    }
    let ortho = fit(&data, &ortho_params)?;
    let orthonormal_fit_seconds = started.elapsed().as_secs_f64();
    let ortho_trace = ortho.trace().expect("a fitted map has a trace");

    // The baselines: the first two principal components (PP's initial A, without the fit),
    // and a seeded random 2 x 8 A on PP's whitening.
    let pca = StateMap::principal_components(&data, 2)?;
    let whitening = map.whitening().cloned();
    let k = whitening.as_ref().map_or(data.n_features(), |w| w.n_components());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seeds.random_a);
    let random_a = Mat::from_fn(2, k, |_, _| rng.random_range(-1.0..=1.0));
    let random = StateMap::from_projection(whitening.clone(), random_a, data.states())?;
    // The closed-form linear baselines, in the same whitened coordinates.
    let white = match &whitening {
        Some(w) => data.try_map_states(|m| w.apply(m))?,
        None => data.clone(),
    };
    let linear_a = baseline::linear_predictive_projection(&white, 2)?;
    let linear = StateMap::from_projection(whitening.clone(), linear_a, data.states())?;
    let tica_a = baseline::tica_projection(&white, 2)?;
    let tica = StateMap::from_projection(whitening, tica_a, data.states())?;

    // 4-5. For each map: project and scale to the unit square, cover the projected training
    // states with RBF centres (the same cover seed for every map), LSPI, evaluate.
    let mut by_map = Vec::with_capacity(6);
    let mut figure = None;
    let mut pvf_graph = (f64::NAN, 0);
    for (state_map, sigmas, with_pvf) in [
        (&map, vec![settings.sigma, settings.paper_sigma], true),
        (&ortho, vec![settings.sigma], false),
        (&pca, vec![settings.sigma], false),
        (&random, vec![settings.sigma], false),
        (&linear, vec![settings.sigma], false),
        (&tica, vec![settings.sigma], false),
    ] {
        let fast_map = state_map.affine();
        let projected = state_map.transform_transitions(&data)?;
        let mut cover_rng = Xoshiro256PlusPlus::seed_from_u64(seeds.cover);
        let centres = random_cover(projected.states(), settings.cover_radius, &mut cover_rng)?;
        let cc = canonical_correlations(projected.states(), truth.states());
        let mut runs = sigmas
            .iter()
            .map(|&sigma| {
                let basis = RbfBasis::new(centres.clone(), sigma, projected.n_actions())?;
                projected_method(settings, seeds, &fast_map, &projected, basis, 0.0)
            })
            .collect::<Result<Vec<_>, Error>>()?;
        if with_pvf {
            // The proto-value functions on the same projected samples, subsampled with the
            // cover's seed.
            let started = Instant::now();
            let basis = ProtoValueBasis::from_transitions(&projected, &settings.pvf.seed(seeds.cover))?;
            let components = basis.eigenvalues().iter().filter(|&&l| l < 1e-9).count();
            pvf_graph = (basis.sigma(), components);
            let seconds = started.elapsed().as_secs_f64();
            runs.push(projected_method(settings, seeds, &fast_map, &projected, basis, seconds)?);
        }
        if keep_figure && figure.is_none() {
            let initial = pca.transform(data.states())?;
            figure =
                Some(FigureData { truth: truth.states().to_owned(), initial, learned: projected.states().to_owned() });
        }
        by_map.push((runs, cc));
    }
    let [
        (pp_runs, pp_cc),
        (ortho_runs, ortho_cc),
        (pca_runs, pca_cc),
        (random_runs, random_cc),
        (linear_runs, linear_cc),
        (tica_runs, tica_cc),
    ]: [_; 6] = by_map.try_into().expect("six maps");
    // The table's order: pp, pp_paper_sigma, pp_pvf, pp_orthonormal, true_state, pca, random_projection,
    // linear, tica.
    let mut methods = pp_runs;
    methods.extend(ortho_runs);
    methods.push(true_state(settings, seeds, &truth)?);
    methods.extend(pca_runs);
    methods.extend(random_runs);
    methods.extend(linear_runs);
    methods.extend(tica_runs);
    for (m, key) in methods.iter_mut().zip(Method::ALL.map(Method::key)) {
        m.method = key;
    }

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
        pp_canonical_correlations: pp_cc,
        pp_orthonormal_canonical_correlations: ortho_cc,
        orthonormal_fit_evaluations: ortho_trace.evaluations,
        orthonormal_fit_seconds,
        orthonormal_fit_stop: ortho_trace.stop.to_string(),
        orthonormal_width: ortho_trace.width.unwrap_or(f64::NAN),
        pca_canonical_correlations: pca_cc,
        random_canonical_correlations: random_cc,
        linear_canonical_correlations: linear_cc,
        tica_canonical_correlations: tica_cc,
        pvf_sigma: pvf_graph.0,
        pvf_components: pvf_graph.1,
        methods,
        figure,
    })
}
