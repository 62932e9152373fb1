//! The search over starts on the chaotic map (`x' = 1 - 2x^2` beside an action-steered `y`,
//! behind the paper's noise): no linear method sees `x`, the plain fit collapses onto `y`, and
//! the orthonormal fit after the search recovers both. Deterministic (everything is seeded); a
//! few seconds in the dev profile.

#[allow(dead_code)]
#[path = "../examples/common/stats.rs"]
mod stats;

use pp::core::{FitParams, FitStart, Judge, Rows, Search, StateMap, fit};
use pp::envs::tasks::{CartPole, ChaoticMap, VelocityCart};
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

    let params = FitParams::paper(2).rows(Rows::Orthonormal).search(Search::default().samples(1000).judge(None));
    let searched = fit(&data, &params).unwrap();
    let trace = searched.trace().unwrap();
    assert!(smallest(&searched) > 0.99, "{} {trace:?}", smallest(&searched));
    let screen = trace.search.as_ref().unwrap();
    assert_eq!(screen.samples, 1000);
    assert_eq!(screen.screened.len(), 19);
    // What won was a random start: the closed-form ones keep the linearly predictable y.
    assert!(matches!(trace.starts[0].init, FitStart::Candidate { .. }), "{:?}", trace.starts[0]);
}

/// `Search::judge` on the same chaotic data: the paper's collapsed answer scores worse
/// than the best screened start, so the search's answer is returned, bit for bit.
#[test]
fn the_paper_first_search_drops_a_collapsed_paper_fit() {
    let (mixing, collect) = (3, 1003);
    let mut noisy = NoisyMixed::task(ChaoticMap::new(), mixing);
    let data = collect_episodes(&mut noisy, 30, 100, collect, uniform_random(2).unwrap()).unwrap();
    let search = Search::default().samples(1000).judge(None);
    let orthonormal = FitParams::paper(2).rows(Rows::Orthonormal);
    let searched = fit(&data, &orthonormal.clone().search(search)).unwrap();
    let judged = fit(&data, &orthonormal.search(search.judge(Judge::default()))).unwrap();
    let verdict = judged.trace().unwrap().search.as_ref().unwrap().paper.unwrap();
    assert!(!verdict.kept && verdict.conditioning < Judge::default().min_conditioning, "{verdict:?}");
    assert_eq!(judged.projection(), searched.projection());
}

/// On the paper's noisy pendulum, where the paper's fit finds the state, its answer stands:
/// the same `A` as `FitParams::paper`, bit for bit.
#[test]
fn the_paper_first_search_keeps_the_paper_fit_on_the_pendulum() {
    let mut noisy = NoisyMixed::pendulum(11);
    let data = collect_episodes(&mut noisy, 200, 100, 12, uniform_random(3).unwrap()).unwrap();
    let paper = fit(&data, &FitParams::paper(2)).unwrap();
    let params = FitParams::paper(2).rows(Rows::Orthonormal).search(Search::default().judge(Judge::default()));
    let judged = fit(&data, &params).unwrap();
    let verdict = judged.trace().unwrap().search.as_ref().unwrap().paper.unwrap();
    assert!(verdict.kept, "{verdict:?}");
    assert_eq!(judged.projection(), paper.projection());
}

/// `Search::judge` on CartPole behind the noisy mix (the suite's seed 15), where the
/// paper's fit finds the state without collapsing but its row space, judged with one width,
/// scores a little above the best screened start: within `Judge::tolerance`, so its answer
/// stands, bit for bit.
#[test]
fn the_paper_first_search_tolerates_an_uncollapsed_paper_fit() {
    let mut noisy = NoisyMixed::task(CartPole::new(), 15);
    let data = collect_episodes(&mut noisy, 300, 500, 1015, uniform_random(2).unwrap()).unwrap();
    let paper = fit(&data, &FitParams::paper(4)).unwrap();
    let params = FitParams::paper(4).rows(Rows::Orthonormal).search(Search::default().judge(Judge::default()));
    let judged = fit(&data, &params).unwrap();
    let verdict = judged.trace().unwrap().search.as_ref().unwrap().paper.unwrap();
    assert!(verdict.kept && verdict.value > verdict.best_screened, "{verdict:?}");
    assert!(verdict.conditioning >= Judge::default().min_conditioning, "{verdict:?}");
    assert_eq!(judged.projection(), paper.projection());
}

/// `Search::judge` on the velocity cart behind the noisy mix (the suite's seed 8): the
/// paper's answer has not collapsed but scores 3.35x the best screened start, so the first
/// verdict rejects it; the cart's velocity is set by the action alone (`v' = VELOCITIES[a]`
/// plus noise), so the search runs again without that direction, where the paper's answer
/// scores within `Judge::tolerance` of the best, and its `A` is returned whole, bit for bit.
/// (Here that answer holds `x` but only part of `v`: the smallest canonical correlation is
/// 0.979, where the search's answer with the velocity held 0.9999; docs/results.md.)
#[test]
fn the_paper_first_search_keeps_the_paper_fit_judged_without_the_action_echo() {
    let mut noisy = NoisyMixed::task(VelocityCart::new(), 8);
    let data = collect_episodes(&mut noisy, 100, 50, 1008, uniform_random(3).unwrap()).unwrap();
    let paper = fit(&data, &FitParams::paper(2)).unwrap();
    let params = FitParams::paper(2).rows(Rows::Orthonormal).search(Search::default().judge(Judge::default()));
    let judged = fit(&data, &params).unwrap();
    let search = judged.trace().unwrap().search.as_ref().unwrap();
    let first = search.paper.unwrap();
    assert!(!first.kept && first.conditioning >= Judge::default().min_conditioning, "{first:?}");
    let echo = search.echo.as_ref().unwrap();
    assert!(
        Some(echo.share) == Judge::default().echo_share && echo.dropped.len() == 1 && echo.dropped[0] > 0.98,
        "{echo:?}"
    );
    let second = search.without_echo.as_ref().unwrap().paper.unwrap();
    assert!(second.kept && second.value > second.best_screened, "{second:?}");
    assert!(judged.trace().unwrap().action_echo.is_none());
    assert_eq!(judged.projection(), paper.projection());
}
