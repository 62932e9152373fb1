//! The fast kernel for `d <= 3`: the Gaussian sums interpolated through a regular grid, in time
//! linear in the number of points (plus the grid's size).
//!
//! Every sum the objective needs is a Gauss transform `sum_l K(z_k - z_l) q_l` or its first
//! moment `sum_l K(z_k - z_l) (z_k - z_l) q_l`, for per-point weights `q_l` built from `w_l`,
//! `1 / Z_l` and `mu_l / Z_l` (DESIGN §1.2 expanded in `w`; the `z_k - z_l` factors stay inside the
//! kernel, so nothing cancels in `z`). Each is evaluated as FIt-SNE evaluates its sums:
//!
//! 1. spread each weight onto a regular grid (spacing `h`) with Lagrange interpolation of order
//!    `P` in every coordinate;
//! 2. convolve the grid with the kernel, which for `exp(-|r|^2)` and `r exp(-|r|^2)` is
//!    separable: one 1-D stencil per axis, cut where the Gaussian falls below `exp(-40)`;
//! 3. interpolate the result back at every point with the same weights.
//!
//! The interpolation error is absolute (a fraction of the kernel's peak), so it is small only
//! relative to rows whose sums are large. Only the *dense* points go on the grid: those with
//! enough others within squared distance `2.25 d` that `Z_k >= 0.1` is guaranteed. Every other
//! point is *sparse*: its neighbours (all points within `s_k + ln(n / tol)` of it, `s_k` its
//! nearest squared distance, kept symmetric between sparse points) are found through a
//! hash of cells, and each pair with a sparse point is summed exactly, in both rows.
//!
//! The grid spacing follows the tolerance (`h = 0.19 (tol / 1e-4)^(1/6)`, calibrated so that
//! the relative error of the gradient is about `tol` on data whose next states are
//! independent of the states), and shrinks further where the expansion of `|w_k - w_l|^2`
//! cancels (next states far from their mean compared with their neighbours'). The fast
//! kernel declines, and the caller uses another, when `d > 3`, when more than a quarter of the
//! points are sparse, when the grid would be mostly empty (more than [`NODES_PER_POINT`] nodes per dense point, or more than
//! [`MAX_NODES`]), or when sparse rows dominate (more than [`SPARSE_PER_POINT`] exactly summed
//! pairs per point, or [`SPARSE_PAIRS`] in all): the truncated kernel is faster there.
//!
//! The result does not depend on the number of threads: spreading runs in one fixed order,
//! the convolution and the interpolation write disjoint outputs, and the sparse points' shares
//! are added in a fixed order.
use super::{Projected, Sums};
use rayon::prelude::*;
use std::collections::HashMap;

/// Interpolation order: Lagrange polynomials through `P` grid nodes per coordinate.
const P: usize = 6;
/// The kernel's stencils end where `exp(-r^2) < exp(-CUT2)`.
const CUT2: f64 = 40.0;
/// Dense rows have `Z_k` at least this (by construction; the kernel checks it).
const Z_FLOOR: f64 = 0.1;
/// Largest grid the fast kernel builds.
pub const MAX_NODES: usize = 1 << 22;
/// Most neighbour pairs the exact treatment of sparse rows may sum before the fast kernel
/// declines.
pub const SPARSE_PAIRS: usize = 400_000_000;
/// The fast kernel declines a grid with more nodes than this per dense point (mostly empty: the
/// truncated kernel is faster there).
pub const NODES_PER_POINT: usize = 16;
/// ... and more exactly summed neighbour pairs than this per point (mostly sparse rows).
pub const SPARSE_PER_POINT: usize = 200;
/// Points per chunk of the parallel interpolation.
const CHUNK: usize = 1024;

/// The grid spacing for a tolerance: the interpolation error of order `P` falls as `h^P`.
fn spacing(tol: f64) -> f64 {
    (0.19 * (tol / 1e-4).powf(1.0 / P as f64)).clamp(0.02, 0.6)
}

/// Side of the cells that decide which points are dense.
const FINE: f64 = 0.5;
/// Side of the cells that find a sparse point's neighbours.
const COARSE: f64 = 2.0;

/// Rings of cells a neighbour search walks before it looks at every point instead.
const MAX_RINGS: i64 = 24;

/// A cell's integer coordinates (unused axes 0).
type Cell = [i64; 3];

fn cell(p: &Projected, i: usize, side: f64) -> Cell {
    let mut c = [0; 3];
    for (a, v) in c.iter_mut().enumerate().take(p.d) {
        *v = (p.zc(a)[i] / side).floor() as i64;
    }
    c
}

/// The offsets of a cube of cells `[-r, r]^d` (unused axes 0), in a fixed order.
fn cube(d: usize, r: i64) -> Vec<Cell> {
    let span = |a: usize| if a < d { -r..=r } else { 0..=0 };
    let mut out = Vec::new();
    for x in span(0) {
        for y in span(1) {
            for z in span(2) {
                out.push([x, y, z]);
            }
        }
    }
    out
}

fn add(a: Cell, b: Cell) -> Cell {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Which points are dense: those with at least `0.1 e^(2.25 d)` others in the `3^d` cells of
/// side [`FINE`] around their own, which guarantees `Z_i >= 0.1` (every such point lies within
/// squared distance `2.25 d` of it).
fn dense_points(p: &Projected) -> Vec<bool> {
    let need = (0.1 * (2.25 * p.d as f64).exp()).ceil() as usize + 1;
    let mut count: HashMap<Cell, usize> = HashMap::new();
    let cells: Vec<Cell> = (0..p.n).map(|i| cell(p, i, FINE)).collect();
    cells.iter().for_each(|c| *count.entry(*c).or_default() += 1);
    let around = cube(p.d, 1);
    cells
        .par_iter()
        .map(|&c| around.iter().map(|&o| count.get(&add(c, o)).copied().unwrap_or(0)).sum::<usize>() >= need)
        .collect()
}

/// Every point within squared distance `s + reach` of point `i` (`s` its nearest squared
/// distance), with that distance, in index order; found through cells of side [`COARSE`].
fn neighbours(p: &Projected, i: usize, reach: f64, cells: &HashMap<Cell, Vec<u32>>) -> Vec<(u32, f64)> {
    let home = cell(p, i, COARSE);
    let mut near = f64::INFINITY;
    let mut found = Vec::new();
    for r in 0i64.. {
        // Points in ring r are at least (r - 1) COARSE away.
        let gap = ((r - 1).max(0) as f64) * COARSE;
        if gap * gap > near + reach {
            break;
        }
        if r > MAX_RINGS {
            // Far from everything: look at every point.
            found = (0..p.n).filter(|&j| j != i).map(|j| (j as u32, p.z_dist(i, j))).collect();
            near = found.iter().map(|&(_, dz)| dz).fold(f64::INFINITY, f64::min);
            break;
        }
        for o in cube(p.d, r).into_iter().filter(|o| o.iter().any(|v| v.abs() == r)) {
            for &j in cells.get(&add(home, o)).map_or(&[][..], |v| v.as_slice()) {
                if j as usize != i {
                    let dz = p.z_dist(i, j as usize);
                    near = near.min(dz);
                    found.push((j, dz));
                }
            }
        }
    }
    found.retain(|&(_, dz)| dz <= near + reach);
    found.sort_unstable_by_key(|&(j, _)| j);
    found
}

/// Nodes of the grid the fast kernel would build for `p` at tolerance `tol` (over the dense
/// points), or `None` when it cannot run (`d > 3`, no dense point, a non-finite coordinate).
pub fn grid_nodes(p: &Projected, tol: f64) -> Option<usize> {
    if p.d > 3 || p.n < 2 {
        return None;
    }
    let dense = dense_points(p);
    let idx: Vec<usize> = (0..p.n).filter(|&i| dense[i]).collect();
    Grid::new(p, &idx, tol).map(|g| g.nodes())
}

/// The fast kernel at tolerance `tol` (a positive fraction, e.g. `1e-4`); `None` when it
/// declines (see the module docs).
pub fn fast(p: &Projected, tol: f64) -> Option<Sums> {
    let (n, d) = (p.n, p.d);
    if d > 3 || n < 2 || (0..d).any(|c| p.zc(c).iter().any(|v| !v.is_finite())) {
        return None;
    }
    let is_dense = dense_points(p);
    let dense: Vec<usize> = (0..n).filter(|&i| is_dense[i]).collect();
    let sparse: Vec<usize> = (0..n).filter(|&i| !is_dense[i]).collect();
    // Cheap checks first: mostly sparse points, or a mostly empty grid.
    if sparse.len() > n / 4
        || Grid::new(p, &dense, tol).is_none_or(|g| g.nodes() > MAX_NODES.min(NODES_PER_POINT * dense.len()))
    {
        return None;
    }
    // Next states centred on their mean: the sums of |w|^2 cancel less.
    let mean: Vec<f64> = (0..d).map(|c| p.wc(c).iter().sum::<f64>() / n as f64).collect();
    let w = |i: usize, c: usize| p.wc(c)[i] - mean[c];
    let w2 = |i: usize| (0..d).map(|c| w(i, c) * w(i, c)).sum::<f64>();

    // The sparse points' neighbours, exactly.
    let mut cells: HashMap<Cell, Vec<u32>> = HashMap::new();
    (0..n).for_each(|i| cells.entry(cell(p, i, COARSE)).or_default().push(i as u32));
    // Farther points carry less than `tol / n` of a row's mass each (at most `tol` together).
    let reach = (n as f64 / tol).ln();
    let mut lists: Vec<Vec<(u32, f64)>> = sparse.par_iter().map(|&i| neighbours(p, i, reach, &cells)).collect();
    drop(cells);
    // A pair of sparse points is kept when either's search found it: the farther one's
    // probabilities `p_ji` may be large where the nearer one's are not.
    let mut slot = vec![usize::MAX; n];
    sparse.iter().enumerate().for_each(|(r, &i)| slot[i] = r);
    let mut extra: Vec<Vec<(u32, f64)>> = vec![Vec::new(); sparse.len()];
    for (r, list) in lists.iter().enumerate() {
        for &(j, dz) in list {
            let sj = slot[j as usize];
            if sj != usize::MAX && lists[sj].binary_search_by_key(&(sparse[r] as u32), |&(k, _)| k).is_err() {
                extra[sj].push((sparse[r] as u32, dz));
            }
        }
    }
    for (list, more) in lists.iter_mut().zip(extra) {
        if !more.is_empty() {
            list.extend(more);
            list.sort_unstable_by_key(|&(j, _)| j);
        }
    }
    let pairs: usize = lists.iter().map(Vec::len).sum();
    if pairs > SPARSE_PAIRS.min(SPARSE_PER_POINT * n) {
        return None;
    }

    // Pass 1. Dense rows: the grid over the dense points (the point itself included, K(0) = 1),
    // plus the sparse points' terms exactly. Sparse rows: exactly.
    let c1 = d + 2;
    let mut q = vec![0.0; dense.len() * c1];
    for (row, &i) in q.chunks_mut(c1).zip(&dense) {
        row[0] = 1.0;
        for c in 0..d {
            row[1 + c] = w(i, c);
        }
        row[d + 1] = w2(i);
    }
    let pass1 = |tol: f64| -> Option<(Grid, Vec<Loc>, Vec<f64>)> {
        let grid = Grid::new(p, &dense, tol).filter(|g| g.nodes() <= MAX_NODES.min(NODES_PER_POINT * dense.len()))?;
        let loc: Vec<Loc> = dense.iter().map(|&i| grid.locate(p, i)).collect();
        let s1 = grid.transform(&loc, &q, c1, None);
        Some((grid, loc, s1))
    };
    // sum K u = |w_k|^2 sum K - 2 w_k . sum K w + sum K |w|^2 cancels where the next states are
    // far from their mean compared with their neighbours': the interpolation error grows by
    // the ratio of the terms to the result, so the spacing is set for `tol` divided by it.
    let (mut grid, mut loc, mut s1) = pass1(tol)?;
    let ratio = {
        let (mut terms, mut result) = (0.0, 0.0);
        for (r, &k) in dense.iter().enumerate() {
            let g = &s1[r * c1..(r + 1) * c1];
            terms += w2(k) * g[0] + g[d + 1];
            result += w2(k) * g[0] - 2.0 * (0..d).map(|c| w(k, c) * g[1 + c]).sum::<f64>() + g[d + 1];
        }
        terms / result.max(f64::MIN_POSITIVE)
    };
    if ratio > 2.0 {
        (grid, loc, s1) = pass1(tol / ratio)?;
    }
    let mut z_sum = vec![0.0; n];
    let mut wu = vec![0.0; n];
    for (r, &k) in dense.iter().enumerate() {
        let g = &s1[r * c1..(r + 1) * c1];
        z_sum[k] = g[0] - 1.0;
        wu[k] = w2(k) * g[0] - 2.0 * (0..d).map(|c| w(k, c) * g[1 + c]).sum::<f64>() + g[d + 1];
    }
    let mut log_z = vec![0.0; n];
    let mut mu = vec![0.0; n];
    for (&i, list) in sparse.iter().zip(&lists) {
        let near = list.iter().map(|&(_, dz)| dz).fold(f64::INFINITY, f64::min);
        let (mut z, mut m) = (0.0, 0.0);
        for &(j, dz) in list {
            let (k, u) = ((near - dz).exp(), p.w_dist(i, j as usize));
            z += k;
            m += k * u;
            if is_dense[j as usize] {
                let kk = (-dz).exp();
                z_sum[j as usize] += kk;
                wu[j as usize] += kk * u;
            }
        }
        log_z[i] = z.ln() - near;
        mu[i] = m / z;
    }
    for &k in &dense {
        if z_sum[k].is_nan() || z_sum[k] < Z_FLOOR {
            return None;
        }
        log_z[k] = z_sum[k].ln();
        mu[k] = wu[k] / z_sum[k];
    }

    // Pass 2 over the dense points, both sides of every dense pair. Weights: c = 1/Z, b = mu/Z.
    // K channels: c, c w. Moment channels: 1, b, w, |w|^2, c, c w, c |w|^2.
    let (ck, cm) = (d + 1, 5 + 2 * d);
    let mut qk = vec![0.0; dense.len() * ck];
    let mut qm = vec![0.0; dense.len() * cm];
    for (r, &i) in dense.iter().enumerate() {
        let (cc, bb, ww) = (1.0 / z_sum[i], mu[i] / z_sum[i], w2(i));
        let rk = &mut qk[r * ck..(r + 1) * ck];
        rk[0] = cc;
        let rm = &mut qm[r * cm..(r + 1) * cm];
        rm[0] = 1.0;
        rm[1] = bb;
        for c in 0..d {
            rk[1 + c] = cc * w(i, c);
            rm[2 + c] = w(i, c);
            rm[4 + d + c] = cc * w(i, c);
        }
        rm[2 + d] = ww;
        rm[3 + d] = cc;
        rm[4 + 2 * d] = cc * ww;
    }
    let t = grid.transform(&loc, &qk, ck, None);
    let v: Vec<Vec<f64>> = (0..d).map(|axis| grid.transform(&loc, &qm, cm, Some(axis))).collect();
    let mut gz = vec![0.0; n * d];
    let mut gw = vec![0.0; n * d];
    for (r, &k) in dense.iter().enumerate() {
        let (ck_, ak, ww) = (1.0 / z_sum[k], mu[k] / z_sum[k], w2(k));
        // sum K and sum K w over the dense points, from pass 1.
        let sk = &s1[r * c1..(r + 1) * c1];
        let tk = &t[r * ck..(r + 1) * ck];
        for c in 0..d {
            let vk = &v[c][r * cm..(r + 1) * cm];
            let wv: f64 = (0..d).map(|e| w(k, e) * vk[2 + e]).sum();
            let cwv: f64 = (0..d).map(|e| w(k, e) * vk[4 + d + e]).sum();
            let u_part = ww * vk[0] - 2.0 * wv + vk[2 + d];
            let cu_part = ww * vk[3 + d] - 2.0 * cwv + vk[4 + 2 * d];
            gz[k * d + c] = 2.0 * (ak * vk[0] + vk[1] - ck_ * u_part - cu_part);
            // gw = 2 sum_l K (c_k + c_l) (w_k - w_l); the point itself cancels.
            gw[k * d + c] = 2.0 * (ck_ * (w(k, c) * sk[0] - sk[1 + c]) + w(k, c) * tk[0] - tk[1 + c]);
        }
    }
    // Every pair with a sparse point, exactly: the sparse row whole, and both sides of the pair
    // in a dense neighbour's row (computed in parallel, added in a fixed order).
    let pair = |k: usize, l: usize, dz: f64, out: &mut [f64]| {
        let u = p.w_dist(k, l);
        let (pkl, plk) = ((-dz - log_z[k]).exp(), (-dz - log_z[l]).exp());
        let a = pkl * (mu[k] - u) + plk * (mu[l] - u);
        for c in 0..d {
            out[c] += 2.0 * a * (p.zc(c)[k] - p.zc(c)[l]);
            out[d + c] += 2.0 * (pkl + plk) * (p.wc(c)[k] - p.wc(c)[l]);
        }
    };
    let shares: Vec<(Vec<f64>, Vec<f64>)> = sparse
        .par_iter()
        .zip(&lists)
        .map(|(&i, list)| {
            let mut own = vec![0.0; 2 * d];
            let mut theirs = Vec::new();
            for &(j, dz) in list {
                pair(i, j as usize, dz, &mut own);
                if is_dense[j as usize] {
                    let mut g = vec![0.0; 2 * d];
                    pair(j as usize, i, dz, &mut g);
                    theirs.extend(g);
                }
            }
            (own, theirs)
        })
        .collect();
    for ((&i, list), (own, theirs)) in sparse.iter().zip(&lists).zip(&shares) {
        gz[i * d..(i + 1) * d].copy_from_slice(&own[..d]);
        gw[i * d..(i + 1) * d].copy_from_slice(&own[d..]);
        let dense_nb = list.iter().filter(|&&(j, _)| is_dense[j as usize]);
        for (&(j, _), g) in dense_nb.zip(theirs.chunks(2 * d)) {
            let j = j as usize;
            for c in 0..d {
                gz[j * d + c] += g[c];
                gw[j * d + c] += g[d + c];
            }
        }
    }
    Some(Sums { u: mu.iter().sum(), gz, gw, pairs })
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
    /// The grid over the points `idx` of `p`.
    fn new(p: &Projected, idx: &[usize], tol: f64) -> Option<Self> {
        if p.d > 3 || idx.is_empty() || tol.is_nan() || tol <= 0.0 {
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

    /// `out_i = sum_l K(z_i - z_l) q_l` for `c` channels (row-major `n x c` in and out), with
    /// `K = exp(-|r|^2)`, or `K = r_axis exp(-|r|^2)` when `moment` names an axis.
    fn transform(&self, loc: &[Loc], q: &[f64], c: usize, moment: Option<usize>) -> Vec<f64> {
        let [sx, sy, _] = self.size;
        // Spread, in point order.
        let mut g = vec![0.0; self.nodes() * c];
        for (i, l) in loc.iter().enumerate() {
            let qi = &q[i * c..(i + 1) * c];
            for a2 in 0..self.span(2) {
                for a1 in 0..self.span(1) {
                    let w12 = l.weight[2][a2] * l.weight[1][a1];
                    let row = ((l.base[2] + a2) * sy + l.base[1] + a1) * sx + l.base[0];
                    for a0 in 0..self.span(0) {
                        let wt = w12 * l.weight[0][a0];
                        let node = &mut g[(row + a0) * c..(row + a0 + 1) * c];
                        node.iter_mut().zip(qi).for_each(|(x, &v)| *x += wt * v);
                    }
                }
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
            for (o, l) in out.chunks_mut(c).zip(loc) {
                for a2 in 0..self.span(2) {
                    for a1 in 0..self.span(1) {
                        let w12 = l.weight[2][a2] * l.weight[1][a1];
                        let row = ((l.base[2] + a2) * sy + l.base[1] + a1) * sx + l.base[0];
                        for a0 in 0..self.span(0) {
                            let wt = w12 * l.weight[0][a0];
                            let node = &g[(row + a0) * c..(row + a0 + 1) * c];
                            o.iter_mut().zip(node).for_each(|(x, &v)| *x += wt * v);
                        }
                    }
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
