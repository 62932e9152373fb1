//! The fast kernel for `d <= 3`: the truncated kernel, except inside clusters of points that
//! are dense at the kernel's scale, whose pairs are summed through a regular grid in time
//! linear in the cluster's size (plus the grid's).
//!
//! Every sum the objective needs is a Gauss transform `sum_l K(z_k - z_l) q_l` or its first
//! moment `sum_l K(z_k - z_l) (z_k - z_l) q_l`, for per-point weights `q_l` built from `w_l`,
//! `1 / Z_l` and `mu_l / Z_l` (the gradient expanded in `w`, docs/algorithm.md; the `z_k - z_l` factors stay inside
//! the kernel, so nothing cancels in `z`). Within a cluster each is evaluated as FIt-SNE
//! evaluates its sums:
//!
//! 1. spread each weight onto a regular grid (spacing `h`) with Lagrange interpolation through
//!    `P = 6` nodes in every coordinate;
//! 2. convolve the grid with the kernel, which for `exp(-|r|^2)` and `r exp(-|r|^2)` is
//!    separable: one 1-D stencil per axis, cut where the Gaussian falls below `exp(-40)`;
//! 3. interpolate the result back at every point with the same weights.
//!
//! The interpolation error is absolute (a fraction of the kernel's peak), so it is small only
//! relative to rows whose sums are large. So only *dense* points can be in a cluster: those
//! with enough others within squared distance `d` that `Z_k >= 0.1` is guaranteed (and more
//! than that needs, see `dense_points`). The
//! dense points are ordered first (by their own k-d split into blocks of 64, then the other
//! points by theirs); the dense blocks are split in halves as that order was until each
//! part's grid has at most [`NODES_PER_POINT`] node per point (where the grid pays: each point
//! then has thousands of neighbours within the truncation radius), parts smaller than
//! [`MIN_CLUSTER`] are dropped and neighbouring parts merged while their union still fits.
//! The block pairs within a cluster leave the truncated kernel's schedule; every other pair
//! (a sparse point, two clusters, a cluster and the rest) is summed as the truncated kernel
//! sums it, vectorised and truncated to `mass`. With no cluster the result is the truncated
//! kernel's, bit for bit.
//!
//! The grid spacing follows the tolerance (`h = 0.19 (tol / 1e-4)^(1/6)`, calibrated so that
//! the relative error of the gradient is about `tol` on data whose next states are
//! independent of the states), and shrinks further where the expansion of `|w_k - w_l|^2`
//! cancels (next states far from their mean compared with their neighbours').
//!
//! The result does not depend on the number of threads: spreading runs in one fixed order,
//! the convolution and the interpolation write disjoint outputs, and the block pairs run as
//! the truncated kernel's do.
use super::engine::{B, Extra, NEAR};
use super::truncated::{blocked, order, truncated};
use super::{Projected, Sums};
use rayon::prelude::*;
use std::collections::HashMap;

/// Interpolation order: Lagrange polynomials through `P` grid nodes per coordinate.
const P: usize = 6;
/// The kernel's stencils end where `exp(-r^2) < exp(-CUT2)`.
const CUT2: f64 = 40.0;
/// Largest grid the fast kernel builds.
const MAX_NODES: usize = 1 << 22;
/// A cluster's grid has at most this many nodes per point (denser than that, each point has
/// thousands of neighbours within the truncation radius and the grid pays).
const NODES_PER_POINT: usize = 1;
/// Points of a cluster below which it stays with the block pairs (they are as fast there).
pub const MIN_CLUSTER: usize = 4096;
/// Points per chunk of the parallel interpolation.
const CHUNK: usize = 1024;

/// The grid spacing for a tolerance: the interpolation error of order `P` falls as `h^P`.
fn spacing(tol: f64) -> f64 {
    (0.19 * (tol / 1e-4).powf(1.0 / P as f64)).clamp(0.02, 0.6)
}

/// Side of the cells that decide which points are dense.
const FINE: f64 = 0.5;

/// A cell's integer coordinates (unused axes 0).
type Cell = [i64; 3];

fn cell(p: &Projected, i: usize) -> Cell {
    let mut c = [0; 3];
    for (a, v) in c.iter_mut().enumerate().take(p.d) {
        *v = (p.zc(a)[i] / FINE).floor() as i64;
    }
    c
}

/// Which points are dense: those with at least `0.1 e^(2.25 d)` others in the `3^d` cells of
/// side [`FINE`] around their own. Every such point lies within squared distance `d`, so
/// `Z_i >= 0.1 e^(1.25 d) > 0.1`; the count is stricter than that bound needs because thinly
/// dense points make clusters that do not pay (see docs/performance.md, section "The fast
/// kernel's settings").
fn dense_points(p: &Projected) -> Vec<bool> {
    let need = (0.1 * (2.25 * p.d as f64).exp()).ceil() as usize + 1;
    let mut count: HashMap<Cell, usize> = HashMap::new();
    let cells: Vec<Cell> = (0..p.n).map(|i| cell(p, i)).collect();
    cells.iter().for_each(|c| *count.entry(*c).or_default() += 1);
    let span = |a: usize| if a < p.d { -1..=1 } else { 0..=0 };
    let mut around = Vec::new();
    for x in span(0) {
        for y in span(1) {
            for z in span(2) {
                around.push([x, y, z]);
            }
        }
    }
    cells
        .par_iter()
        .map(|&c| {
            around
                .iter()
                .map(|o| count.get(&[c[0] + o[0], c[1] + o[1], c[2] + o[2]]).copied().unwrap_or(0))
                .sum::<usize>()
                >= need
        })
        .collect()
}

/// The fast kernel: the truncated kernel to `mass` (every pair with `mass = 1`), except that
/// within each cluster of dense blocks the pairs are summed on a grid at tolerance `tol` (a
/// positive fraction, e.g. `1e-4`). `None` for `d > 3`.
pub fn fast(p: &Projected, mass: f64, tol: f64) -> Option<Sums> {
    fast_with(p, mass, tol, MIN_CLUSTER)
}

/// [`fast`] with clusters of at least `min_cluster` points.
pub(super) fn fast_with(p: &Projected, mass: f64, tol: f64, min_cluster: usize) -> Option<Sums> {
    // The grid has no reward channel: with a reward term the caller sums the pairs exactly.
    if p.d > 3 || p.n < 2 || tol.is_nan() || tol <= 0.0 || p.reward.is_some() {
        return None;
    }
    // The dense points first, in their own k-d order, so that blocks are dense or not as a
    // whole; then the others.
    let dense = dense_points(p);
    let mut perm: Vec<u32> = (0..p.n as u32).filter(|&i| dense[i as usize]).collect();
    order(p, &mut perm);
    let ranges = find(p, &perm, tol, min_cluster);
    if ranges.is_empty() {
        return Some(truncated(p, mass));
    }
    let mut rest: Vec<u32> = (0..p.n as u32).filter(|&i| !dense[i as usize]).collect();
    order(p, &mut rest);
    perm.extend(rest);
    Some(blocked(p, mass, Some(perm), |q, _, own| Clusters::new(q, own, ranges, tol)))
}

/// The clusters among the dense points `dense` (in their k-d order, blocks of [`B`]): ranges
/// of blocks, split in halves as the order was until each part's grid fits (or the part is
/// smaller than `min_cluster`), then neighbouring parts merged while their union fits; each
/// with its grid.
fn find(p: &Projected, dense: &[u32], tol: f64, min_cluster: usize) -> Vec<(std::ops::Range<usize>, Grid)> {
    // Blocks wholly of dense points; the last, partial one shares its block with the others.
    let whole = dense.len() / B;
    let points = |blocks: &std::ops::Range<usize>| -> Vec<usize> {
        dense[blocks.start * B..blocks.end.min(whole) * B].iter().map(|&i| i as usize).collect()
    };
    let small =
        |blocks: &std::ops::Range<usize>| blocks.end.min(whole).saturating_sub(blocks.start) * B < min_cluster.max(2);
    let grid = |blocks: &std::ops::Range<usize>| -> Option<Grid> {
        if small(blocks) {
            return None;
        }
        let idx = points(blocks);
        Grid::new(p, &idx, tol).filter(|g| g.fits(idx.len()))
    };
    let mut found = Vec::new();
    let mut todo: Vec<std::ops::Range<usize>> = std::iter::once(0..dense.len().div_ceil(B)).collect();
    while let Some(blocks) = todo.pop() {
        if small(&blocks) {
            continue;
        }
        match grid(&blocks) {
            Some(g) => found.push((blocks.start..blocks.end.min(whole), g)),
            None => {
                let mid = blocks.start + blocks.len() / 2;
                todo.push(mid..blocks.end);
                todo.push(blocks.start..mid);
            }
        }
    }
    // The pairs between neighbouring parts would otherwise go to the block pairs.
    found.sort_unstable_by_key(|(b, _)| b.start);
    let mut merged: Vec<(std::ops::Range<usize>, Grid)> = Vec::new();
    for (blocks, g) in found {
        if let Some(last) = merged.last_mut().filter(|(l, _)| l.end == blocks.start)
            && let Some(union) = grid(&(last.0.start..blocks.end))
        {
            *last = (last.0.start..blocks.end, union);
            continue;
        }
        merged.push((blocks, g));
    }
    merged
}

/// The dense clusters whose pairs the grid sums (each on a grid of its own).
struct Clusters {
    d: usize,
    parts: Vec<Cluster>,
}

/// Pass 1's channels per point (`d + 2` of them): `1`, the centred next state `w` (`d`
/// coordinates) and `|w|^2`. Their Gauss transforms give `Z_k` and `sum_l K_kl u_kl`.
#[derive(Clone, Copy)]
struct StatsChannels {
    d: usize,
}

impl StatsChannels {
    fn one(self) -> usize {
        0
    }
    fn w(self, c: usize) -> usize {
        1 + c
    }
    fn w2(self) -> usize {
        self.d + 1
    }
    fn len(self) -> usize {
        self.d + 2
    }
}

/// Pass 2's channels for the plain Gauss transform (`d + 1` of them), with `c_l = 1 / Z_l`
/// (`exp` of the engine's `c_l` for a row with shift 0): `c` and `c w` (`d` coordinates).
#[derive(Clone, Copy)]
struct KernelChannels {
    d: usize,
}

impl KernelChannels {
    fn c(self) -> usize {
        0
    }
    fn c_w(self, e: usize) -> usize {
        1 + e
    }
    fn len(self) -> usize {
        self.d + 1
    }
}

/// Pass 2's channels for the first-moment transforms (`2 d + 5` of them), with `c_l = 1 / Z_l`
/// and `b_l = mu_l / Z_l`: `1`, `b`, `w` (`d` coordinates), `|w|^2`, `c`, `c w` (`d`
/// coordinates), `c |w|^2`.
#[derive(Clone, Copy)]
struct MomentChannels {
    d: usize,
}

impl MomentChannels {
    fn one(self) -> usize {
        0
    }
    fn b(self) -> usize {
        1
    }
    fn w(self, e: usize) -> usize {
        2 + e
    }
    fn w2(self) -> usize {
        2 + self.d
    }
    fn c(self) -> usize {
        3 + self.d
    }
    fn c_w(self, e: usize) -> usize {
        4 + self.d + e
    }
    fn c_w2(self) -> usize {
        4 + 2 * self.d
    }
    fn len(self) -> usize {
        5 + 2 * self.d
    }
}

/// One cluster: its points (in block order), their next states (centred) and grid.
struct Cluster {
    idx: Vec<usize>,
    w: Vec<f64>,
    grid: Grid,
    loc: Vec<Loc>,
    /// Pass 1's grid sums ([`StatsChannels`] per point), kept for pass 2.
    s1: Vec<f64>,
}

impl Clusters {
    /// The clusters over `q` (points in block order, dense ones first) for the block ranges
    /// `ranges` (with their grids), and each block's cluster (a range, empty for none). A
    /// cluster with a row whose block has no point within the engine's shared-frame distance
    /// (so its shift would not be 0) is left to the block pairs.
    fn new(
        q: &Projected,
        own: &[f64],
        ranges: Vec<(std::ops::Range<usize>, Grid)>,
        tol: f64,
    ) -> (Option<Self>, Vec<std::ops::Range<usize>>) {
        let (n, d) = (q.n, q.d);
        let nb = n.div_ceil(B);
        let ranges: Vec<_> =
            ranges.into_iter().filter(|(b, _)| own[b.start * B..b.end * B].iter().all(|&o| o <= NEAR)).collect();
        let mut cluster = vec![0..0; nb];
        for (blocks, _) in &ranges {
            blocks.clone().for_each(|r| cluster[r] = blocks.clone());
        }
        // Next states centred on their mean: the sums of |w|^2 cancel less.
        let mean: Vec<f64> = (0..d).map(|c| q.wc(c).iter().sum::<f64>() / n as f64).collect();
        let mut parts = Vec::new();
        for (blocks, grid) in ranges {
            // The same points as `find` saw: the dense ones come first in `q`.
            let idx: Vec<usize> = (blocks.start * B..blocks.end * B).collect();
            let w = (0..d).flat_map(|c| idx.iter().map(|&i| q.wc(c)[i] - mean[c]).collect::<Vec<_>>()).collect();
            let loc = idx.iter().map(|&i| grid.locate(q, i)).collect();
            let mut part = Cluster { idx, w, grid, loc, s1: Vec::new() };
            // Pass 1's grid sums need only the points, so they run here.
            part.pass1(q, tol);
            parts.push(part);
        }
        if parts.is_empty() {
            return (None, Vec::new());
        }
        (Some(Self { d, parts }), cluster)
    }
}

impl Cluster {
    fn wc(&self, i: usize, c: usize) -> f64 {
        self.w[c * self.idx.len() + i]
    }
    fn w2(&self, i: usize, d: usize) -> f64 {
        (0..d).map(|c| self.wc(i, c) * self.wc(i, c)).sum()
    }

    /// Pass 1's sums `1, w, |w|^2` over the cluster, with the spacing refined where
    /// `sum K u = |w_k|^2 sum K - 2 w_k . sum K w + sum K |w|^2` cancels (next states far from
    /// their mean compared with their neighbours'): the interpolation error grows by the ratio
    /// of the terms to the result, so the spacing is set for `tol` divided by it.
    fn pass1(&mut self, q: &Projected, tol: f64) {
        let (m, d) = (self.idx.len(), q.d);
        let ch = StatsChannels { d };
        let c1 = ch.len();
        let mut weights = vec![0.0; m * c1];
        for (i, row) in weights.chunks_mut(c1).enumerate() {
            row[ch.one()] = 1.0;
            for c in 0..d {
                row[ch.w(c)] = self.wc(i, c);
            }
            row[ch.w2()] = self.w2(i, d);
        }
        self.s1 = self.grid.transform(&self.loc, &weights, c1, None);
        let (mut terms, mut result) = (0.0, 0.0);
        for i in 0..m {
            let g = &self.s1[i * c1..(i + 1) * c1];
            terms += self.w2(i, d) * g[ch.one()] + g[ch.w2()];
            result += self.w2(i, d) * g[ch.one()] - 2.0 * (0..d).map(|c| self.wc(i, c) * g[ch.w(c)]).sum::<f64>()
                + g[ch.w2()];
        }
        let ratio = terms / result.max(f64::MIN_POSITIVE);
        if ratio > 2.0
            && let Some(finer) = Grid::new(q, &self.idx, tol / ratio).filter(|g| g.fits(m))
        {
            self.loc = self.idx.iter().map(|&i| finer.locate(q, i)).collect();
            self.grid = finer;
            self.s1 = self.grid.transform(&self.loc, &weights, c1, None);
        }
    }
}

impl Extra for Clusters {
    fn stats(&mut self, zs: &mut [f64], ms: &mut [f64]) {
        let d = self.d;
        let ch = StatsChannels { d };
        let c1 = ch.len();
        for part in &self.parts {
            for (r, &k) in part.idx.iter().enumerate() {
                let g = &part.s1[r * c1..(r + 1) * c1];
                // The point itself: K(0) = 1 in Z; its terms cancel in sum K u.
                zs[k] += g[ch.one()] - 1.0;
                let wk = |c: usize| part.wc(r, c);
                ms[k] +=
                    part.w2(r, d) * g[ch.one()] - 2.0 * (0..d).map(|c| wk(c) * g[ch.w(c)]).sum::<f64>() + g[ch.w2()];
            }
        }
    }

    fn gradient(&mut self, cl: &[f64], mu: &[f64], g: &mut [f64], len: usize) {
        let d = self.d;
        let (sc, kc, mc) = (StatsChannels { d }, KernelChannels { d }, MomentChannels { d });
        let (c1, ck, cm) = (sc.len(), kc.len(), mc.len());
        for part in &self.parts {
            let m = part.idx.len();
            let mut qk = vec![0.0; m * ck];
            let mut qm = vec![0.0; m * cm];
            for (r, &i) in part.idx.iter().enumerate() {
                let (cc, ww) = (cl[i].exp(), part.w2(r, d));
                let rk = &mut qk[r * ck..(r + 1) * ck];
                rk[kc.c()] = cc;
                let rm = &mut qm[r * cm..(r + 1) * cm];
                rm[mc.one()] = 1.0;
                rm[mc.b()] = mu[i] * cc;
                for c in 0..d {
                    rk[kc.c_w(c)] = cc * part.wc(r, c);
                    rm[mc.w(c)] = part.wc(r, c);
                    rm[mc.c_w(c)] = cc * part.wc(r, c);
                }
                rm[mc.w2()] = ww;
                rm[mc.c()] = cc;
                rm[mc.c_w2()] = cc * ww;
            }
            let t = part.grid.transform(&part.loc, &qk, ck, None);
            let v: Vec<Vec<f64>> = (0..d).map(|axis| part.grid.transform(&part.loc, &qm, cm, Some(axis))).collect();
            for (r, &k) in part.idx.iter().enumerate() {
                let (ckk, ww) = (cl[k].exp(), part.w2(r, d));
                let ak = mu[k] * ckk;
                let wk = |c: usize| part.wc(r, c);
                let sk = &part.s1[r * c1..(r + 1) * c1];
                let tk = &t[r * ck..(r + 1) * ck];
                for c in 0..d {
                    let vk = &v[c][r * cm..(r + 1) * cm];
                    let wv: f64 = (0..d).map(|e| wk(e) * vk[mc.w(e)]).sum();
                    let cwv: f64 = (0..d).map(|e| wk(e) * vk[mc.c_w(e)]).sum();
                    let u_part = ww * vk[mc.one()] - 2.0 * wv + vk[mc.w2()];
                    let cu_part = ww * vk[mc.c()] - 2.0 * cwv + vk[mc.c_w2()];
                    // Halved, as the block pairs' sums are.
                    g[c * len + k] += ak * vk[mc.one()] + vk[mc.b()] - ckk * u_part - cu_part;
                    // gw = 2 sum_l K (c_k + c_l) (w_k - w_l); the point itself cancels.
                    g[(d + c) * len + k] +=
                        ckk * (wk(c) * sk[sc.one()] - sk[sc.w(c)]) + wk(c) * tk[kc.c()] - tk[kc.c_w(c)];
                }
            }
        }
    }

    fn pairs(&self) -> usize {
        self.parts.iter().map(|p| p.idx.len() * (p.idx.len() - 1)).sum()
    }
    fn points(&self) -> usize {
        self.parts.iter().map(|p| p.idx.len()).sum()
    }
}

/// A point's place on the grid: the first of its `P` nodes along each axis and their weights.
#[derive(Clone, Copy)]
struct Loc {
    base: [usize; 3],
    weight: [[f64; P]; 3],
}

/// A regular grid over the projected points (axes beyond `d` have one node).
struct Grid {
    d: usize,
    h: f64,
    lo: [f64; 3],
    size: [usize; 3],
}

impl Grid {
    /// The grid over the points `idx` of `p` (`d <= 3` and `tol > 0`, as [`fast_with`] checks).
    fn new(p: &Projected, idx: &[usize], tol: f64) -> Option<Self> {
        if idx.is_empty() {
            return None;
        }
        let h = spacing(tol);
        let (mut lo, mut size) = ([0.0; 3], [1; 3]);
        for c in 0..p.d {
            let x = p.zc(c);
            let (min, max) =
                idx.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &i| (a.min(x[i]), b.max(x[i])));
            if !(min.is_finite() && max.is_finite()) || (max - min) / h > 1e7 {
                return None;
            }
            lo[c] = min - (P / 2) as f64 * h;
            size[c] = ((max - lo[c]) / h).floor() as usize + P / 2 + 1;
        }
        Some(Self { d: p.d, h, lo, size })
    }

    fn nodes(&self) -> usize {
        self.size.iter().product()
    }

    /// Whether the grid is worth building for `m` points.
    fn fits(&self, m: usize) -> bool {
        self.nodes() <= MAX_NODES.min(NODES_PER_POINT * m)
    }

    fn locate(&self, p: &Projected, i: usize) -> Loc {
        let mut loc = Loc { base: [0; 3], weight: [[0.0; P]; 3] };
        for a in 0..3 {
            if a >= self.d {
                loc.weight[a][0] = 1.0;
                continue;
            }
            let u = (p.zc(a)[i] - self.lo[a]) / self.h;
            let base = (u.floor() as usize + 1).saturating_sub(P / 2).min(self.size[a] - P);
            let t = u - base as f64;
            loc.base[a] = base;
            // Lagrange weights through nodes 0..P at position t.
            for j in 0..P {
                let mut l = 1.0;
                for m in (0..P).filter(|&m| m != j) {
                    l *= (t - m as f64) / (j as f64 - m as f64);
                }
                loc.weight[a][j] = l;
            }
        }
        loc
    }

    /// Nodes each axis's interpolation touches (`P`, or one on unused axes).
    fn span(&self, a: usize) -> usize {
        if a < self.d { P } else { 1 }
    }

    /// The grid nodes a point at `l` interpolates from, with their weights, into `out`; how
    /// many there are.
    #[inline(always)]
    fn nodes_of(&self, l: &Loc, out: &mut [(usize, f64); P * P * P]) -> usize {
        let [sx, sy, _] = self.size;
        let mut k = 0;
        for a2 in 0..self.span(2) {
            for a1 in 0..self.span(1) {
                let w12 = l.weight[2][a2] * l.weight[1][a1];
                let row = ((l.base[2] + a2) * sy + l.base[1] + a1) * sx + l.base[0];
                for a0 in 0..self.span(0) {
                    out[k] = (row + a0, w12 * l.weight[0][a0]);
                    k += 1;
                }
            }
        }
        k
    }

    /// `out_i = sum_l K(z_i - z_l) q_l` for `c` channels (row-major `n x c` in and out), with
    /// `K = exp(-|r|^2)`, or `K = r_axis exp(-|r|^2)` when `moment` names an axis.
    fn transform(&self, loc: &[Loc], q: &[f64], c: usize, moment: Option<usize>) -> Vec<f64> {
        // Spread, in point order.
        let mut g = vec![0.0; self.nodes() * c];
        let mut nodes = [(0, 0.0); P * P * P];
        for (i, l) in loc.iter().enumerate() {
            let qi = &q[i * c..(i + 1) * c];
            let k = self.nodes_of(l, &mut nodes);
            for &(node, wt) in &nodes[..k] {
                g[node * c..(node + 1) * c].iter_mut().zip(qi).for_each(|(x, &v)| *x += wt * v);
            }
        }
        // Convolve, one axis at a time.
        for a in 0..self.d {
            let m = (CUT2.sqrt() / self.h).ceil() as usize;
            let stencil: Vec<f64> = (0..=2 * m)
                .map(|k| {
                    let r = (k as f64 - m as f64) * self.h;
                    if moment == Some(a) { r * (-r * r).exp() } else { (-r * r).exp() }
                })
                .collect();
            g = self.convolve(&g, c, a, &stencil);
        }
        // Interpolate back.
        let mut out = vec![0.0; loc.len() * c];
        out.par_chunks_mut(CHUNK * c).zip(loc.par_chunks(CHUNK)).for_each(|(out, loc)| {
            let mut nodes = [(0, 0.0); P * P * P];
            for (o, l) in out.chunks_mut(c).zip(loc) {
                let k = self.nodes_of(l, &mut nodes);
                for &(node, wt) in &nodes[..k] {
                    o.iter_mut().zip(&g[node * c..(node + 1) * c]).for_each(|(x, &v)| *x += wt * v);
                }
            }
        });
        out
    }

    /// Convolves every line of the grid along axis `a` with a centred stencil
    /// (`out[i] = sum_k stencil[k] in[i + m - k]`).
    fn convolve(&self, g: &[f64], c: usize, a: usize, stencil: &[f64]) -> Vec<f64> {
        let len = self.size[a];
        let stride: usize = self.size[..a].iter().product();
        let m = stencil.len() / 2;
        let lines = self.nodes() / len;
        let mut out = vec![0.0; g.len()];
        // Line `j`: its first node, with `stride` between nodes.
        let first = |j: usize| (j / stride) * stride * len + j % stride;
        let parts: Vec<Vec<f64>> = (0..lines)
            .into_par_iter()
            .with_min_len(16)
            .map(|j| {
                let f = first(j);
                let mut line = vec![0.0; len * c];
                for i in 0..len {
                    let o = &mut line[i * c..(i + 1) * c];
                    let lo = i.saturating_sub(m);
                    let hi = (i + m).min(len - 1);
                    for src in lo..=hi {
                        let s = stencil[i + m - src];
                        let x = &g[(f + src * stride) * c..(f + src * stride + 1) * c];
                        o.iter_mut().zip(x).for_each(|(y, &v)| *y += s * v);
                    }
                }
                line
            })
            .collect();
        for (j, line) in parts.iter().enumerate() {
            let f = first(j);
            for i in 0..len {
                out[(f + i * stride) * c..(f + i * stride + 1) * c].copy_from_slice(&line[i * c..(i + 1) * c]);
            }
        }
        out
    }
}
