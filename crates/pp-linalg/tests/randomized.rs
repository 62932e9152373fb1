//! The randomized PCA solver and the block-reading fits: agreement with the exact solver,
//! the same bits for every element type, thread count and repeated seed, and typed errors.
use pp_linalg::{KeepComponents, LinalgError, Mat, MatRef, Pca, PcaSolver, RowMajor, Rows, Whitening};
use rand::{SeedableRng, rngs::Xoshiro256PlusPlus};
use rand_distr::{Distribution, StandardNormal};

/// `n x d` row-major: a mean, `scales.len()` strong directions (standard normal scores times
/// `scales`, random loadings) and standard normal noise times `noise`.
fn spiked(n: usize, d: usize, scales: &[f64], noise: f64, seed: u64) -> Vec<f64> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
    let loadings: Vec<Vec<f64>> = scales.iter().map(|_| (0..d).map(|_| g()).collect()).collect();
    let mut x = vec![0.0; n * d];
    for i in 0..n {
        let z: Vec<f64> = scales.iter().map(|s| s * g()).collect();
        for j in 0..d {
            let signal: f64 = z.iter().zip(&loadings).map(|(z, l)| z * l[j]).sum();
            x[i * d + j] = 3.0 + (j % 7) as f64 + signal + noise * g();
        }
    }
    x
}

/// Rounds `x` to pixels: `128 + x`, clamped to 0..=255.
fn pixels(x: &[f64]) -> Vec<u8> {
    x.iter().map(|v| (128.0 + v).round().clamp(0.0, 255.0) as u8).collect()
}

fn mat(x: &[f64], n: usize, d: usize) -> Mat<f64> {
    Mat::from_fn(n, d, |i, j| x[i * d + j])
}

/// The sine of the largest principal angle between the row spaces of `a` and `b` (both with
/// orthonormal rows): the spectral norm of `a - (a b^T) b`.
fn sin_largest_angle(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> f64 {
    let r = a.to_owned() - (a * b.transpose()) * b;
    let gram = &r * r.transpose();
    let e = pp_linalg::symmetric_eigen(gram.as_ref()).unwrap();
    e.values()[0].max(0.0).sqrt()
}

fn bits(p: &Pca) -> String {
    serde_json::to_string(p).unwrap()
}

const SCALES: [f64; 8] = [20.0, 17.0, 14.0, 12.0, 10.0, 8.0, 6.0, 5.0];

fn assert_close_to_exact(exact: &Pca, fast: &Pca, tol: f64) {
    assert_eq!(exact.n_components(), fast.n_components());
    let sin = sin_largest_angle(exact.components(), fast.components());
    assert!(sin <= tol, "sin of the largest principal angle {sin:e}");
    for (a, b) in exact.variances().iter().zip(fast.variances()) {
        assert!((a - b).abs() <= tol * a, "variance {a} vs {b}");
    }
    let (ea, eb) = (exact.explained_variance_ratio(), fast.explained_variance_ratio());
    assert!((ea - eb).abs() <= tol, "explained variance ratio {ea} vs {eb}");
    assert!((exact.total_variance() - fast.total_variance()).abs() <= 1e-12 * exact.total_variance());
    assert_eq!(exact.dropped(), fast.dropped());
}

#[test]
fn randomized_matches_the_exact_subspace_on_spiked_data() {
    let (n, d) = (2000, 600);
    let x = mat(&spiked(n, d, &SCALES, 0.5, 1), n, d);
    let keep = KeepComponents::Count(8);
    let exact = Pca::fit(x.as_ref(), keep).unwrap();
    let fast = Pca::fit_with(x.as_ref(), keep, PcaSolver::randomized(1)).unwrap();
    assert_close_to_exact(&exact, &fast, 1e-6);
    // The same mean bits (both sum each column in row order), and the same components one by
    // one: the variances are distinct and the sign rule is shared.
    assert_eq!(exact.mean(), fast.mean());
    for r in 0..8 {
        for j in 0..d {
            assert!((exact.components()[(r, j)] - fast.components()[(r, j)]).abs() < 1e-6);
        }
    }
    // Another seed lands within the tolerance too, and fewer power iterations still do here.
    let other = Pca::fit_with(x.as_ref(), keep, PcaSolver::randomized(2)).unwrap();
    assert_close_to_exact(&exact, &other, 1e-6);
    assert_ne!(bits(&fast), bits(&other));
    let quick = PcaSolver::Randomized { oversampling: 5, power_iterations: Some(2), seed: 3 };
    assert_close_to_exact(&exact, &Pca::fit_with(x.as_ref(), keep, quick).unwrap(), 1e-6);
    // The same seed gives the same bits.
    assert_eq!(bits(&fast), bits(&Pca::fit_with(x.as_ref(), keep, PcaSolver::randomized(1)).unwrap()));
    // Whitening through blocks agrees with the dense path.
    let w = Whitening::fit_with(x.as_ref(), keep, PcaSolver::randomized(1)).unwrap();
    let (dense, blocks) = (w.apply(x.as_ref()).unwrap(), w.apply_rows(&x).unwrap());
    assert_eq!(blocks.shape(), (n, 8));
    for i in 0..n {
        for c in 0..8 {
            assert!((dense[(i, c)] - blocks[(i, c)]).abs() < 1e-9);
        }
    }
    let var0: f64 = (0..n).map(|i| blocks[(i, 0)] * blocks[(i, 0)]).sum::<f64>() / (n - 1) as f64;
    assert!((var0 - 1.0).abs() < 1e-6);
    // A randomized fit survives a serde round trip (its checks hold).
    let back: Pca = serde_json::from_str(&bits(&fast)).unwrap();
    assert_eq!(bits(&back), bits(&fast));
}

#[test]
fn exact_solver_over_blocks_matches_fit() {
    let (n, d) = (300, 40);
    let x = mat(&spiked(n, d, &[5.0, 3.0, 2.0], 0.3, 4), n, d);
    for keep in [KeepComponents::All, KeepComponents::Count(3), KeepComponents::VarianceFraction(0.9)] {
        let dense = Pca::fit(x.as_ref(), keep).unwrap();
        let blocks = Pca::fit_rows(&x, keep, PcaSolver::Exact).unwrap();
        assert_eq!(dense.n_components(), blocks.n_components());
        assert_eq!(dense.dropped(), blocks.dropped());
        assert!(sin_largest_angle(dense.components(), blocks.components()) < 1e-9);
        for (a, b) in dense.variances().iter().zip(blocks.variances()) {
            assert!((a - b).abs() <= 1e-9 * a);
        }
        // Exact and Auto (exact at this width) through fit_with are fit itself.
        assert_eq!(bits(&dense), bits(&Pca::fit_with(x.as_ref(), keep, PcaSolver::Exact).unwrap()));
        assert_eq!(bits(&dense), bits(&Pca::fit_with(x.as_ref(), keep, PcaSolver::Auto).unwrap()));
    }
}

#[test]
fn u8_f32_and_f64_sources_give_the_same_bits() {
    let (n, d) = (1500, 300);
    let px = pixels(&spiked(n, d, &[30.0, 20.0, 12.0, 8.0, 5.0], 2.0, 5));
    let as_f32: Vec<f32> = px.iter().map(|&v| f32::from(v)).collect();
    let as_f64: Vec<f64> = px.iter().map(|&v| f64::from(v)).collect();
    let dense = mat(&as_f64, n, d);
    let keep = KeepComponents::Count(5);
    for solver in [PcaSolver::randomized(9), PcaSolver::Exact] {
        let a = Whitening::fit_rows(&RowMajor::new(&px, n, d).unwrap(), keep, solver).unwrap();
        let b = Whitening::fit_rows(&RowMajor::new(&as_f32, n, d).unwrap(), keep, solver).unwrap();
        let c = Whitening::fit_rows(&RowMajor::new(&as_f64, n, d).unwrap(), keep, solver).unwrap();
        let m = Whitening::fit_rows(&dense, keep, solver).unwrap();
        for other in [&b, &c, &m] {
            assert_eq!(bits(a.pca()), bits(other.pca()));
        }
        let ya = a.apply_rows(&RowMajor::new(&px, n, d).unwrap()).unwrap();
        let yb = a.apply_rows(&RowMajor::new(&as_f32, n, d).unwrap()).unwrap();
        let ym = a.apply_rows(&dense).unwrap();
        assert!(ya == yb && ya == ym);
    }
    // The randomized fit of the pixels is the exact one's to the tolerance.
    let exact = Pca::fit(dense.as_ref(), keep).unwrap();
    let fast = Pca::fit_rows(&RowMajor::new(&px, n, d).unwrap(), keep, PcaSolver::randomized(9)).unwrap();
    assert_close_to_exact(&exact, &fast, 1e-6);
}

#[test]
fn one_two_and_three_threads_give_the_same_bits() {
    // D = 2500: blocks of 419 rows, so 3 blocks and 10 column chunks per block.
    let (n, d) = (1000, 2500);
    let px = pixels(&spiked(n, d, &[25.0, 15.0, 9.0], 3.0, 6));
    let src = RowMajor::new(&px, n, d).unwrap();
    let keep = KeepComponents::Count(3);
    let run = |threads: usize, solver: PcaSolver| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let w = Whitening::fit_rows(&src, keep, solver).unwrap();
            let y = w.apply_rows(&src).unwrap();
            (bits(w.pca()), y)
        })
    };
    let one = run(1, PcaSolver::Auto);
    assert_eq!(one, run(2, PcaSolver::Auto));
    assert_eq!(one, run(3, PcaSolver::Auto));
    // Auto picked the randomized solver with its seed.
    assert_eq!(one, run(2, PcaSolver::randomized(pp_linalg::randomized::AUTO_SEED)));
    let (n, d) = (2000, 600);
    let x = mat(&spiked(n, d, &SCALES, 0.5, 7), n, d);
    let exact_blocks = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| bits(&Pca::fit_rows(&x, KeepComponents::Count(8), PcaSolver::Exact).unwrap()))
    };
    assert_eq!(exact_blocks(1), exact_blocks(2));
}

#[test]
fn auto_is_exact_below_its_width_and_for_fractions() {
    let count = KeepComponents::Count(30);
    assert_eq!(PcaSolver::Auto.resolve(count, 2047), PcaSolver::Exact);
    assert_eq!(PcaSolver::Auto.resolve(count, 2048), PcaSolver::randomized(0));
    assert_eq!(PcaSolver::Auto.resolve(KeepComponents::Count(503), 2048), PcaSolver::Exact);
    assert_eq!(PcaSolver::Auto.resolve(KeepComponents::Count(502), 2048), PcaSolver::randomized(0));
    assert_eq!(PcaSolver::Auto.resolve(KeepComponents::All, 19_200), PcaSolver::Exact);
    assert_eq!(PcaSolver::Auto.resolve(KeepComponents::VarianceFraction(0.5), 19_200), PcaSolver::Exact);
    assert_eq!(PcaSolver::Exact.resolve(count, 19_200), PcaSolver::Exact);
    let r = PcaSolver::randomized(5);
    assert_eq!(r.resolve(count, 10), r);
    let json = serde_json::to_string(&r).unwrap();
    assert_eq!(serde_json::from_str::<PcaSolver>(&json).unwrap(), r);
}

#[test]
fn errors_name_the_problem() {
    let r = PcaSolver::randomized(0);
    let count = KeepComponents::Count(2);
    // All-constant input.
    let flat = vec![7u8; 40 * 30];
    let flat = RowMajor::new(&flat, 40, 30).unwrap();
    for solver in [r, PcaSolver::Exact] {
        assert_eq!(Pca::fit_rows(&flat, count, solver).unwrap_err(), LinalgError::NoVariance { n: 40 });
    }
    // One row is no variance either.
    let one = RowMajor::new(&[1.0f32, 2.0, 3.0], 1, 3).unwrap();
    assert_eq!(Pca::fit_rows(&one, KeepComponents::Count(1), r).unwrap_err(), LinalgError::NoVariance { n: 1 });
    // k above the data's rank: three exact directions, no noise.
    let (n, d) = (200, 50);
    let low = mat(&spiked(n, d, &[4.0, 3.0, 2.0], 0.0, 8), n, d);
    let want = LinalgError::RankTooLow { asked: 5, rank: 3, dim: 50 };
    assert_eq!(Pca::fit_with(low.as_ref(), KeepComponents::Count(5), r).unwrap_err(), want);
    assert_eq!(Pca::fit(low.as_ref(), KeepComponents::Count(5)).unwrap_err(), want);
    assert!(want.to_string().contains("only span 3 directions (of 50); ask for at most 3"));
    let fit3 = Pca::fit_with(low.as_ref(), KeepComponents::Count(3), r).unwrap();
    assert_eq!(fit3.dropped(), 47);
    assert_eq!(fit3.dropped(), Pca::fit(low.as_ref(), KeepComponents::Count(3)).unwrap().dropped());
    // k above the width.
    let narrow = mat(&spiked(100, 6, &[3.0, 2.0], 0.5, 9), 100, 6);
    let want = LinalgError::RankTooLow { asked: 7, rank: 6, dim: 6 };
    assert_eq!(Pca::fit_with(narrow.as_ref(), KeepComponents::Count(7), r).unwrap_err(), want);
    assert_eq!(Pca::fit(narrow.as_ref(), KeepComponents::Count(7)).unwrap_err(), want);
    // Zero components.
    assert!(matches!(Pca::fit_with(narrow.as_ref(), KeepComponents::Count(0), r), Err(LinalgError::Empty(_))));
    // Mismatched shapes: a buffer that is not n * D, data of the wrong width to whiten.
    let err = RowMajor::new(&[0u8; 99], 10, 10).unwrap_err();
    assert_eq!(err, LinalgError::BufferLength { what: "row-major data", len: 99, rows: 10, cols: 10, expected: 100 });
    assert!(err.to_string().contains("needs 100"));
    assert!(RowMajor::new(&[0.0f32; 5], usize::MAX, 2).is_err());
    let w = Whitening::fit_with(narrow.as_ref(), count, r).unwrap();
    let wide = Mat::<f64>::zeros(3, 7);
    assert_eq!(
        w.apply_rows(&wide).unwrap_err(),
        LinalgError::ColumnMismatch { what: "data to project", expected: 6, found: 7 }
    );
    // Non-finite values, with their row and column.
    let (n, d) = (1500, 40);
    let mut bad: Vec<f32> = spiked(n, d, &[3.0], 0.5, 10).into_iter().map(|v| v as f32).collect();
    bad[1234 * d + 17] = f32::NAN;
    bad[1300 * d + 2] = f32::INFINITY;
    let bad = RowMajor::new(&bad, n, d).unwrap();
    for solver in [r, PcaSolver::Exact] {
        let err = Pca::fit_rows(&bad, count, solver).unwrap_err();
        assert!(matches!(err, LinalgError::NonFinite { row: 1234, col: 17, value, .. } if value.is_nan()), "{err}");
    }
    let w = Whitening::fit_rows(&RowMajor::new(&[0.0, 1.0, 2.0, 0.0, 4.0, 1.0], 3, 2).unwrap(), count, r).unwrap();
    let inf = Mat::from_fn(3, 2, |i, j| if (i, j) == (2, 1) { f64::INFINITY } else { 1.0 });
    assert!(matches!(w.apply_rows(&inf).unwrap_err(), LinalgError::NonFinite { row: 2, col: 1, .. }));
    // Zero rows or columns.
    let empty = RowMajor::<u8>::new(&[], 0, 10).unwrap();
    let err = Pca::fit_rows(&empty, count, r).unwrap_err();
    assert_eq!(err, LinalgError::EmptyData { what: "PCA input", rows: 0, cols: 10 });
    assert!(err.to_string().contains("at least two samples"));
    assert!(matches!(
        Pca::fit_rows(&Mat::<f64>::zeros(5, 0), count, PcaSolver::Exact),
        Err(LinalgError::EmptyData { rows: 5, cols: 0, .. })
    ));
    assert_eq!(w.apply_rows(&RowMajor::<u8>::new(&[], 0, 2).unwrap()).unwrap().shape(), (0, 2));
    // The randomized solver needs a count; a bad fraction is still that error first.
    for (keep, what) in [
        (KeepComponents::All, "KeepComponents::All"),
        (KeepComponents::VarianceFraction(0.9), "KeepComponents::VarianceFraction"),
    ] {
        let err = Pca::fit_with(narrow.as_ref(), keep, r).unwrap_err();
        assert_eq!(err, LinalgError::RandomizedNeedsCount { keep: what });
        assert!(err.to_string().contains("pass KeepComponents::Count(k)"));
    }
    assert_eq!(
        Pca::fit_with(narrow.as_ref(), KeepComponents::VarianceFraction(1.5), r).unwrap_err(),
        LinalgError::InvalidVarianceFraction(1.5)
    );
    assert_eq!((bad.n_rows(), bad.n_cols()), (1500, 40));
}
