//! Fingerprints of the fit: for a broad set of settings and data, a hash of the returned
//! `A`'s bits and the trace's key fields, one line each. Two builds that print the same lines
//! return the same `A`s, bit for bit.
//!
//! `cargo run --example fit_fingerprint`
use pp::core::{Control, FitParams, FitTrace, Init, Rows, Search, StateMap, WarmStart, fit, fit_rows, fit_view};
use pp::envs::tasks::{CartPole, ChaoticMap, VelocityCart};
use pp::envs::{NoisyMixed, collect_episodes, uniform_random};
use pp::linalg::{KeepComponents, Transitions};

type Error = Box<dyn std::error::Error>;

fn fnv(bits: impl IntoIterator<Item = u64>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for b in bits {
        for byte in b.to_le_bytes() {
            h ^= u64::from(byte);
            h = h.wrapping_mul(0x100_0000_01b3);
        }
    }
    h
}

fn a_hash(m: &StateMap) -> u64 {
    let a = m.projection();
    fnv((0..a.nrows()).flat_map(|i| (0..a.ncols()).map(move |j| a[(i, j)].to_bits())))
}

fn trace_line(t: &FitTrace) -> String {
    let starts: Vec<String> = t
        .starts
        .iter()
        .map(|s| format!("{:?}/{}/{:016x}/{:?}", s.init, s.evaluations, s.final_value.to_bits(), s.stop))
        .collect();
    let verdict = |s: &pp::core::SearchTrace| {
        s.paper.map_or("-".to_string(), |v| {
            format!("{:016x}:{:016x}:{}", v.value.to_bits(), v.best_screened.to_bits(), v.kept)
        })
    };
    let search = t.search.as_ref().map_or("none".to_string(), |s| {
        format!(
            "n{} screened{} h{:016x} v{} echo{:?} second{}",
            s.samples,
            s.screened.len(),
            fnv(s.screened.iter().flat_map(|x| [x.evaluations as u64, x.value.to_bits()])),
            verdict(s),
            s.echo.as_ref().map(|e| e.dropped.len()),
            s.without_echo.as_ref().map_or("-".to_string(), |w| verdict(w)),
        )
    });
    format!(
        "evals {} init {:016x} final {:016x} stop {:?} best {} width {:?} values {:016x} warm {:?} reward {:?} echo {:?} starts [{}] search [{}]",
        t.evaluations,
        t.initial_value.to_bits(),
        t.final_value.to_bits(),
        t.stop,
        t.best_start,
        t.width.map(f64::to_bits),
        fnv(t.values.iter().map(|v| v.to_bits())),
        t.warm_start.as_ref().map(|w| (w.samples, w.evaluations, w.final_value.to_bits())),
        t.reward_error.map(f64::to_bits),
        t.action_echo.as_ref().map(|e| e.dropped.len()),
        starts.join(" "),
        search,
    )
}

fn report(name: &str, data: &Transitions, params: &FitParams) -> Result<(), Error> {
    let (mut budget, mut seen) = (0, 0);
    let map = fit_view(data.view(), params, &mut |p| {
        budget = p.max_evals;
        seen += 1;
        Control::Continue
    })?;
    let t = map.trace().unwrap();
    println!("{name}: A {:016x} {}", a_hash(&map), trace_line(t));
    let used: usize = t.starts.iter().map(|s| s.evaluations).sum();
    let screened: usize = t.search.as_ref().map_or(0, |s| s.screened.iter().map(|c| c.evaluations).sum());
    println!("{name}: budget-reported {budget} ; evaluations-seen {seen} ; in-starts {used} ; in-screen {screened}");
    Ok(())
}

fn stopped(name: &str, data: &Transitions, params: &FitParams, after: usize) -> Result<(), Error> {
    let mut seen = 0;
    let map = fit_view(data.view(), params, &mut |_| {
        seen += 1;
        if seen >= after { Control::Stop } else { Control::Continue }
    })?;
    println!("{name} stop@{after}: A {:016x} {}", a_hash(&map), trace_line(map.trace().unwrap()));
    Ok(())
}

fn main() -> Result<(), Error> {
    let started = std::time::Instant::now();
    let pendulum =
        |episodes| collect_episodes(&mut NoisyMixed::pendulum(11), episodes, 100, 12, uniform_random(3).unwrap());
    let big = pendulum(1300)?; // above the warm start's 10,000
    let small = pendulum(500)?;
    let chaotic = collect_episodes(&mut NoisyMixed::task(ChaoticMap::new(), 3), 30, 100, 1003, uniform_random(2)?)?;
    let velocity = collect_episodes(&mut NoisyMixed::task(VelocityCart::new(), 8), 100, 50, 1008, uniform_random(3)?)?;
    let cartpole = collect_episodes(&mut NoisyMixed::task(CartPole::new(), 15), 300, 500, 1015, uniform_random(2)?)?;
    println!(
        "data: big {} small {} chaotic {} velocity {} cartpole {}",
        big.len(),
        small.len(),
        chaotic.len(),
        velocity.len(),
        cartpole.len()
    );

    let plain_search = Search::default().judge(None);
    let configs: Vec<(&str, &Transitions, FitParams)> = vec![
        ("big paper(2)", &big, FitParams::paper(2)),
        ("big new(2)", &big, FitParams::new(2)),
        ("big new(2).restarts(2)", &big, FitParams::new(2).restarts(2)),
        ("big new(2).reward", &big, FitParams::new(2).reward_weight(100.0)),
        ("small paper(2)", &small, FitParams::paper(2)),
        ("small new(2).warm1000", &small, FitParams::new(2).warm_start(Some(WarmStart::default().samples(1000)))),
        (
            "small new(2).warm1000.reward.restarts1",
            &small,
            FitParams::new(2)
                .warm_start(Some(WarmStart::default().samples(1000).refine_evals(3)))
                .reward_weight(100.0)
                .restarts(1),
        ),
        (
            "small ortho.search.warm1000",
            &small,
            FitParams::paper(2)
                .rows(Rows::Orthonormal)
                .search(plain_search.keep(2))
                .warm_start(Some(WarmStart::default().samples(1500))),
        ),
        ("velocity new(2).warm1000", &velocity, FitParams::new(2).warm_start(Some(WarmStart::default().samples(1000)))),
        ("small new(1)", &small, FitParams::new(1)),
        ("small new(2)", &small, FitParams::new(2)),
        ("small new(3)", &small, FitParams::new(3)),
        ("small new(2).restarts(2)", &small, FitParams::new(2).restarts(2)),
        ("small new(2).restarts(4)", &small, FitParams::new(2).restarts(4)),
        ("chaotic new(2).restarts(4)", &chaotic, FitParams::new(2).restarts(4)),
        ("small new(3).restarts(2)", &small, FitParams::new(3).restarts(2)),
        ("velocity new(2).restarts(1)", &velocity, FitParams::new(2).restarts(1)),
        ("small paper(2).restarts(2)", &small, FitParams::paper(2).restarts(2).seed(5)),
        ("small new(2).rows(Free)", &small, FitParams::new(2).rows(Rows::Free)),
        ("small new(2).rows(GramSchmidt)", &small, FitParams::new(2).rows(Rows::GramSchmidt)),
        ("small paper(2).rows(GramSchmidt)", &small, FitParams::paper(2).rows(Rows::GramSchmidt)),
        ("small new(2).search(None)", &small, FitParams::new(2).search(None)),
        ("small new(2).search(default)", &small, FitParams::new(2).search(plain_search)),
        ("small new(2).search(keep2,seed3)", &small, FitParams::new(2).search(plain_search.keep(2).seed(3))),
        ("small paper(2).search(default)", &small, FitParams::paper(2).search(plain_search.samples(500))),
        ("small new(2).reward", &small, FitParams::new(2).reward_weight(100.0)),
        ("small paper(2).reward", &small, FitParams::paper(2).reward_weight(100.0)),
        ("small paper(2).reward.noled", &small, FitParams::paper(2).reward_weight(100.0).reward_start(false)),
        ("small new(2).reward.restarts(1)", &small, FitParams::new(2).reward_weight(100.0).restarts(1)),
        ("small new(2).echo", &small, FitParams::new(2).action_echo(0.9)),
        ("small paper(2).echo", &small, FitParams::paper(2).action_echo(0.5)),
        ("small paper(2).white(None)", &small, FitParams::paper(2).whitening(None)),
        ("small new(2).white(Count5)", &small, FitParams::new(2).whitening(KeepComponents::Count(5))),
        ("small paper(2).init(Linear)", &small, FitParams::paper(2).init(Init::Linear)),
        ("small ortho.init(Linear)", &small, FitParams::paper(2).rows(Rows::Orthonormal).init(Init::Linear)),
        ("small paper(2).init(Random3)", &small, FitParams::paper(2).init(Init::Random { seed: 3 })),
        ("small new(2).init(Random3)", &small, FitParams::new(2).init(Init::Random { seed: 3 })),
        ("small paper(2).dirtol(None).evals(60)", &small, FitParams::paper(2).direction_tol(None).max_evals(60)),
        ("small ortho", &small, FitParams::paper(2).rows(Rows::Orthonormal)),
        ("chaotic paper(2)", &chaotic, FitParams::paper(2)),
        ("chaotic new(2)", &chaotic, FitParams::new(2)),
        ("chaotic ortho.search(default)", &chaotic, FitParams::paper(2).rows(Rows::Orthonormal).search(plain_search)),
        ("chaotic new(2).echo", &chaotic, FitParams::new(2).action_echo(0.9)),
        ("velocity paper(2)", &velocity, FitParams::paper(2)),
        ("velocity new(2)", &velocity, FitParams::new(2)),
        ("velocity new(2).echo", &velocity, FitParams::new(2).action_echo(0.9)),
        ("velocity new(2).search(None).echo", &velocity, FitParams::new(2).search(None).action_echo(0.9)),
        ("cartpole new(4)", &cartpole, FitParams::new(4)),
    ];
    for (name, data, params) in &configs {
        report(name, data, params)?;
    }
    for after in [10, 60, 200, 500] {
        stopped("small new(2)", &small, &FitParams::new(2), after)?;
    }
    stopped("small new(2).reward", &small, &FitParams::new(2).reward_weight(100.0), 250)?;
    stopped("velocity new(2)", &velocity, &FitParams::new(2), 700)?;
    // fit_rows and fit: the same settings through both entry points.
    let p = FitParams::new(2);
    let rows = fit_rows(
        &small.states().to_owned(),
        &small.next_states().to_owned(),
        small.actions(),
        small.rewards(),
        &p,
        &mut |_| Control::Continue,
    )?;
    println!("small fit_rows new(2): A {:016x} {}", a_hash(&rows), trace_line(rows.trace().unwrap()));
    let plain = fit(&small, &p)?;
    println!(
        "small fit new(2) params recorded: {}",
        plain.trace().unwrap().params.as_ref() == Some(p.check()?.params())
    );
    eprintln!("{:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}
