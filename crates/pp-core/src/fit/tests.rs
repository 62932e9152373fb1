//! The fit's tests (the driver through its public entry points).
use crate::error::CoreError;
use crate::*;
use faer::{Mat, MatRef};
use pp_linalg::{KeepComponents, Transitions, TransitionsView};

pub(crate) fn rotation_data(n: usize, noise_dims: usize) -> Transitions {
    // Two true coordinates rotating slowly, plus deterministic distractors, mixed.
    let dim = 2 + noise_dims;
    let raw = |i: usize| -> Vec<f64> {
        let t = i as f64 * 0.21;
        let mut v = vec![t.cos() * (1.0 + 0.3 * (t * 0.07).sin()), t.sin()];
        for k in 0..noise_dims {
            v.push((((i * 7919 + k * 104_729) % 1000) as f64 / 1000.0 - 0.5) * 3.0);
        }
        v
    };
    let mix = |v: Vec<f64>| -> Vec<f64> {
        (0..dim)
            .map(|r| {
                (0..dim)
                    .map(|c| {
                        v[c] * (1.0 + ((r * 3 + c * 5) % 7) as f64 / 7.0) * if (r + c) % 2 == 0 { 1.0 } else { -0.5 }
                    })
                    .sum()
            })
            .collect()
    };
    let mut b = Transitions::builder(dim, 1);
    for i in 0..n {
        b.push(&mix(raw(i)), 0, 0.0, &mix(raw(i + 1)), false).unwrap();
    }
    b.build().unwrap()
}

#[test]
fn fit_lowers_the_objective_and_maps_to_the_unit_box() {
    let data = rotation_data(200, 3);
    let map = fit(&data, &FitParams::paper(2).max_evals(60)).unwrap();
    let t = map.trace().unwrap();
    assert!(t.final_value < t.initial_value, "{t:?}");
    assert!(t.evaluations <= 61);
    let z = map.transform(data.states()).unwrap();
    for c in 0..2 {
        let col: Vec<f64> = (0..z.nrows()).map(|i| z[(i, c)]).collect();
        assert_eq!(col.iter().cloned().fold(f64::INFINITY, f64::min), 0.0);
        assert_eq!(col.iter().cloned().fold(f64::NEG_INFINITY, f64::max), 1.0);
    }
}

#[test]
fn params_are_validated_before_work() {
    let data = rotation_data(30, 1);
    assert!(matches!(
        fit(&data, &FitParams::paper(0)),
        Err(CoreError::InvalidComponents { n_components: 0, n_features: 3 })
    ));
    assert!(matches!(
        fit(&data, &FitParams::paper(4)),
        Err(CoreError::InvalidComponents { n_components: 4, n_features: 3 })
    ));
    let no_mass = FitParams::paper(2).objective(ObjectiveParams::default().mass(0.0));
    assert!(matches!(fit(&data, &no_mass), Err(CoreError::InvalidMass(_))));
    assert!(matches!(no_mass.check(), Err(CoreError::InvalidMass(_))));
    assert!(matches!(
        fit(&data, &FitParams::paper(2).direction_tol(Some(f64::NAN))),
        Err(CoreError::InvalidParameter { name: "direction_tol", .. })
    ));
    assert!(matches!(
        fit(&data, &FitParams::paper(2).warm_start(Some(WarmStart::default().samples(1)))),
        Err(CoreError::InvalidParameter { name: "warm_start.samples", .. })
    ));
    assert!(matches!(fit(&data, &FitParams::paper(2).max_evals(0)), Err(CoreError::InvalidBudget(0))));
    let bad = Init::Given(Mat::zeros(2, 2));
    assert!(matches!(fit(&data, &FitParams::paper(2).init(bad)), Err(CoreError::MatrixShape { .. })));
    assert!(StateMap::from_json("{").is_err());
}

#[test]
fn warm_start_fits_a_subsample_then_refines() {
    let data = rotation_data(400, 2);
    let w = WarmStart::default().samples(100).refine_evals(5).seed(3);
    let map = fit(&data, &FitParams::paper(2).max_evals(40).warm_start(Some(w))).unwrap();
    let t = map.trace().unwrap();
    let ws = t.warm_start.as_ref().expect("400 > 2 * 100 samples");
    assert_eq!(ws.samples, 100);
    assert!(ws.evaluations <= 40 && t.evaluations <= ws.evaluations + 5, "{t:?}");
    assert!(matches!(t.stop, FitStop::Budget | FitStop::Converged | FitStop::DirectionSettled { .. }), "{t:?}");
    assert_ne!(ws.stop, FitStop::LineSearchFailed, "{t:?}");
    // The refinement ran on all 400 samples: at most 400 * 399 ordered pairs.
    assert!(t.pairs > 0 && t.pairs <= 400 * 399, "{t:?}");
    // Without a warm start (or with too little data for one) the trace says so.
    let plain = fit(&data, &FitParams::paper(2).max_evals(10).warm_start(None)).unwrap();
    assert!(plain.trace().unwrap().warm_start.is_none());
    let small = fit(&data, &FitParams::paper(2).max_evals(10).warm_start(Some(w.samples(300)))).unwrap();
    assert!(small.trace().unwrap().warm_start.is_none());
}

#[test]
fn orthonormal_fit_keeps_orthonormal_rows_and_learns_a_width() {
    let data = rotation_data(300, 3);
    for method in [crate::Method::Exact, crate::Method::Truncated, crate::Method::Fast, crate::Method::Auto] {
        let params = FitParams::paper(2)
            .rows(Rows::Orthonormal)
            .objective(ObjectiveParams::default().method(method))
            .max_evals(40);
        let map = fit(&data, &params).unwrap();
        let t = map.trace().expect("a fitted map has a trace");
        let w = t.width.expect("an orthonormal fit records its width");
        assert!(w.is_finite() && w > 0.0, "{t:?}");
        assert!(t.final_value < t.initial_value && t.evaluations <= 40, "{method:?}: {t:?}");
        assert!(t.values.windows(2).all(|v| v[1] <= v[0]), "{t:?}");
        // A = w Q with orthonormal rows.
        let a = map.projection();
        let g = a * a.transpose();
        for i in 0..2 {
            for j in 0..2 {
                let expected = if i == j { w * w } else { 0.0 };
                assert!((g[(i, j)] - expected).abs() <= 1e-10 * w * w, "{method:?}: A A^T = {g:?}, w = {w}");
            }
        }
        // The plain fit has no width.
        assert!(fit(&data, &FitParams::paper(2).max_evals(5)).unwrap().trace().unwrap().width.is_none());
    }
}

#[test]
fn orthonormal_fit_with_a_warm_start_and_a_given_start() {
    let data = rotation_data(400, 2);
    let w = WarmStart { samples: 100, refine_evals: 4, seed: 3 };
    let map = fit(&data, &FitParams::paper(2).rows(Rows::Orthonormal).max_evals(30).warm_start(Some(w))).unwrap();
    let t = map.trace().expect("a fitted map has a trace");
    assert!(t.warm_start.is_some() && t.width.is_some(), "{t:?}");
    // The start's row space and width: a rank-deficient start cannot be orthonormalised.
    let rank_one = Init::Given(Mat::from_fn(2, 4, |i, _| (i + 1) as f64));
    let err = fit(&data, &FitParams::paper(2).rows(Rows::Orthonormal).init(rank_one.clone())).unwrap_err();
    assert!(matches!(err, CoreError::DegenerateMatrix { .. }), "{err}");
    // The plain fit starts from it (its rank is free to change).
    assert!(fit(&data, &FitParams::paper(2).init(rank_one).max_evals(5)).is_ok());
    // A scaled start keeps its scale as the width: [2I 0] starts at w = 2, the plain start's ||A||.
    let scaled = Init::Given(Mat::from_fn(2, 4, |i, j| if i == j { 2.0 } else { 0.0 }));
    let one = fit(&data, &FitParams::paper(2).rows(Rows::Orthonormal).init(scaled).max_evals(1)).unwrap();
    assert_eq!(one.trace().unwrap().width, Some(2.0));
}

#[test]
fn random_init_is_seeded() {
    let data = rotation_data(60, 2);
    let p = FitParams::paper(2).init(Init::Random { seed: 4 }).max_evals(5);
    let (a, b) = (fit(&data, &p).unwrap(), fit(&data, &p).unwrap());
    assert_eq!(a.projection(), b.projection());
}

#[test]
fn restarts_keep_the_lowest_objective_and_list_every_start() {
    let data = rotation_data(150, 3);
    let single = fit(&data, &FitParams::paper(2).max_evals(20)).unwrap();
    let params = FitParams::paper(2).max_evals(20).restarts(3).seed(11);
    let map = fit(&data, &params).unwrap();
    let t = map.trace().unwrap();
    assert_eq!(t.starts.len(), 4);
    assert_eq!(t.starts[0].init, FitStart::Init(InitKind::Identity));
    assert_eq!(t.starts[0].final_value, single.trace().unwrap().final_value);
    for (r, s) in t.starts.iter().enumerate().skip(1) {
        assert_eq!(s.init, FitStart::Restart { index: r });
        assert!(s.evaluations >= 1 && s.evaluations <= 20, "{s:?}");
    }
    let lowest = t.starts.iter().map(|s| s.final_value).fold(f64::INFINITY, f64::min);
    assert_eq!(t.final_value, lowest);
    assert_eq!(t.starts[t.best_start].final_value, lowest);
    assert_eq!(t.evaluations, t.starts[t.best_start].evaluations);
    // Seeded: the same restarts again, other ones with another seed.
    let again = fit(&data, &params).unwrap();
    let values = |m: &StateMap| m.trace().unwrap().starts.iter().map(|s| s.final_value).collect::<Vec<_>>();
    assert_eq!(values(&again), values(&map));
    assert_eq!(again.projection(), map.projection());
    let other = fit(&data, &params.clone().seed(12)).unwrap();
    assert_ne!(values(&other)[1..], values(&map)[1..]);
}

#[test]
fn an_observer_stop_ends_the_fit_and_skips_the_restarts() {
    let data = rotation_data(150, 3);
    for rows in [Rows::Free, Rows::Orthonormal] {
        let params = FitParams::paper(2).max_evals(50).restarts(2).rows(rows);
        let full = fit(&data, &params.clone().restarts(0)).unwrap();
        let mut seen = Vec::new();
        let map = fit_view(data.view(), &params, &mut |p| {
            seen.push(*p);
            if seen.len() == 5 { Control::Stop } else { Control::Continue }
        })
        .unwrap();
        let t = map.trace().unwrap();
        assert_eq!(seen.len(), 5, "no evaluation is reported after the stop");
        assert_eq!(seen.iter().map(|p| p.evaluations).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
        assert!(seen.windows(2).all(|w| w[1].value <= w[0].value), "the lowest value so far");
        assert_eq!(t.stop, FitStop::Stopped);
        assert_eq!(t.evaluations, 5);
        assert_eq!(t.starts.len(), 1, "no restart runs after a stop");
        // The line searches completed before the stop are the uninterrupted fit's; the cut
        // one ends at the best point it had evaluated.
        assert!(t.final_value.is_finite() && t.final_value <= t.initial_value);
        let full_values = &full.trace().unwrap().values;
        assert_eq!(t.values[0], full_values[0]);
        let done = &t.values[..t.values.len() - 1];
        assert_eq!(done, &full_values[..done.len()]);
    }
}

#[test]
fn a_row_major_view_fits_the_same_bits_as_the_owned_batch() {
    let data = rotation_data(300, 3);
    let (n, k) = (data.len(), data.n_features());
    let (s, s2) = (pp_linalg::to_row_major(data.states()), pp_linalg::to_row_major(data.next_states()));
    let view = TransitionsView::new(
        MatRef::from_row_major_slice(&s, n, k),
        data.actions(),
        data.rewards(),
        MatRef::from_row_major_slice(&s2, n, k),
        data.terminal(),
        data.n_actions(),
    )
    .unwrap();
    for params in [FitParams::paper(2).max_evals(30), FitParams::paper(2).max_evals(30).whitening(None)] {
        let owned = fit(&data, &params).unwrap();
        let viewed = fit_view(view, &params, &mut |_| Control::Continue).unwrap();
        assert_eq!(owned.projection(), viewed.projection());
        assert_eq!(owned.trace().unwrap().values, viewed.trace().unwrap().values);
        assert_eq!(owned.transform(data.states()).unwrap(), viewed.transform(data.states()).unwrap());
    }
}

#[test]
fn fit_stop_reads_as_before_and_round_trips() {
    assert_eq!(FitStop::Budget.to_string(), "the budget is used up");
    assert_eq!(FitStop::Converged.to_string(), "converged");
    assert_eq!(FitStop::LineSearchFailed.to_string(), "the line search failed twice in a row");
    let settled = FitStop::DirectionSettled { tol: 1e-3 };
    assert_eq!(settled.to_string(), "the direction of A settled (moved < 1e-3 over 3 line searches)");
    let json = serde_json::to_string(&settled).unwrap();
    assert_eq!(serde_json::from_str::<FitStop>(&json).unwrap(), settled);
}

#[test]
fn a_fitted_whitening_keeps_the_components_asked_for() {
    let data = rotation_data(200, 3);
    let map = fit(&data, &FitParams::paper(2).whitening(KeepComponents::Count(3)).max_evals(10)).unwrap();
    assert_eq!(map.whitening().unwrap().n_components(), 3);
    assert_eq!(map.projection().ncols(), 3);
    assert!(fit(&data, &FitParams::paper(4).whitening(KeepComponents::Count(3))).is_err());
}

/// A large, predictable rotation that says nothing about the reward (whitened components
/// 0 and 1), a smaller noisy drift that decides it (component 2) and weak noise (3).
fn distractor_data(n: usize) -> Transitions {
    let mut x = 0.0f64;
    let mut rows = Vec::with_capacity(n + 1);
    for i in 0..=n {
        let t = i as f64 * 0.3;
        let h = ((i * 7919) % 1000) as f64 / 1000.0 - 0.5;
        x = 0.9 * x + h;
        let noise = (((i * 104_729) % 997) as f64 / 997.0 - 0.5) * 0.5;
        rows.push([5.0 * t.cos(), 5.0 * t.sin(), x, noise]);
    }
    let s = Mat::from_fn(n, 4, |i, j| rows[i][j]);
    let s2 = Mat::from_fn(n, 4, |i, j| rows[i + 1][j]);
    let r = (0..n).map(|i| if rows[i][2] > 0.3 { -1.0 } else { 0.0 }).collect();
    Transitions::new(s, vec![0; n], r, s2, vec![false; n], 1).unwrap()
}

fn a_bits(m: &StateMap) -> Vec<u64> {
    let a = m.projection();
    (0..a.nrows()).flat_map(|i| (0..a.ncols()).map(move |j| a[(i, j)].to_bits())).collect()
}

#[test]
fn reward_weight_zero_is_the_plain_fit() {
    let data = distractor_data(300);
    let plain = fit(&data, &FitParams::paper(2).max_evals(25)).unwrap();
    let zero = fit(&data, &FitParams::paper(2).max_evals(25).reward_weight(0.0)).unwrap();
    assert_eq!(a_bits(&plain), a_bits(&zero));
    let (p, z) = (plain.trace().unwrap(), zero.trace().unwrap());
    assert_eq!((&p.values, p.evaluations, p.starts.len()), (&z.values, z.evaluations, 1));
    assert_eq!((p.reward_error, z.reward_error), (None, None));
}

#[test]
fn the_reward_led_start_runs_second_counts_its_lead_and_the_lower_objective_is_kept() {
    let data = distractor_data(300);
    let params = FitParams::paper(1).max_evals(25).reward_weight(crate::ObjectiveParams::DEFAULT_REWARD_WEIGHT);
    let map = fit(&data, &params).unwrap();
    let trace = map.trace().unwrap();
    assert_eq!(trace.starts.len(), 2);
    assert_eq!(
        (&trace.starts[0].init, &trace.starts[1].init),
        (&FitStart::Init(InitKind::Identity), &FitStart::RewardLed)
    );
    let best = trace.starts.iter().map(|s| s.final_value).fold(f64::INFINITY, f64::min);
    assert_eq!(trace.final_value, best);
    assert!(trace.reward_error.is_some_and(|e| e > 0.0 && e < 1.5), "{:?}", trace.reward_error);
    // The lead stage has a third of the budget (9 of 25) on top of the start's own 25; its
    // values are not among the trace's (they are of the heavier objective).
    let led = &trace.starts[1];
    assert!(led.evaluations > 25 && led.evaluations <= 25 + 9, "{led:?}");
    // Off: one start only, the same as the first start above.
    let first = fit(&data, &params.clone().reward_start(false)).unwrap();
    assert_eq!(
        first.trace().unwrap().starts,
        trace.starts[..1]
            .iter()
            .map(|s| FitStartSummary { seconds: first.trace().unwrap().starts[0].seconds, ..s.clone() })
            .collect::<Vec<_>>()
    );
}

#[test]
fn reward_aware_fits_are_thread_independent_and_work_orthonormal() {
    let data = distractor_data(400);
    let params = FitParams::paper(2).max_evals(20).reward_weight(crate::ObjectiveParams::DEFAULT_REWARD_WEIGHT);
    let run = |threads: usize, p: &FitParams| {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| fit(&data, p).unwrap())
    };
    assert_eq!(a_bits(&run(1, &params)), a_bits(&run(2, &params)));
    let ortho = params.clone().rows(Rows::Orthonormal);
    let (m1, m2) = (run(1, &ortho), run(2, &ortho));
    assert_eq!(a_bits(&m1), a_bits(&m2));
    let t = m1.trace().unwrap();
    assert!(t.final_value < t.initial_value && t.width.is_some() && t.reward_error.is_some());
    // A = w Q with orthonormal rows.
    let (a, w) = (m1.projection(), t.width.unwrap());
    for i in 0..2 {
        for j in 0..2 {
            let dot: f64 = (0..a.ncols()).map(|c| a[(i, c)] * a[(j, c)]).sum::<f64>() / (w * w);
            assert!((dot - f64::from(u8::from(i == j))).abs() < 1e-10, "{dot}");
        }
    }
}

#[test]
fn settings_round_trip_through_json_and_are_checked_when_read() {
    let given = Init::Given(Mat::from_fn(2, 3, |i, j| (i * 3 + j) as f64 - 1.5));
    let all = [
        FitParams::new(2),
        FitParams::paper(2),
        FitParams::paper(3)
            .rows(Rows::Orthonormal)
            .init(Init::Random { seed: 7 })
            .whitening(KeepComponents::Count(5))
            .direction_tol(None)
            .restarts(4)
            .seed(9)
            .warm_start(None)
            .reward_weight(crate::ObjectiveParams::DEFAULT_REWARD_WEIGHT)
            .reward_start(false),
        FitParams::paper(2).rows(Rows::GramSchmidt).init(given).whitening(None).max_evals(17),
        FitParams::paper(1).init(Init::Linear).whitening(KeepComponents::VarianceFraction(0.9)),
    ];
    for p in all {
        let json = p.to_json();
        assert_eq!(FitParams::from_json(&json).unwrap(), p, "{json}");
    }
    // Missing fields take the defaults; n_components is required; unknown fields and invalid
    // values are errors that say what is wrong.
    assert_eq!(FitParams::from_json(r#"{"n_components": 2}"#).unwrap(), FitParams::new(2));
    let err = |json: &str| FitParams::from_json(json).unwrap_err().to_string();
    assert!(err("{}").contains("n_components"), "{}", err("{}"));
    assert!(err(r#"{"n_components": 2, "whiten": false}"#).contains("unknown field `whiten`"));
    assert!(err(r#"{"n_components": 0}"#).contains("n_components"));
    assert!(err(r#"{"n_components": 2, "max_evals": 0}"#).contains("budget"));
    assert!(err(r#"{"n_components": 2, "direction_tol": -1.0}"#).contains("direction_tol"));
    assert!(err(r#"{"n_components": 2, "objective": {"mass": 2.0}}"#).contains("mass"));
    assert!(err(r#"{"n_components": 2, "warm_start": {"samples": 1}}"#).contains("warm_start.samples"));
    assert!(err(r#"{"n_components": 2, "rows": "sideways"}"#).contains("unknown variant"));
    // The minimisers' settings are checked the same way.
    assert!(serde_json::from_str::<crate::minimize::CgParams>(r#"{"value_tol": -1.0}"#).is_err());
    assert!(serde_json::from_str::<crate::minimize::stiefel::StiefelParams>(r#"{"gradient_tol": -1.0}"#).is_err());
    let cg: crate::minimize::CgParams = serde_json::from_str(r#"{"red": 2.0}"#).unwrap();
    assert_eq!(cg, crate::minimize::CgParams::default().red(2.0));
}

#[test]
fn a_fitted_map_records_its_settings_and_keeps_them_through_json() {
    let data = rotation_data(80, 2);
    let params = FitParams::paper(2).max_evals(8).rows(Rows::GramSchmidt).whitening(KeepComponents::Count(3));
    let map = fit(&data, &params).unwrap();
    let valid = params.check().unwrap();
    assert_eq!(map.trace().unwrap().params.as_ref(), Some(valid.params()));
    let back = StateMap::from_json(&map.to_json()).unwrap();
    assert_eq!(back.trace().unwrap().params.as_ref(), Some(valid.params()));
    // A map saved without them still reads.
    let mut v: serde_json::Value = serde_json::from_str(&map.to_json()).unwrap();
    v["trace"].as_object_mut().unwrap().remove("params");
    assert!(StateMap::from_json(&v.to_string()).unwrap().trace().unwrap().params.is_none());
}

#[test]
fn the_minimisers_settings_are_recorded_checked_and_used() {
    use crate::minimize::stiefel::StiefelParams;
    use crate::minimize::{CgParams, Length};
    // Settings saved before the minimisers' settings existed read with their defaults.
    let mut old: serde_json::Value = serde_json::from_str(&FitParams::new(2).to_json()).unwrap();
    for field in ["cg", "stiefel"] {
        assert!(old.as_object_mut().unwrap().remove(field).is_some(), "{field} is serialised");
    }
    let read = FitParams::from_json(&old.to_string()).unwrap();
    assert_eq!(read, FitParams::new(2).cg(CgParams::default()).stiefel(StiefelParams::default()));
    // Set ones round-trip; invalid ones, and a length (the fit sets the budgets), are errors.
    let set = FitParams::new(2).cg(CgParams::default().red(3.0)).stiefel(StiefelParams::default().max_step(0.25));
    assert_eq!(FitParams::from_json(&set.to_json()).unwrap(), set);
    let name = |p: FitParams| match p.check() {
        Err(CoreError::InvalidParameter { name, .. }) => name,
        other => panic!("{other:?}"),
    };
    assert_eq!(name(FitParams::new(2).cg(CgParams::default().red(0.0))), "red");
    assert_eq!(name(FitParams::new(2).stiefel(StiefelParams::default().max_log_step(-1.0))), "max_log_step");
    assert_eq!(name(FitParams::new(2).cg(CgParams::default().length(Length::Evaluations(9)))), "cg.length");
    assert_eq!(
        name(FitParams::new(2).stiefel(StiefelParams::default().length(Length::LineSearches(3)))),
        "stiefel.length"
    );
    assert!(FitParams::from_json(r#"{"n_components": 2, "cg": {"red": -1.0}}"#).is_err());
    // The stages run with them, and the map records them.
    let data = rotation_data(120, 2);
    let free = FitParams::paper(2).max_evals(30);
    let stiefel = FitParams::new(2).search(None).max_evals(30);
    for (default, changed) in [
        (free.clone(), free.cg(CgParams::default().red(50.0))),
        (stiefel.clone(), stiefel.stiefel(StiefelParams::default().max_step(0.05))),
    ] {
        let (a, b) = (fit(&data, &default).unwrap(), fit(&data, &changed).unwrap());
        assert_ne!(a_bits(&a), a_bits(&b));
        assert_eq!(b.trace().unwrap().params.as_ref(), Some(changed.check().unwrap().params()));
    }
}

#[test]
fn the_search_screens_every_start_and_fits_the_lowest_on_all_the_data() {
    let data = rotation_data(400, 3);
    let search = Search::default().candidates(4).samples(100).evals(6).keep(2).seed(3).judge(None);
    for rows in [Rows::Free, Rows::Orthonormal] {
        let params = FitParams::paper(2).rows(rows).max_evals(20).search(search);
        let map = fit(&data, &params).unwrap();
        let t = map.trace().unwrap();
        let s = t.search.as_ref().expect("the search is traced");
        assert_eq!(s.samples, 100);
        let kinds: Vec<&FitStart> = s.screened.iter().map(|c| &c.init).collect();
        assert_eq!(
            kinds[..3],
            [&FitStart::Init(InitKind::Identity), &FitStart::Init(InitKind::Linear), &FitStart::Tica]
        );
        assert_eq!(
            kinds[3..],
            (1..=4).map(|index| FitStart::Candidate { index }).collect::<Vec<_>>().iter().collect::<Vec<_>>()[..]
        );
        assert!(s.screened.iter().all(|c| (1..=6).contains(&c.evaluations) && c.value.is_finite()), "{s:?}");
        // The two lowest screened starts, in that order, are the fit's starts.
        let mut ranked = s.screened.clone();
        ranked.sort_by(|a, b| a.value.total_cmp(&b.value));
        assert_eq!(t.starts.len(), 2);
        assert_eq!(t.starts[0].init, ranked[0].init);
        assert_eq!(t.starts[1].init, ranked[1].init);
        assert_eq!(t.final_value, t.starts[t.best_start].final_value);
        assert!(t.starts.iter().all(|st| st.final_value >= t.final_value));
        // Seeded and repeatable.
        let again = fit(&data, &params).unwrap();
        assert_eq!(again.projection(), map.projection());
        assert_eq!(again.trace().unwrap().search.as_ref().unwrap().screened, s.screened);
    }
}

#[test]
fn the_search_keeps_the_restarts_and_small_data_are_screened_whole() {
    let data = rotation_data(150, 3);
    let params =
        FitParams::paper(2).max_evals(10).restarts(1).search(Search::default().candidates(2).samples(100).evals(3));
    let t = fit(&data, &params).unwrap().trace().unwrap().clone();
    assert_eq!(t.search.as_ref().unwrap().samples, 150, "150 <= 2 x 100: screened on everything");
    assert_eq!(t.starts.len(), 2);
    assert_eq!(t.starts[1].init, FitStart::Restart { index: 1 });
    // Without the search, the same restart from the same seed.
    let plain = fit(&data, &params.clone().search(None)).unwrap();
    assert_eq!(
        plain.trace().unwrap().starts[1],
        FitStartSummary { seconds: plain.trace().unwrap().starts[1].seconds, ..t.starts[1].clone() }
    );
}

#[test]
fn an_observer_stop_during_the_search_returns_the_best_screened_start() {
    let data = rotation_data(400, 3);
    let params = FitParams::paper(2)
        .rows(Rows::Orthonormal)
        .search(Search::default().candidates(3).samples(100).evals(4).judge(None));
    let mut calls = 0;
    let map = fit_view(data.view(), &params, &mut |_| {
        calls += 1;
        if calls == 10 { Control::Stop } else { Control::Continue }
    })
    .unwrap();
    let t = map.trace().unwrap();
    assert_eq!(t.stop, FitStop::Stopped);
    assert_eq!(t.starts.len(), 1);
    let s = t.search.as_ref().unwrap();
    assert!(s.screened.len() < 6, "the screen stops too: {s:?}");
    let lowest = s.screened.iter().map(|c| c.value).fold(f64::INFINITY, f64::min);
    assert_eq!(t.final_value, lowest);
    assert!(map.transform(data.states()).unwrap().col_as_slice(0).iter().all(|v| v.is_finite()));
}

#[test]
fn the_paper_first_search_keeps_the_paper_fit_or_the_search_bit_for_bit() {
    let data = rotation_data(400, 3);
    let search = Search::default().candidates(3).samples(100).evals(6).judge(None);
    let orthonormal = FitParams::paper(2).rows(Rows::Orthonormal).max_evals(20);
    let paper = fit(&data, &orthonormal.clone().rows(Rows::Free)).unwrap();
    let searched = fit(&data, &orthonormal.clone().search(search)).unwrap();
    for candidates in [0, 3] {
        let s = search.candidates(candidates).judge(Judge::default());
        let map = fit(&data, &orthonormal.clone().search(s)).unwrap();
        let t = map.trace().unwrap();
        let screen = t.search.as_ref().unwrap();
        let verdict = screen.paper.expect("the paper's fit is judged");
        let best = screen.screened.iter().map(|c| c.value).fold(f64::INFINITY, f64::min);
        assert_eq!(verdict.best_screened, best);
        assert!(verdict.value.is_finite() && verdict.value > 0.0, "{verdict:?}");
        assert_eq!(verdict, Judge::default().verdict(verdict.value, best, verdict.conditioning));
        assert!(verdict.conditioning > 0.0 && verdict.conditioning <= 1.0, "{verdict:?}");
        assert_eq!(t.params.as_ref().unwrap().check().unwrap().search(), Some(s));
        let expected = if verdict.kept { &paper } else { &searched };
        if verdict.kept || candidates == 3 {
            assert_eq!(a_bits(&map), a_bits(expected), "kept: {}", verdict.kept);
        }
        if verdict.kept {
            let summary = |t: &FitTrace| {
                t.starts.iter().map(|s| (s.init.clone(), s.evaluations, s.final_value.to_bits())).collect::<Vec<_>>()
            };
            assert_eq!(summary(t), summary(paper.trace().unwrap()));
        }
    }
}

#[test]
fn the_paper_first_search_needs_orthonormal_rows_and_reports_progress_on_one_scale() {
    let free = FitParams::paper(2).search(Search::default().judge(Judge::default()));
    let e = free.check().unwrap_err().to_string();
    assert!(e.contains("search.judge") && e.contains("orthonormal"), "{e}");
    let p = FitParams::paper(2)
        .rows(Rows::Orthonormal)
        .max_evals(10)
        .search(Search::default().candidates(2).samples(100).evals(3).judge(Judge::default()));
    assert_eq!(FitParams::from_json(&p.to_json()).unwrap(), p);
    let data = rotation_data(400, 3);
    let mut seen = Vec::new();
    fit_view(data.view(), &p, &mut |progress| {
        seen.push((progress.evaluations, progress.max_evals));
        Control::Continue
    })
    .unwrap();
    let total = seen[0].1;
    assert!(seen.iter().all(|&(e, m)| m == total && e <= total), "{seen:?}");
    assert!(seen.windows(2).all(|w| w[0].0 < w[1].0), "evaluations count up across the paper's fit and the screen");
}

#[test]
fn search_settings_are_checked() {
    for bad in [r#"{"keep": 0}"#, r#"{"evals": 0}"#, r#"{"samples": 1}"#, r#"{"screen": 3}"#] {
        assert!(serde_json::from_str::<Search>(bad).is_err(), "{bad}");
    }
    let p = FitParams::paper(2).search(Search::default().keep(2));
    assert_eq!(FitParams::from_json(&p.to_json()).unwrap(), p);
    let default = FitParams::from_json(r#"{"n_components": 2}"#).unwrap().check().unwrap().search();
    assert_eq!(default, Some(Search::default().judge(Judge::default())));
    let e = FitParams::from_json(r#"{"n_components": 2, "search": {"keep": 0}}"#).unwrap_err().to_string();
    assert!(e.contains("search.keep"), "{e}");
}

#[test]
fn the_default_fit_is_the_judged_search_with_orthonormal_rows_whatever_the_setters_order() {
    let judged = Search::default().judge(Judge::default());
    let valid = |p: &FitParams| p.check().unwrap();
    assert_eq!(FitParams::DEFAULT_ROWS, Rows::Orthonormal);
    assert_eq!(valid(&FitParams::new(2)).search(), Some(judged));
    assert_eq!(valid(&FitParams::new(2)), valid(&FitParams::paper(2).rows(Rows::Orthonormal).search(judged)));
    // A setter sets one thing: the rows set twice end where they were set last.
    assert_eq!(FitParams::new(2).rows(Rows::Free).rows(Rows::Orthonormal), FitParams::new(2));
    assert_eq!(valid(&FitParams::new(2).rows(Rows::Free)), valid(&FitParams::paper(2)));
    // Read back as the setters build it, resolved the same way.
    let read = |json: &str| FitParams::from_json(json).unwrap();
    assert_eq!(read(r#"{"n_components": 2}"#), FitParams::new(2));
    assert_eq!(valid(&read(r#"{"n_components": 2, "rows": "free"}"#)), valid(&FitParams::paper(2)));
    assert_eq!(read(r#"{"n_components": 2, "rows": "gram_schmidt"}"#), FitParams::new(2).rows(Rows::GramSchmidt));
    assert_eq!(valid(&read(r#"{"n_components": 2, "rows": "gram_schmidt"}"#)).search(), None);
    // A search given with other rows is a plain one; with orthonormal rows it is judged
    // unless its judge is set to none.
    let free_search = valid(&read(r#"{"n_components": 2, "rows": "free", "search": {}}"#));
    assert_eq!(free_search.search(), Some(Search::default().judge(None)));
    assert_eq!(
        valid(&read(r#"{"n_components": 2, "search": {"candidates": 3}}"#)).search(),
        Some(judged.candidates(3))
    );
    let plain = valid(&read(r#"{"n_components": 2, "search": {"judge": null}}"#));
    assert_eq!(plain.search(), Some(Search::default().judge(None)));
    assert_eq!(read(r#"{"n_components": 2, "search": null}"#), FitParams::new(2).search(None));
    let e = FitParams::from_json(r#"{"n_components": 2, "rows": "free", "search": {"paper_first": true}}"#);
    assert!(e.unwrap_err().to_string().contains("search.judge"));
    // The settings' earlier form, `paper_first`, reads as the judge it meant.
    let old = read(r#"{"n_components": 2, "search": {"paper_first": true, "candidates": 16}}"#);
    assert_eq!(valid(&old).search(), Some(judged));
    let old_plain = read(r#"{"n_components": 2, "search": {"paper_first": false}}"#);
    assert_eq!(valid(&old_plain).search(), Some(Search::default().judge(None)));
    // The resolved settings check to themselves and round-trip.
    for p in [FitParams::new(2), FitParams::paper(2), FitParams::new(2).rows(Rows::Free).search(Search::default())] {
        assert_eq!(read(&p.to_json()), p);
        let v = valid(&p);
        assert_eq!(valid(v.params()), v);
        assert_eq!(read(&v.params().to_json()), *v.params());
    }
}

/// `restarts(n)` runs its `n` restarts once under the default (the paper's fit first): where
/// the paper's answer is kept, beside its first start with free rows; where it is rejected,
/// beside the search's start with orthonormal rows (and not also inside the paper's fit, as
/// before, where the rejected paper's fit had run them too). The evaluations the observer
/// sees beyond the fit without restarts are exactly the listed restarts'.
#[test]
fn the_default_fit_runs_its_restarts_once() {
    let mut verdicts = Vec::new();
    let small = Search::default().candidates(3).samples(100).evals(4);
    for (data, max_evals, search) in [(rotation_data(400, 3), 40, small), (echo_data(300), 10, Search::default())] {
        let params = FitParams::new(2).max_evals(max_evals).search(search);
        let run = |p: &FitParams| {
            let mut seen = 0;
            let map = fit_view(data.view(), p, &mut |_| {
                seen += 1;
                Control::Continue
            })
            .unwrap();
            (map.trace().unwrap().clone(), seen)
        };
        let (t, seen) = run(&params.clone().restarts(2));
        let (single, seen_single) = run(&params);
        let restarts: Vec<_> = t.starts.iter().filter(|s| matches!(s.init, FitStart::Restart { .. })).collect();
        assert_eq!((restarts.len(), t.starts.len()), (2, 3), "{:?}", t.starts);
        let kept = t.search.as_ref().unwrap().paper.unwrap().kept;
        assert_eq!(single.search.as_ref().unwrap().paper.unwrap().kept, kept);
        assert_eq!(t.starts[0].final_value.to_bits(), single.starts[0].final_value.to_bits());
        assert_eq!(seen - seen_single, restarts.iter().map(|s| s.evaluations).sum::<usize>(), "kept: {kept}");
        verdicts.push(kept);
    }
    assert!(verdicts.contains(&false) && verdicts.contains(&true), "{verdicts:?}");
}

/// Frames of `w` "pixels" (u8): a bright bar drifting over a fixed background, the bar's
/// position the state; `next` is the frame after.
fn bar_frames(n: usize, w: usize) -> Vec<u8> {
    (0..(n + 1) * w)
        .map(|v| {
            let (i, j) = (v / w, v % w);
            let centre = (w as f64 / 2.0) * (1.0 + (i as f64 * 0.05).sin() * 0.8);
            let bar = 150.0 * (-((j as f64 - centre) / 3.0).powi(2)).exp();
            let texture = ((i * 31 + j * 17) % 7) as f64;
            (40.0 + bar + texture) as u8
        })
        .collect()
}

#[test]
fn fit_rows_reads_u8_f32_and_f64_to_the_same_bits_and_agrees_with_the_f64_fit() {
    use pp_linalg::RowMajor;
    let (n, w) = (240, 24);
    let px = bar_frames(n, w);
    let actions: Vec<usize> = (0..n).map(|i| i % 2).collect();
    let rewards = vec![0.0; n];
    let params = FitParams::paper(2).max_evals(8).whitening(KeepComponents::Count(6));
    let u8_map = {
        let (s, s2) = (RowMajor::new(&px[..n * w], n, w).unwrap(), RowMajor::new(&px[w..], n, w).unwrap());
        fit_rows(&s, &s2, &actions, &rewards, &params, &mut |_| Control::Continue).unwrap()
    };
    let f32s: Vec<f32> = px.iter().map(|&v| f32::from(v)).collect();
    let f64s: Vec<f64> = px.iter().map(|&v| f64::from(v)).collect();
    let f32_map = {
        let (s, s2) = (RowMajor::new(&f32s[..n * w], n, w).unwrap(), RowMajor::new(&f32s[w..], n, w).unwrap());
        fit_rows(&s, &s2, &actions, &rewards, &params, &mut |_| Control::Continue).unwrap()
    };
    let f64_map = {
        let (s, s2) = (RowMajor::new(&f64s[..n * w], n, w).unwrap(), RowMajor::new(&f64s[w..], n, w).unwrap());
        fit_rows(&s, &s2, &actions, &rewards, &params, &mut |_| Control::Continue).unwrap()
    };
    assert_eq!(a_bits(&u8_map), a_bits(&f32_map));
    assert_eq!(a_bits(&u8_map), a_bits(&f64_map));
    // The in-memory fit of the same numbers: equal up to the rounding of the block sums.
    let s = MatRef::from_row_major_slice(&f64s[..n * w], n, w);
    let s2 = MatRef::from_row_major_slice(&f64s[w..], n, w);
    let view = TransitionsView::new(s, &actions, &rewards, s2, &[false; 240], 2).unwrap();
    let mem = fit_view(view, &params, &mut |_| Control::Continue).unwrap();
    let (z_rows, z_mem) = (u8_map.transform(s).unwrap(), mem.transform(s).unwrap());
    let worst =
        (0..n).flat_map(|i| (0..2).map(move |c| (i, c))).map(|ij| (z_rows[ij] - z_mem[ij]).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "the two fits' states differ by {worst}");
    assert_eq!(u8_map.trace().unwrap().evaluations, mem.trace().unwrap().evaluations);
}

#[test]
fn fit_rows_whitens_wide_frames_by_the_randomized_solver_and_reports_bad_input() {
    use pp_linalg::{LinalgError, PcaSolver, RowMajor};
    let (n, w) = (300, 2100);
    let px = bar_frames(n, w);
    let (s, s2) = (RowMajor::new(&px[..n * w], n, w).unwrap(), RowMajor::new(&px[w..], n, w).unwrap());
    let actions = vec![0; n];
    let rewards = vec![0.0; n];
    let params = FitParams::paper(2).max_evals(5).whitening(KeepComponents::Count(8));
    assert_eq!(params.whitening_solver_for(w), PcaSolver::randomized(0));
    let map = fit_rows(&s, &s2, &actions, &rewards, &params, &mut |_| Control::Continue).unwrap();
    assert_eq!((map.n_features(), map.whitening().unwrap().n_components()), (w, 8));
    // Every direction of wide frames by the randomized solver is a settings error.
    let every = FitParams::paper(2).whitening_solver(PcaSolver::randomized(1));
    assert!(matches!(
        fit_rows(&s, &s2, &actions, &rewards, &every, &mut |_| Control::Continue),
        Err(CoreError::InvalidParameter { name: "whitening_solver", .. })
    ));
    // Counts and widths that disagree are named before any work.
    let short = RowMajor::new(&px[w..n * w], n - 1, w).unwrap();
    assert!(matches!(
        fit_rows(&s, &short, &actions, &rewards, &params, &mut |_| Control::Continue),
        Err(CoreError::Linalg(LinalgError::RowMismatch { what: "next states", .. }))
    ));
    let narrow = RowMajor::new(&px[..n * (w - 1)], n, w - 1).unwrap();
    assert!(matches!(
        fit_rows(&s, &narrow, &actions, &rewards, &params, &mut |_| Control::Continue),
        Err(CoreError::Linalg(LinalgError::ColumnMismatch { what: "next states", .. }))
    ));
    // A NaN in f32 frames is an error naming it, not a NaN map.
    let mut f: Vec<f32> = px[..n * w].iter().map(|&v| f32::from(v)).collect();
    f[5 * w + 3] = f32::NAN;
    let g: Vec<f32> = px[w..].iter().map(|&v| f32::from(v)).collect();
    let (fs, gs) = (RowMajor::new(&f, n, w).unwrap(), RowMajor::new(&g, n, w).unwrap());
    let err = fit_rows(&fs, &gs, &actions, &rewards, &params, &mut |_| Control::Continue).unwrap_err();
    assert!(matches!(err, CoreError::Linalg(LinalgError::NonFinite { row: 5, col: 3, .. })), "{err}");
}

/// The judge's rule: no higher than the best screened start, or within its tolerance of it
/// where `A` is conditioned at least its `min_conditioning`; an `A` that lost a direction
/// (infinite value, conditioning 0) is never kept. Its values are the documented ones, and
/// they round-trip through JSON.
#[test]
fn the_judge_tolerates_an_uncollapsed_answer_within_its_factor() {
    let judge = Judge::default();
    assert_eq!((judge.tolerance, judge.min_conditioning, judge.echo_share), (2.5, 0.03, Some(0.9)));
    assert_eq!((judge.width_span, judge.width_tol), (4.0, 0.02));
    let (t, c) = (judge.tolerance, judge.min_conditioning);
    assert!(judge.verdict(1.0, 1.0, 0.0).kept);
    assert!(!judge.verdict(1.01, 1.0, c * 0.99).kept);
    assert!(judge.verdict(t, 1.0, c).kept);
    assert!(!judge.verdict(t * 1.01, 1.0, 1.0).kept);
    assert!(!judge.verdict(f64::INFINITY, 1.0, 0.0).kept);
    let stricter = Judge { tolerance: 1.5, ..judge };
    assert!(!stricter.verdict(2.0, 1.0, 0.5).kept);
    assert_eq!(serde_json::from_str::<Judge>(&serde_json::to_string(&stricter).unwrap()).unwrap(), stricter);
    for bad in
        [r#"{"tolerance": 0.5}"#, r#"{"min_conditioning": 2.0}"#, r#"{"echo_share": 0.0}"#, r#"{"width_tol": 0.0}"#]
    {
        assert!(serde_json::from_str::<Judge>(bad).is_err(), "{bad}");
    }
    let v = judge.verdict(2.0, 1.0, 0.5);
    assert_eq!((v.value, v.best_screened, v.conditioning, v.kept), (2.0, 1.0, 0.5, true));
}

/// A slow rotation (two coordinates), an echo of the last action (`s` shows the previous
/// action's value, `s'` this one's: the action alone sets it), and two distractors, mixed.
fn echo_data(n: usize) -> Transitions {
    let echo = [-1.5, 0.0, 1.5];
    let action = |i: usize| (i * 7 + i / 3) % 3;
    let raw = |i: usize, last: usize| -> Vec<f64> {
        let t = i as f64 * 0.21;
        vec![
            t.cos(),
            t.sin(),
            echo[last],
            (((i * 7919) % 1000) as f64 / 1000.0 - 0.5) * 2.0,
            (((i * 104_729 + 13) % 997) as f64 / 997.0 - 0.5) * 2.0,
        ]
    };
    let mix = |v: Vec<f64>| -> Vec<f64> {
        (0..5)
            .map(|r| {
                (0..5)
                    .map(|c| {
                        v[c] * (1.0 + ((r * 3 + c * 5) % 7) as f64 / 7.0) * if (r + c) % 2 == 0 { 1.0 } else { -0.5 }
                    })
                    .sum()
            })
            .collect()
    };
    let mut b = Transitions::builder(5, 3);
    for i in 0..n {
        let a = action(i);
        b.push(&mix(raw(i, action(i + 2))), a, 0.0, &mix(raw(i + 1, a)), false).unwrap();
    }
    b.build().unwrap()
}

/// The share of each projected coordinate's variance between the actions' means.
fn between_action_shares(z: MatRef<'_, f64>, actions: &[usize]) -> Vec<f64> {
    let n = z.nrows();
    (0..z.ncols())
        .map(|c| {
            let mean = (0..n).map(|i| z[(i, c)]).sum::<f64>() / n as f64;
            let total = (0..n).map(|i| (z[(i, c)] - mean).powi(2)).sum::<f64>() / n as f64;
            let between: f64 = (0..3)
                .map(|a| {
                    let part: Vec<f64> = (0..n).filter(|&i| actions[i] == a).map(|i| z[(i, c)]).collect();
                    let m = part.iter().sum::<f64>() / part.len() as f64;
                    part.len() as f64 / n as f64 * (m - mean).powi(2)
                })
                .sum();
            between / total
        })
        .collect()
}

#[test]
fn the_action_echo_is_left_out_and_the_rows_avoid_it() {
    let data = echo_data(300);
    let params = FitParams::paper(2).rows(Rows::Orthonormal).max_evals(60);
    // The echo is the one direction the action alone sets.
    let map = fit(&data, &params.clone().action_echo(0.5)).unwrap();
    let t = map.trace().unwrap();
    let e = t.action_echo.as_ref().expect("recorded");
    assert_eq!(e.dropped.len(), 1, "{e:?}");
    assert!(e.dropped[0] > 0.99 && e.largest_kept < 0.2, "{e:?}");
    assert_eq!(t.params.as_ref(), Some(params.clone().action_echo(0.5).check().unwrap().params()));
    // The rows still orthonormal (on the whitened coordinates), and none reads the echo.
    let a = map.projection();
    let q = pp_linalg::gram_schmidt_rows(a).unwrap();
    for r in 0..2 {
        let scale: f64 = (0..a.ncols()).map(|c| a[(r, c)] * q[(r, c)]).sum();
        for c in 0..a.ncols() {
            assert!((a[(r, c)] - scale * q[(r, c)]).abs() < 1e-9 * scale.abs());
        }
    }
    let z2 = map.transform(data.next_states()).unwrap();
    for s in between_action_shares(z2.as_ref(), data.actions()) {
        assert!(s < 0.2, "a row reads the echo: share {s}");
    }
    // Without the setting the orthonormal fit spends a row on the echo.
    let plain = fit(&data, &params).unwrap();
    assert!(plain.trace().unwrap().action_echo.is_none());
    let z2 = plain.transform(data.next_states()).unwrap();
    assert!(between_action_shares(z2.as_ref(), data.actions()).iter().any(|&s| s > 0.9));
}

#[test]
fn the_action_echo_changes_nothing_where_no_direction_reaches_the_share_and_is_checked() {
    let data = echo_data(200);
    let params = FitParams::paper(2).max_evals(30);
    let with = fit(&data, &params.clone().action_echo(1.0)).unwrap();
    assert_eq!(a_bits(&with), a_bits(&fit(&data, &params).unwrap()));
    assert!(with.trace().unwrap().action_echo.as_ref().unwrap().dropped.is_empty());
    for bad in [0.0, -0.1, 1.5, f64::NAN] {
        assert!(matches!(
            fit(&data, &params.clone().action_echo(bad)),
            Err(CoreError::InvalidParameter { name: "action_echo", .. })
        ));
    }
    let e = fit(&data, &FitParams::paper(5).action_echo(0.5)).unwrap_err();
    assert!(
        matches!(e, CoreError::ActionEchoTooWide { dropped: 1, width: 5, remaining: 4, n_components: 5, .. }),
        "{e}"
    );
    // A given start of the whitened width is carried to the reduced coordinates.
    let a0 = Mat::from_fn(2, 5, |r, c| if r == c { 1.0 } else { 0.1 });
    let map = fit(&data, &params.clone().init(Init::Given(a0)).action_echo(0.5)).unwrap();
    assert_eq!(map.projection().ncols(), 5);
}

/// The judge where the screen rejects an uncollapsed paper's answer and one
/// direction of the next states is the action's echo: the search runs again without it, and
/// (rejected there too) its answer there is fitted, with no row on the echo.
#[test]
fn the_paper_first_search_judges_again_without_the_action_echo() {
    let data = echo_data(300);
    // A short budget leaves the paper's answer near `[I 0]`, uncollapsed and beaten.
    let search = Search::default().judge(Judge::default());
    let params = FitParams::paper(2).rows(Rows::Orthonormal).max_evals(10).search(search);
    let map = fit(&data, &params).unwrap();
    let t = map.trace().unwrap();
    let s = t.search.as_ref().unwrap();
    let first = s.paper.unwrap();
    assert!(!first.kept && first.conditioning >= Judge::default().min_conditioning, "{first:?}");
    let echo = s.echo.as_ref().expect("the echo found");
    assert_eq!((Some(echo.share), echo.dropped.len()), (Judge::default().echo_share, 1), "{echo:?}");
    let second = s.without_echo.as_ref().expect("judged again");
    assert!(!second.paper.unwrap().kept, "{second:?}");
    assert!(second.screened.len() >= 4 && second.samples == data.len());
    assert_eq!(t.action_echo.as_ref(), Some(echo));
    assert_eq!(t.params.as_ref(), Some(params.check().unwrap().params()));
    let z2 = map.transform(data.next_states()).unwrap();
    for share in between_action_shares(z2.as_ref(), data.actions()) {
        assert!(share < 0.2, "a row reads the echo: share {share}");
    }
    // The trace reads back, and one without the new fields too.
    let json = serde_json::to_string(t).unwrap();
    assert_eq!(&serde_json::from_str::<FitTrace>(&json).unwrap(), t);
    let mut old: serde_json::Value = serde_json::from_str(&json).unwrap();
    let search = old["search"].as_object_mut().unwrap();
    search.remove("echo");
    search.remove("without_echo");
    let old: FitTrace = serde_json::from_value(old).unwrap();
    assert!(old.search.unwrap().without_echo.is_none());
}

#[test]
fn a_trace_names_its_starts_as_before() {
    let read = |json: &str| serde_json::from_str::<FitStart>(json).unwrap();
    let starts = [
        (FitStart::Init(InitKind::Identity), r#""identity""#),
        (FitStart::Init(InitKind::Random { seed: 3 }), r#"{"random":{"seed":3}}"#),
        (FitStart::Init(InitKind::Given), r#""given""#),
        (FitStart::Init(InitKind::Linear), r#""linear""#),
        (FitStart::Tica, r#""tica""#),
        (FitStart::Candidate { index: 2 }, r#"{"candidate":{"index":2}}"#),
        (FitStart::Restart { index: 4 }, r#"{"restart":{"index":4}}"#),
        (FitStart::RewardLed, r#""reward_led""#),
    ];
    for (start, json) in starts {
        assert_eq!(serde_json::to_string(&start).unwrap(), json);
        assert_eq!(read(json), start);
    }
    // The restart's form of earlier versions still reads; an unknown start does not.
    assert_eq!(read(r#"{"orthonormal":{"restart":5}}"#), FitStart::Restart { index: 5 });
    assert!(serde_json::from_str::<FitStart>(r#""sideways""#).is_err());
    assert!(serde_json::from_str::<FitStart>(r#"{"random":{"seed":-1}}"#).is_err());
    // A map's trace names the start of its settings' init.
    let data = rotation_data(60, 1);
    let map = fit(&data, &FitParams::paper(1).init(Init::Random { seed: 8 }).max_evals(5)).unwrap();
    assert_eq!(map.trace().unwrap().starts[0].init, FitStart::Init(Init::Random { seed: 8 }.kind()));
}
