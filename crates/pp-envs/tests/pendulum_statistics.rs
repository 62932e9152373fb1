//! The simulator reproduces the statistics of the paper's pendulum data sets (paper §3.1) as an
//! independent implementation of the protocol measured them:
//! 500 random-action trials from upright of at most 100 steps give 4300-4500 samples, with
//! variance of theta about 0.35 and of theta' about 5.97 (variances of the sampled states `s`).
//!
//! Measured with seeds 0..20: 4384-4527 samples (mean 4460, sd 49), var theta 0.340-0.357
//! (mean 0.346, sd 0.005), var theta' 5.78-6.10 (mean 5.96, sd 0.085). Each seed must lie at
//! least four of those standard deviations inside the bounds below, and the mean over the
//! seeds near the published values.
use pp_envs::{Env, Pendulum, collect_episodes, uniform_random};

const SEEDS: u64 = 8;

fn sample_variance(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
}

/// `(samples, var theta, var theta')` of one 500-trial data set.
fn statistics(seed: u64) -> (usize, f64, f64) {
    let mut env = Pendulum::new();
    let policy = uniform_random(env.n_actions()).unwrap();
    let data = collect_episodes(&mut env, 500, 100, seed, policy).unwrap();
    let column = |j| (0..data.len()).map(|i| data.states()[(i, j)]).collect::<Vec<_>>();
    (data.len(), sample_variance(&column(0)), sample_variance(&column(1)))
}

#[test]
fn random_trials_match_published_statistics() {
    let mut sums = (0.0, 0.0, 0.0);
    for seed in 0..SEEDS {
        let (n, var_theta, var_theta_dot) = statistics(seed);
        println!("seed {seed}: {n} samples, var theta {var_theta:.4}, var theta' {var_theta_dot:.4}");
        assert!((4250..=4650).contains(&n), "seed {seed}: {n} samples");
        assert!((0.32..=0.38).contains(&var_theta), "seed {seed}: var theta {var_theta}");
        assert!((5.5..=6.4).contains(&var_theta_dot), "seed {seed}: var theta' {var_theta_dot}");
        sums = (sums.0 + n as f64, sums.1 + var_theta, sums.2 + var_theta_dot);
    }
    let k = SEEDS as f64;
    let (n, var_theta, var_theta_dot) = (sums.0 / k, sums.1 / k, sums.2 / k);
    assert!((4300.0..=4500.0).contains(&n), "mean samples {n}");
    assert!((var_theta - 0.35).abs() < 0.015, "mean var theta {var_theta}");
    assert!((var_theta_dot - 5.97).abs() < 0.15, "mean var theta' {var_theta_dot}");
}
