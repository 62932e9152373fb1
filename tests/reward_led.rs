//! The reward-led start on a small pendulum-with-distractor data set: the plain fit learns the
//! predictable oscillator, the reward-aware fit (the default weight and start) the pendulum.
//! Deterministic (everything is seeded); a few seconds in the dev profile.

#[allow(dead_code)]
#[path = "../examples/common/stats.rs"]
mod stats;

use pp::core::{FitParams, FitStart, ObjectiveParams, StateMap, fit};
use pp::envs::{Distractor, Pendulum, collect_episodes, uniform_random};
use stats::canonical_correlations;

#[test]
fn the_reward_aware_fit_finds_the_pendulum_where_the_plain_fit_takes_the_distractor() {
    let (mixing, collect) = (3, 103);
    let mut env = Distractor::noisy_pendulum(5.0, 0.3, mixing).unwrap();
    let data = collect_episodes(&mut env, 200, 100, collect, uniform_random(3).unwrap()).unwrap();
    // The same trials without the mix: (theta, theta') and the oscillator.
    let mut hidden = Distractor::new(Pendulum::new(), 5.0, 0.3).unwrap();
    let truth = collect_episodes(&mut hidden, 200, 100, collect, uniform_random(3).unwrap()).unwrap();
    let smaller_cc = |m: &StateMap, cols: usize| {
        let z = m.transform_transitions(&data).unwrap();
        canonical_correlations(z.states(), truth.states().subcols(cols, 2))[1]
    };

    let plain = fit(&data, &FitParams::paper(2)).unwrap();
    assert!(smaller_cc(&plain, 2) > 0.99 && smaller_cc(&plain, 0) < 0.1, "{:?}", plain.trace());

    let reward = fit(&data, &FitParams::paper(2).reward_weight(ObjectiveParams::DEFAULT_REWARD_WEIGHT)).unwrap();
    let trace = reward.trace().unwrap();
    assert_eq!(trace.starts[trace.best_start].init, FitStart::RewardLed, "{trace:?}");
    assert!(smaller_cc(&reward, 0) > 0.99 && smaller_cc(&reward, 2) < 0.1, "{trace:?}");
    assert!(trace.reward_error.is_some_and(|e| e < 0.05), "{trace:?}");
}
