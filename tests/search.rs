//! The search over starts on the chaotic map (`x' = 1 - 2x^2` beside an action-steered `y`,
//! behind the paper's noise): no linear method sees `x`, the plain fit collapses onto `y`, and
//! the orthonormal fit after the search recovers both. Deterministic (everything is seeded); a
//! few seconds in the dev profile.

#[allow(dead_code)]
#[path = "../examples/common/stats.rs"]
mod stats;

use pp::core::{FitParams, FitStart, Rows, Search, StateMap, fit};
use pp::envs::tasks::ChaoticMap;
use pp::envs::{NoisyMixed, collect_episodes, uniform_random};
use stats::canonical_correlations;

#[test]
fn the_search_recovers_the_chaotic_map_where_one_start_does_not() {
    let (mixing, collect) = (3, 1003);
    let mut noisy = NoisyMixed::task(ChaoticMap::new(), mixing);
    let data = collect_episodes(&mut noisy, 30, 100, collect, uniform_random(2).unwrap()).unwrap();
    let truth = collect_episodes(&mut ChaoticMap::new(), 30, 100, collect, uniform_random(2).unwrap()).unwrap();
    let smallest = |m: &StateMap| {
        let z = m.transform_transitions(&data).unwrap();
        canonical_correlations(z.states(), truth.states())[1]
    };
    let linear = StateMap::linear_predictive(&data, 2).unwrap();
    assert!(smallest(&linear) < 0.5, "{}", smallest(&linear));
    let plain = fit(&data, &FitParams::paper(2)).unwrap();
    assert!(smallest(&plain) < 0.9, "{}", smallest(&plain));

    let params = FitParams::new(2).rows(Rows::Orthonormal).search(Search::default().samples(1000));
    let searched = fit(&data, &params).unwrap();
    let trace = searched.trace().unwrap();
    assert!(smallest(&searched) > 0.99, "{} {trace:?}", smallest(&searched));
    let screen = trace.search.as_ref().unwrap();
    assert_eq!(screen.samples, 1000);
    assert_eq!(screen.screened.len(), 19);
    // What won was a random start: the closed-form ones keep the linearly predictable y.
    assert!(matches!(trace.starts[0].init, FitStart::Candidate { .. }), "{:?}", trace.starts[0]);
}
