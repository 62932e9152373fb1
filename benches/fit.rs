//! A whole fit on the paper's pendulum data: 500 random-action trials of at most 100 steps on
//! the noisy-mixed pendulum (about 4400 transitions, D = 8), three mixing matrices. `pendulum`
//! is the paper's fit (`FitParams::paper(2)`: whitening, `A = [I 0]`, free rows, the default
//! stopping rule); `pendulum_default` the library's default (`FitParams::new(2)`: the paper's
//! fit first, judged by a screen of starts), whose target is under a second at this size and
//! at most three plain fits (docs/results.md).
//!
//! `cargo bench --bench fit`
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use pp::core::{FitParams, fit};
use pp::envs::{Env, NoisyMixed, collect_episodes, uniform_random};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("fit");
    group.sample_size(10);
    for seed in [1, 2, 3] {
        let mut env = NoisyMixed::pendulum(seed);
        let random = uniform_random(env.n_actions()).unwrap();
        let data = collect_episodes(&mut env, 500, 100, seed, random).unwrap();
        let params = FitParams::paper(2);
        let map = fit(&data, &params).unwrap();
        let trace = map.trace().unwrap();
        eprintln!(
            "mixing seed {seed}: {} transitions, {} evaluations, objective {:.4} -> {:.4}, {:.3} s",
            data.len(),
            trace.evaluations,
            trace.initial_value,
            trace.final_value,
            trace.seconds
        );
        group.bench_with_input(BenchmarkId::new("pendulum", format!("mixing{seed}")), &data, |b, data| {
            b.iter(|| black_box(fit(black_box(data), &params).unwrap()))
        });
        let default = FitParams::new(2);
        group.bench_with_input(BenchmarkId::new("pendulum_default", format!("mixing{seed}")), &data, |b, data| {
            b.iter(|| black_box(fit(black_box(data), &default).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
