//! Your own environment through the whole pipeline: implement [`Env`], check it, collect random
//! transitions, fit a predictive projection, learn a policy with LSPI on the projected unit box,
//! and compare it with a random policy.
//!
//! The task: a ball sits on the crest of a hill and rolls off unless the ground under it is
//! nudged left or right (`x'' = 4 x + 5 u + noise`, `u` in {-1, 0, 1}); leaving `|x| < 1` ends
//! the episode with reward -1, every other step gives 0. Its sensors report `[x, x']` and three
//! vibration channels that carry nothing but noise; [`NoisyMixed`] adds three more noise
//! channels and mixes all eight with a random matrix, so no single observation says where the
//! ball is.
//!
//! ```text
//! cargo run --release --example custom_env [-- --seed SEED --restarts RESTARTS]
//! ```
//!
//! The fit has local minima here, so it restarts twice from random orthonormal starts by
//! default (`--restarts`; measured in docs/reproducing.md).
use clap::Parser;
use faer::linalg::solvers::SolveLstsq;
use pp::core::{FitParams, Rows, StateMap, fit};
use pp::envs::{Env, EnvError, NoisyMixed, Step, check_env, collect_episodes, evaluate_policy, uniform_random};
use pp::linalg::{Mat, Transitions};
use pp::lspi::{GreedyPolicy, LspiParams, RbfBasis, lspi, random_cover};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use std::error::Error;

/// Your own environment (a ball on a hilltop) through the whole pipeline.
#[derive(Parser, Debug)]
#[command(version, long_about = None)]
struct Args {
    /// Seed of everything random (the environment and its mixing, the data, the fit's
    /// restarts, LSPI's cover, the evaluation).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Random orthonormal restarts of the fit after `[I 0]`, the lowest objective kept.
    #[arg(long, default_value_t = 2)]
    restarts: usize,
}

/// A ball on a hilltop, observed with three useless vibration sensors.
pub struct Hilltop {
    state: Option<[f64; 2]>,
    rng: Xoshiro256PlusPlus,
}

impl Hilltop {
    /// A hilltop whose starts and sensor noise come from a generator seeded with `seed` (until
    /// `reset` is given a seed of its own).
    pub fn new(seed: u64) -> Self {
        Self { state: None, rng: Xoshiro256PlusPlus::seed_from_u64(seed) }
    }
    fn observe(&mut self, [x, v]: [f64; 2]) -> Vec<f64> {
        [x, v].into_iter().chain((0..3).map(|_| self.rng.random_range(-2.0..2.0))).collect()
    }
}

impl Env for Hilltop {
    fn n_actions(&self) -> usize {
        3
    }
    fn n_features(&self) -> usize {
        5
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        self.rng = seed.map_or(self.rng.clone(), Xoshiro256PlusPlus::seed_from_u64);
        let start = [self.rng.random_range(-0.2..0.2), self.rng.random_range(-0.2..0.2)];
        self.state = Some(start);
        Ok(self.observe(start))
    }
    fn step(&mut self, action: usize) -> Result<Step, EnvError> {
        let [x, v] = self.state.ok_or(EnvError::NeedsReset)?;
        let u = [-1.0, 0.0, 1.0].get(action).ok_or(EnvError::InvalidAction { action, n_actions: 3 })?;
        let v = v + 0.1 * (4.0 * x + 5.0 * u + self.rng.random_range(-3.0..3.0));
        let next = [x + 0.1 * v, v];
        let terminated = next[0].abs() > 1.0;
        self.state = (!terminated).then_some(next);
        Ok(Step { obs: self.observe(next), reward: if terminated { -1.0 } else { 0.0 }, terminated, truncated: false })
    }
    fn true_state(&self) -> Option<Vec<f64>> {
        self.state.map(|s| s.to_vec())
    }
}

/// A 2-D predictive projection with orthonormal rows: the fit from `[I 0]` and `restarts`
/// random restarts (seeded by `seed`), keeping the lowest objective (it has local minima).
pub fn fit_best(data: &Transitions, restarts: usize, seed: u64) -> Result<StateMap, Box<dyn Error>> {
    let map = fit(data, &FitParams::paper(2).rows(Rows::GramSchmidt).restarts(restarts).seed(seed))?;
    let trace = map.trace().ok_or("a fitted map has a trace")?;
    let values: Vec<f64> = trace.starts.iter().map(|s| s.final_value).collect();
    println!("{} random transitions; objective after each start: {values:.2?}", data.len());
    Ok(map)
}

/// LSPI with RBFs on a random cover of the mapped training states (radius = width = 0.15).
pub fn learn(data: &Transitions, map: &StateMap, seed: u64) -> Result<GreedyPolicy<RbfBasis>, Box<dyn Error>> {
    let mapped = map.transform_transitions(data)?;
    let centres = random_cover(mapped.states(), 0.15, &mut Xoshiro256PlusPlus::seed_from_u64(seed))?;
    let result = lspi(&mapped, RbfBasis::new(centres, 0.15, 3)?, &LspiParams::new(0.95).ridge(0.1))?;
    println!("  LSPI: {} RBF centres, {:?}", result.policy.basis().n_centres(), result.termination);
    Ok(result.policy)
}

/// The fraction of the variance of `y` that an affine function of the columns of `z` explains.
pub fn r_squared(z: &Mat<f64>, y: &[f64]) -> f64 {
    let x = Mat::from_fn(z.nrows(), z.ncols() + 1, |i, j| if j == 0 { 1.0 } else { z[(i, j - 1)] });
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let y = Mat::from_fn(y.len(), 1, |i, _| y[i] - mean);
    (&x * x.qr().solve_lstsq(&y)).squared_norm_l2() / y.squared_norm_l2()
}

/// `steps` observations and the true states behind them, cycling through the actions and
/// resetting after each fall.
pub fn rollout(env: &mut impl Env, steps: usize, seed: u64) -> Result<(Mat<f64>, Vec<Vec<f64>>), EnvError> {
    let (mut obs, mut truth) = (Vec::new(), Vec::new());
    let mut o = env.reset(Some(seed))?;
    for i in 0..steps {
        truth.push(env.true_state().expect("a simulator knows its state"));
        obs.push(o);
        let step = env.step(i % env.n_actions())?;
        o = if step.terminated { env.reset(None)? } else { step.obs };
    }
    Ok((Mat::from_fn(steps, env.n_features(), |i, j| obs[i][j]), truth))
}

fn main() -> Result<(), Box<dyn Error>> {
    let Args { seed, restarts } = Args::parse();
    let mut env = NoisyMixed::new(Hilltop::new(seed), 3, 1.0, seed)?;
    check_env(&mut env)?;

    // Random-action episodes, then a 2-D predictive projection of the 8 mixed channels.
    let data = collect_episodes(&mut env, 200, 100, seed, uniform_random(3)?)?;
    let map = fit_best(&data, restarts, seed)?;

    // Does the learned state space hold the true (x, x')? Check on a fresh rollout.
    let (observations, truth) = rollout(&mut env, 2000, seed + 1)?;
    let pca = StateMap::principal_components(&data, 2)?;
    // The closed-form linear baselines (docs/results.md).
    let linear = StateMap::linear_predictive(&data, 2)?;
    let tica = StateMap::tica(&data, 2)?;
    println!("mean steps on the hill over 100 episodes (at most 500), by state space:");
    for (name, map) in [
        ("predictive projection", &map),
        ("first two principal components", &pca),
        ("linear predictive projection", &linear),
        ("TICA", &tica),
    ] {
        let z = map.transform(observations.as_ref())?;
        let r2 = |k: usize| r_squared(&z, &truth.iter().map(|s| s[k]).collect::<Vec<_>>());
        println!("{name}: explains {:.3} of the variance of x and {:.3} of x'", r2(0), r2(1));
        let policy = learn(&data, map, seed)?;
        let act = |o: &[f64], _: &mut _| policy.act(&map.transform_one(o).expect("8 values")).expect("a 2-D state");
        let stats = evaluate_policy(&mut env, 100, 500, seed + 2, act)?;
        println!("  greedy policy: {:6.1} steps ({} rolled off)", stats.mean_steps(), stats.n_terminated());
    }
    let random = evaluate_policy(&mut env, 100, 500, seed + 2, uniform_random(3)?)?;
    println!("random actions:  {:6.1} steps ({} rolled off)", random.mean_steps(), random.n_terminated());
    Ok(())
}
