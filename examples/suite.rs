//! The suite: every state-learning method on every task of the repository's generators, over
//! many seeds, in one table. The tasks are the paper's noisy-mixed pendulum (paper §3.1),
//! three that isolate one effect each (`pp_envs::tasks`) and the pendulum with a distractor
//! (`pp_envs::Distractor`: an uncontrolled oscillator mixed in, which the plain objective
//! prefers; its true state is the pendulum's two coordinates), all behind the paper's noise
//! (six mixed dimensions of variance 10), and the camera robot (paper §3.2, the robot
//! example's protocol: 6000 frames of 1200 pixels whitened to 25 components); data come from
//! the uniformly random policy and seed `s` draws the mixing matrix and the episodes (the
//! robot: seed `s` is the robot example's `--seed s`). For each method and data set: the smallest
//! canonical correlation between the projected training states and their true state (1: the
//! projection holds all of the true state, linearly), the seconds, and for the PP fits the
//! singular values of `A` (a collapsed fit has some near zero), the evaluations and the final
//! objective. The robot's pose is no linear function of its frames, so its rows say instead how
//! much of the pose the 2-D projection keeps: the cross-validated 10-NN `R^2` of the distance
//! and the angle of the wall ahead (the robot example's structure check). The methods
//! (`--methods` picks some; on the robot each starts from the example's fit,
//! `camera::paper_params`, and the baselines whiten to its 25 components):
//!
//! * `pp`: the paper's fit (`FitParams::paper(d)`: whitening, `A = [I 0]`, free rows);
//! * `pp_search_orthonormal`: the orthonormal fit after the search over starts
//!   (`FitParams::paper(d).rows(Rows::Orthonormal).search(Search::default().judge(None))`);
//! * `pp_paper_first`: the library's default fit (`FitParams::new(d)`: orthonormal rows, the
//!   paper's fit first, kept unless a screened start beats it clearly,
//!   `Search::default().judge(Judge::default())`);
//! * `pp_paper_first_echo`: the same with the directions the action alone sets left out
//!   (`FitParams::action_echo(0.9)`);
//! * `pp_reward`, `pp_paper_first_reward`: `pp` and `pp_paper_first` with the reward term
//!   (`FitParams::reward_weight(ObjectiveParams::DEFAULT_REWARD_WEIGHT)`, with its reward-led start), on the
//!   tasks whose reward depends on the state (the pendulum and the distractor);
//! * `pp_linear_start`: the paper's fit from the linear predictive projection (`Init::Linear`);
//! * `pp_orthonormal`, `pp_orthonormal_linear_start`: the orthonormal fit from `[I 0]` and from
//!   the linear start;
//! * `linear`, `tica`, `pca`: the closed-form projections (`StateMap::linear_predictive`,
//!   `StateMap::tica`, `StateMap::principal_components`);
//! * `random`: a seeded random projection of the whitened states.
//!
//! ```text
//! cargo run --release --example suite -- --seeds 20 --control --out results/suite
//! cargo run --release --example suite -- --tasks pendulum --seeds 100 --pendulum-protocol-seed 7
//! ```
//!
//! `--control` adds LSPI on each projected space (a seeded random cover, Gaussian RBFs) and
//! its greedy policy's mean steps on the noisy task, on the pendulum and the distractor (the
//! pendulum example's protocol: radius 0.05, width 0.1, ridge 1e-2, at most 3000 steps) and CartPole
//! (docs/gymnasium.md's: radius and width 0.3, ridge 1e-6, at most 500 steps), and on the robot
//! LSPI with the example's 16-RBF grid and its greedy policy's mean reward over the example's
//! 80 trials of at most 50 steps (so `pp` on seeds 0-3 is the robot example's `pp` row).
//!
//! `--out DIR` writes `table.md`, `results.json` and `figure.svg` (the share of seeds that
//! recover the state, per method and task). The full control protocols (100 runs, confidence
//! intervals) are the pendulum and robot examples'; the Gymnasium tasks are in
//! `crates/pp-py/examples`. See docs/results.md.
use clap::Parser;
use pp::core::{ActionEchoTrace, FitParams, Init, Judge, ObjectiveParams, Rows, Search, StateMap, Verdict, fit};
use pp::envs::create::{SimCreate, collect_with_recovery, wall_ahead};
use pp::envs::tasks::{CartPole, ChaoticMap, VelocityCart};
use pp::envs::{
    DEFAULT_DISTRACTOR_AMPLITUDE, DEFAULT_DISTRACTOR_RATE, Distractor, Env, NoisyMixed, Pendulum, collect_episodes,
    evaluate_policy, uniform_random,
};
use pp::linalg::Transitions;
use pp::linalg::{KeepComponents, Mat, Whitening};
use pp::lspi::{LspiParams, RbfBasis, lspi, random_cover};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

mod common;

use common::camera;
use common::seeds::sub_seed;

type Error = Box<dyn std::error::Error + Send + Sync>;

#[derive(Parser)]
struct Args {
    /// Seeds per task (0, 1, ...).
    #[arg(long, default_value_t = 20)]
    seeds: usize,
    /// Tasks to run, comma-separated: pendulum, cartpole, velocity_cart, chaotic, distractor,
    /// robot.
    #[arg(long, value_delimiter = ',', default_value = "pendulum,cartpole,velocity_cart,chaotic,distractor,robot")]
    tasks: Vec<String>,
    /// Use the pendulum example's data for the pendulum task: run `r` takes that example's
    /// mixing and collection seeds for run `r` of its `--seed K`.
    #[arg(long, value_name = "K")]
    pendulum_protocol_seed: Option<u64>,
    /// Methods to run, comma-separated (default: all; see the module docs).
    #[arg(long, value_delimiter = ',')]
    methods: Option<Vec<String>>,
    /// Write `table.md`, `results.json` and `figure.svg` here.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The search methods' random starts (default: `Search::default()`'s).
    #[arg(long, value_name = "N")]
    search_candidates: Option<usize>,
    /// The search methods' screening subsample (default: `Search::default()`'s).
    #[arg(long, value_name = "N")]
    search_samples: Option<usize>,
    /// The search methods' evaluations per screened start (default: `Search::default()`'s).
    #[arg(long, value_name = "N")]
    search_evals: Option<usize>,
    /// Also LSPI on every projected space and its greedy policy's evaluation, on the tasks
    /// with a control protocol (the pendulum, CartPole and the distractor: mean steps
    /// balanced; the robot: mean reward per trial).
    #[arg(long)]
    control: bool,
    /// Evaluation episodes per policy (with --control).
    #[arg(long, value_name = "N", default_value_t = 20)]
    control_episodes: usize,
}

impl Args {
    /// The search of the search methods, `Search::default()` without a judge, with the flags
    /// given.
    fn search(&self) -> Search {
        let mut s = Search::default().judge(None);
        if let Some(n) = self.search_candidates {
            s = s.candidates(n);
        }
        if let Some(n) = self.search_samples {
            s = s.samples(n);
        }
        if let Some(n) = self.search_evals {
            s = s.evals(n);
        }
        s
    }
}

/// A task: how to collect its data (noisy-mixed observations and the true states of the
/// same episodes, or the camera's frames and the robot's poses) and the projected width.
struct Task {
    name: &'static str,
    n_components: usize,
    what: &'static str,
    /// The camera robot (`camera::paper_params`: whitened to 25 components, Gram-Schmidt rows
    /// after the paper's fit; the pose is no linear function of the frames, so the table
    /// reports how much of it the projection keeps instead of canonical correlations).
    camera: bool,
    /// The LSPI protocol of `--control`, where the task has one.
    control: Option<Control>,
    /// Whether its reward depends on the state (the reward term's methods run only there).
    reward: bool,
    /// How many leading coordinates of the replayed states are the true state (`None`: all).
    state_width: Option<usize>,
}

/// LSPI in a projected space (unit box): a seeded random cover of the training states with
/// `radius`, Gaussian RBFs of width `sigma` per action, discount `gamma`, the LSTDQ `ridge`;
/// its greedy policy evaluated for at most `cap` steps per episode.
#[derive(Debug, Clone, Copy)]
struct Control {
    radius: f64,
    sigma: f64,
    gamma: f64,
    ridge: f64,
    cap: usize,
}

/// The pendulum example's protocol (docs/reproducing.md), for the pendulum and the distractor.
const PENDULUM_CONTROL: Control = Control { radius: 0.05, sigma: 0.1, gamma: 0.95, ridge: 1e-2, cap: 3000 };

const TASKS: [Task; 6] = [
    Task {
        name: "pendulum",
        n_components: 2,
        what: "the paper's noisy pendulum, 500 trials of at most 100 steps",
        control: Some(PENDULUM_CONTROL),
        reward: true,
        state_width: None,
        camera: false,
    },
    Task {
        name: "cartpole",
        n_components: 4,
        what: "CartPole-v1, 300 episodes (random policy)",
        // docs/gymnasium.md's settings for CartPole.
        control: Some(Control { radius: 0.3, sigma: 0.3, gamma: 0.95, ridge: 1e-6, cap: 500 }),
        reward: false,
        state_width: None,
        camera: false,
    },
    Task {
        name: "velocity_cart",
        n_components: 2,
        what: "velocity set by the action, 100 episodes of at most 50 steps",
        control: None,
        reward: false,
        state_width: None,
        camera: false,
    },
    Task {
        name: "chaotic",
        n_components: 2,
        what: "x' = 1 - 2x^2 beside an action-steered y, 50 episodes of 100 steps",
        control: None,
        reward: false,
        state_width: None,
        camera: false,
    },
    Task {
        name: "distractor",
        n_components: 2,
        what: "the paper's noisy pendulum with an oscillator mixed in, 500 trials of at most 100 steps; the state: \
               the pendulum's (theta, theta')",
        control: Some(PENDULUM_CONTROL),
        reward: true,
        state_width: Some(2),
        camera: false,
    },
    Task {
        name: "robot",
        n_components: 2,
        what: "the simulated Create's camera (paper §3.2), 6000 random-policy steps turning about after each collision; \
               the state: the pose, scored by 10-NN R^2 of the wall's distance and angle ahead",
        // The robot example's protocol (`camera`): the 16-RBF grid, 80 trials of 50 steps.
        control: None,
        reward: false,
        state_width: None,
        camera: true,
    },
];

/// `--control` for one map: LSPI on the projected training data, and the mean steps of its
/// greedy policy on the noisy task (the data set's mixing; the evaluation seed is the data
/// set's, the same for every method).
fn control(
    task: &Task,
    c: Control,
    map: &StateMap,
    data: &Transitions,
    seed: usize,
    args: &Args,
) -> Result<f64, Error> {
    let projected = map.transform_transitions(data)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(sub_seed(7, seed, 11));
    let centres = random_cover(projected.states(), c.radius, &mut rng)?;
    let basis = RbfBasis::new(centres, c.sigma, data.n_actions())?;
    let result = lspi(&projected, basis, &LspiParams::new(c.gamma).ridge(c.ridge))?;
    let affine = map.affine();
    let (mut z, mut psi) = (vec![0.0; map.n_components()], Vec::new());
    let mut act = |obs: &[f64], _: &mut _| {
        affine.apply(obs, &mut z).expect("the map takes the task's observations");
        result.policy.act_with(&z, &mut psi).expect("the basis takes the projected state")
    };
    let (mixing, _) = data_seeds(task, seed, args);
    let (episodes, eval_seed) = (args.control_episodes, sub_seed(7, seed, 12));
    let stats = match task.name {
        "pendulum" => {
            evaluate_policy(&mut NoisyMixed::task(Pendulum::new(), mixing), episodes, c.cap, eval_seed, &mut act)?
        }
        "cartpole" => {
            evaluate_policy(&mut NoisyMixed::task(CartPole::new(), mixing), episodes, c.cap, eval_seed, &mut act)?
        }
        "distractor" => evaluate_policy(
            &mut NoisyMixed::task(distracted_pendulum()?, mixing),
            episodes,
            c.cap,
            eval_seed,
            &mut act,
        )?,
        other => return Err(format!("no control protocol for {other:?}").into()),
    };
    Ok(stats.mean_steps())
}

/// `--control` on the camera robot: LSPI on the projected training data with the robot
/// example's basis and discount, and its greedy policy's mean reward over the example's 80
/// trials of at most 50 steps (data set `seed` is the example's `--seed`).
fn robot_control(map: &StateMap, data: &Transitions, seed: usize) -> Result<f64, Error> {
    let projected = map.transform_transitions(data)?;
    let result = lspi(&projected, camera::basis()?, &LspiParams::new(camera::GAMMA))?;
    let affine = map.affine();
    let mut z = vec![0.0; map.n_components()];
    let trials = camera::run_trials(
        &mut SimCreate::new(),
        camera::TRIALS,
        camera::MAX_STEPS,
        seed as u64,
        || {},
        |obs, _, _, _| {
            affine.apply(obs, &mut z).expect("the map takes the camera's frames");
            result.policy.act(&z).expect("the basis takes the projected state")
        },
    )?;
    Ok(common::stats::mean(trials.iter().map(|t| t.reward)))
}

/// Collects `episodes` of at most `steps` from `inner` behind the noise, and the same episodes
/// on `inner` alone (the noisy mix hands its reset seed to the inner environment and the
/// random policy ignores observations, so the hidden trajectories agree; checked).
fn collect<E: Env + Clone>(
    inner: E,
    mixing: u64,
    collect_seed: u64,
    episodes: usize,
    steps: usize,
) -> Result<(Transitions, Transitions), Error> {
    let n_actions = inner.n_actions();
    let mut noisy = NoisyMixed::task(inner.clone(), mixing);
    let data = collect_episodes(&mut noisy, episodes, steps, collect_seed, uniform_random(n_actions)?)?;
    let mut plain = inner;
    let truth = collect_episodes(&mut plain, episodes, steps, collect_seed, uniform_random(n_actions)?)?;
    if data.actions() != truth.actions() || data.terminal() != truth.terminal() {
        return Err("the replay on the plain environment does not match the noisy episodes".into());
    }
    Ok((data, truth))
}

/// The mixing matrix's seed and the collection's seed of data set `seed`.
fn data_seeds(task: &Task, seed: usize, args: &Args) -> (u64, u64) {
    match (task.name, args.pendulum_protocol_seed) {
        ("pendulum", Some(k)) => (sub_seed(k, seed, 1), sub_seed(k, seed, 2)),
        _ => (seed as u64, 1000 + seed as u64),
    }
}

/// What a task's projections are scored against.
enum Truth {
    /// The true states of the same episodes (canonical correlations).
    States(Transitions),
    /// The distance and the angle of the wall ahead of the robot at each sample (the camera).
    Wall { distance: Vec<f64>, angle: Vec<f64> },
}

fn task_data(task: &Task, seed: usize, args: &Args) -> Result<(Transitions, Truth), Error> {
    let (mixing, collect_seed) = data_seeds(task, seed, args);
    let states = |(data, truth)| Ok((data, Truth::States(truth)));
    match task.name {
        "pendulum" => states(collect(Pendulum::new(), mixing, collect_seed, 500, 100)?),
        "cartpole" => states(collect(CartPole::new(), mixing, collect_seed, 300, 500)?),
        "velocity_cart" => states(collect(VelocityCart::new(), mixing, collect_seed, 100, 50)?),
        "chaotic" => states(collect(ChaoticMap::new(), mixing, collect_seed, 50, 100)?),
        // Its truth holds the pendulum, then the oscillator (`Task::state_width`).
        "distractor" => states(collect(distracted_pendulum()?, mixing, collect_seed, 500, 100)?),
        // Seed `s` is the robot example's `--seed s` (its data, and its trials under --control).
        "robot" => {
            let mut robot = SimCreate::new();
            let size = robot.size();
            let recorded = collect_with_recovery(&mut robot, camera::STEPS, seed as u64, uniform_random(3)?, |r| {
                r.pose().expect("a simulated robot has a pose after its reset")
            })?;
            let walls: Vec<_> = recorded.states.iter().map(|&pose| wall_ahead(pose, size)).collect();
            let truth = Truth::Wall {
                distance: walls.iter().map(|w| w.distance).collect(),
                angle: walls.iter().map(|w| w.angle).collect(),
            };
            Ok((recorded.transitions, truth))
        }
        other => Err(format!("unknown task {other:?}").into()),
    }
}

/// The pendulum with the default distractor (`Distractor::noisy_pendulum` without the mix).
fn distracted_pendulum() -> Result<Distractor<Pendulum>, Error> {
    Ok(Distractor::new(Pendulum::new(), DEFAULT_DISTRACTOR_AMPLITUDE, DEFAULT_DISTRACTOR_RATE)?)
}

/// One method on one data set.
#[derive(Debug, Clone, Serialize)]
struct Record {
    task: &'static str,
    seed: usize,
    method: &'static str,
    samples: usize,
    /// Canonical correlations with the true state, largest first.
    canonical_correlations: Vec<f64>,
    /// Singular values of `A` (whitened coordinates), largest first.
    singular_values: Vec<f64>,
    evaluations: usize,
    final_value: f64,
    seconds: f64,
    /// `pp_paper_first`: how the search judged the paper's fit.
    paper_verdict: Option<Verdict>,
    /// `pp_paper_first`: the second verdict, without the action's echo, where one was given.
    paper_without_echo: Option<Verdict>,
    /// `pp_paper_first_echo`: the shares of the directions left out and of the largest kept.
    action_echo: Option<ActionEchoTrace>,
    /// `--control`: the mean steps of LSPI's greedy policy on the projected space.
    control_steps: Option<f64>,
    /// The camera robot: cross-validated 10-NN `R^2` of the wall's distance and angle ahead
    /// from the 2-D projection (5 contiguous folds), as the robot example's structure check.
    wall_r2: Option<[f64; 2]>,
    /// The camera robot, `--control`: the mean reward per trial of LSPI's greedy policy.
    control_reward: Option<f64>,
}

impl Record {
    fn smallest(&self) -> f64 {
        self.canonical_correlations.iter().copied().fold(1.0, f64::min)
    }
}

/// The methods, in the table's order.
const METHODS: [&str; 13] = [
    "pp",
    "pp_search_orthonormal",
    "pp_paper_first",
    "pp_paper_first_echo",
    "pp_reward",
    "pp_paper_first_reward",
    "pp_linear_start",
    "pp_orthonormal",
    "pp_orthonormal_linear_start",
    "linear",
    "tica",
    "pca",
    "random",
];

/// The paper's fit on `task` (its whitening and rows; the other PP methods start from it).
fn paper_params(task: &Task) -> FitParams {
    if task.camera { camera::paper_params() } else { FitParams::paper(task.n_components) }
}

/// The components the whitening of the closed-form baselines and `random` keeps: the
/// fit's.
fn whitening_of(task: &Task) -> KeepComponents {
    if task.camera { KeepComponents::Count(camera::COMPONENTS) } else { KeepComponents::All }
}

fn state_map(method: &str, data: &Transitions, task: &Task, seed: usize, search: Search) -> Result<StateMap, Error> {
    let (d, paper) = (task.n_components, paper_params(task));
    let orthonormal = paper.clone().rows(Rows::Orthonormal);
    Ok(match method {
        "pp" => fit(data, &paper)?,
        "pp_search_orthonormal" => fit(data, &orthonormal.search(search))?,
        "pp_paper_first" => fit(data, &orthonormal.search(search.judge(Judge::default())))?,
        "pp_paper_first_echo" => fit(data, &orthonormal.search(search.judge(Judge::default())).action_echo(0.9))?,
        "pp_reward" => fit(data, &paper.reward_weight(ObjectiveParams::DEFAULT_REWARD_WEIGHT))?,
        "pp_paper_first_reward" => fit(
            data,
            &orthonormal.search(search.judge(Judge::default())).reward_weight(ObjectiveParams::DEFAULT_REWARD_WEIGHT),
        )?,
        "pp_linear_start" => fit(data, &paper.init(Init::Linear))?,
        "pp_orthonormal" => fit(data, &orthonormal)?,
        "pp_orthonormal_linear_start" => fit(data, &orthonormal.init(Init::Linear))?,
        "linear" => StateMap::linear_predictive_with(data, d, whitening_of(task))?,
        "tica" => StateMap::tica_with(data, d, whitening_of(task))?,
        "pca" => StateMap::principal_components(data, d)?,
        "random" => {
            // Uniform entries on the whitened coordinates, seeded by the data set's seed.
            let whitening = Whitening::fit(data.states(), whitening_of(task))?;
            let k = whitening.n_components();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(sub_seed(7, seed, 3));
            let a = Mat::from_fn(d, k, |_, _| rng.random_range(-1.0..=1.0));
            StateMap::from_projection(Some(whitening), a, data.states())?
        }
        other => return Err(format!("unknown method {other:?}").into()),
    })
}

fn run_one(task: &Task, seed: usize, args: &Args) -> Result<Vec<Record>, Error> {
    let (data, truth) = task_data(task, seed, args)?;
    let mut out = Vec::new();
    for method in METHODS {
        if args.methods.as_ref().is_some_and(|m| !m.iter().any(|x| x == method))
            || (method.ends_with("_reward") && !task.reward)
        {
            continue;
        }
        let started = Instant::now();
        let map = state_map(method, &data, task, seed, args.search())?;
        let seconds = started.elapsed().as_secs_f64();
        let control_steps = match task.control {
            Some(c) if args.control => Some(control(task, c, &map, &data, seed, args)?),
            _ => None,
        };
        let control_reward = if task.camera && args.control { Some(robot_control(&map, &data, seed)?) } else { None };
        let z = map.transform(data.states())?;
        let (canonical_correlations, wall_r2) = match &truth {
            Truth::States(truth) => {
                let state = truth.states().subcols(0, task.state_width.unwrap_or(truth.n_features()));
                (common::stats::canonical_correlations(z.as_ref(), state), None)
            }
            Truth::Wall { distance, angle } => {
                let points: Vec<[f64; 2]> = (0..z.nrows()).map(|i| [z[(i, 0)], z[(i, 1)]]).collect();
                (Vec::new(), Some([distance, angle].map(|y| camera::knn_r2(&points, y, 10, 5))))
            }
        };
        let singular_values = map.projection().singular_values().map_err(|e| format!("SVD of A: {e:?}"))?;
        let search = map.trace().and_then(|t| t.search.as_ref());
        out.push(Record {
            task: task.name,
            seed,
            method,
            samples: data.len(),
            canonical_correlations,
            singular_values,
            evaluations: map.trace().map_or(0, |t| t.evaluations),
            final_value: map.trace().map_or(f64::NAN, |t| t.final_value),
            seconds,
            paper_verdict: search.and_then(|s| s.paper),
            paper_without_echo: search.and_then(|s| s.without_echo.as_ref()).and_then(|s| s.paper),
            action_echo: map.trace().and_then(|t| t.action_echo.clone()),
            control_steps,
            wall_r2,
            control_reward,
        });
    }
    Ok(out)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

fn table(records: &[Record], tasks: &[&Task], seeds: usize) -> String {
    let mut s = String::new();
    let states: Vec<&Task> = tasks.iter().copied().filter(|t| !t.camera).collect();
    if !states.is_empty() {
        state_table(&mut s, records, &states, seeds);
    }
    for task in tasks.iter().filter(|t| t.camera) {
        camera_table(&mut s, records, task, seeds);
    }
    s
}

/// The rows of the tasks with a linear truth: canonical correlations, and the PP fits'
/// collapse.
fn state_table(s: &mut String, records: &[Record], tasks: &[&Task], seeds: usize) {
    let with_control = records.iter().any(|r| r.control_steps.is_some());
    let _ = writeln!(s, "Smallest canonical correlation with the true state, {seeds} seeds per task:\n");
    let _ = writeln!(
        s,
        "| task | d | n (median) | method | median | min | >= 0.99 | evaluations (median) | seconds (median) |{}",
        if with_control { " LSPI steps (mean over seeds) |" } else { "" }
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|{}", if with_control { "---|" } else { "" });
    for task in tasks {
        for method in METHODS {
            let rs: Vec<&Record> = records.iter().filter(|r| r.task == task.name && r.method == method).collect();
            if rs.is_empty() {
                continue;
            }
            let cc: Vec<f64> = rs.iter().map(|r| r.smallest()).collect();
            let min = cc.iter().copied().fold(1.0, f64::min);
            let good = cc.iter().filter(|&&c| c >= 0.99).count();
            let _ = writeln!(
                s,
                "| {} | {} | {:.0} | {method} | {:.4} | {:.4} | {good}/{} | {:.0} | {:.3} |{}",
                task.name,
                task.n_components,
                median(rs.iter().map(|r| r.samples as f64).collect()),
                median(cc.clone()),
                min,
                rs.len(),
                median(rs.iter().map(|r| r.evaluations as f64).collect()),
                median(rs.iter().map(|r| r.seconds).collect()),
                match (with_control, rs.iter().map(|r| r.control_steps).collect::<Option<Vec<f64>>>()) {
                    (false, _) => String::new(),
                    (true, None) => " - |".to_string(),
                    (true, Some(v)) => format!(" {:.1} |", common::stats::mean(v.iter().copied())),
                },
            );
        }
    }
    let _ =
        writeln!(s, "\nPP fits: collapse (smallest over largest singular value of A below 1e-2) and the worst runs:\n");
    let _ = writeln!(s, "| task | method | collapsed | median sv ratio | worst seed: cc, singular values, objective |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for task in tasks {
        for method in ["pp", "pp_linear_start"] {
            let rs: Vec<&Record> = records.iter().filter(|r| r.task == task.name && r.method == method).collect();
            if rs.is_empty() {
                continue;
            }
            let ratio = |r: &Record| r.singular_values.last().copied().unwrap_or(0.0) / r.singular_values[0];
            let collapsed = rs.iter().filter(|r| ratio(r) < 1e-2).count();
            let worst = rs.iter().min_by(|a, b| a.smallest().total_cmp(&b.smallest())).expect("non-empty");
            let sv: Vec<String> = worst.singular_values.iter().map(|v| format!("{v:.3}")).collect();
            let _ = writeln!(
                s,
                "| {} | {method} | {collapsed}/{} | {:.3} | seed {}: {:.4}, [{}], {:.3} |",
                task.name,
                rs.len(),
                median(rs.iter().map(|r| ratio(r)).collect()),
                worst.seed,
                worst.smallest(),
                sv.join(", "),
                worst.final_value
            );
        }
    }
}

/// The camera robot's rows: how much of the pose each 2-D projection keeps (no linear
/// function of the frames is the pose, so no canonical correlations), and with `--control`
/// LSPI's reward per trial, per seed.
fn camera_table(s: &mut String, records: &[Record], task: &Task, seeds: usize) {
    let rs = |method: &str| -> Vec<&Record> {
        records.iter().filter(|r| r.task == task.name && r.method == method).collect()
    };
    let with_control = records.iter().any(|r| r.task == task.name && r.control_reward.is_some());
    let _ = writeln!(
        s,
        "\n{}: cross-validated 10-NN R^2 of the wall's distance and angle ahead from the 2-D projection, {seeds} \
         seeds:\n",
        task.name
    );
    let _ = writeln!(
        s,
        "| task | d | n (median) | method | distance R^2 (median) | angle R^2 (median) | angle R^2 (min) | evaluations \
         (median) | seconds (median) |{}",
        if with_control { " LSPI reward per trial (mean over seeds) | per seed |" } else { "" }
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|{}", if with_control { "---|---|" } else { "" });
    for method in METHODS {
        let rs = rs(method);
        if rs.is_empty() {
            continue;
        }
        let r2 = |k: usize| rs.iter().map(|r| r.wall_r2.map_or(f64::NAN, |w| w[k])).collect::<Vec<f64>>();
        let control = match rs.iter().map(|r| r.control_reward).collect::<Option<Vec<f64>>>() {
            Some(v) if with_control => {
                let each: Vec<String> = v.iter().map(|x| format!("{x:.2}")).collect();
                format!(" {:.2} | {} |", common::stats::mean(v.iter().copied()), each.join(", "))
            }
            _ if with_control => " - | - |".to_string(),
            _ => String::new(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} | {method} | {:.3} | {:.3} | {:.3} | {:.0} | {:.3} |{control}",
            task.name,
            task.n_components,
            median(rs.iter().map(|r| r.samples as f64).collect()),
            median(r2(0)),
            median(r2(1)),
            r2(1).into_iter().fold(f64::INFINITY, f64::min),
            median(rs.iter().map(|r| r.evaluations as f64).collect()),
            median(rs.iter().map(|r| r.seconds).collect()),
        );
    }
}

/// `figure.svg`: one cell per method and task, shaded by the share of seeds whose smallest
/// canonical correlation is at least 0.99, labelled with the count.
fn figure(path: &std::path::Path, records: &[Record], tasks: &[&Task], seeds: usize) -> Result<(), Error> {
    use plotters::prelude::*;
    let tasks: Vec<&Task> = tasks.iter().copied().filter(|t| !t.camera).collect();
    let methods: Vec<&str> = METHODS.iter().copied().filter(|m| records.iter().any(|r| r.method == *m)).collect();
    let (cell_w, cell_h, left, top) = (130i32, 30i32, 220i32, 60i32);
    let size = ((left + cell_w * tasks.len() as i32 + 20) as u32, (top + cell_h * methods.len() as i32 + 20) as u32);
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE)?;
    let font = ("sans-serif", 15).into_font();
    root.draw(&Text::new(
        format!("seeds (of {seeds}) whose smallest canonical correlation >= 0.99"),
        (10, 10),
        font.clone(),
    ))?;
    for (j, task) in tasks.iter().enumerate() {
        root.draw(&Text::new(task.name.to_string(), (left + cell_w * j as i32 + 8, top - 22), font.clone()))?;
    }
    for (i, method) in methods.iter().enumerate() {
        let y = top + cell_h * i as i32;
        root.draw(&Text::new(method.to_string(), (10, y + 8), font.clone()))?;
        for (j, task) in tasks.iter().enumerate() {
            let cc: Vec<f64> =
                records.iter().filter(|r| r.task == task.name && r.method == *method).map(Record::smallest).collect();
            if cc.is_empty() {
                continue;
            }
            let good = cc.iter().filter(|&&c| c >= 0.99).count();
            let share = good as f64 / cc.len() as f64;
            // White (none) to green (all).
            let shade = |full: u8| (255.0 - share * (255.0 - f64::from(full))).round() as u8;
            let x = left + cell_w * j as i32;
            root.draw(&Rectangle::new(
                [(x, y), (x + cell_w - 4, y + cell_h - 4)],
                RGBColor(shade(46), shade(160), shade(67)).filled(),
            ))?;
            root.draw(&Text::new(format!("{good}/{}", cc.len()), (x + 45, y + 7), font.clone()))?;
        }
    }
    root.present()?;
    Ok(())
}

fn main() -> Result<(), Error> {
    let args = Args::parse();
    if args.seeds == 0 {
        return Err("--seeds must be at least 1".into());
    }
    let tasks: Vec<&Task> = args
        .tasks
        .iter()
        .map(|name| TASKS.iter().find(|t| t.name == name).ok_or_else(|| format!("unknown task {name:?}")))
        .collect::<Result<_, _>>()?;
    for t in &tasks {
        eprintln!("{}: {} (d = {})", t.name, t.what, t.n_components);
    }
    let started = Instant::now();
    let jobs: Vec<(&Task, usize)> = tasks.iter().flat_map(|&t| (0..args.seeds).map(move |s| (t, s))).collect();
    // One step per data set (a task and a seed, every method on it); drawn on a terminal only.
    let bar = common::progress::counter(jobs.len(), "suite", "data sets");
    let records: Vec<Record> = jobs
        .par_iter()
        .map(|&(t, s)| {
            let out = run_one(t, s, &args);
            bar.set_message(format!("{} seed {s} done", t.name));
            bar.inc(1);
            out
        })
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .flatten()
        .collect();
    bar.finish_and_clear();
    let text = table(&records, &tasks, args.seeds);
    println!("{text}");
    eprintln!("{:.1} s", started.elapsed().as_secs_f64());
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("table.md"), &text)?;
        std::fs::write(dir.join("results.json"), serde_json::to_string_pretty(&records)?)?;
        figure(&dir.join("figure.svg"), &records, &tasks, args.seeds)?;
        eprintln!("wrote {}", dir.display());
    }
    Ok(())
}
