//! The inverted-pendulum experiment of Sprague, "Predictive Projections" (IJCAI 2009), §3.1.
//!
//! Per run (independent, seeded from `--seed` and the run number):
//!
//! 1. a new noisy-mixed pendulum: `(theta, theta')` and 6 Gaussian noise dimensions of
//!    variance 10, mixed by a random 8 x 8 matrix;
//! 2. 500 random-action trials of at most 100 steps from upright and still;
//! 3. predictive projections: whiten, `A = [I 0]`, d = 2, conjugate gradients;
//! 4. project, scale to the unit square, place RBF centres by the random cover (radius 0.05),
//!    LSPI (gamma 0.95);
//! 5. 100 trials of at most 3000 steps from upright, the greedy policy acting on the mixed
//!    observations through the state map; the run's score is the mean balancing steps.
//!
//! On the same samples: PP with proto-value functions instead of RBFs (`pp_pvf`,
//! docs/extensions.md), PP with the paper's literal RBF width (sigma = .02), LSPI on the true
//! state with L&P's basis, the first two principal components, and a random projection.
//!
//! ```text
//! cargo run --release --example pendulum -- --runs 100 --out results/pendulum
//! ```
//!
//! Prints a table, writes `results.json`, `figure1_projections.png` (first run) and
//! `figure2_balancing.png` (all runs) to `--out`. See `docs/reproducing.md`.
#[path = "../common/mod.rs"]
mod common;
mod experiment;
mod plots;
mod report;

use clap::Parser;
use common::args::{OrthonormalStart, PvfArgs};
use experiment::{LspiStart, Method, RunResult, Settings};
use rayon::prelude::*;
use report::Report;
use std::path::PathBuf;
use std::time::Instant;

/// The paper's inverted-pendulum experiment (Sprague 2009, §3.1) with its baselines.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// Number of independent runs (the paper: 100).
    #[arg(long, default_value_t = 100)]
    runs: usize,
    /// Seed of the whole experiment; run r uses seeds derived from (seed, r).
    #[arg(long, default_value_t = 2009)]
    seed: u64,
    /// Folder for results.json and the figures.
    #[arg(long, default_value = "results/pendulum")]
    out: PathBuf,
    /// Worker threads (default: one per core). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// RBF width for `pp` and the two projection baselines, in the unit square. The paper's
    /// text says .02 (reported as `pp_paper_sigma`: the bumps barely overlap and LSPI mostly
    /// fails); 0.1 with the ridge below worked best of the widths tried (docs/reproducing.md).
    #[arg(long, default_value_t = 0.1)]
    sigma: f64,
    /// Ridge added to each LSTDQ matrix of `pp`, `pp_paper_sigma` and the two projection
    /// baselines.
    #[arg(long, default_value_t = 1e-2)]
    ridge: f64,
    /// Ridge of the true-state baseline (L&P's plain LSTDQ: none).
    #[arg(long, default_value_t = 0.0)]
    true_state_ridge: f64,
    /// Evaluation budget of the PP fit (default: `FitParams`'s).
    #[arg(long)]
    fit_max_evals: Option<usize>,
    /// Tolerance of the fit's stopping rule on the direction of A; 0 turns it off (default:
    /// `FitParams`'s).
    #[arg(long)]
    direction_tol: Option<f64>,
    /// LSPI's first policy: `zero` (zero weights: "always push left", the library's default,
    /// with ties going to the lowest action) or `random` (LSTDQ of the uniformly random policy,
    /// as in L&P's code, which breaks the ties of zero weights at random).
    #[arg(long, value_enum, default_value_t = LspiStart::Zero)]
    lspi_init: LspiStart,
    /// Fit on a seeded subsample of this many transitions first, then refine on all of them
    /// (`FitParams::warm_start`; the library's default only subsamples data sets over twice
    /// its default size, which the pendulum's are not). 0: always fit on all the data.
    #[arg(long)]
    fit_subsample: Option<usize>,
    /// Random orthonormal restarts of the PP fit after `[I 0]`, the lowest objective kept
    /// (`FitParams::restarts`; default: the library's).
    #[arg(long)]
    restarts: Option<usize>,
    /// Start of the orthonormal fit (the `pp_orthonormal` row): `linear` (the linear
    /// predictive projection, `Init::Linear`), `identity` (`[I 0]`, as the plain fit),
    /// `search` (`FitParams::search`) or `paper-first` (`Search::judge`: the paper's fit,
    /// kept unless a screened start beats it clearly).
    #[arg(long, value_enum, default_value_t = OrthonormalStart::Linear)]
    orthonormal_start: OrthonormalStart,
    /// Also run the methods beyond the paper's (PP with proto-value functions, the orthonormal
    /// fit, the linear predictive projection and TICA); the paper's five rows and the default fit's run always. The
    /// suite example compares every method across tasks (docs/results.md).
    #[arg(long)]
    all_methods: bool,
    /// Evaluation trials per method and run.
    #[arg(long, default_value_t = 100)]
    eval_trials: usize,
    /// Step cap of an evaluation trial.
    #[arg(long, default_value_t = 3000)]
    eval_steps: usize,
    #[command(flatten)]
    pvf: PvfArgs,
}

fn main() {
    if let Err(e) = run(Args::parse()) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run(args: Args) -> Result<(), experiment::Error> {
    if args.runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    let settings = Settings {
        seed: args.seed,
        train_trials: 500,
        train_max_steps: 100,
        eval_trials: args.eval_trials,
        eval_max_steps: args.eval_steps,
        gamma: 0.95,
        cover_radius: 0.05,
        sigma: args.sigma,
        paper_sigma: 0.02,
        ridge: args.ridge,
        true_state_ridge: args.true_state_ridge,
        lspi_init: args.lspi_init,
        lspi_max_iterations: 20,
        lspi_epsilon: 1e-5,
        fit_max_evals: args.fit_max_evals,
        fit_direction_tol: args.direction_tol.map(|t| (t > 0.0).then_some(t)),
        fit_subsample: args.fit_subsample,
        fit_restarts: args.restarts,
        orthonormal_start: args.orthonormal_start,
        all_methods: args.all_methods,
        true_state_sigma: 1.0,
        pvf: args.pvf.params(),
    };
    settings.pvf.check()?;
    std::fs::create_dir_all(&args.out)?;
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = args.threads {
        pool = pool.num_threads(t);
    }
    let pool = pool.build()?;
    let threads = pool.current_num_threads();
    println!(
        "pendulum (Sprague 2009, §3.1): {} runs, seed {}, {} threads; RBF sigma {} (and the paper's {}), ridge {} (true state: {}), LSPI start {:?}",
        args.runs,
        args.seed,
        threads,
        settings.sigma,
        settings.paper_sigma,
        settings.ridge,
        settings.true_state_ridge,
        settings.lspi_init
    );

    let bar = common::progress::counter(args.runs, "runs", "runs");
    let started = Instant::now();
    let results: Vec<RunResult> = pool.install(|| {
        (0..args.runs)
            .into_par_iter()
            .map(|r| {
                let result = experiment::run(&settings, r, r == 0);
                if let Ok(res) = &result {
                    bar.set_message(format!("last: run {r}, pp {:.0} steps", res.methods[0].mean_steps));
                }
                bar.inc(1);
                result
            })
            .collect::<Result<_, _>>()
    })?;
    bar.finish_and_clear();
    let total = started.elapsed().as_secs_f64();

    let report = Report::new(&results, total, threads, settings.eval_max_steps);
    report.print(&results);
    let path = args.out.join("results.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report.json(&results, &settings))? + "\n")?;
    println!("wrote {}", path.display());

    if let Some(fig) = &results[0].figure {
        let path = args.out.join("figure1_projections.png");
        let caption = format!(
            "Figure 1 (run 0 of seed {}): {} training samples coloured by their true state",
            args.seed, results[0].samples
        );
        plots::figure1(&path, fig, &caption).map_err(|e| e.to_string())?;
        println!("wrote {}", path.display());
    }
    let columns: Vec<plots::MethodColumn> = report
        .methods
        .iter()
        .map(|m| plots::MethodColumn {
            label: label(m.method, &settings),
            run_means: m.run_means.clone(),
            mean: m.summary.mean,
            ci95: m.summary.ci95,
            min: m.summary.min,
            max: m.summary.max,
        })
        .collect();
    let path = args.out.join("figure2_balancing.png");
    let caption = format!(
        "Figure 2: mean balancing steps per run ({} runs, {} trials each), 95% CI, stars at min and max",
        args.runs, settings.eval_trials
    );
    plots::figure2(&path, &columns, settings.eval_max_steps as f64, &caption).map_err(|e| e.to_string())?;
    println!("wrote {}", path.display());
    Ok(())
}

fn label(m: Method, s: &Settings) -> String {
    match m {
        Method::Pp => format!("PP (sigma {})", s.sigma),
        Method::PpPaperSigma => format!("PP (sigma {})", s.paper_sigma),
        Method::PpDefault => format!("PP, default fit (sigma {})", s.sigma),
        Method::PpPvf => "PP, proto-value functions".into(),
        Method::PpOrthonormal => format!("PP orthonormal (sigma {})", s.sigma),
        Method::TrueState => "true state (L&P)".into(),
        Method::Pca => "first 2 PCs".into(),
        Method::RandomProjection => "random 2 x 8 A".into(),
        Method::Linear => "linear predictive".into(),
        Method::Tica => "TICA".into(),
    }
}
