//! Validation of `pp-lspi` against Lagoudakis & Parr (2003, §9.2) on the true-state pendulum.
//!
//! Their setting: the state `(theta, theta')` itself, a block per action of a constant and nine
//! Gaussian RBFs on the grid `{-pi/4, 0, pi/4} x {-1, 0, 1}` with `sigma^2 = 1` (30 features),
//! `gamma = 0.95`; training samples from "random episodes" that start in a slightly perturbed
//! state close to upright and follow uniformly random actions until the pendulum falls; the
//! learned greedy policy is then tested on episodes of at most 3000 steps. L&P report about
//! 2850 balancing steps on average with 1000 training episodes.
//!
//! One choice their paper leaves open matters: the initial policy. LSPI starts from zero
//! weights, and L&P's code breaks ties between equal Q-values at random, so its first
//! iteration evaluates the uniformly random policy; `pp-lspi` breaks ties deterministically
//! (lowest action), so from zero weights it first evaluates "always push left". Both are run:
//!
//! * `zero`: `lspi` from `InitialPolicy::Zero` (the library's default);
//! * `random`: the weights of LSTDQ for the uniformly random policy (a random action per
//!   next state, from a seeded hash of the state) given to `lspi` as `InitialPolicy::Weights`, which
//!   reproduces L&P's first iteration.
//!
//! Each repetition `r` draws its own training set from seed `seed + r` and tests on its own
//! stream; test episodes start upright and still.
//!
//! ```text
//! cargo run --release --example lspi_pendulum -- --seed 0 --episodes 100,300,1000 --reps 10
//! ```
//!
//! Results: docs/reproducing.md, section "LSPI on the true-state pendulum".
mod common;

use clap::Parser;
use common::seeds::hashed_random_action;
use common::stats::mean;
use pp::envs::{Env, EnvError, Pendulum, Step, collect_episodes, evaluate_policy, uniform_random};
use pp::lspi::{InitialPolicy, LspiParams, RbfBasis, SolveMethod, Termination, lspi, lstdq};
use pp::report::Summary;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use std::error::Error;
use std::f64::consts::FRAC_PI_4;
use std::time::Instant;

#[derive(Parser, Debug)]
#[command(about = "LSPI on the true-state pendulum with Lagoudakis & Parr's basis, against their 2850 steps")]
struct Args {
    /// Base seed; repetition r uses seed + r.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Training episodes per data set; a comma-separated list gives a sweep.
    #[arg(long, value_delimiter = ',', default_value = "100,300,1000")]
    episodes: Vec<usize>,
    /// Repetitions (independent training sets and tests) per setting.
    #[arg(long, default_value_t = 10)]
    reps: usize,
    /// Test episodes per learned policy.
    #[arg(long, default_value_t = 20)]
    test_episodes: usize,
    /// Step cap of the test episodes.
    #[arg(long, default_value_t = 3000)]
    max_steps: usize,
    /// Training episodes start at theta and theta' uniform in [-perturb, perturb].
    #[arg(long, default_value_t = 0.1)]
    perturb: f64,
    /// Ridge delta added to each LSTDQ matrix (L&P: none).
    #[arg(long, default_value_t = 0.0)]
    ridge: f64,
    /// Worker threads (default: rayon's choice).
    #[arg(long)]
    threads: Option<usize>,
}

/// The pendulum with episodes that start at `theta, theta'` uniform in `[-half_width, half_width]`.
struct PerturbedStart {
    pendulum: Pendulum,
    half_width: f64,
    rng: Xoshiro256PlusPlus,
}

impl PerturbedStart {
    fn new(half_width: f64) -> Self {
        Self { pendulum: Pendulum::new(), half_width, rng: Xoshiro256PlusPlus::seed_from_u64(0) }
    }
}

impl Env for PerturbedStart {
    fn n_actions(&self) -> usize {
        self.pendulum.n_actions()
    }
    fn n_features(&self) -> usize {
        self.pendulum.n_features()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5851_f42d_4c95_7f2d);
        }
        self.pendulum.reset(seed)?;
        let h = self.half_width;
        let (theta, theta_dot) = (self.rng.random_range(-h..=h), self.rng.random_range(-h..=h));
        self.pendulum.reset_to(theta, theta_dot)
    }
    fn step(&mut self, action: usize) -> Result<Step, EnvError> {
        self.pendulum.step(action)
    }
    fn true_state(&self) -> Option<Vec<f64>> {
        self.pendulum.true_state()
    }
}

/// The initial policy of LSPI.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Start {
    Zero,
    Random,
}

impl Start {
    fn name(self) -> &'static str {
        match self {
            Start::Zero => "zero",
            Start::Random => "random",
        }
    }
}

/// What one repetition measured.
#[derive(Debug, Clone)]
struct Rep {
    samples: usize,
    mean_steps: f64,
    balanced: usize,
    termination: Termination,
    iterations: usize,
    /// LSTDQ solves that fell back to minimum-norm least squares (singular systems).
    fallbacks: usize,
    seconds: f64,
}

fn run_rep(args: &Args, episodes: usize, start: Start, rep: usize) -> Result<Rep, Box<dyn Error + Send + Sync>> {
    let started = Instant::now();
    let seed = args.seed + rep as u64;
    let mut env = PerturbedStart::new(args.perturb);
    let data = collect_episodes(&mut env, episodes, args.max_steps, seed, uniform_random(3)?)?;
    let basis = RbfBasis::grid(&[vec![-FRAC_PI_4, 0.0, FRAC_PI_4], vec![-1.0, 0.0, 1.0]], 1.0, 3)?;
    let mut params = LspiParams::new(0.95).ridge(args.ridge);
    if start == Start::Random {
        let random = |s: &[f64]| hashed_random_action(s, seed, 3);
        let weights = lstdq(&data, &basis, random, &params.lstdq())?.weights;
        params = params.init(InitialPolicy::Weights(weights));
    }
    let result = lspi(&data, basis, &params)?;
    let policy = &result.policy;
    let mut test_env = Pendulum::new();
    let stats = evaluate_policy(&mut test_env, args.test_episodes, args.max_steps, seed ^ 0x7e57, |s, _| {
        policy.act(s).expect("the pendulum's 2-D state")
    })?;
    Ok(Rep {
        samples: data.len(),
        mean_steps: stats.mean_steps(),
        balanced: stats.episodes.len() - stats.n_terminated(),
        termination: result.termination,
        // The `random` start ran one LSTDQ solve before `lspi`.
        iterations: result.iterations.len() + usize::from(start == Start::Random),
        fallbacks: result.iterations.iter().filter(|it| it.solve != SolveMethod::Lu).count(),
        seconds: started.elapsed().as_secs_f64(),
    })
}

fn termination_counts(reps: &[Rep]) -> String {
    let count = |f: fn(&Termination) -> bool| reps.iter().filter(|r| f(&r.termination)).count();
    let converged = count(|t| matches!(t, Termination::Converged { .. }));
    let cycle = count(|t| matches!(t, Termination::PolicyCycle { .. }));
    let max = count(|t| matches!(t, Termination::MaxIterations));
    format!("{converged}/{cycle}/{max}")
}

fn main() -> Result<(), Box<dyn Error + Send + Sync>> {
    let args = Args::parse();
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global()?;
    }
    let started = Instant::now();
    println!("LSPI on the true-state pendulum, Lagoudakis & Parr (2003) setting");
    println!(
        "  basis: constant + 3 x 3 RBF grid {{-pi/4, 0, pi/4}} x {{-1, 0, 1}}, sigma = 1, per action (30 features)"
    );
    println!(
        "  gamma 0.95, epsilon 1e-5, at most 20 iterations, LSTDQ ridge {} (LU; min-norm least squares if singular)",
        args.ridge
    );
    println!(
        "  training: random-action episodes from theta, theta' ~ U[-{p}, {p}] until the fall; seeds {}..{}",
        args.seed,
        args.seed + args.reps as u64 - 1,
        p = args.perturb
    );
    println!(
        "  test: {} episodes per policy from upright and still, at most {} steps",
        args.test_episodes, args.max_steps
    );
    println!("  L&P: about 2850 of 3000 with 1000 episodes; an independent numpy prototype: 2184\n");

    let mut rows = Vec::new();
    for &episodes in &args.episodes {
        for start in [Start::Zero, Start::Random] {
            let reps = (0..args.reps)
                .into_par_iter()
                .map(|rep| run_rep(&args, episodes, start, rep))
                .collect::<Result<Vec<_>, _>>()?;
            rows.push((episodes, start, reps));
        }
    }

    println!(
        "{:>8}  {:>6}  {:>7}  {:>10}  {:>17}  {:>6}  {:>6}  {:>8}  {:>8}  {:>5}  {:>6}  {:>5}",
        "episodes",
        "init",
        "samples",
        "mean steps",
        "95% CI",
        "min",
        "max",
        "balanced",
        "conv/cyc/max",
        "iters",
        "lstsq",
        "s/rep"
    );
    for (episodes, start, reps) in &rows {
        let means: Vec<f64> = reps.iter().map(|r| r.mean_steps).collect();
        let s = Summary::bounded(&means, 0.0, args.max_steps as f64);
        let balanced: usize = reps.iter().map(|r| r.balanced).sum();
        println!(
            "{:>8}  {:>6}  {:>7.0}  {:>10.1}  [{:>7.1}, {:>7.1}]  {:>6.0}  {:>6.0}  {:>8}  {:>12}  {:>5.1}  {:>6}  {:>5.2}",
            episodes,
            start.name(),
            mean(reps.iter().map(|r| r.samples as f64)),
            s.mean,
            s.ci95[0],
            s.ci95[1],
            s.min,
            s.max,
            format!("{balanced}/{}", reps.len() * args.test_episodes),
            termination_counts(reps),
            mean(reps.iter().map(|r| r.iterations as f64)),
            reps.iter().map(|r| r.fallbacks).sum::<usize>(),
            mean(reps.iter().map(|r| r.seconds)),
        );
    }
    println!(
        "\nmean steps of each repetition, seed {} first (c: LSPI stopped on a policy cycle, m: at 20 iterations):",
        args.seed
    );
    for (episodes, start, reps) in &rows {
        let mark = |t: &Termination| match t {
            Termination::Converged { .. } => "",
            Termination::PolicyCycle { .. } => "c",
            Termination::MaxIterations => "m",
        };
        let means: Vec<String> = reps.iter().map(|r| format!("{:.0}{}", r.mean_steps, mark(&r.termination))).collect();
        println!("{:>8}  {:>6}  {}", episodes, start.name(), means.join(" "));
    }
    println!(
        "\n(balanced: test episodes that reached the cap; conv/cyc/max: LSPI converged, detected a policy cycle, hit 20 iterations;"
    );
    println!(" iters: LSTDQ solves per run; lstsq: solves that needed the least-squares fallback, all runs)");
    println!("total {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}
