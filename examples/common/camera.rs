//! The camera robot's protocol (Sprague 2009 §3.2; docs/reproducing.md), shared by the robot
//! example and the suite: the fit's settings, the LSPI basis, the test trials, and how much of
//! the pose a 2-D projection keeps.
use pp::core::{FitParams, Rows};
use pp::envs::create::{Pose, SimCreate};
use pp::envs::{Env, PolicyRng};
use pp::linalg::KeepComponents;
use pp::lspi::RbfBasis;
use rand::SeedableRng;
use std::error::Error;

/// Random-policy steps of training data.
pub const STEPS: usize = 6000;
/// Test trials per method.
pub const TRIALS: usize = 80;
/// Steps per trial at most.
pub const MAX_STEPS: usize = 50;
/// Discount of LSPI.
pub const GAMMA: f64 = 0.9;
/// Principal components the frames are whitened to.
pub const COMPONENTS: usize = 25;

/// The paper's fit on the camera's frames: PCA to 25 dimensions, whitened; a 2 x 25 `A` from
/// `[I 0]`, orthonormalised by Gram-Schmidt after the fit; 150 evaluations, or until the
/// direction of `A` moves by less than the default 1e-3 over three line searches (1e-2 stops
/// too early here).
pub fn paper_params() -> FitParams {
    FitParams::paper(2).whitening(KeepComponents::Count(COMPONENTS)).rows(Rows::GramSchmidt).max_evals(150)
}

/// LSPI's basis: 16 Gaussian RBFs at `{.2, .4, .6, .8}^2` of the unit square,
/// `sigma^2 = .03`, per action.
pub fn basis() -> Result<RbfBasis, Box<dyn Error + Send + Sync>> {
    let levels = vec![0.2, 0.4, 0.6, 0.8];
    Ok(RbfBasis::grid(&[levels.clone(), levels], 0.03f64.sqrt(), 3)?)
}

/// One test trial's outcome.
pub struct Trial {
    pub reward: f64,
    pub crashed: bool,
    pub actions: Vec<usize>,
}

/// Runs `trials` trials of at most `max_steps` steps; trial `t` starts from the pose that
/// `reset(Some(seed + 1_000_003 (t + 1)))` draws, the same for every method. `done` is called
/// after each trial (a progress bar).
pub fn run_trials(
    robot: &mut SimCreate,
    trials: usize,
    max_steps: usize,
    seed: u64,
    mut done: impl FnMut(),
    mut policy: impl FnMut(&[f64], Pose, usize, &mut PolicyRng) -> usize,
) -> Result<Vec<Trial>, Box<dyn Error + Send + Sync>> {
    let mut rng = PolicyRng::seed_from_u64(seed ^ 0x5eed);
    let mut out = Vec::with_capacity(trials);
    for t in 0..trials {
        let mut obs = robot.reset(Some(seed.wrapping_add(1_000_003 * (t as u64 + 1))))?;
        let mut trial = Trial { reward: 0.0, crashed: false, actions: Vec::new() };
        for k in 0..max_steps {
            let pose = robot.pose().ok_or("no pose after reset")?;
            let action = policy(&obs, pose, k, &mut rng);
            trial.actions.push(action);
            let step = robot.step(action)?;
            trial.reward += step.reward;
            if step.terminated {
                trial.crashed = true;
                break;
            }
            obs = step.obs;
        }
        out.push(trial);
        done();
    }
    Ok(out)
}

/// Cross-validated `R^2` of `k`-NN regression (mean of the `k` nearest training points) from
/// `points` to `y`, over `folds` contiguous blocks (the samples are one trajectory, so random
/// folds would put each point's time neighbours in its training set).
pub fn knn_r2(points: &[[f64; 2]], y: &[f64], k: usize, folds: usize) -> f64 {
    let n = points.len();
    let mean = y.iter().sum::<f64>() / n as f64;
    let total: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    let mut residual = 0.0;
    for f in 0..folds {
        let (lo, hi) = (f * n / folds, (f + 1) * n / folds);
        let train: Vec<usize> = (0..n).filter(|i| !(lo..hi).contains(i)).collect();
        for i in lo..hi {
            let mut d: Vec<(f64, usize)> = train
                .iter()
                .map(|&j| ((points[i][0] - points[j][0]).powi(2) + (points[i][1] - points[j][1]).powi(2), j))
                .collect();
            let k = k.min(d.len());
            d.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
            let guess = d[..k].iter().map(|&(_, j)| y[j]).sum::<f64>() / k as f64;
            residual += (y[i] - guess).powi(2);
        }
    }
    1.0 - residual / total
}
