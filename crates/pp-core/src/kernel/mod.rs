//! The pairwise sums of one action partition, in the projected space.
//!
//! For projected states `z_i` and projected next states `w_i` (`i = 1..n`) the kernel returns
//! `U = sum_i mu_i` and the per-row gradients `gz`, `gw` of docs/algorithm.md (section "Gradient"):
//!
//! ```text
//! p_ij = exp(-|z_i - z_j|^2) / Z_i,  mu_i = sum_j p_ij |w_i - w_j|^2
//! gz_k = 2 sum_l [p_kl (mu_k - u_kl) + p_lk (mu_l - u_kl)] (z_k - z_l)
//! gw_k = 2 sum_l [p_kl + p_lk] (w_k - w_l)
//! ```
//!
//! Two passes (pass 1: the shift, `Z_i` and `mu_i` of each row; pass 2: the gradient of each
//! row); no `n x n` matrix is ever formed (memory `O(n d)`) and the result does not depend on
//! the number of threads (every sum runs in a fixed order).
//!
//! * [`exact`](fn@exact): every pair; each unordered pair visited once and eight at a time (AVX-512 or
//!   AVX2 with FMA where the CPU has them, the same bits either way);
//! * [`truncated`](fn@truncated): only the block pairs that hold the neighbours carrying a fraction `mass` of
//!   each row's probability (docs/algorithm.md, "Truncated"), found through a k-d tree in the
//!   projected space, and evaluated by the block engine;
//! * [`fast`](fn@fast) (`d <= 3`): the Gaussian sums interpolated through a regular grid, in
//!   time linear in `n`, to a tolerance (grid spacing) with a measured gradient error; it
//!   declines where the points are sparse at the kernel's scale.
//!
//! All three run on one block engine ([`engine`]: the shifts, the pair schedule and the two
//! passes), whose vector code [`isa`] compiles for each instruction set. The module is internal
//! to the crate: users choose a kernel through [`Method`](crate::Method) on the objective.
mod engine;
mod exact;
mod exp;
mod fast;
mod isa;
mod simd;
mod truncated;

pub(crate) use exact::exact;
pub(crate) use fast::{MIN_CLUSTER, fast};
pub(crate) use truncated::truncated;

/// Points per block in both kernels' pair schedules (a partition of at most this many points
/// is one block, and truncation cannot drop any of its pairs).
pub(crate) const BLOCK: usize = engine::B;

/// The projected points of one partition, coordinate-major (`z[c * n + i]` is coordinate `c`
/// of point `i`), and optionally their rewards.
#[derive(Debug, Clone)]
pub(crate) struct Projected {
    n: usize,
    d: usize,
    z: Vec<f64>,
    w: Vec<f64>,
    reward: Option<Rewards>,
}

/// Each point's reward `r_i` and the weight `gamma` of the reward's pair cost
/// `v_ij = (r_i - r_j)^2` in the `z` gradient (docs/extensions.md).
#[derive(Debug, Clone)]
pub(crate) struct Rewards {
    r: Vec<f64>,
    gamma: f64,
}

impl Projected {
    /// Wraps coordinate-major projected states `z` and next states `w` (`d * n` values each).
    ///
    /// # Panics
    /// If the lengths are not `d * n` (a programming error inside the crate).
    pub(crate) fn new(n: usize, d: usize, z: Vec<f64>, w: Vec<f64>) -> Self {
        assert!(z.len() == n * d && w.len() == n * d, "projected buffers must hold d * n values");
        Self { n, d, z, w, reward: None }
    }
    /// The same points with rewards `r` (`n` values): the kernels also return
    /// `V = sum_i nu_i`, `nu_i = sum_j p_ij (r_i - r_j)^2`, and their `gz` is the gradient of
    /// `U + gamma V` (`gw` stays that of `U`, which alone depends on the next states).
    ///
    /// # Panics
    /// If `r` does not hold `n` values (a programming error inside the crate).
    pub(crate) fn with_rewards(mut self, r: Vec<f64>, gamma: f64) -> Self {
        assert_eq!(r.len(), self.n, "one reward per point");
        self.reward = Some(Rewards { r, gamma });
        self
    }
    /// Number of points.
    pub(crate) fn len(&self) -> usize {
        self.n
    }
    fn zc(&self, c: usize) -> &[f64] {
        &self.z[c * self.n..(c + 1) * self.n]
    }
    fn wc(&self, c: usize) -> &[f64] {
        &self.w[c * self.n..(c + 1) * self.n]
    }
    #[inline]
    fn z_dist(&self, i: usize, j: usize) -> f64 {
        (0..self.d).map(|c| self.zc(c)[i] - self.zc(c)[j]).map(|t| t * t).sum()
    }
    #[inline]
    fn w_dist(&self, i: usize, j: usize) -> f64 {
        (0..self.d).map(|c| self.wc(c)[i] - self.wc(c)[j]).map(|t| t * t).sum()
    }
    /// `(r_i - r_j)^2` (0 without rewards).
    #[inline]
    fn r_dist(&self, i: usize, j: usize) -> f64 {
        self.reward.as_ref().map_or(0.0, |rw| (rw.r[i] - rw.r[j]) * (rw.r[i] - rw.r[j]))
    }
    /// The reward weight `gamma` (0 without rewards).
    fn gamma(&self) -> f64 {
        self.reward.as_ref().map_or(0.0, |rw| rw.gamma)
    }
}

/// The kernel's output for one partition.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Sums {
    /// `U = sum_i mu_i`.
    pub u: f64,
    /// `V = sum_i nu_i`, `nu_i = sum_j p_ij (r_i - r_j)^2` (0 without rewards).
    pub v: f64,
    /// `dU/dz_i`, row-major `n x d`.
    pub gz: Vec<f64>,
    /// `dU/dw_i`, row-major `n x d`.
    pub gw: Vec<f64>,
    /// Ordered pairs `(i, j)` that entered the sums (`n (n - 1)` for the exact kernel).
    pub pairs: usize,
    /// Points whose pairs among themselves were summed on the fast kernel's grid.
    pub grid_points: usize,
}

/// The plain scalar form of the exact kernel: the reference the fast paths are tested against.
pub(crate) fn reference(p: &Projected) -> Sums {
    let (n, d) = (p.n, p.d);
    let mut shift = vec![0.0; n];
    let mut log_z = vec![0.0; n];
    let mut mu = vec![0.0; n];
    let mut nu = vec![0.0; n];
    let gamma = p.gamma();
    for i in 0..n {
        let s = (0..n).filter(|&j| j != i).map(|j| p.z_dist(i, j)).fold(f64::INFINITY, f64::min);
        let (mut z, mut m, mut v) = (0.0, 0.0, 0.0);
        for j in (0..n).filter(|&j| j != i) {
            let k = (s - p.z_dist(i, j)).exp();
            z += k;
            m += k * p.w_dist(i, j);
            v += k * p.r_dist(i, j);
        }
        shift[i] = s;
        log_z[i] = z.ln();
        mu[i] = m / z;
        nu[i] = v / z;
    }
    // The z gradient's pair cost and its expectation.
    let cost = |k: usize, l: usize| p.w_dist(k, l) + gamma * p.r_dist(k, l);
    let expected: Vec<f64> = (0..n).map(|i| mu[i] + gamma * nu[i]).collect();
    let mut gz = vec![0.0; n * d];
    let mut gw = vec![0.0; n * d];
    for k in 0..n {
        for l in (0..n).filter(|&l| l != k) {
            let (dz, u) = (p.z_dist(k, l), cost(k, l));
            let pkl = (shift[k] - dz - log_z[k]).exp();
            let plk = (shift[l] - dz - log_z[l]).exp();
            let a = pkl * (expected[k] - u) + plk * (expected[l] - u);
            for c in 0..d {
                gz[k * d + c] += 2.0 * a * (p.zc(c)[k] - p.zc(c)[l]);
                gw[k * d + c] += 2.0 * (pkl + plk) * (p.wc(c)[k] - p.wc(c)[l]);
            }
        }
    }
    Sums { u: mu.iter().sum(), v: nu.iter().sum(), gz, gw, pairs: n * n.saturating_sub(1), grid_points: 0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng, rngs::Xoshiro256PlusPlus};

    pub(crate) fn random_projected(n: usize, d: usize, scale: f64, seed: u64) -> Projected {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let z = (0..n * d).map(|_| rng.random_range(-1.0..1.0) * scale).collect();
        let w = (0..n * d).map(|_| rng.random_range(-1.0..1.0) * scale).collect();
        Projected::new(n, d, z, w)
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    #[test]
    fn sizes_are_the_ones_the_method_docs_state() {
        // `Method::Auto`'s documentation states these two numbers.
        assert_eq!((BLOCK, MIN_CLUSTER), (64, 4096));
    }

    #[test]
    fn exact_matches_reference() {
        for (n, d, scale) in [
            (2, 1, 1.0),
            (9, 2, 1.5),
            (37, 3, 0.7),
            (20, 4, 2.0),
            (13, 6, 1.0),
            (70, 5, 1.0),
            (130, 6, 2.0),
            (100, 7, 1.5),
            (150, 8, 2.0),
            (40, 9, 1.0),
            (64, 2, 10.0),
            (65, 2, 1.0),
            (250, 2, 3.0),
        ] {
            let p = random_projected(n, d, scale, n as u64);
            let (a, b) = (exact(&p), reference(&p));
            assert!(rel(a.u, b.u) < 1e-12, "n={n} d={d}: {} vs {}", a.u, b.u);
            let gmax = b.gz.iter().chain(&b.gw).fold(0.0f64, |m, v| m.max(v.abs()));
            for (x, y) in a.gz.iter().zip(&b.gz).chain(a.gw.iter().zip(&b.gw)) {
                assert!((x - y).abs() <= 1e-11 * gmax, "n={n} d={d}: {x} vs {y}");
            }
            assert_eq!(a.pairs, n * (n - 1));
        }
    }

    /// `p` with rewards: a step in the first coordinate plus a smooth part.
    pub(crate) fn rewarded(p: Projected, gamma: f64) -> Projected {
        let r = (0..p.n).map(|i| if p.zc(0)[i] > 0.0 { -1.0 } else { 0.0 } + 0.3 * (p.wc(0)[i]).sin()).collect();
        p.with_rewards(r, gamma)
    }

    #[test]
    fn exact_with_rewards_matches_reference() {
        for (n, d, scale, gamma) in [
            (9, 2, 1.5, 2.0),
            (37, 3, 0.7, 50.0),
            (65, 2, 1.0, 0.5),
            (250, 2, 3.0, 10.0),
            (130, 4, 2.0, 1.0),
            (140, 6, 2.0, 4.0),
            (90, 8, 1.0, 1.0),
        ] {
            let p = rewarded(random_projected(n, d, scale, n as u64), gamma);
            let (a, b) = (exact(&p), reference(&p));
            assert!(rel(a.u, b.u) < 1e-12 && rel(a.v, b.v) < 1e-12, "n={n} d={d}: {} vs {}", a.v, b.v);
            let gmax = b.gz.iter().chain(&b.gw).fold(0.0f64, |m, v| m.max(v.abs()));
            for (x, y) in a.gz.iter().zip(&b.gz).chain(a.gw.iter().zip(&b.gw)) {
                assert!((x - y).abs() <= 1e-11 * gmax, "n={n} d={d}: {x} vs {y}");
            }
            // The truncated kernel with every pair is the exact one.
            let t = truncated(&p, 1.0);
            assert!(rel(t.v, b.v) < 1e-12);
        }
    }

    #[test]
    fn truncated_reward_gradient_matches_its_finite_differences() {
        // As for the state term: with the neighbour sets held fixed the truncated value of
        // U + gamma V is smooth in z, and gz is its gradient.
        let mut p = random_projected(1000, 2, 100.0, 9);
        p.w.iter_mut().for_each(|v| *v *= 0.01);
        let gamma = 3.0;
        let p = rewarded(p, gamma);
        let t = truncated(&p, 0.99);
        assert!(t.pairs < exact(&p).pairs / 2 && t.v > 0.0);
        let h = 1e-6;
        let value = |z: Vec<f64>| {
            let q = Projected::new(p.n, 2, z, p.w.clone()).with_rewards(p.reward.as_ref().unwrap().r.clone(), gamma);
            let s = truncated(&q, 0.99);
            s.u + gamma * s.v
        };
        for idx in [0, 17, 999] {
            for c in 0..2 {
                let mut zp = p.z.clone();
                let mut zm = p.z.clone();
                zp[c * p.n + idx] += h;
                zm[c * p.n + idx] -= h;
                let fd = (value(zp) - value(zm)) / (2.0 * h);
                let g = t.gz[idx * 2 + c];
                assert!((fd - g).abs() <= 1e-5 * g.abs().max(1.0), "z[{idx}][{c}]: fd {fd} vs {g}");
            }
        }
        // The grid declines points with rewards (the caller sums them exactly).
        assert!(fast(&rewarded(random_projected(5000, 2, 1.0, 2), 1.0), 0.999, 1e-4).is_none());
    }

    #[test]
    fn kernels_are_finite_at_large_scale() {
        for n in [50, 65, 500] {
            let p = random_projected(n, 2, 1e3, 3);
            for s in [exact(&p), truncated(&p, 0.999)] {
                assert!(s.u.is_finite() && s.gz.iter().chain(&s.gw).all(|v| v.is_finite()), "n={n}");
            }
        }
        // Identical points: every pair at distance 0.
        let same = Projected::new(200, 2, vec![0.5; 400], (0..400).map(|i| i as f64 * 0.01).collect());
        let (a, b) = (exact(&same), truncated(&same, 0.999));
        assert!((a.u - b.u).abs() <= 1e-12 * a.u && a.pairs == b.pairs);
    }

    #[test]
    fn truncated_with_full_mass_is_exact() {
        let p = random_projected(40, 2, 3.0, 5);
        let (a, b) = (truncated(&p, 1.0), exact(&p));
        assert!(rel(a.u, b.u) < 1e-12);
    }

    #[test]
    fn truncated_error_is_bounded_by_dropped_mass() {
        for (d, scale, seed) in
            [(1, 45.0, 1), (2, 18.0, 2), (2, 67.0, 3), (3, 30.0, 4), (4, 40.0, 5), (6, 60.0, 6), (8, 80.0, 7)]
        {
            let p = random_projected(1500, d, scale, seed);
            let e = exact(&p);
            for mass in [0.9, 0.99, 0.999] {
                let t = truncated(&p, mass);
                // Each mu_i moves by at most (1 - mass) * max_j u_ij.
                let bound: f64 = (0..p.n)
                    .map(|i| (0..p.n).filter(|&j| j != i).map(|j| p.w_dist(i, j)).fold(0.0, f64::max))
                    .sum::<f64>()
                    * (1.0 - mass);
                assert!((t.u - e.u).abs() <= bound, "d={d} mass={mass}: |{} - {}| > {bound}", t.u, e.u);
                assert!(t.pairs <= e.pairs);
            }
            // At this scale the truncation drops most pairs.
            let kept = truncated(&p, 0.999).pairs;
            assert!(d >= 4 || kept < e.pairs / 2, "d={d}: {kept} of {}", e.pairs);
            assert!(kept <= e.pairs);
        }
    }

    #[test]
    fn truncated_gradient_matches_its_finite_differences() {
        // With the neighbour sets held fixed the truncated value is smooth; a tiny step keeps them.
        // Spread-out states (so truncation drops most block pairs), next states on the unit scale
        // (so the value, and the finite differences' rounding, stay small).
        let mut p = random_projected(1000, 2, 100.0, 9);
        p.w.iter_mut().for_each(|v| *v *= 0.01);
        let t = truncated(&p, 0.99);
        assert!(t.pairs < exact(&p).pairs / 2);
        let h = 1e-6;
        for idx in [0, 17, 999] {
            for c in 0..2 {
                let mut zp = p.z.clone();
                let mut zm = p.z.clone();
                zp[c * p.n + idx] += h;
                zm[c * p.n + idx] -= h;
                let up = truncated(&Projected::new(p.n, 2, zp, p.w.clone()), 0.99).u;
                let um = truncated(&Projected::new(p.n, 2, zm, p.w.clone()), 0.99).u;
                let fd = (up - um) / (2.0 * h);
                let g = t.gz[idx * 2 + c];
                assert!((fd - g).abs() <= 1e-5 * g.abs().max(1.0), "z[{idx}][{c}]: fd {fd} vs {g}");
            }
        }
    }

    /// `|a - b| / |b|` over all the gradient's entries.
    fn grad_rel(a: &Sums, b: &Sums) -> f64 {
        let diff: f64 = a.gz.iter().zip(&b.gz).chain(a.gw.iter().zip(&b.gw)).map(|(x, y)| (x - y) * (x - y)).sum();
        let norm: f64 = b.gz.iter().chain(&b.gw).map(|y| y * y).sum();
        (diff / norm).sqrt()
    }

    /// Dense points (`n` uniform in a box of side `2 scale`) with `outliers` far from them and
    /// from one another, next states near the states (as in a dynamical system).
    fn dense_with_outliers(n: usize, d: usize, scale: f64, outliers: usize, seed: u64) -> Projected {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let m = n + outliers;
        let mut z = vec![0.0; m * d];
        let mut w = vec![0.0; m * d];
        for i in 0..m {
            for c in 0..d {
                let x =
                    if i < n { rng.random_range(-1.0..1.0) * scale } else { 40.0 + 9.0 * (i - n) as f64 + c as f64 };
                z[c * m + i] = x + 25.0;
                w[c * m + i] = x + 25.0 + rng.random_range(-1.0..1.0) * 2.0;
            }
        }
        Projected::new(m, d, z, w)
    }

    #[test]
    fn fast_gradient_error_is_within_its_tolerance() {
        // Dense blobs (one cluster on the grid), independent next states far from their mean,
        // and dense data with isolated outliers (summed as block pairs), d = 1, 2, 3.
        let cases = [
            (random_projected(3000, 2, 3.0, 7), 1e-4),
            (random_projected(3000, 2, 3.0, 7), 1e-3),
            (random_projected(2000, 1, 100.0, 8), 1e-4),
            (dense_with_outliers(2000, 2, 3.0, 12, 9), 1e-4),
            (dense_with_outliers(1500, 1, 40.0, 5, 10), 1e-4),
            (dense_with_outliers(6000, 3, 1.0, 6, 11), 1e-4),
        ];
        for (k, (p, tol)) in cases.iter().enumerate() {
            let e = exact(p);
            let f = fast::fast_with(p, 1.0, *tol, 256).unwrap();
            assert!(f.grid_points > p.n / 2, "case {k}: {} of {} points on the grid", f.grid_points, p.n);
            let g = grad_rel(&f, &e);
            assert!(
                g <= 2.0 * tol && rel(f.u, e.u) <= *tol,
                "case {k} (d = {}): gradient {g:.2e}, value {:.2e}",
                p.d,
                rel(f.u, e.u)
            );
        }
    }

    #[test]
    fn fast_is_truncated_where_nothing_is_dense() {
        // Sparse at the kernel's scale: no cluster, the truncated kernel's result bit for bit.
        let p = random_projected(5000, 2, 300.0, 1);
        let f = fast(&p, 0.999, 1e-4).unwrap();
        assert_eq!(f.grid_points, 0);
        assert_eq!(f, truncated(&p, 0.999));
        // d > 3 is not for the grid.
        assert!(fast(&random_projected(500, 4, 1.0, 2), 0.999, 1e-4).is_none());
    }

    #[test]
    fn fast_does_not_depend_on_thread_count() {
        let p = dense_with_outliers(5000, 2, 4.0, 20, 12);
        let run = |threads| {
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| fast(&p, 0.999, 1e-4))
        };
        let one = run(1);
        assert!(one.as_ref().is_some_and(|s| s.grid_points > 0));
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
    }

    #[test]
    fn kernels_do_not_depend_on_thread_count() {
        // Small and dense; larger and spread out, so that truncation drops block pairs and the
        // k-d order and the schedule have many blocks.
        for (n, d, scale) in [(333, 2, 4.0), (3000, 2, 60.0), (2000, 6, 60.0)] {
            let p = random_projected(n, d, scale, 11);
            let run = |threads| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| (exact(&p), truncated(&p, 0.999)))
            };
            let one = run(1);
            assert_eq!(one, run(2), "n={n}");
            assert_eq!(one, run(3), "n={n}");
            // With rewards too.
            let p = rewarded(p.clone(), 4.0);
            let run = |threads| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| (exact(&p), truncated(&p, 0.999)))
            };
            let one = run(1);
            assert_eq!(one, run(2), "n={n}");
            assert_eq!(one, run(3), "n={n}");
        }
    }
}
