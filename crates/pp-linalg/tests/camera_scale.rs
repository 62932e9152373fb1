//! PCA whitening at camera scale, timed by hand (not part of the normal suite):
//!
//! ```text
//! /usr/bin/time -v cargo test --release -p pp-linalg --test camera_scale -- --ignored --nocapture
//! ```
//!
//! 6400 frames of 160 x 120 = 19,200 `u8` pixels (123 MB), 30 components, randomized solver.
use pp_linalg::{KeepComponents, PcaSolver, RowMajor, Whitening};
use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};
use std::time::Instant;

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

#[test]
#[ignore = "camera scale (6400 x 19,200 u8 pixels); run in release, see the module docs"]
fn camera_scale_randomized_whitening() {
    let (n, d, k) = (6400, 19_200, 30);
    let t = Instant::now();
    let px = frames(n, d, 1);
    eprintln!("generated {n} x {d} u8 frames in {:.2} s", t.elapsed().as_secs_f64());
    let src = RowMajor::new(&px, n, d).unwrap();
    let t = Instant::now();
    let w = Whitening::fit_rows(&src, KeepComponents::Count(k), PcaSolver::randomized(0)).unwrap();
    let fit = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let y = w.apply_rows(&src).unwrap();
    let apply = t.elapsed().as_secs_f64();
    let pca = w.pca();
    eprintln!(
        "fit {fit:.2} s, apply_rows {apply:.2} s ({} threads); {k} components explain {:.4} of the variance; variances {:.1} .. {:.2}",
        rayon::current_num_threads(),
        pca.explained_variance_ratio(),
        pca.variances()[0],
        pca.variances()[k - 1]
    );
    assert_eq!(y.shape(), (n, k));
    assert!(pca.explained_variance_ratio() > 0.5);
}
