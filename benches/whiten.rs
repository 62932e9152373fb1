//! PCA whitening fits: the randomized solver at camera scale (6400 frames of 160 x 120 =
//! 19,200 `u8` pixels, 30 components, read in row blocks) and, for comparison, the exact
//! solver at the largest feature width the examples use (2000 x 1200 `f64`).
//!
//! `cargo bench --bench whiten`
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use pp::linalg::{KeepComponents, Mat, PcaSolver, RowMajor, Whitening};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use std::hint::black_box;

/// `n` frames of `d` pixels: 128 plus 16 smooth patterns with random per-frame weights
/// (amplitudes decaying as 1/c) and uniform noise in [-8, 8), clamped to 0..=255.
fn frames(n: usize, d: usize, seed: u64) -> Vec<u8> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let patterns: Vec<Vec<f32>> =
        (0..16).map(|c| (0..d).map(|j| (j as f32 * (c + 1) as f32 * 7e-4 + c as f32).sin()).collect()).collect();
    let mut out = vec![0u8; n * d];
    let mut row = vec![0f32; d];
    for frame in out.chunks_exact_mut(d) {
        row.fill(128.0);
        for (c, p) in patterns.iter().enumerate() {
            let w = (rng.random::<f32>() - 0.5) * 120.0 / (c + 1) as f32;
            for (v, &q) in row.iter_mut().zip(p) {
                *v += w * q;
            }
        }
        for (o, &v) in frame.iter_mut().zip(&row) {
            *o = (v + rng.random_range(-8.0f32..8.0)).clamp(0.0, 255.0) as u8;
        }
    }
    out
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("whitening_fit");
    group.sample_size(10);
    let (n, d, k) = (6400, 19_200, 30);
    let px = frames(n, d, 1);
    let src = RowMajor::new(&px, n, d).unwrap();
    let keep = KeepComponents::Count(k);
    group.bench_with_input(BenchmarkId::new("randomized_u8", format!("{n}x{d}_k{k}")), &src, |b, src| {
        b.iter(|| black_box(Whitening::fit_rows(black_box(src), keep, PcaSolver::randomized(0)).unwrap()))
    });
    let (n, d) = (2000, 1200);
    let small = frames(n, d, 2);
    let x = Mat::from_fn(n, d, |i, j| f64::from(small[i * d + j]));
    group.bench_with_input(BenchmarkId::new("exact_f64", format!("{n}x{d}_k{k}")), &x, |b, x| {
        b.iter(|| black_box(Whitening::fit_with(black_box(x.as_ref()), keep, PcaSolver::Exact).unwrap()))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
