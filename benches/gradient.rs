//! Objective + gradient at the paper's sizes: the pendulum (n = 4400, D = 8, d = 2) and the
//! robot (n = 6000, D = 25, d = 2), three equal action partitions, whitened-like Gaussian
//! data with a linear next-state map. `A = s [I 0]` with `s = 1` (where every fit starts)
//! and `s = 30` (where fits end up, and where truncation pays). Then a six-dimensional
//! projection (Acrobot-v1 behind the noise mix: n = 2500, D = 12, d = 6).
//!
//! `cargo bench --bench gradient`
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use pp::core::{Method, ObjectiveParams, PpObjective};
use pp::linalg::{Mat, Transitions};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use std::hint::black_box;

fn gaussian(rng: &mut Xoshiro256PlusPlus) -> f64 {
    // Box-Muller; enough for benchmark data.
    let (u, v): (f64, f64) = (rng.random_range(f64::EPSILON..1.0), rng.random());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn data(n: usize, dim: usize, seed: u64) -> Transitions {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let s = Mat::from_fn(n, dim, |_, _| gaussian(&mut rng));
    let s2 = Mat::from_fn(n, dim, |i, j| 0.95 * s[(i, j)] + 0.1 * s[(i, (j + 1) % dim)] + 0.1 * gaussian(&mut rng));
    let actions = (0..n).map(|i| i % 3).collect();
    Transitions::new(s, actions, vec![0.0; n], s2, vec![false; n], 3).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("objective_gradient");
    group.sample_size(20);
    for (name, n, dim) in [("pendulum", 4400, 8), ("robot", 6000, 25)] {
        let data = data(n, dim, 7);
        for scale in [1.0, 10.0, 30.0] {
            let a = Mat::from_fn(2, dim, |i, j| if i == j { scale } else { 0.0 });
            for (label, method, mass) in
                [("exact", Method::Exact, 1.0), ("truncated", Method::Truncated, 0.999), ("auto", Method::Auto, 0.999)]
            {
                let obj = PpObjective::new(&data, &ObjectiveParams::default().mass(mass).method(method)).unwrap();
                group.bench_with_input(
                    BenchmarkId::new(format!("{name}/{label}"), format!("scale{scale}")),
                    &a,
                    |b, a| b.iter(|| black_box(obj.evaluate(black_box(a.as_ref())).unwrap().value)),
                );
            }
        }
    }
    // d = 6: the block engine up to d = 8.
    let acrobot = data(2500, 12, 7);
    for scale in [1.0, 10.0] {
        let a = Mat::from_fn(6, 12, |i, j| if i == j { scale } else { 0.0 });
        for (label, method, mass) in [("exact", Method::Exact, 1.0), ("auto", Method::Auto, 0.999)] {
            let obj = PpObjective::new(&acrobot, &ObjectiveParams::default().mass(mass).method(method)).unwrap();
            group.bench_with_input(
                BenchmarkId::new(format!("acrobot_d6/{label}"), format!("scale{scale}")),
                &a,
                |b, a| b.iter(|| black_box(obj.evaluate(black_box(a.as_ref())).unwrap().value)),
            );
        }
    }
    // The start of a fit on a large batch (A = [I 0]): every point a neighbour of every other,
    // one dense cluster per partition, which the fast kernel sums on a grid.
    let large = data(60_000, 8, 7);
    let a = Mat::from_fn(2, 8, |i, j| if i == j { 1.0 } else { 0.0 });
    for (label, method) in [("fast", Method::Fast), ("auto", Method::Auto)] {
        let obj = PpObjective::new(&large, &ObjectiveParams::default().method(method)).unwrap();
        group.bench_with_input(BenchmarkId::new(format!("start60k/{label}"), "scale1"), &a, |b, a| {
            b.iter(|| black_box(obj.evaluate(black_box(a.as_ref())).unwrap().value))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
