//! A fast end-to-end run of a reduced `examples/custom_env.rs` pipeline: the example's own
//! environment behind noise and mixing, predictive projections with one restart on 150 random
//! episodes, LSPI on the projected unit box, and the greedy policy against random actions.
//! Deterministic (everything is seeded); about 2-3 s in the dev profile.

// The example's `main` is not used here.
#[allow(dead_code)]
#[path = "../examples/custom_env.rs"]
mod custom_env;

use custom_env::{Hilltop, fit_best, learn, r_squared, rollout};
use pp::envs::{NoisyMixed, check_env, collect_episodes, evaluate_policy, uniform_random};

#[test]
fn predictive_projection_recovers_the_state_and_its_policy_beats_random() {
    let seed = 5;
    let mut env = NoisyMixed::new(Hilltop::new(seed), 3, 1.0, seed).unwrap();
    check_env(&mut env).unwrap();
    let data = collect_episodes(&mut env, 150, 100, seed, uniform_random(3).unwrap()).unwrap();
    let map = fit_best(&data, 1, seed).unwrap();

    let (observations, truth) = rollout(&mut env, 500, seed + 1).unwrap();
    let z = map.transform(observations.as_ref()).unwrap();
    for k in 0..2 {
        let r2 = r_squared(&z, &truth.iter().map(|s| s[k]).collect::<Vec<_>>());
        assert!(r2 > 0.95, "true coordinate {k}: R^2 = {r2}, trace {:?}", map.trace());
    }

    let policy = learn(&data, &map, seed).unwrap();
    let act = |o: &[f64], _: &mut _| policy.act(&map.transform_one(o).unwrap()).unwrap();
    let learned = evaluate_policy(&mut env, 20, 200, seed + 2, act).unwrap();
    let random = evaluate_policy(&mut env, 20, 200, seed + 2, uniform_random(3).unwrap()).unwrap();
    let (pp, rnd) = (learned.mean_steps(), random.mean_steps());
    assert!(pp > 150.0 && pp > 5.0 * rnd, "greedy policy {pp} steps, random {rnd} steps");
}
