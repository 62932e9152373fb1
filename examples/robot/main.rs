//! The paper's §3.2 experiment: a simulated iRobot Create learns to drive around its
//! enclosure from camera images.
//!
//! Protocol (Sprague 2009 §3.2; docs/reproducing.md): 6000 steps of a random policy, turning 180
//! degrees after each collision; images cropped to 160 x 100, resized to 20 x 20, flattened
//! to 1200 values, reduced to 25 dimensions by PCA and whitened; predictive projections find
//! a 2 x 25 `A` from `[I 0]`, orthonormalised by Gram-Schmidt, the projections scaled to the
//! unit square; LSPI with 16 RBFs at `{.2,.4,.6,.8}^2`, `sigma^2 = .03`. Compared in the same
//! run with the same LSPI on the first two principal components, a random policy, an oracle
//! that plans on the true pose, `pp_rich`: kernel-based RL in the same PP space, and `pp_pvf`:
//! LSPI in the same PP space with proto-value functions instead of the RBF grid
//! (docs/extensions.md). Each is tested on the same 80 trials from random poses, at most 50
//! steps each.
//!
//! ```text
//! cargo run --release --example robot -- [--seed 0] [--out results/robot] [--steps 6000] [--trials 80]
//! ```
//!
//! Writes `OUT/results.json`, `OUT/fig4_projections.png`, `OUT/fig5_rewards.png` and camera
//! frames `OUT/frame_*.png`.
#[path = "../common/mod.rs"]
mod common;
mod figures;
mod oracle;

use clap::Parser;
use common::args::{OrthonormalStart, PvfArgs};
use common::camera::{self, Trial, knn_r2};
use indicatif::{ProgressBar, ProgressStyle};
use pp::core::{AffineMap, Control, FitTrace, Rows, StateMap, baseline, fit_view};
use pp::envs::create::{
    Action, FrameRecord, Pose, RealismReport, Recorded, SimCreate, collect_with_recovery, wall_ahead,
};
use pp::envs::{PolicyRng, uniform_random};
use pp::linalg::Transitions;
use pp::lspi::{GreedyPolicy, LspiParams, ProtoValueBasis, ProtoValueParams, RbfBasis, lspi};
use pp::report::Summary;
use rand::RngExt;
use serde::Serialize;
use std::collections::BTreeMap;
use std::error::Error;
use std::path::PathBuf;
use std::time::Instant;

/// Why a learned policy takes the mapped observations: both live in the 2-D projected space.
const PROJECTED: &str = "the policy's basis takes the 2-D projected state";

#[derive(Parser, Debug)]
#[command(about = "Sprague (2009) §3.2: the Create robot learns to drive from camera images")]
struct Args {
    /// Seed of everything random (data, fit, trials).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long, default_value = "results/robot")]
    out: PathBuf,
    /// Random-policy steps of training data.
    #[arg(long, default_value_t = camera::STEPS)]
    steps: usize,
    /// Test trials per method.
    #[arg(long, default_value_t = camera::TRIALS)]
    trials: usize,
    /// Start of the orthonormal fit (the `pp_orthonormal` row): `linear` (the linear
    /// predictive projection, `Init::Linear`), `identity` (`[I 0]`, as the plain fit),
    /// `search` (`FitParams::search`) or `paper-first` (`Search::judge`: the paper's fit,
    /// kept unless a screened start beats it clearly).
    #[arg(long, value_enum, default_value_t = OrthonormalStart::Linear)]
    orthonormal_start: OrthonormalStart,
    /// Steps per trial at most.
    #[arg(long, default_value_t = camera::MAX_STEPS)]
    max_steps: usize,
    /// Discount of LSPI and of kernel-based RL.
    #[arg(long, default_value_t = camera::GAMMA)]
    gamma: f64,
    #[command(flatten)]
    pvf: PvfArgs,
}

/// One method's test rewards, as results.json writes them.
#[derive(Serialize)]
struct MethodResult {
    mean_reward: f64,
    ci95: [f64; 2],
    min: f64,
    max: f64,
    rewards: Vec<f64>,
}

/// How a method's trials went, beyond the rewards.
#[derive(Serialize)]
struct Behaviour {
    /// Trials that ended in a collision.
    crashes: usize,
    /// Fraction of consecutive pairs of turns that undo each other (Left then Right or back).
    dither: f64,
}

#[derive(Serialize)]
struct StructureResult {
    r2_distance: f64,
    r2_angle: f64,
}

/// `results.json`: the issue's schema, and everything else under `diagnostics`.
#[derive(Serialize)]
struct Results {
    seed: u64,
    trials: usize,
    methods: BTreeMap<&'static str, MethodResult>,
    structure: BTreeMap<&'static str, StructureResult>,
    diagnostics: Diagnostics,
}

#[derive(Serialize)]
struct Diagnostics {
    behaviour: BTreeMap<&'static str, Behaviour>,
    steps: usize,
    collisions: usize,
    pca_explained_variance: f64,
    realism: RealismReport,
    pp_fit: FitTrace,
    /// The orthonormal fit's trace (`pp_orthonormal`).
    pp_orthonormal_fit: FitTrace,
    /// The proto-value basis of `pp_pvf`: its parameters, Gaussian width and connected
    /// components (Laplacian eigenvalues below 1e-9 among those kept).
    pvf: PvfDiagnostics,
    seconds: BTreeMap<&'static str, f64>,
}

#[derive(Serialize)]
struct PvfDiagnostics {
    params: ProtoValueParams,
    points: usize,
    sigma: f64,
    components: usize,
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {elapsed}").expect("a valid template"),
    );
    bar.set_message(what.to_owned());
    bar
}

/// [`camera::run_trials`] with a progress bar named `what`.
fn run_trials(
    robot: &mut SimCreate,
    trials: usize,
    max_steps: usize,
    seed: u64,
    what: &str,
    policy: impl FnMut(&[f64], Pose, usize, &mut PolicyRng) -> usize,
) -> Result<Vec<Trial>, Box<dyn Error + Send + Sync>> {
    let bar = bar(trials as u64, what);
    let out = camera::run_trials(robot, trials, max_steps, seed, || bar.inc(1), policy)?;
    bar.finish();
    Ok(out)
}

/// `max_steps`: the trials' step limit (a trial's reward, one per step at most, lies in
/// `[0, max_steps]`).
fn summarise(trials: &[Trial], max_steps: usize) -> (MethodResult, Behaviour) {
    let rewards: Vec<f64> = trials.iter().map(|t| t.reward).collect();
    let s = Summary::bounded(&rewards, 0.0, max_steps as f64);
    let (mut undo, mut pairs) = (0usize, 0usize);
    for t in trials {
        for w in t.actions.windows(2) {
            if w[0] != Action::Forward.id() && w[1] != Action::Forward.id() {
                pairs += 1;
                undo += usize::from(w[0] != w[1]);
            }
        }
    }
    let result = MethodResult { mean_reward: s.mean, ci95: s.ci95, min: s.min, max: s.max, rewards };
    let behaviour = Behaviour {
        crashes: trials.iter().filter(|t| t.crashed).count(),
        dither: if pairs == 0 { 0.0 } else { undo as f64 / pairs as f64 },
    };
    (result, behaviour)
}

/// Row `i` of a 2-column matrix.
/// The whole map from a processed image to the unit square, `whitening` then `map`, which is
/// affine: `z = scale(M x + c)`, evaluated with one 2 x 1200 product per observation.
struct Affine(AffineMap);

impl Affine {
    fn new(map: &StateMap) -> Self {
        Self(map.affine())
    }

    fn apply(&self, obs: &[f64]) -> Vec<f64> {
        let mut z = vec![0.0; 2];
        self.0.apply(obs, &mut z).expect("a camera frame has the width the map was fitted on");
        z
    }
}

/// Acts with `act` (a reactive policy) but never undoes the previous turn: where it picks
/// the turn opposite to the one just made, it turns the same way again. An optimal policy on
/// the true pose never undoes a turn (that returns to where it was for no reward), so the
/// restriction costs nothing there; on an aliased 2-D state it stops the Left/Right dithering.
fn no_reverse<'a>(
    mut act: impl FnMut(&[f64]) -> usize + 'a,
) -> impl FnMut(&[f64], Pose, usize, &mut PolicyRng) -> usize + 'a {
    let mut last = Action::Forward.id();
    move |o: &[f64], _: Pose, k: usize, _: &mut PolicyRng| {
        if k == 0 {
            last = Action::Forward.id();
        }
        let mut a = act(o);
        if a != Action::Forward.id() && last != Action::Forward.id() && a != last {
            a = last;
        }
        last = a;
        a
    }
}

fn row2(m: pp::linalg::MatRef<'_, f64>, i: usize) -> [f64; 2] {
    [m[(i, 0)], m[(i, 1)]]
}

fn main() -> Result<(), Box<dyn Error + Send + Sync>> {
    let args = Args::parse();
    std::fs::create_dir_all(&args.out)?;
    let started = Instant::now();
    let mut seconds = BTreeMap::new();
    let mut robot = SimCreate::new();

    // 1. Data: the random policy, turning about after each collision.
    let t = Instant::now();
    let progress = bar(args.steps as u64, "collect");
    let data: Recorded<FrameRecord> =
        collect_with_recovery(&mut robot, args.steps, args.seed, uniform_random(3)?, |r: &SimCreate| {
            progress.set_position(progress.position() + 1);
            r.record().expect("a simulated frame has a record")
        })?;
    progress.finish();
    seconds.insert("collect", t.elapsed().as_secs_f64());
    let raw = &data.transitions;
    println!("{} samples, {} collisions", raw.len(), data.collisions);

    // 2. Realism of the simulated camera, on these frames.
    let t = Instant::now();
    let realism = RealismReport::from_samples(raw.states(), &data.states, robot.size())?;
    println!("\nRealism check (paper: PC1 follows the wall in view, PC2 the lighting):\n{realism}");
    seconds.insert("realism", t.elapsed().as_secs_f64());

    // 3-4. PCA to 25 dimensions, whitened; predictive projection: 2 x 25 from [I 0],
    // orthonormalised, unit square (`camera::paper_params`).
    let t = Instant::now();
    let params = camera::paper_params();
    let fit_bar = bar(150, "PP fit");
    let pp_map = fit_view(raw.view(), &params, &mut |p| {
        fit_bar.set_position(p.evaluations as u64);
        Control::Continue
    })?;
    fit_bar.finish();
    seconds.insert("pp_fit", t.elapsed().as_secs_f64());
    let whitening = pp_map.whitening().ok_or("the fit whitens")?;
    let explained = whitening.pca().explained_variance_ratio();
    println!("PCA: 25 components explain {:.1}% of the variance (paper: about 91%)", 100.0 * explained);
    let trace = pp_map.trace().ok_or("a fitted map has a trace")?.clone();
    println!(
        "PP fit: objective {:.4} -> {:.4} in {} evaluations, {:.1} s ({})",
        trace.initial_value, trace.final_value, trace.evaluations, trace.seconds, trace.stop
    );
    // The same fit with orthonormal rows and a learned width (`pp_orthonormal`).
    let ortho_params = args.orthonormal_start.apply(params.clone().rows(Rows::Orthonormal));
    let ortho_map = fit_view(raw.view(), &ortho_params, &mut |_| Control::Continue)?;
    let ortho_trace = ortho_map.trace().ok_or("a fitted map has a trace")?;
    println!(
        "PP orthonormal fit: objective {:.4} -> {:.4} in {} evaluations, {:.1} s, width {:.2} ({})",
        ortho_trace.initial_value,
        ortho_trace.final_value,
        ortho_trace.evaluations,
        ortho_trace.seconds,
        ortho_trace.width.unwrap_or(f64::NAN),
        ortho_trace.stop
    );
    if let Some(v) = ortho_trace.search.as_ref().and_then(|s| s.paper) {
        println!("  the paper's fit first: {v}");
    }
    // The baseline: the first two (whitened) principal components, scaled the same way.
    let pca_map = StateMap::principal_components(raw, 2)?;
    let (pp_data, pca_data, ortho_data) = (
        pp_map.transform_transitions(raw)?,
        pca_map.transform_transitions(raw)?,
        ortho_map.transform_transitions(raw)?,
    );
    // The closed-form linear baselines in the fit's whitened coordinates (docs/results.md).
    let white = raw.try_map_states(|m| whitening.apply(m))?;
    let closed_form = |a| StateMap::from_projection(Some(whitening.clone()), a, raw.states());
    let linear_map = closed_form(baseline::linear_predictive_projection(&white, 2)?)?;
    let tica_map = closed_form(baseline::tica_projection(&white, 2)?)?;
    let (linear_data, tica_data) = (linear_map.transform_transitions(raw)?, tica_map.transform_transitions(raw)?);

    // 5. Structure: how well each 2-D projection predicts the true distance and angle.
    let t = Instant::now();
    let distance: Vec<f64> = data.states.iter().map(|r| wall_ahead(r.pose, robot.size()).distance).collect();
    let angle: Vec<f64> = data.states.iter().map(|r| wall_ahead(r.pose, robot.size()).angle).collect();
    let points = |d: &Transitions| (0..d.len()).map(|i| row2(d.states(), i)).collect::<Vec<_>>();
    let (pp_points, pca_points, ortho_points) = (points(&pp_data), points(&pca_data), points(&ortho_data));
    let (linear_points, tica_points) = (points(&linear_data), points(&tica_data));
    let mut structure_out = BTreeMap::new();
    for (name, pts) in [
        ("pp", &pp_points),
        ("pca", &pca_points),
        ("pp_orthonormal", &ortho_points),
        ("linear", &linear_points),
        ("tica", &tica_points),
    ] {
        let s = StructureResult { r2_distance: knn_r2(pts, &distance, 10, 5), r2_angle: knn_r2(pts, &angle, 10, 5) };
        structure_out.insert(name, s);
    }
    seconds.insert("structure", t.elapsed().as_secs_f64());

    // 6. Policies.
    let t = Instant::now();
    let basis = camera::basis()?;
    let lspi_params = LspiParams::new(args.gamma);
    let learn = |d: &Transitions, name: &str| -> Result<GreedyPolicy<RbfBasis>, Box<dyn Error + Send + Sync>> {
        let result = lspi(d, basis.clone(), &lspi_params)?;
        println!("LSPI on {name}: {:?} after {} iterations", result.termination, result.iterations.len());
        Ok(result.policy)
    };
    let pp_policy = learn(&pp_data, "PP")?;
    let pca_policy = learn(&pca_data, "PCA")?;
    let ortho_policy = learn(&ortho_data, "PP orthonormal")?;
    let linear_policy = learn(&linear_data, "the linear predictive projection")?;
    let tica_policy = learn(&tica_data, "TICA")?;
    // Proto-value functions on the same PP samples, subsampled with the run's seed.
    let pvf_params = args.pvf.params().seed(args.seed);
    let pvf_basis = ProtoValueBasis::from_transitions(&pp_data, &pvf_params)?;
    let pvf = PvfDiagnostics {
        params: pvf_params,
        points: pvf_basis.n_points(),
        sigma: pvf_basis.sigma(),
        components: pvf_basis.eigenvalues().iter().filter(|&&l| l < 1e-9).count(),
    };
    let pvf_result = lspi(&pp_data, pvf_basis, &lspi_params)?;
    println!(
        "LSPI on PP with proto-value functions: {:?} after {} iterations",
        pvf_result.termination,
        pvf_result.iterations.len()
    );
    let pvf_policy = pvf_result.policy;
    let oracle = oracle::Oracle::new(robot.size(), 0.98);
    seconds.insert("policies", t.elapsed().as_secs_f64());

    // 7. Tests: the same 80 starts for every method.
    let t = Instant::now();
    let (pp_features, pca_features) = (Affine::new(&pp_map), Affine::new(&pca_map));
    let ortho_features = Affine::new(&ortho_map);
    let (linear_features, tica_features) = (Affine::new(&linear_map), Affine::new(&tica_map));
    let (trials, max_steps, seed) = (args.trials, args.max_steps, args.seed);
    let (mut methods, mut behaviour) = (BTreeMap::new(), BTreeMap::new());
    let mut record = |name: &'static str, (m, b): (MethodResult, Behaviour)| {
        methods.insert(name, m);
        behaviour.insert(name, b);
    };
    let pp_trials = run_trials(&mut robot, trials, max_steps, seed, "pp", |o, _, _, _| {
        pp_policy.act(&pp_features.apply(o)).expect(PROJECTED)
    })?;
    record("pp", summarise(&pp_trials, max_steps));
    let rich_trials = run_trials(
        &mut robot,
        trials,
        max_steps,
        seed,
        "pp_rich",
        no_reverse(|o| pp_policy.act(&pp_features.apply(o)).expect(PROJECTED)),
    )?;
    record("pp_rich", summarise(&rich_trials, max_steps));
    let ortho_trials = run_trials(&mut robot, trials, max_steps, seed, "pp_orthonormal", |o, _, _, _| {
        ortho_policy.act(&ortho_features.apply(o)).expect(PROJECTED)
    })?;
    record("pp_orthonormal", summarise(&ortho_trials, max_steps));
    let pvf_trials = run_trials(&mut robot, trials, max_steps, seed, "pp_pvf", |o, _, _, _| {
        pvf_policy.act(&pp_features.apply(o)).expect(PROJECTED)
    })?;
    record("pp_pvf", summarise(&pvf_trials, max_steps));
    let pca_trials = run_trials(&mut robot, trials, max_steps, seed, "pca", |o, _, _, _| {
        pca_policy.act(&pca_features.apply(o)).expect(PROJECTED)
    })?;
    record("pca", summarise(&pca_trials, max_steps));
    let linear_trials = run_trials(&mut robot, trials, max_steps, seed, "linear", |o, _, _, _| {
        linear_policy.act(&linear_features.apply(o)).expect(PROJECTED)
    })?;
    record("linear", summarise(&linear_trials, max_steps));
    let tica_trials = run_trials(&mut robot, trials, max_steps, seed, "tica", |o, _, _, _| {
        tica_policy.act(&tica_features.apply(o)).expect(PROJECTED)
    })?;
    record("tica", summarise(&tica_trials, max_steps));
    let random_trials =
        run_trials(&mut robot, trials, max_steps, seed, "random", |_, _, _, rng| rng.random_range(0..3))?;
    record("random", summarise(&random_trials, max_steps));
    let oracle_trials = run_trials(&mut robot, trials, max_steps, seed, "oracle", |_, pose, _, _| oracle.act(pose))?;
    record("oracle", summarise(&oracle_trials, max_steps));
    seconds.insert("trials", t.elapsed().as_secs_f64());
    // 8. Report.
    println!(
        "\n{:<9} {:>7} {:>17} {:>5} {:>5} {:>8} {:>7}",
        "method", "reward", "95% CI", "min", "max", "crashes", "dither"
    );
    for name in ["pp", "pp_rich", "pp_pvf", "pp_orthonormal", "pca", "linear", "tica", "random", "oracle"] {
        let (m, b) = (&methods[name], &behaviour[name]);
        println!(
            "{name:<14} {:>7.2} [{:>6.2}, {:>6.2}] {:>5} {:>5} {:>5}/{:<2} {:>7.2}",
            m.mean_reward, m.ci95[0], m.ci95[1], m.min, m.max, b.crashes, trials, b.dither
        );
    }
    println!("\nStructure (cross-validated 10-NN R^2 from the 2-D projection):");
    for (name, s) in &structure_out {
        println!("{name:<14} distance {:.3}  angle {:.3}", s.r2_distance, s.r2_angle);
    }

    let t = Instant::now();
    figures::frames(&mut robot, &args.out)?;
    let pp_actions = pp_points.iter().map(|z| pp_policy.act(z)).collect::<Result<Vec<usize>, _>>()?;
    let pca_actions = pca_points.iter().map(|z| pca_policy.act(z)).collect::<Result<Vec<usize>, _>>()?;
    let poses: Vec<Pose> = data.states.iter().map(|r| r.pose).collect();
    figures::figure4(&mut robot, &args.out, &poses, [(&pca_points, &pca_actions), (&pp_points, &pp_actions)])?;
    figures::figure5(&args.out, &methods)?;
    seconds.insert("figures", t.elapsed().as_secs_f64());
    seconds.insert("total", started.elapsed().as_secs_f64());

    let results = Results {
        seed: args.seed,
        trials,
        methods,
        structure: structure_out,
        diagnostics: Diagnostics {
            behaviour,
            steps: raw.len(),
            collisions: data.collisions,
            pca_explained_variance: explained,
            realism,
            pp_fit: trace,
            pp_orthonormal_fit: ortho_trace.clone(),
            pvf,
            seconds: seconds.clone(),
        },
    };
    let path = args.out.join("results.json");
    std::fs::write(&path, serde_json::to_string_pretty(&results)?)?;
    println!("\nwrote {} and figures; {:.1} s in all {:?}", path.display(), seconds["total"], seconds);
    Ok(())
}
