//! Reward-aware predictive projections on the pendulum with a distractor (docs/extensions.md).
//!
//! The noisy-mixed pendulum of §3.1 with one more hidden part: an uncontrolled oscillator
//! (amplitude 5 in each coordinate, 0.3 rad per step) mixed in with the noise
//! (`pp::envs::Distractor`). It is perfectly predictable, so the plain objective prefers it to
//! the pendulum; the reward term (`FitParams::reward_weight`) with its reward-led start
//! (`FitParams::reward_start`) is meant to recover the pendulum. For each seed, on the same
//! samples, plain PP and reward-aware PP: the canonical correlations of the learned 2-D space
//! with the pendulum's (theta, theta') and with the oscillator, and the balancing steps of LSPI
//! in that space with the paper's §3.1 protocol. Then the plain §3.1 task (no distractor) with
//! the reward term off and on.
//!
//! ```text
//! cargo run --release --example distractor                 # 20 seeds (docs/extensions.md)
//! cargo run --release --example distractor -- --seeds 2 --eval-trials 5   # smoke run
//! ```
mod common;

use clap::Parser;
use common::seeds::sub_seed;
use common::stats::{canonical_correlations, mean};
use pp::core::{FitParams, ObjectiveParams, StateMap, fit};
use pp::envs::{
    DEFAULT_DISTRACTOR_AMPLITUDE, DEFAULT_DISTRACTOR_RATE, Distractor, Env, NoisyMixed, Pendulum, collect_episodes,
    evaluate_policy, uniform_random,
};
use pp::linalg::{MatRef, Transitions};
use pp::lspi::{LspiParams, RbfBasis, lspi, random_cover};
use pp::report::Summary;
use rand::{SeedableRng, rngs::Xoshiro256PlusPlus};
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

type Error = Box<dyn std::error::Error + Send + Sync>;

/// Reward-aware predictive projections against plain ones, on the pendulum with a distractor
/// and on the plain §3.1 pendulum.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// Independent seeds (each: a new mixing matrix, new samples).
    #[arg(long, default_value_t = 20)]
    seeds: usize,
    /// Seed of the whole experiment; seed r uses seeds derived from (seed, r).
    #[arg(long, default_value_t = 2009)]
    seed: u64,
    /// Weight of the reward term.
    #[arg(long, default_value_t = ObjectiveParams::DEFAULT_REWARD_WEIGHT)]
    reward_weight: f64,
    /// The distractor's amplitude in each coordinate.
    #[arg(long, default_value_t = DEFAULT_DISTRACTOR_AMPLITUDE)]
    amplitude: f64,
    /// The distractor's angle per step, in radians.
    #[arg(long, default_value_t = DEFAULT_DISTRACTOR_RATE)]
    rate: f64,
    /// Evaluation trials per method and seed (§3.1: 100).
    #[arg(long, default_value_t = 100)]
    eval_trials: usize,
    /// Step cap of an evaluation trial (§3.1: 3000).
    #[arg(long, default_value_t = 3000)]
    eval_steps: usize,
    /// Skip the plain §3.1 task (no distractor).
    #[arg(long)]
    skip_plain: bool,
    /// Fit both rows with the library's default, the paper's fit first (`FitParams::new`:
    /// `Search::judge`, orthonormal rows), instead of the paper's fit
    /// (`FitParams::paper`).
    #[arg(long)]
    paper_first: bool,
    /// Folder for results.json.
    #[arg(long, default_value = "results/distractor")]
    out: PathBuf,
}

/// The §3.1 protocol's constants (as `examples/pendulum`: RBF width 0.1 in the unit square,
/// ridge 1e-2, a random cover of radius 0.05, LSPI from zero weights).
const TRAIN_TRIALS: usize = 500;
const TRAIN_STEPS: usize = 100;
const GAMMA: f64 = 0.95;
const SIGMA: f64 = 0.1;
const RIDGE: f64 = 1e-2;
const COVER_RADIUS: f64 = 0.05;

/// One fitted map on one seed: where it landed and how LSPI did in it.
#[derive(Debug, Clone, Serialize)]
struct MethodRun {
    /// The smaller canonical correlation with the pendulum's (theta, theta').
    pendulum_cc: f64,
    /// The smaller canonical correlation with the oscillator (NaN without one).
    distractor_cc: f64,
    /// Mean balancing steps over the evaluation trials.
    mean_steps: f64,
    /// Final objective and the start that was kept.
    final_value: f64,
    kept_start: String,
    fit_seconds: f64,
}

#[derive(Debug, Clone, Serialize)]
struct SeedRun {
    seed: usize,
    distractor_plain: MethodRun,
    distractor_reward: MethodRun,
    plain_plain: Option<MethodRun>,
    plain_reward: Option<MethodRun>,
}

/// Fits `params` on `data`, then LSPI in its space and the evaluation on `make_env()`, which
/// must observe as the training data did; `truth` holds (theta, theta') and, with a
/// distractor, the oscillator's two coordinates.
fn method<E: Env>(
    args: &Args,
    data: &Transitions,
    truth: MatRef<'_, f64>,
    params: &FitParams,
    seeds: (u64, u64),
    mut env: E,
) -> Result<MethodRun, Error> {
    let started = Instant::now();
    let map: StateMap = fit(data, params)?;
    let fit_seconds = started.elapsed().as_secs_f64();
    let trace = map.trace().expect("a fitted map has a trace");
    let projected = map.transform_transitions(data)?;
    let smaller = |y: MatRef<'_, f64>| canonical_correlations(projected.states(), y)[1];
    let pendulum_cc = smaller(truth.subcols(0, 2));
    let distractor_cc = if truth.ncols() >= 4 { smaller(truth.subcols(2, 2)) } else { f64::NAN };
    let (cover_seed, eval_seed) = seeds;
    let centres = random_cover(projected.states(), COVER_RADIUS, &mut Xoshiro256PlusPlus::seed_from_u64(cover_seed))?;
    let basis = RbfBasis::new(centres, SIGMA, projected.n_actions())?;
    let params = LspiParams::new(GAMMA).ridge(RIDGE).epsilon(1e-5).max_iterations(20);
    let result = lspi(&projected, basis, &params)?;
    let affine = map.affine();
    let (mut z, mut psi) = ([0.0; 2], Vec::new());
    let stats = evaluate_policy(&mut env, args.eval_trials, args.eval_steps, eval_seed, |obs: &[f64], _: &mut _| {
        affine.apply(obs, &mut z).expect("the map takes the environment's observations");
        result.policy.act_with(&z, &mut psi).expect("the basis takes the 2-D projected state")
    })?;
    // As the saved trace names it: "identity", "reward_led", {"orthonormal": {"restart": 1}}.
    let kept_start = match serde_json::to_value(&trace.starts[trace.best_start].init)? {
        serde_json::Value::String(s) => s,
        other => other.to_string(),
    };
    Ok(MethodRun {
        pendulum_cc,
        distractor_cc,
        mean_steps: stats.mean_steps(),
        final_value: trace.final_value,
        kept_start,
        fit_seconds,
    })
}

fn run_seed(args: &Args, r: usize) -> Result<SeedRun, Error> {
    let s = |stream| sub_seed(args.seed, r, stream);
    let (mixing, collect, cover, eval) = (s(1), s(2), s(3), s(5));
    let plain = if args.paper_first { FitParams::new(2) } else { FitParams::paper(2) };
    let reward = plain.clone().reward_weight(args.reward_weight);

    // The pendulum with the distractor inside the mix; the truth is the same trials replayed
    // without the mix (the seed reaches the pendulum and the oscillator unchanged).
    let env = || Distractor::noisy_pendulum(args.amplitude, args.rate, mixing);
    let data = collect_episodes(&mut env()?, TRAIN_TRIALS, TRAIN_STEPS, collect, uniform_random(3)?)?;
    let mut hidden = Distractor::new(Pendulum::new(), args.amplitude, args.rate)?;
    let truth = collect_episodes(&mut hidden, TRAIN_TRIALS, TRAIN_STEPS, collect, uniform_random(3)?)?;
    if data.actions() != truth.actions() {
        return Err("the replay without the mix does not match the trials".into());
    }
    let distractor_plain = method(args, &data, truth.states(), &plain, (cover, eval), env()?)?;
    let distractor_reward = method(args, &data, truth.states(), &reward, (cover, eval), env()?)?;

    // The plain §3.1 task, reward term off and on.
    let (plain_plain, plain_reward) = if args.skip_plain {
        (None, None)
    } else {
        let data = collect_episodes(
            &mut NoisyMixed::pendulum(mixing),
            TRAIN_TRIALS,
            TRAIN_STEPS,
            collect,
            uniform_random(3)?,
        )?;
        let truth = collect_episodes(&mut Pendulum::new(), TRAIN_TRIALS, TRAIN_STEPS, collect, uniform_random(3)?)?;
        let off = method(args, &data, truth.states(), &plain, (cover, eval), NoisyMixed::pendulum(mixing))?;
        let on = method(args, &data, truth.states(), &reward, (cover, eval), NoisyMixed::pendulum(mixing))?;
        (Some(off), Some(on))
    };
    Ok(SeedRun { seed: r, distractor_plain, distractor_reward, plain_plain, plain_reward })
}

/// One row of the summary table.
#[derive(Debug, Serialize)]
struct Row {
    task: &'static str,
    method: &'static str,
    steps: Summary,
    balanced_seeds: usize,
    pendulum_cc: Summary,
    pendulum_cc_above_099: usize,
    distractor_cc: Option<Summary>,
    fit_seconds: f64,
}

fn row(task: &'static str, method: &'static str, runs: &[&MethodRun], cap: f64) -> Row {
    let steps: Vec<f64> = runs.iter().map(|m| m.mean_steps).collect();
    let pend: Vec<f64> = runs.iter().map(|m| m.pendulum_cc).collect();
    let dist: Vec<f64> = runs.iter().map(|m| m.distractor_cc).filter(|v| v.is_finite()).collect();
    Row {
        task,
        method,
        steps: Summary::bounded(&steps, 0.0, cap),
        balanced_seeds: steps.iter().filter(|&&v| v == cap).count(),
        pendulum_cc: Summary::bounded(&pend, 0.0, 1.0),
        pendulum_cc_above_099: pend.iter().filter(|&&v| v >= 0.99).count(),
        distractor_cc: (!dist.is_empty()).then(|| Summary::bounded(&dist, 0.0, 1.0)),
        fit_seconds: mean(runs.iter().map(|m| m.fit_seconds)),
    }
}

fn main() {
    if let Err(e) = run(Args::parse()) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run(args: Args) -> Result<(), Error> {
    println!(
        "distractor: {} seeds (seed {}), amplitude {}, rate {} rad/step, reward weight {}, {} x {} evaluation steps",
        args.seeds, args.seed, args.amplitude, args.rate, args.reward_weight, args.eval_trials, args.eval_steps
    );
    let started = Instant::now();
    let runs: Vec<SeedRun> = (0..args.seeds).into_par_iter().map(|r| run_seed(&args, r)).collect::<Result<_, _>>()?;
    let cap = args.eval_steps as f64;
    println!(
        "\nper seed: smaller canonical correlation with the pendulum / the distractor, balancing steps, kept start"
    );
    for r in &runs {
        let show = |m: &MethodRun| {
            format!("{:.4}/{:.4} {:6.0} {}", m.pendulum_cc, m.distractor_cc, m.mean_steps, m.kept_start)
        };
        println!("{:3}  plain {}  |  reward {}", r.seed, show(&r.distractor_plain), show(&r.distractor_reward));
        if let (Some(a), Some(b)) = (&r.plain_plain, &r.plain_reward) {
            println!(
                "     §3.1 plain {:.4} {:6.0}  |  reward {:.4} {:6.0} {}",
                a.pendulum_cc, a.mean_steps, b.pendulum_cc, b.mean_steps, b.kept_start
            );
        }
    }
    let mut rows = vec![
        row("distractor", "pp", &runs.iter().map(|r| &r.distractor_plain).collect::<Vec<_>>(), cap),
        row("distractor", "pp_reward", &runs.iter().map(|r| &r.distractor_reward).collect::<Vec<_>>(), cap),
    ];
    if !args.skip_plain {
        rows.push(row("plain_3_1", "pp", &runs.iter().filter_map(|r| r.plain_plain.as_ref()).collect::<Vec<_>>(), cap));
        rows.push(row(
            "plain_3_1",
            "pp_reward",
            &runs.iter().filter_map(|r| r.plain_reward.as_ref()).collect::<Vec<_>>(),
            cap,
        ));
    }
    println!(
        "\n| task | method | balancing steps, mean [95% CI] | seeds at {} | pendulum cc (smaller), mean [min] | seeds >= 0.99 | distractor cc (smaller), mean [max] | fit s |",
        args.eval_steps
    );
    println!("|---|---|---|---|---|---|---|---|");
    for r in &rows {
        let dist = r.distractor_cc.as_ref().map_or("-".to_string(), |d| format!("{:.3} [{:.3}]", d.mean, d.max));
        println!(
            "| {} | {} | {:.1} [{:.1}, {:.1}] | {}/{} | {:.4} [{:.4}] | {}/{} | {} | {:.2} |",
            r.task,
            r.method,
            r.steps.mean,
            r.steps.ci95[0],
            r.steps.ci95[1],
            r.balanced_seeds,
            r.steps.n,
            r.pendulum_cc.mean,
            r.pendulum_cc.min,
            r.pendulum_cc_above_099,
            r.pendulum_cc.n,
            dist,
            r.fit_seconds
        );
    }
    println!("\n{:.1} s in all", started.elapsed().as_secs_f64());
    std::fs::create_dir_all(&args.out)?;
    let path = args.out.join("results.json");
    let json = serde_json::json!({ "rows": rows, "runs": runs, "seeds": args.seeds, "seed": args.seed,
        "reward_weight": args.reward_weight, "amplitude": args.amplitude, "rate": args.rate });
    std::fs::write(&path, serde_json::to_string_pretty(&json)? + "\n")?;
    println!("wrote {}", path.display());
    Ok(())
}
