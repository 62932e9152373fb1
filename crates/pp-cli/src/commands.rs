//! The subcommands: [`objective`], [`fit`], [`baseline`] and [`transform`], each taking its parsed flags.
use crate::error::{CliError, Result};
use crate::io::{self, Format};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use pp_core::{
    Control, CoreError, FitParams, FitProgress, Init, Judge, Method, ObjectiveParams, PpObjective, Rows, Search,
    StateMap,
};
use pp_linalg::{KeepComponents, LinalgError, Mat, PcaSolver, Transitions, Whitening};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The transition data and objective settings shared by `objective` and `fit`.
#[derive(Debug, Args)]
pub struct DataArgs {
    /// States, n x D (.npy or .csv; a 1-D .npy array of length n is n x 1).
    #[arg(long, value_name = "FILE")]
    pub states: PathBuf,
    /// Next states, n x D, row i following row i of --states.
    #[arg(long, value_name = "FILE")]
    pub next_states: PathBuf,
    /// Action of each sample: n integer ids 0, 1, ... (n x 1 or 1-D; integral floats accepted).
    #[arg(long, value_name = "FILE")]
    pub actions: PathBuf,
    /// Fraction of each row's probability mass the neighbour sums keep, in (0, 1]; 1 is exact.
    #[arg(long, value_name = "X", default_value_t = ObjectiveParams::DEFAULT_MASS)]
    pub mass: f64,
    /// How the neighbour sums are evaluated: auto, exact, truncated or fast (grid-interpolated,
    /// d <= 3).
    #[arg(long, value_name = "METHOD", default_value = "auto")]
    pub method: Method,
    /// The fast kernel's tolerance: the relative gradient error it aims for, in (0, 0.1].
    #[arg(long, value_name = "X", default_value_t = ObjectiveParams::DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Use the raw states instead of PCA-whitening them first.
    #[arg(long)]
    pub no_whiten: bool,
}

impl DataArgs {
    /// The objective's settings from `--mass`, `--method` and `--tolerance`.
    fn objective(&self) -> ObjectiveParams {
        ObjectiveParams::default().mass(self.mass).method(self.method).tolerance(self.tolerance)
    }
}

/// Flags of `pp objective`.
#[derive(Debug, Args)]
pub struct ObjectiveArgs {
    /// The data and objective settings.
    #[command(flatten)]
    pub data: DataArgs,
    /// The projection A, d x D (d x k when whitening drops null directions).
    #[arg(long, value_name = "FILE")]
    pub matrix: PathBuf,
    /// Evaluate this many times and report the mean time per evaluation.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub repeat: usize,
}

/// Flags of `pp fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// The data and objective settings.
    #[command(flatten)]
    pub data: DataArgs,
    /// Output dimension d (1 <= d <= D); `--dim` is an alias.
    #[arg(long, visible_alias = "dim", value_name = "D")]
    pub n_components: usize,
    /// Budget of objective evaluations (of each start).
    #[arg(long, value_name = "N", default_value_t = FitParams::DEFAULT_MAX_EVALS)]
    pub max_evals: usize,
    /// Random restarts with orthonormal rows after the first start (seeded by --seed); the
    /// fit with the lowest objective is kept.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub restarts: usize,
    /// Initial A: `identity` ([I_d 0]), `linear` (the linear predictive projection, as `pp
    /// baseline linear` computes it), `random` (seeded by --seed) or a d x D matrix file.
    #[arg(long, value_name = "identity|linear|random|FILE", default_value = "identity")]
    pub init: String,
    /// Seed of `--init random` and of the restarts (default 0).
    #[arg(long, value_name = "K")]
    pub seed: Option<u64>,
    /// Orthonormalise the rows of A after an unconstrained fit (Gram-Schmidt; with the paper's
    /// fit, no search unless --search is given).
    #[arg(long)]
    pub gram_schmidt: bool,
    /// Fit with orthonormal rows and one learned width, A = w Q (cannot lose a dimension)
    /// [default: true, without --gram-schmidt]; `--orthonormal false` is the paper's
    /// unconstrained fit (no search unless --search is given).
    #[arg(long, value_name = "BOOL", num_args = 0..=1, default_missing_value = "true")]
    pub orthonormal: Option<bool>,
    /// Search over many starts: screen --init, the linear and TICA projections and
    /// --search-candidates random starts for --search-evals evaluations each on a subsample of
    /// --search-samples and fit the best on all the data (docs/algorithm.md, "The search")
    /// [default: true with orthonormal rows];
    /// `--search false` fits from --init alone.
    #[arg(long, value_name = "BOOL", num_args = 0..=1, default_missing_value = "true")]
    pub search: Option<bool>,
    /// Whitening before the fit: keep K principal components (an integer, `--whitening 30`) or
    /// those explaining a fraction F of the variance (a decimal in (0, 1], `--whitening 0.99`);
    /// default: every non-null direction, as the paper. `--no-whiten` fits on the raw states.
    #[arg(long, value_name = "K|F", value_parser = parse_keep, conflicts_with = "no_whiten")]
    pub whitening: Option<KeepComponents>,
    /// How the whitening finds its directions: `auto` (exact, except for --whitening K on
    /// states at least 2048 wide, such as camera frames: the seeded randomized range finder),
    /// `exact`, or `randomized` / `randomized:SEED` (needs --whitening K).
    #[arg(long, value_name = "auto|exact|randomized[:SEED]", value_parser = parse_solver, default_value = "auto")]
    pub whitening_solver: PcaSolver,
    /// Random starts the search screens (with --search; default 16).
    #[arg(long, value_name = "N")]
    pub search_candidates: Option<usize>,
    /// Size of the subsample the search screens its starts on, at least 2 (with --search;
    /// default 1000).
    #[arg(long, value_name = "N")]
    pub search_samples: Option<usize>,
    /// Evaluations of each screened start, at least 1 (with --search; default 20).
    #[arg(long, value_name = "N")]
    pub search_evals: Option<usize>,
    /// Screened starts fitted on all the data, the lowest screened objectives first, at least
    /// 1 (with --search; default 1).
    #[arg(long, value_name = "N")]
    pub search_keep: Option<usize>,
    /// Seed of the search's subsample and random starts (with --search; default 0).
    #[arg(long, value_name = "SEED")]
    pub search_seed: Option<u64>,
    /// With --search and orthonormal rows: fit the paper's way first (free rows) and keep that
    /// answer unless a screened start beats its row space clearly (docs/algorithm.md, "The
    /// paper's fit first") [default: true with orthonormal rows]; `--search-paper-first false`
    /// fits the search's best start alone.
    #[arg(long, value_name = "BOOL", num_args = 0..=1, default_missing_value = "true")]
    pub search_paper_first: Option<bool>,
    /// Leave out the directions of the next states whose variance lies at least this share
    /// (in (0, 1]) between the actions' means: what the action alone sets, such as a drawn
    /// last action (docs/algorithm.md, "Directions the action alone sets"); default: keep all.
    #[arg(long, value_name = "SHARE")]
    pub action_echo: Option<f64>,
    /// Reward of each sample (n values: a 1-D array or one column). Given, the fit adds the
    /// reward term (the soft-neighbour reward prediction error, docs/extensions.md) at
    /// --reward-weight.
    #[arg(long, value_name = "FILE")]
    pub rewards: Option<PathBuf>,
    /// Weight of the reward term (needs --rewards; 0 turns it off) [default:
    /// 100, the library's `ObjectiveParams::DEFAULT_REWARD_WEIGHT`].
    #[arg(long, value_name = "W", requires = "rewards")]
    pub reward_weight: Option<f64>,
    /// Where to write the fitted state map (JSON).
    #[arg(long, value_name = "MAP.json")]
    pub out: PathBuf,
}

/// The closed-form projections of `pp baseline`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BaselineMethod {
    /// The first d principal components of the states (whitened).
    Pca,
    /// TICA: the top-d eigenvectors of the symmetrised lag-one covariance of the whitened
    /// states (slow directions; the actions are ignored).
    Tica,
    /// The linear predictive projection: the d directions of the next state that a linear
    /// model of each action predicts best, applied to the current state.
    Linear,
}

/// Flags of `pp baseline`.
#[derive(Debug, Args)]
pub struct BaselineArgs {
    /// Which projection.
    #[arg(value_enum)]
    pub method: BaselineMethod,
    /// States, n x D (.npy or .csv).
    #[arg(long, value_name = "FILE")]
    pub states: PathBuf,
    /// Next states, n x D, row i following row i of --states.
    #[arg(long, value_name = "FILE")]
    pub next_states: PathBuf,
    /// Action of each sample: n integer ids 0, 1, ...
    #[arg(long, value_name = "FILE")]
    pub actions: PathBuf,
    /// Output dimension d (1 <= d <= D); `--dim` is an alias.
    #[arg(long, visible_alias = "dim", value_name = "D")]
    pub n_components: usize,
    /// Whitening of tica and linear, as `pp fit --whitening`: keep K principal components (an
    /// integer) or a variance fraction F (a decimal); default every non-null direction. (pca
    /// keeps the d leading components.)
    #[arg(long, value_name = "K|F", value_parser = parse_keep)]
    pub whitening: Option<KeepComponents>,
    /// Where to write the state map (JSON; apply it with `pp transform`).
    #[arg(long, value_name = "MAP.json")]
    pub out: PathBuf,
}

/// Flags of `pp transform`.
#[derive(Debug, Args)]
pub struct TransformArgs {
    /// A state map written by `pp fit`.
    #[arg(long, value_name = "MAP.json")]
    pub map: PathBuf,
    /// States to map, n x D.
    #[arg(long, value_name = "FILE")]
    pub states: PathBuf,
    /// Where to write the mapped states, n x d (.csv or .npy).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// What `pp objective` prints.
#[derive(Debug, Serialize)]
struct ObjectiveOutput {
    /// `f(A)`.
    value: f64,
    /// `df/dA`, d rows of k.
    gradient: Vec<Vec<f64>>,
    /// Mean wall-clock seconds of one evaluation over `--repeat`.
    seconds_per_evaluation: f64,
    /// Partitions the truncated and the fast kernel evaluated (the rest: exact).
    truncated_partitions: usize,
    fast_partitions: usize,
    /// Ordered pairs summed (the fast kernel's only where it computed rows exactly).
    pairs: usize,
}

fn shown(path: &Path) -> String {
    path.display().to_string()
}

/// Names the input that a library error is about, so the message says which file or flag to fix.
fn core_error(e: CoreError, data: &DataArgs, matrix: Option<&Path>) -> CliError {
    let context = match &e {
        CoreError::PartitionTooSmall { .. } => shown(&data.actions),
        CoreError::InvalidMass(_) => "--mass".to_string(),
        CoreError::InvalidTolerance(_) => "--tolerance".to_string(),
        CoreError::InvalidBudget(_) => "--max-evals".to_string(),
        CoreError::ConstantRewards { .. } => "--rewards".to_string(),
        CoreError::InvalidParameter { name: "reward_weight", .. } => "--reward-weight".to_string(),
        CoreError::InvalidParameter { name: "method", .. } => "--method".to_string(),
        CoreError::InvalidParameter { name: "search.samples", .. } => "--search-samples".to_string(),
        CoreError::InvalidParameter { name: "search.evals", .. } => "--search-evals".to_string(),
        CoreError::InvalidParameter { name: "search.keep", .. } => "--search-keep".to_string(),
        CoreError::InvalidParameter { name: "action_echo", .. } | CoreError::ActionEchoTooWide { .. } => {
            "--action-echo".to_string()
        }
        CoreError::InvalidComponents { .. } => "--n-components".to_string(),
        CoreError::MatrixShape { .. } | CoreError::DegenerateMatrix { .. } => {
            matrix.map_or_else(|| "--init".to_string(), shown)
        }
        CoreError::Linalg(LinalgError::NoVariance { .. } | LinalgError::RankTooLow { .. }) => shown(&data.states),
        CoreError::Linalg(LinalgError::DependentRows { .. }) => "--gram-schmidt".to_string(),
        _ => format!("{}, {}, {}", shown(&data.states), shown(&data.next_states), shown(&data.actions)),
    };
    CliError::Core { context, source: e }
}

/// The three data files of [`DataArgs`] (without the objective's settings).
struct DataFiles<'a> {
    states: &'a Path,
    next_states: &'a Path,
    actions: &'a Path,
}

fn read_transitions(data: &DataArgs) -> Result<Transitions> {
    read_files(&DataFiles { states: &data.states, next_states: &data.next_states, actions: &data.actions })
}

/// Reads the three data files, checks that they fit together and builds the transitions
/// (rewards and terminal flags are not used by the objective: zeros and `false`).
fn read_files(data: &DataFiles<'_>) -> Result<Transitions> {
    let states = io::read_matrix(data.states)?;
    let next_states = io::read_matrix(data.next_states)?;
    let actions = io::read_actions(data.actions)?;
    let n = states.nrows();
    check_shapes(data, states.shape(), next_states.shape(), actions.len())?;
    let n_actions = actions.iter().max().map_or(0, |&a| a + 1);
    Transitions::new(states, actions, vec![0.0; n], next_states, vec![false; n], n_actions).map_err(|source| {
        CliError::Linalg {
            context: format!("{}, {}, {}", shown(data.states), shown(data.next_states), shown(data.actions)),
            source,
        }
    })
}

/// Checks that the states `(n, D)`, the next states and the `n_actions` action ids fit
/// together, naming the file that does not.
fn check_shapes(data: &DataFiles<'_>, states: (usize, usize), next: (usize, usize), n_actions: usize) -> Result<()> {
    let (n, dim) = states;
    let mismatch = |path: &Path, what: &str, found: usize, expected: usize, why: &str| CliError::Shape {
        path: shown(path),
        message: format!("has {found} {what} but {} has {expected}; {why}", shown(data.states)),
    };
    let per_sample = "every sample needs a state, an action and a next state";
    if next.0 != n {
        return Err(mismatch(data.next_states, "rows", next.0, n, per_sample));
    }
    if next.1 != dim {
        return Err(mismatch(data.next_states, "columns", next.1, dim, "states and next states need the same width"));
    }
    if n_actions != n {
        return Err(mismatch(data.actions, "rows", n_actions, n, per_sample));
    }
    Ok(())
}

/// One reward per sample from `path` (a 1-D array or a single column of `n` rows).
fn read_rewards(path: &Path, n: usize) -> Result<Vec<f64>> {
    let r = io::read_matrix(path)?;
    if r.ncols() != 1 {
        return Err(CliError::Shape {
            path: shown(path),
            message: format!("has {} columns; give one reward per sample (a 1-D array or a single column)", r.ncols()),
        });
    }
    if r.nrows() != n {
        return Err(CliError::Shape {
            path: shown(path),
            message: format!("has {} rows but the states have {n}; every sample needs a reward", r.nrows()),
        });
    }
    Ok((0..n).map(|i| r[(i, 0)]).collect())
}

/// `data` with the rewards read from `path` (one per sample).
fn with_rewards(data: Transitions, path: &Path) -> Result<Transitions> {
    let rewards = read_rewards(path, data.len())?;
    let context = |source| CliError::Linalg { context: shown(path), source };
    Transitions::new(
        data.states().to_owned(),
        data.actions().to_vec(),
        rewards,
        data.next_states().to_owned(),
        data.terminal().to_vec(),
        data.n_actions(),
    )
    .map_err(context)
}

/// The observations `pp transform` maps: memory-mapped frames, or a matrix in memory.
enum StatesFile {
    Frames(io::MappedFrames),
    InMemory(Mat<f64>),
}

/// What `pp fit` fits on: transitions in memory, or memory-mapped `uint8`/`float32` frames
/// with their actions and rewards.
enum FitInput {
    InMemory(Transitions),
    Frames { states: io::MappedFrames, next_states: io::MappedFrames, actions: Vec<usize>, rewards: Vec<f64> },
}

impl FitInput {
    /// Reads the data files (and `rewards`, one per sample): `.npy` frames of `uint8` or
    /// `float32` to be whitened are memory-mapped and read a block of rows at a time,
    /// everything else is read into memory as `float64`.
    fn read(data: &DataArgs, rewards: Option<&Path>) -> Result<Self> {
        let frames = match (io::map_frames(&data.states)?, io::map_frames(&data.next_states)?) {
            (Some(s), Some(s2)) if !data.no_whiten => Some((s, s2)),
            _ => None,
        };
        let Some((states, next_states)) = frames else {
            let t = read_transitions(data)?;
            return Ok(Self::InMemory(match rewards {
                Some(path) => with_rewards(t, path)?,
                None => t,
            }));
        };
        let files = DataFiles { states: &data.states, next_states: &data.next_states, actions: &data.actions };
        let actions = io::read_actions(&data.actions)?;
        let shape = |f: &io::MappedFrames| (f.n_rows(), f.n_cols());
        check_shapes(&files, shape(&states), shape(&next_states), actions.len())?;
        let n = states.n_rows();
        let rewards = rewards.map_or_else(|| Ok(vec![0.0; n]), |path| read_rewards(path, n))?;
        Ok(Self::Frames { states, next_states, actions, rewards })
    }

    /// The states' width `D`.
    fn n_features(&self) -> usize {
        match self {
            Self::InMemory(t) => t.n_features(),
            Self::Frames { states, .. } => states.n_cols(),
        }
    }

    fn fit(&self, params: &FitParams, observer: &mut dyn FnMut(&FitProgress) -> Control) -> pp_core::Result<StateMap> {
        match self {
            Self::InMemory(t) => pp_core::fit_view(t.view(), params, observer),
            Self::Frames { states, next_states, actions, rewards } => {
                pp_core::fit_rows(&*states.source(), &*next_states.source(), actions, rewards, params, observer)
            }
        }
    }
}

/// A note for shape errors when whitening kept only `k` of the `dim` state directions.
fn whitening_note(k: usize, dim: usize) -> String {
    if k < dim {
        format!(
            "; whitening kept only {k} of the D = {dim} state directions (it dropped {} with no variance), \
             so A needs {k} columns (or pass --no-whiten to work on the raw states)",
            dim - k
        )
    } else {
        String::new()
    }
}

/// `pp objective`: evaluates the objective and its gradient at `--matrix` and returns the
/// JSON line to print: `{"value": f, "gradient": [[..], ..], "seconds_per_evaluation": t}`.
pub fn objective(args: &ObjectiveArgs) -> Result<String> {
    if args.repeat == 0 {
        return Err(CliError::Flag { flag: "--repeat", message: "must be at least 1, got 0".to_string() });
    }
    let data = &args.data;
    let raw = read_transitions(data)?;
    let a = io::read_matrix(&args.matrix)?;
    let dim = raw.n_features();
    let transitions = if data.no_whiten {
        raw
    } else {
        let context = |source| CliError::Linalg { context: shown(&data.states), source };
        let w = Whitening::fit(raw.states(), KeepComponents::All).map_err(context)?;
        raw.try_map_states(|m| w.apply(m)).map_err(context)?
    };
    let k = transitions.n_features();
    if a.ncols() != k || a.nrows() == 0 || a.nrows() > k {
        return Err(CliError::Shape {
            path: shown(&args.matrix),
            message: format!(
                "A is {} x {}, expected d x {k} with 1 <= d <= {k}{}",
                a.nrows(),
                a.ncols(),
                whitening_note(k, dim)
            ),
        });
    }
    let objective =
        PpObjective::new(&transitions, &data.objective()).map_err(|e| core_error(e, data, Some(&args.matrix)))?;
    let run = || -> Result<(pp_core::Evaluation, f64)> {
        let start = Instant::now();
        let e = objective.evaluate(a.as_ref()).map_err(|e| core_error(e, data, Some(&args.matrix)))?;
        Ok((e, start.elapsed().as_secs_f64()))
    };
    let (mut e, mut seconds) = run()?;
    for _ in 1..args.repeat {
        let (again, t) = run()?;
        e = again;
        seconds += t;
    }
    let g = &e.gradient;
    let out = ObjectiveOutput {
        value: e.value,
        gradient: (0..g.nrows()).map(|i| (0..g.ncols()).map(|j| g[(i, j)]).collect()).collect(),
        seconds_per_evaluation: seconds / args.repeat as f64,
        truncated_partitions: e.truncated_partitions,
        fast_partitions: e.fast_partitions,
        pairs: e.pairs,
    };
    serde_json::to_string(&out)
        .map_err(|e| CliError::Output { what: "result", message: format!("cannot encode the result as JSON: {e}") })
}

/// Parses `--init` (and `--seed`).
fn parse_init(args: &FitArgs) -> Result<Init> {
    let init = match args.init.as_str() {
        "identity" => Init::Identity,
        "linear" => Init::Linear,
        "random" => return Ok(Init::Random { seed: args.seed.unwrap_or(0) }),
        path => Init::Given(io::read_matrix(Path::new(path))?),
    };
    if args.seed.is_some() && args.restarts == 0 {
        return Err(CliError::Flag {
            flag: "--seed",
            message: "only applies to --init random or --restarts".to_string(),
        });
    }
    Ok(init)
}

fn progress_bar(max_evals: usize) -> ProgressBar {
    let bar = ProgressBar::new(max_evals as u64);
    let style = ProgressStyle::with_template("{spinner} [{elapsed}] {bar:30} {pos}/{len} evaluations, f = {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}

/// The one rows setting of `--orthonormal` and `--gram-schmidt`.
fn rows(args: &FitArgs) -> Result<Rows> {
    match (args.orthonormal, args.gram_schmidt) {
        (Some(true), true) => Err(CliError::Flag {
            flag: "--gram-schmidt",
            message: "choose one of --orthonormal (orthonormal rows during the fit) and --gram-schmidt \
                      (orthonormalised after an unconstrained fit)"
                .to_string(),
        }),
        (_, true) => Ok(Rows::GramSchmidt),
        (Some(false), false) => Ok(Rows::Free),
        (Some(true), false) => Ok(Rows::Orthonormal),
        (None, false) => Ok(FitParams::DEFAULT_ROWS),
    }
}

/// `--whitening-solver auto|exact|randomized[:SEED]`.
fn parse_solver(text: &str) -> std::result::Result<PcaSolver, String> {
    match text.split_once(':') {
        None if text == "auto" => Ok(PcaSolver::Auto),
        None if text == "exact" => Ok(PcaSolver::Exact),
        None if text == "randomized" => Ok(PcaSolver::randomized(0)),
        Some(("randomized", seed)) => seed
            .parse()
            .map(PcaSolver::randomized)
            .map_err(|_| format!("the seed of randomized:SEED must be a non-negative integer, got '{seed}'")),
        _ => Err(format!("use auto, exact, randomized or randomized:SEED; got '{text}'")),
    }
}

/// `--whitening K|F`: an integer count of components or a decimal variance fraction.
fn parse_keep(s: &str) -> std::result::Result<KeepComponents, String> {
    if let Ok(k) = s.parse::<usize>() {
        return if k >= 1 { Ok(KeepComponents::Count(k)) } else { Err("keep at least 1 component".to_string()) };
    }
    match s.parse::<f64>() {
        Ok(f) if f > 0.0 && f <= 1.0 => Ok(KeepComponents::VarianceFraction(f)),
        Ok(f) => Err(format!("a variance fraction must be in (0, 1], got {f}")),
        Err(_) => Err(format!(
            "expected a number of components (an integer such as 30) or a variance fraction (such as 0.99), got {s:?}"
        )),
    }
}

/// Shares of the variance between the actions' means, for the summary: `0.9973, 0.9951`.
fn shares(values: &[f64]) -> String {
    values.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(", ")
}

/// The search setting of `--search` and the `--search-*` flags: `None` leaves it to the
/// library, which resolves it by the rows ([`FitParams::check`]: the judged search with
/// orthonormal rows, none with other rows); `Some(None)` turns it off.
fn search(args: &FitArgs, rows: Rows) -> Result<Option<Option<Search>>> {
    let given = [
        ("--search-candidates", args.search_candidates.is_some()),
        ("--search-samples", args.search_samples.is_some()),
        ("--search-evals", args.search_evals.is_some()),
        ("--search-keep", args.search_keep.is_some()),
        ("--search-seed", args.search_seed.is_some()),
        ("--search-paper-first", args.search_paper_first.is_some()),
    ];
    let flag = given.iter().find(|(_, set)| *set).map(|&(flag, _)| flag);
    let by_default = || FitParams::new(1).rows(rows).check().is_ok_and(|v| v.search().is_some());
    match (args.search, flag) {
        (Some(false), Some(flag)) => Err(CliError::Flag { flag, message: "only applies with --search".to_string() }),
        (Some(false), None) => Ok(Some(None)),
        (None, None) => Ok(None),
        (None, Some(flag)) if !by_default() => Err(CliError::Flag {
            flag,
            message: "only applies with --search (the default search needs orthonormal rows; add --search)".to_string(),
        }),
        _ => {
            let s = Search::default();
            let s = args.search_paper_first.map_or(s, |p| s.judge(p.then(Judge::default)));
            let s = args.search_samples.map_or(s, |n| s.samples(n));
            let s = args.search_evals.map_or(s, |n| s.evals(n));
            let s = args.search_keep.map_or(s, |n| s.keep(n));
            let s = args.search_seed.map_or(s, |n| s.seed(n));
            Ok(Some(Some(args.search_candidates.map_or(s, |n| s.candidates(n)))))
        }
    }
}

/// `pp fit`: fits a state map, writes it to `--out` and prints a summary on stderr.
pub fn fit(args: &FitArgs) -> Result<()> {
    let data = &args.data;
    // Fail on a bad --init before reading the data.
    let init = parse_init(args)?;
    let init_path = match &init {
        Init::Given(_) => Some(Path::new(&args.init)),
        _ => None,
    };
    let input = FitInput::read(data, args.rewards.as_deref())?;
    let dim = input.n_features();
    let reward_weight =
        if args.rewards.is_some() { args.reward_weight.unwrap_or(ObjectiveParams::DEFAULT_REWARD_WEIGHT) } else { 0.0 };
    let rows = rows(args)?;
    let params = FitParams::new(args.n_components)
        .objective(data.objective())
        .reward_weight(reward_weight)
        .max_evals(args.max_evals)
        .restarts(args.restarts)
        .seed(args.seed.unwrap_or(0))
        .init(init)
        .rows(rows)
        .action_echo(args.action_echo)
        .whitening(if data.no_whiten { None } else { args.whitening.or(FitParams::DEFAULT_WHITENING) })
        .whitening_solver(args.whitening_solver);
    let params = match search(args, rows)? {
        Some(search) => params.search(search),
        None => params,
    };
    let bar = progress_bar(args.max_evals);
    let mut show = |p: &FitProgress| {
        bar.set_length(p.max_evals as u64);
        bar.set_position(p.evaluations.min(p.max_evals) as u64);
        bar.set_message(format!("{:.6}", p.value));
        Control::Continue
    };
    let result = input.fit(&params, &mut show);
    if let (Ok(_), FitInput::Frames { states, .. }) = (&result, &input) {
        eprintln!(
            "read {} x {} {} frames in place (memory-mapped), whitened a block of rows at a time",
            states.n_rows(),
            states.n_cols(),
            states.dtype()
        );
    }
    bar.finish_and_clear();
    let map = result.map_err(|e| {
        let note = match &e {
            CoreError::InvalidComponents { n_features: k, .. } | CoreError::MatrixShape { cols: k, .. } => {
                whitening_note(*k, dim)
            }
            _ => String::new(),
        };
        match core_error(e, data, init_path) {
            CliError::Core { context, source } if !note.is_empty() => {
                CliError::Shape { path: context, message: format!("{source}{note}") }
            }
            other => other,
        }
    })?;
    io::write_text(&args.out, &map.to_json())?;
    if let Some(t) = map.trace() {
        eprintln!(
            "fit: d = {} of D = {dim}, {} evaluations (budget {}), objective {:.6} -> {:.6} in {:.3} s; stopped: {}",
            map.n_components(),
            t.evaluations,
            args.max_evals,
            t.initial_value,
            t.final_value,
            t.seconds,
            t.stop
        );
        eprintln!(
            "kernel at the last evaluation: truncated in {} partition(s), fast in {}, {} ordered pairs summed",
            t.truncated_partitions, t.fast_partitions, t.pairs
        );
        if let Some(s) = &t.search {
            let best = s.screened.iter().map(|c| c.value).fold(f64::INFINITY, f64::min);
            eprintln!(
                "search: {} starts screened on {} samples in {:.3} s (lowest screened objective {best:.6})",
                s.screened.len(),
                s.samples,
                s.seconds
            );
            if let Some(v) = s.paper {
                eprintln!("paper's fit first: {v}");
            }
            if let (Some(e), Some(v)) = (&s.echo, s.without_echo.as_ref().and_then(|w| w.paper)) {
                eprintln!(
                    "judged again without the {} direction(s) the action alone sets (shares {}): {v}",
                    e.dropped.len(),
                    shares(&e.dropped)
                );
            }
        }
        if let Some(e) = &t.action_echo {
            eprintln!(
                "action echo: {} direction(s) left out as set by the action alone (shares {}; largest kept {:.4})",
                e.dropped.len(),
                shares(&e.dropped),
                e.largest_kept
            );
        }
        if t.starts.len() > 1 {
            let values: Vec<String> = t.starts.iter().map(|s| format!("{:.6}", s.final_value)).collect();
            eprintln!(
                "restarts: kept start {} of {} (final objective per start: {})",
                t.best_start + 1,
                t.starts.len(),
                values.join(", ")
            );
        }
        if let Some(w) = t.width {
            eprintln!("orthonormal fit: A = w Q with width w = {w:.6}");
        }
        if let Some(e) = t.reward_error {
            eprintln!(
                "reward term: weight {reward_weight}, normalised reward error {e:.6} (1: the neighbours say nothing about the reward, 0: they predict it)"
            );
        }
        if t.whitening_dropped > 0 {
            eprintln!("note: whitening dropped {} state direction(s) with no variance", t.whitening_dropped);
        }
    }
    eprintln!("wrote {}", shown(&args.out));
    Ok(())
}

/// `pp baseline`: computes a closed-form projection, writes its state map to `--out` and
/// prints a summary on stderr.
pub fn baseline(args: &BaselineArgs) -> Result<()> {
    let files = DataFiles { states: &args.states, next_states: &args.next_states, actions: &args.actions };
    let transitions = read_files(&files)?;
    let dim = transitions.n_features();
    let whitening = args.whitening.unwrap_or(KeepComponents::All);
    if args.whitening.is_some() && args.method == BaselineMethod::Pca {
        return Err(CliError::Flag {
            flag: "--whitening",
            message: "applies to tica and linear (pca keeps the d leading components)".to_string(),
        });
    }
    let map = match args.method {
        BaselineMethod::Pca => StateMap::principal_components(&transitions, args.n_components),
        BaselineMethod::Tica => StateMap::tica_with(&transitions, args.n_components, whitening),
        BaselineMethod::Linear => StateMap::linear_predictive_with(&transitions, args.n_components, whitening),
    }
    .map_err(|e| {
        let context = match &e {
            CoreError::InvalidComponents { n_features: k, .. } => {
                return CliError::Shape {
                    path: "--n-components".to_string(),
                    message: format!("{e}{}", whitening_note(*k, dim)),
                };
            }
            CoreError::SingularRegression { .. } => shown(&args.actions),
            CoreError::Linalg(LinalgError::Singular { .. }) => shown(&args.next_states),
            CoreError::Linalg(LinalgError::NoVariance { .. } | LinalgError::RankTooLow { .. }) => shown(&args.states),
            _ => format!("{}, {}, {}", shown(&args.states), shown(&args.next_states), shown(&args.actions)),
        };
        CliError::Core { context, source: e }
    })?;
    io::write_text(&args.out, &map.to_json())?;
    eprintln!("baseline {:?}: d = {} of D = {dim}, closed form (no minimisation)", args.method, map.n_components());
    let dropped = map.whitening().map_or(0, |w| w.pca().dropped());
    if dropped > 0 {
        eprintln!("note: whitening dropped {dropped} state direction(s) with no variance");
    }
    eprintln!("wrote {}", shown(&args.out));
    Ok(())
}

/// `pp transform`: maps `--states` through a fitted state map and writes the result.
pub fn transform(args: &TransformArgs) -> Result<()> {
    Format::of(&args.out)?;
    let map = StateMap::from_json(&io::read_text(&args.map)?)
        .map_err(|source| CliError::Core { context: shown(&args.map), source })?;
    // uint8 / float32 frames are memory-mapped and read a block of rows at a time.
    let states = match io::map_frames(&args.states)? {
        Some(frames) => StatesFile::Frames(frames),
        None => StatesFile::InMemory(io::read_matrix(&args.states)?),
    };
    let width = match &states {
        StatesFile::Frames(f) => f.n_cols(),
        StatesFile::InMemory(m) => m.ncols(),
    };
    if width != map.n_features() {
        return Err(CliError::Shape {
            path: shown(&args.states),
            message: format!(
                "has {width} columns but the state map {} was fitted on states with D = {}",
                shown(&args.map),
                map.n_features()
            ),
        });
    }
    let z = match &states {
        StatesFile::Frames(f) => map.transform_rows(&*f.source()),
        StatesFile::InMemory(m) => map.transform(m.as_ref()),
    }
    .map_err(|source| CliError::Core { context: shown(&args.states), source })?;
    io::write_matrix(&args.out, z.as_ref())
}
