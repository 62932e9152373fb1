//! What predictive projections add over closed-form linear methods: on the noisy-mixed
//! pendulum (paper §3.1) and three tasks that isolate one effect each (`pp_envs::tasks`), all
//! behind the paper's noise (six mixed dimensions of variance 10), over many seeds, the
//! smallest canonical correlation between each projection of the training states and their
//! true state, for
//!
//! * `pp`: `fit` with `FitParams::new(d)` (whitening, `A = [I 0]`, today's defaults);
//! * `pp_linear_start`: the same from the linear predictive projection (`Init::Linear`);
//! * `linear`: the linear predictive projection (`StateMap::linear_predictive`);
//! * `tica`: TICA (`StateMap::tica`);
//! * `pca`: the first `d` whitened principal components (the fit's start).
//!
//! For the PP fits it also reports the singular values of `A` (a collapsed fit has some near
//! zero), the evaluations and the final objective. Data come from the uniformly random
//! policy; seed `s` draws the mixing matrix and the episodes.
//!
//! ```text
//! cargo run --release --example linear_baselines -- --seeds 20 --out results/linear_baselines
//! cargo run --release --example linear_baselines -- --tasks pendulum --seeds 100 --pendulum-protocol-seed 7
//! ```
//!
//! `--out DIR` writes `table.md` and `results.json`. See docs/linear-baselines.md.
use clap::Parser;
use pp::core::{FitParams, Init, Rows, StateMap, fit};
use pp::envs::tasks::{CartPole, ChaoticMap, VelocityCart};
use pp::envs::{Env, NoisyMixed, Pendulum, collect_episodes, uniform_random};
use pp::linalg::Transitions;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

mod common;

use common::seeds::sub_seed;

type Error = Box<dyn std::error::Error + Send + Sync>;

#[derive(Parser)]
struct Args {
    /// Seeds per task (0, 1, ...).
    #[arg(long, default_value_t = 20)]
    seeds: usize,
    /// Tasks to run, comma-separated: pendulum, cartpole, velocity_cart, chaotic.
    #[arg(long, value_delimiter = ',', default_value = "pendulum,cartpole,velocity_cart,chaotic")]
    tasks: Vec<String>,
    /// Use the pendulum example's data for the pendulum task: run `r` takes that example's
    /// mixing and collection seeds for run `r` of its `--seed K`.
    #[arg(long, value_name = "K")]
    pendulum_protocol_seed: Option<u64>,
    /// Write `table.md` and `results.json` here.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// A task: how to collect its data (noisy-mixed observations and the true states of the
/// same episodes) and the projected width.
struct Task {
    name: &'static str,
    n_components: usize,
    what: &'static str,
}

const TASKS: [Task; 4] = [
    Task { name: "pendulum", n_components: 2, what: "the paper's noisy pendulum, 500 trials of at most 100 steps" },
    Task { name: "cartpole", n_components: 4, what: "CartPole-v1, 300 episodes (random policy)" },
    Task {
        name: "velocity_cart",
        n_components: 2,
        what: "velocity set by the action, 100 episodes of at most 50 steps",
    },
    Task {
        name: "chaotic",
        n_components: 2,
        what: "x' = 1 - 2x^2 beside an action-steered y, 50 episodes of 100 steps",
    },
];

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

fn task_data(task: &Task, seed: usize, args: &Args) -> Result<(Transitions, Transitions), Error> {
    let (mixing, collect_seed) = match (task.name, args.pendulum_protocol_seed) {
        ("pendulum", Some(k)) => (sub_seed(k, seed, 1), sub_seed(k, seed, 2)),
        _ => (seed as u64, 1000 + seed as u64),
    };
    match task.name {
        "pendulum" => collect(Pendulum::new(), mixing, collect_seed, 500, 100),
        "cartpole" => collect(CartPole::new(), mixing, collect_seed, 300, 500),
        "velocity_cart" => collect(VelocityCart::new(), mixing, collect_seed, 100, 50),
        "chaotic" => collect(ChaoticMap::new(), mixing, collect_seed, 50, 100),
        other => Err(format!("unknown task {other:?}").into()),
    }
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
}

impl Record {
    fn smallest(&self) -> f64 {
        self.canonical_correlations.iter().copied().fold(1.0, f64::min)
    }
}

/// The methods, in the table's order.
const METHODS: [&str; 7] =
    ["pp", "pp_linear_start", "pp_orthonormal", "pp_orthonormal_linear_start", "linear", "tica", "pca"];

fn state_map(method: &str, data: &Transitions, d: usize) -> Result<StateMap, Error> {
    Ok(match method {
        "pp" => fit(data, &FitParams::new(d))?,
        "pp_linear_start" => fit(data, &FitParams::new(d).init(Init::Linear))?,
        "pp_orthonormal" => fit(data, &FitParams::new(d).rows(Rows::Orthonormal))?,
        "pp_orthonormal_linear_start" => fit(data, &FitParams::new(d).rows(Rows::Orthonormal).init(Init::Linear))?,
        "linear" => StateMap::linear_predictive(data, d)?,
        "tica" => StateMap::tica(data, d)?,
        "pca" => StateMap::principal_components(data, d)?,
        other => return Err(format!("unknown method {other:?}").into()),
    })
}

fn run_one(task: &Task, seed: usize, args: &Args) -> Result<Vec<Record>, Error> {
    let (data, truth) = task_data(task, seed, args)?;
    let mut out = Vec::new();
    for method in METHODS {
        let started = Instant::now();
        let map = state_map(method, &data, task.n_components)?;
        let seconds = started.elapsed().as_secs_f64();
        let z = map.transform(data.states())?;
        let canonical_correlations = common::stats::canonical_correlations(z.as_ref(), truth.states());
        let singular_values = map.projection().singular_values().map_err(|e| format!("SVD of A: {e:?}"))?;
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
    let _ = writeln!(s, "Smallest canonical correlation with the true state, {seeds} seeds per task:\n");
    let _ = writeln!(
        s,
        "| task | d | n (median) | method | median | min | >= 0.99 | evaluations (median) | seconds (median) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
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
                "| {} | {} | {:.0} | {method} | {:.4} | {:.4} | {good}/{} | {:.0} | {:.3} |",
                task.name,
                task.n_components,
                median(rs.iter().map(|r| r.samples as f64).collect()),
                median(cc.clone()),
                min,
                rs.len(),
                median(rs.iter().map(|r| r.evaluations as f64).collect()),
                median(rs.iter().map(|r| r.seconds).collect()),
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
    s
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
    let records: Vec<Record> = jobs
        .par_iter()
        .map(|&(t, s)| run_one(t, s, &args))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .flatten()
        .collect();
    let text = table(&records, &tasks, args.seeds);
    println!("{text}");
    eprintln!("{:.1} s", started.elapsed().as_secs_f64());
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("table.md"), &text)?;
        std::fs::write(dir.join("results.json"), serde_json::to_string_pretty(&records)?)?;
        eprintln!("wrote {}", dir.display());
    }
    Ok(())
}
