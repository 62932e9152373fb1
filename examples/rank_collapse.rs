//! The plain fit against the orthonormal fit (`FitParams::orthonormal`) on two tasks where the
//! plain objective can prefer an `A` that is not of full rank (paper §2): a CartPole with
//! Gymnasium CartPole-v1's dynamics (d = 4) and a chaotic map `x' = 1 - 2 x^2` beside an
//! action-steered `y` (d = 2), each behind the noisy mix of the pendulum experiment (6 white
//! noise dimensions of variance 10, a random mixing matrix), random actions.
//!
//! For each task and seed it prints the singular values of the learned `A` (a collapse shows as
//! singular values orders of magnitude apart) and the smallest canonical correlation between
//! the projected training states and the true state.
//!
//! ```text
//! cargo run --release --example rank_collapse                 # 6 seeds of each task
//! cargo run --release --example rank_collapse -- --seeds 2    # quicker
//! ```
#[path = "pendulum/stats.rs"]
#[allow(dead_code)]
mod stats;

use clap::Parser;
use pp::core::{FitParams, fit};
use pp::envs::{Env, EnvError, NoisyMixed, Step, collect_episodes, uniform_random};
use pp::linalg::Transitions;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use stats::canonical_correlations;

#[derive(Parser)]
struct Args {
    /// Seeds per task (0, 1, ...).
    #[arg(long, default_value_t = 6)]
    seeds: u64,
    /// CartPole episodes per seed.
    #[arg(long, default_value_t = 300)]
    cartpole_episodes: usize,
    /// Chaotic-map episodes of 100 steps per seed.
    #[arg(long, default_value_t = 50)]
    chaotic_episodes: usize,
}

/// Gymnasium CartPole-v1's dynamics (explicit Euler, tau = 0.02 s), its termination
/// (|x| > 2.4 or |theta| > 12 degrees) and its start (each state uniform in [-0.05, 0.05]).
struct CartPole {
    state: [f64; 4],
    rng: Xoshiro256PlusPlus,
}

impl Env for CartPole {
    fn n_actions(&self) -> usize {
        2
    }
    fn obs_dim(&self) -> usize {
        4
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        self.state = std::array::from_fn(|_| self.rng.random_range(-0.05..0.05));
        Ok(self.state.to_vec())
    }
    fn step(&mut self, action: usize) -> Result<Step, EnvError> {
        let (gravity, masspole, total_mass, length, force_mag, tau) = (9.8, 0.1, 1.1, 0.5, 10.0, 0.02);
        let polemass_length = masspole * length;
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if action == 1 { force_mag } else { -force_mag };
        let (sin, cos) = theta.sin_cos();
        let temp = (force + polemass_length * theta_dot * theta_dot * sin) / total_mass;
        let theta_acc = (gravity * sin - cos * temp) / (length * (4.0 / 3.0 - masspole * cos * cos / total_mass));
        let x_acc = temp - polemass_length * theta_acc * cos / total_mass;
        self.state = [x + tau * x_dot, x_dot + tau * x_acc, theta + tau * theta_dot, theta_dot + tau * theta_acc];
        let terminated = self.state[0].abs() > 2.4 || self.state[2].abs() > 12.0 * 2.0 * std::f64::consts::PI / 360.0;
        Ok(Step { obs: self.state.to_vec(), reward: 1.0, terminated, truncated: false })
    }
    fn true_state(&self) -> Option<Vec<f64>> {
        Some(self.state.to_vec())
    }
}

/// `x' = 1 - 2 x^2` (chaotic on [-1, 1]; x and x' are uncorrelated) and `y' = 0.8 y + 0.3 (a - 1)`
/// for actions 0, 1, 2; the start uniform in [-1, 1]^2.
struct ChaoticMap {
    state: [f64; 2],
    rng: Xoshiro256PlusPlus,
}

impl Env for ChaoticMap {
    fn n_actions(&self) -> usize {
        3
    }
    fn obs_dim(&self) -> usize {
        2
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        self.state = [self.rng.random_range(-1.0..1.0), self.rng.random_range(-1.0..1.0)];
        Ok(self.state.to_vec())
    }
    fn step(&mut self, action: usize) -> Result<Step, EnvError> {
        let [x, y] = self.state;
        self.state = [1.0 - 2.0 * x * x, 0.8 * y + 0.3 * (action as f64 - 1.0)];
        Ok(Step { obs: self.state.to_vec(), reward: 0.0, terminated: false, truncated: false })
    }
    fn true_state(&self) -> Option<Vec<f64>> {
        Some(self.state.to_vec())
    }
}

/// Noisy-mixed data and the true states of the same trials (replayed on the inner task with
/// the same seed, as the pendulum experiment does).
fn data<E: Env, F: Fn() -> E>(make: F, episodes: usize, seed: u64) -> Result<(Transitions, Transitions), EnvError> {
    let mut noisy = NoisyMixed::new(make(), 6, 10.0, seed.wrapping_mul(7919) + 1)?;
    let n_actions = noisy.n_actions();
    let observed = collect_episodes(&mut noisy, episodes, 200, seed, uniform_random(n_actions)?)?;
    let truth = collect_episodes(&mut make(), episodes, 200, seed, uniform_random(n_actions)?)?;
    assert_eq!(observed.actions(), truth.actions(), "the replay follows the same trials");
    Ok((observed, truth))
}

fn report(
    task: &str,
    seed: u64,
    observed: &Transitions,
    truth: &Transitions,
    d: usize,
) -> Result<(), Box<dyn std::error::Error>> {
    for orthonormal in [false, true] {
        let map = fit(observed, &FitParams::new(d).orthonormal(orthonormal))?;
        let a = map.projection();
        let sv: Vec<String> =
            a.singular_values().map_err(|e| format!("{e:?}"))?.iter().map(|s| format!("{s:.4}")).collect();
        let z = map.project(observed.states())?;
        let cc = canonical_correlations(z.as_ref(), truth.states());
        let t = map.trace().ok_or("a fitted map has a trace")?;
        println!(
            "| {task} | {seed} | {} | {} | {} | {:.4} | {:.1} | {} |",
            if orthonormal { "orthonormal" } else { "plain" },
            observed.len(),
            sv.join(", "),
            cc.iter().copied().fold(f64::INFINITY, f64::min),
            t.final_value,
            t.evaluations,
        );
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    println!(
        "| task | seed | fit | samples | singular values of A | smallest canonical correlation | objective | evaluations |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let rng = || Xoshiro256PlusPlus::seed_from_u64(0);
    for seed in 0..args.seeds {
        let (observed, truth) = data(|| CartPole { state: [0.0; 4], rng: rng() }, args.cartpole_episodes, seed)?;
        report("CartPole", seed, &observed, &truth, 4)?;
    }
    for seed in 0..args.seeds {
        let (observed, truth) = data(|| ChaoticMap { state: [0.0; 2], rng: rng() }, args.chaotic_episodes, seed)?;
        report("chaotic map", seed, &observed, &truth, 2)?;
    }
    Ok(())
}
