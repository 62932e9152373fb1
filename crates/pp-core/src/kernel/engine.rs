//! The block engine shared by the three kernels: the sums over a schedule of block pairs, each
//! unordered pair of points visited once, eight at a time.
//!
//! The points are copied into coordinate arrays padded to a multiple of [`B`] with far-away
//! sentinels (their kernel weight is exactly 0), so the inner loops have no tail. The loops are
//! written once over eight-lane vectors ([`Simd`]); [`isa`](super::isa) compiles them for
//! AVX-512, AVX2 and plain scalar code and runs the best the CPU has. The exact kernel visits
//! every block pair, the truncated kernel the ones its k-d tree keeps, the fast kernel those
//! minus the pairs inside its grid clusters, whose sums it adds through [`Extra`].
//!
//! # Three passes
//! 0. each row's log-sum-exp shift (docs/algorithm.md): 0 when its own block holds a
//!    point within [`NEAR`] (then its largest weight `exp(-d)` is still a normal number), else
//!    its smallest squared distance over all points (outliers, or `A` scaled far up);
//! 1. each row's `Z_i` and `mu_i`;
//! 2. each row's gradient terms.
//!
//! # Each pair once
//! The pair terms are symmetric (`|z_k - z_l|`, `|w_k - w_l|`) or antisymmetric (`z_k - z_l`), so
//! a pair `{k, l}` serves both rows with one `exp` if both rows' weights can be written in one
//! frame. Row `k`'s weights are `exp(shift_k - d_kl)`; for a block of rows `R` against a block of
//! columns `C` with `s = min shift` over both, `exp(shift_k - d_kl) = exp(shift_k - s) exp(s - d_kl)`
//! and the second factor is shared. It is at most 1, and it cannot underflow while it matters as
//! long as the shifts in `R` and `C` lie within [`SPREAD`] of each other; block pairs with a wider
//! spread (outliers far from everything) fall back to one `exp` per row side, in each row's own
//! frame. Both ways agree to rounding (tested against the plain [`reference`](super::reference)).
//!
//! # Which pairs
//! [`Visit::All`] is every block pair (the exact kernel); [`Visit::Some`] lists them (the
//! truncated kernel, which orders the points into spatially compact blocks first and keeps the
//! block pairs that can hold a row's kept neighbours). Either way the same code runs.
//!
//! # Determinism
//! The block pairs `(r, c)`, `c >= r`, are dealt to at most [`MAX_GROUPS`] contiguous ranges
//! of row blocks with about equal work, chosen from the schedule alone. A range adds its
//! row-side sums in column-block order and its column-side sums into a buffer of its own; the
//! buffers are added in range order at the end. Nothing depends on which thread ran which range,
//! so the result is the same for any number of threads; every instruction-set path uses the same
//! operations (fused multiply-adds everywhere), so the bits agree across them too.
use super::isa::{self, Isa};
use super::simd::{Simd, W, at, at_mut};
use super::{Projected, Sums};
use rayon::prelude::*;

/// The largest projected dimension the block engine is compiled for (the exact and truncated
/// kernels fall back to the scalar [`reference`](super::reference) above it).
pub(super) const MAX_BLOCK_D: usize = 8;

/// Points per block: the unit of the pair schedule and of the shared frames.
pub(super) const B: usize = 64;
/// Widest spread of shifts (squared distances) for which a block pair shares one `exp`:
/// `exp(s - d)` must not underflow for any pair that matters (`d - shift_k < 40`), and
/// `exp(-(512 + 40))` is far above the smallest normal double.
const SPREAD: f64 = 512.0;
/// A row with a point this close (squared distance) in its own block takes shift 0.
pub(super) const NEAR: f64 = 500.0;
/// At most this many groups (see the module docs); more only add buffers.
const MAX_GROUPS: usize = 16;
/// Sentinel coordinate for padding: its squared distance to any real point (about 1e300 per
/// coordinate) makes every kernel weight 0 while staying finite.
const FAR: f64 = 1e150;
const INF: f64 = f64::INFINITY;

/// The points of one partition in coordinate arrays padded to whole blocks of [`B`] with
/// far-away sentinels (weight exactly 0), so that the inner loops have no tail.
pub(super) struct Padded<const D: usize> {
    n: usize,
    len: usize,
    nb: usize,
    z: [Vec<f64>; D],
    w: [Vec<f64>; D],
    /// Each point's reward (padding 0), empty without a reward term.
    r: Vec<f64>,
}

impl<const D: usize> Padded<D> {
    fn new(p: &Projected) -> Self {
        let n = p.n;
        let nb = n.div_ceil(B);
        let len = nb * B;
        let pad = |src: &[f64], fill: f64| {
            let mut v = src.to_vec();
            v.resize(len, fill);
            v
        };
        Self {
            n,
            len,
            nb,
            z: std::array::from_fn(|c| pad(p.zc(c), FAR)),
            w: std::array::from_fn(|c| pad(p.wc(c), 0.0)),
            r: p.reward.as_ref().map_or_else(Vec::new, |rw| pad(&rw.r, 0.0)),
        }
    }
    /// The real rows of block `r`.
    fn rows(&self, r: usize) -> std::ops::Range<usize> {
        r * B..((r + 1) * B).min(self.n)
    }
    #[inline(always)]
    fn zk(&self, k: usize) -> [f64; D] {
        std::array::from_fn(|c| self.z[c][k])
    }
    #[inline(always)]
    fn wk(&self, k: usize) -> [f64; D] {
        std::array::from_fn(|c| self.w[c][k])
    }
}

#[inline(always)]
fn min2(a: f64, b: f64) -> f64 {
    if b < a { b } else { a }
}

/// How a block pair is evaluated.
#[derive(Clone, Copy)]
enum Pair {
    /// One `exp` per row side and one per column side, each in its own frame.
    Apart,
    /// One shared `exp(s - d)`; `fr = exp(lo_r - s)`, `fc = exp(lo_c - s)` carry the blocks'
    /// smallest shifts to `s`.
    Shared { s: f64, fr: f64, fc: f64 },
}

/// The smallest and largest shift over each block's real points.
pub(super) struct Spread {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Spread {
    fn new(shift: &[f64], nb: usize, n: usize) -> Self {
        let blocks = (0..nb).map(|r| &shift[r * B..((r + 1) * B).min(n)]);
        let lo = blocks.clone().map(|b| b.iter().copied().fold(INF, min2)).collect();
        let hi = blocks.map(|b| b.iter().copied().fold(f64::NEG_INFINITY, f64::max)).collect();
        Self { lo, hi }
    }
    /// Whether block `r`'s own shifts are close enough to share a frame.
    fn tight(&self, r: usize) -> bool {
        self.hi[r] - self.lo[r] <= SPREAD
    }
    /// How the block pair `(r, c)`, `r < c`, is evaluated.
    fn pair(&self, r: usize, c: usize) -> Pair {
        let s = min2(self.lo[r], self.lo[c]);
        if self.hi[r].max(self.hi[c]) - s <= SPREAD {
            Pair::Shared { s, fr: (self.lo[r] - s).exp(), fc: (self.lo[c] - s).exp() }
        } else {
            Pair::Apart
        }
    }
    /// `exp(v_i - lo(block of i))` where the block is tight (0 elsewhere, never used there).
    fn factors(&self, v: &[f64], n: usize, len: usize) -> Vec<f64> {
        let mut f = vec![0.0; len];
        for (i, fi) in f.iter_mut().enumerate().take(n) {
            let r = i / B;
            if self.tight(r) {
                *fi = (v[i] - self.lo[r]).exp();
            }
        }
        f
    }
}

/// Which block pairs the sums visit: block `r` always meets itself, and the later blocks
/// [`later`](Visit::later) lists.
pub(super) enum Visit {
    /// Every block pair (the exact kernel).
    All,
    /// Only these (the truncated kernel): `later[r]` holds the blocks `c > r` that block `r`
    /// meets, ascending; `near[r]` every block it meets in either direction, itself included,
    /// ascending; `own[r]` whether block `r` meets itself (the fast kernel sums some blocks'
    /// own pairs on its grid instead).
    Some { later: Vec<Vec<u32>>, near: Vec<Vec<u32>>, own: Vec<bool> },
}

impl Visit {
    fn own(&self, r: usize) -> bool {
        match self {
            Visit::All => true,
            Visit::Some { own, .. } => own[r],
        }
    }
    fn later(&self, r: usize, nb: usize) -> Vec<usize> {
        match self {
            Visit::All => (r + 1..nb).collect(),
            Visit::Some { later, .. } => later[r].iter().map(|&c| c as usize).collect(),
        }
    }
    /// The columns a far row of block `r` searches for its nearest point.
    fn near(&self, r: usize, len: usize) -> Vec<std::ops::Range<usize>> {
        match self {
            Visit::All => std::iter::once(0..len).collect(),
            Visit::Some { near, .. } => near[r].iter().map(|&c| c as usize * B..(c as usize + 1) * B).collect(),
        }
    }
}

/// A contiguous range of row blocks evaluated by one task, and the column blocks it writes.
pub(super) struct Group {
    rows: std::ops::Range<usize>,
    /// `slot[c]`: where column block `c` lives in the group's column buffer (`u32::MAX`: never).
    slot: Vec<u32>,
    /// The column blocks it writes, ascending.
    touched: Vec<u32>,
}

/// Deals the row blocks to at most [`MAX_GROUPS`] contiguous ranges of about equal work, chosen
/// from the schedule alone (so never from the number of threads); `d` is the projected
/// dimension.
fn plan(visit: &Visit, nb: usize, d: usize) -> Vec<Group> {
    let work: Vec<usize> = (0..nb)
        .map(|r| {
            1 + match visit {
                Visit::All => nb - 1 - r,
                Visit::Some { later, .. } => later[r].len(),
            }
        })
        .collect();
    let total: usize = work.iter().sum();
    // Every pair: each range's column buffer spans about all the points (2 d values each,
    // counted as at least 8); keep them to about 256 MiB in all.
    let by_memory = match visit {
        Visit::All => ((1usize << 25) / (2 * d.max(4) * nb * B)).max(1),
        Visit::Some { .. } => MAX_GROUPS,
    };
    let g = nb.clamp(1, MAX_GROUPS).min(by_memory);
    let mut groups = Vec::with_capacity(g);
    let (mut start, mut acc) = (0, 0);
    for (r, w) in work.iter().enumerate() {
        acc += w;
        if acc * g >= (groups.len() + 1) * total || r + 1 == nb {
            groups.push(start..r + 1);
            start = r + 1;
        }
    }
    groups
        .into_iter()
        .map(|rows| {
            let mut touched: Vec<u32> = rows.clone().flat_map(|r| visit.later(r, nb)).map(|c| c as u32).collect();
            touched.sort_unstable();
            touched.dedup();
            let mut slot = vec![u32::MAX; nb];
            for (i, &c) in touched.iter().enumerate() {
                slot[c as usize] = i as u32;
            }
            Group { rows, slot, touched }
        })
        .collect()
}

/// One group's result: `values` per row of its blocks (value-major:
/// `rows[v * nr + i]` for the `i`-th row of the range, `nr = B * blocks`) and `values` column
/// buffers over its touched blocks (`cols[v * nt + slot * B + lane]`, `nt = B * touched`).
pub(super) struct Part {
    rows: Vec<f64>,
    cols: Vec<f64>,
}

/// Broadcasts a point's coordinates.
#[inline(always)]
fn splat<S: Simd, const D: usize>(s: S, x: [f64; D]) -> [S::V; D] {
    // Loops, not closures, in the vector code: a closure may be compiled without the
    // caller's target features, and its intrinsics then become calls.
    let mut out = [s.splat(0.0); D];
    for c in 0..D {
        out[c] = s.splat(x[c]);
    }
    out
}

/// `|q - x_j|^2` for the eight points at `j`, and the differences `q - x_j` per coordinate.
#[inline(always)]
fn diffs<S: Simd, const D: usize>(s: S, q: &[S::V; D], x: &[Vec<f64>; D], j: usize) -> (S::V, [S::V; D]) {
    let mut t = [s.splat(0.0); D];
    for c in 0..D {
        t[c] = s.sub(q[c], s.load(at(&x[c], j)));
    }
    let mut d2 = s.splat(0.0);
    for tc in &t {
        d2 = s.fma(*tc, *tc, d2);
    }
    (d2, t)
}

/// Marks the point itself as infinitely far away if it is one of the eight at `j`.
#[inline(always)]
fn exclude_self<S: Simd>(s: S, v: S::V, k: usize, j: usize) -> S::V {
    if (j..j + W).contains(&k) { s.with_lane(v, k - j, INF) } else { v }
}

/// Pass 0 for the rows of block `r`, given each row's nearest squared distance within its own
/// block (`own`, from [`own_rows`]): each row's shift. Any shift at most [`NEAR`] below the
/// row's smallest squared distance keeps its largest weight a normal number and none above 1,
/// so a row whose own block holds a point within `NEAR` gets 0; only the others need their
/// smallest distance over every block the schedule pairs with `r`.
#[inline(always)]
pub(super) fn shift_rows<S: Simd, const D: usize>(
    s: S,
    p: &Padded<D>,
    visit: &Visit,
    own: &[f64],
    r: usize,
) -> Vec<f64> {
    let mut out = Vec::with_capacity(B);
    let mut far: Option<Vec<std::ops::Range<usize>>> = None;
    for k in p.rows(r) {
        out.push(if own[k] <= NEAR {
            0.0
        } else {
            let cols = far.get_or_insert_with(|| visit.near(r, p.len));
            let mut best = INF;
            for c in cols.iter() {
                best = min2(best, nearest(s, p, k, c.clone()));
            }
            best
        });
    }
    out
}

/// Each real row of block `r`: its smallest squared distance to another point of the block
/// (infinite for a block of one).
#[inline(always)]
pub(super) fn own_rows<S: Simd, const D: usize>(s: S, p: &Padded<D>, r: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(B);
    for k in p.rows(r) {
        out.push(nearest(s, p, k, r * B..(r + 1) * B));
    }
    out
}

/// The smallest squared distance from point `k` to the points `cols` other than itself.
#[inline(always)]
fn nearest<S: Simd, const D: usize>(s: S, p: &Padded<D>, k: usize, cols: std::ops::Range<usize>) -> f64 {
    let zk = splat(s, p.zk(k));
    let mut low = s.splat(INF);
    for j in cols.step_by(W) {
        let (d2, _) = diffs(s, &zk, &p.z, j);
        low = s.min(low, exclude_self(s, d2, k, j));
    }
    s.hmin(low)
}

/// The block pairs row block `r` evaluates beyond itself: each later column block, how its
/// pair is evaluated, and where its column sums go in the group's buffer (in lanes).
fn pairs_of(visit: &Visit, spread: &Spread, group: &Group, r: usize) -> Vec<(usize, Pair, usize)> {
    let nb = group.slot.len();
    visit.later(r, nb).into_iter().map(|c| (c, spread.pair(r, c), group.slot[c] as usize * B)).collect()
}

/// Pass 1's inputs: the points, the schedule, and each padded point's shift and its factor
/// `exp(shift_i - lo(block of i))` into its block's shared frame. `R`: the points carry
/// rewards, and the pass also sums `sum_j K_ij (r_i - r_j)^2`.
pub(super) struct StatsInputs<'a, const D: usize, const R: bool> {
    pub(super) p: &'a Padded<D>,
    pub(super) visit: &'a Visit,
    pub(super) spread: &'a Spread,
    pub(super) shift: &'a [f64],
    pub(super) fac: &'a [f64],
}

/// Pass 2's inputs: the points, the schedule, and each padded point's
/// `c_i = shift_i - ln Z_i`, `mu_i` and `rho_i = exp(c_i - lo(block of i))`. `R`: the pair
/// cost in the `z` gradient is `u_ij + gamma (r_i - r_j)^2`, and `mu_i` is its expectation
/// `mu_i + gamma nu_i`; the `w` gradient is the state term's alone.
pub(super) struct GradientInputs<'a, const D: usize, const R: bool> {
    pub(super) p: &'a Padded<D>,
    pub(super) visit: &'a Visit,
    pub(super) spread: &'a Spread,
    pub(super) cl: &'a [f64],
    pub(super) mu: &'a [f64],
    pub(super) rho: &'a [f64],
    pub(super) gamma: f64,
}

/// One row block as a pass sees it: its index `r`, whether it meets itself (`own`), and the
/// later column blocks it meets (from [`pairs_of`]).
#[derive(Clone, Copy)]
struct RowBlock<'a> {
    r: usize,
    own: bool,
    pairs: &'a [(usize, Pair, usize)],
}

/// Pass 1 for one group: each row's `Z_i` and `sum_j K_ij u_ij` in the row's own frame
/// (`K_ij = exp(shift_i - d_ij)`).
#[inline(always)]
pub(super) fn stats_group<S: Simd, const D: usize, const R: bool>(s: S, q: &StatsInputs<D, R>, group: &Group) -> Part {
    let StatsInputs { p, visit, spread, fac, .. } = *q;
    let (nr, nt) = (group.rows.len() * B, group.touched.len() * B);
    let values = 2 + usize::from(R);
    let mut rows = vec![0.0; values * nr];
    let mut cols = vec![0.0; values * nt];
    let mut tmp = Vec::new();
    for r in group.rows.clone() {
        let pairs = pairs_of(visit, spread, group, r);
        // This row block's column sums, pair by pair, before they are carried to each
        // column's own frame.
        let np = pairs.len() * B;
        tmp.clear();
        tmp.resize(values * np, 0.0);
        let block = RowBlock { r, own: visit.own(r), pairs: &pairs };
        for k in p.rows(r) {
            let (rz, rm, rv) = stats_row(s, q, block, k, &mut tmp);
            let i = k - group.rows.start * B;
            rows[i] = s.hsum(rz);
            rows[nr + i] = s.hsum(rm);
            if R {
                rows[2 * nr + i] = s.hsum(rv);
            }
        }
        for (e, &(c, pair, off)) in pairs.iter().enumerate() {
            for lane in 0..B {
                let beta = match pair {
                    Pair::Shared { fc, .. } => fac[c * B + lane] * fc,
                    Pair::Apart => 1.0,
                };
                let (t, o) = (e * B + lane, off + lane);
                for v in 0..values {
                    cols[v * nt + o] = beta.mul_add(tmp[v * np + t], cols[v * nt + o]);
                }
            }
        }
    }
    Part { rows, cols }
}

/// `(r_k - r_j)^2` for the eight points at `j` (zero without rewards).
#[inline(always)]
fn reward_cost<S: Simd, const D: usize, const R: bool>(s: S, p: &Padded<D>, rk: S::V, j: usize) -> S::V {
    if R {
        let t = s.sub(rk, s.load(at(&p.r, j)));
        s.mul(t, t)
    } else {
        s.splat(0.0)
    }
}

/// The pair cost the `z` gradient sees for the eight points at `j`: `u`, plus
/// `gamma (r_k - r_j)^2` with rewards.
#[inline(always)]
fn pair_cost<S: Simd, const D: usize, const R: bool>(
    s: S,
    p: &Padded<D>,
    rk: S::V,
    gam: S::V,
    u: S::V,
    j: usize,
) -> S::V {
    if R { s.fma(gam, reward_cost::<S, D, R>(s, p, rk, j), u) } else { u }
}

/// Pass 1 for row `k` of `block`: its own block (unless it does not meet itself), then each
/// of its pairs, whose column sums go to `tmp` (`Z`, `sum K u`, and with `R` `sum K v`, pair
/// by pair, in each block pair's frame).
#[inline(always)]
fn stats_row<S: Simd, const D: usize, const R: bool>(
    s: S,
    q: &StatsInputs<D, R>,
    block: RowBlock,
    k: usize,
    tmp: &mut [f64],
) -> (S::V, S::V, S::V) {
    let StatsInputs { p, shift, fac, .. } = *q;
    let RowBlock { r, own, pairs } = block;
    let (zk, wk, shk) = (splat(s, p.zk(k)), splat(s, p.wk(k)), s.splat(shift[k]));
    let rk = s.splat(if R { p.r[k] } else { 0.0 });
    let (mut rz, mut rm, mut rv) = (s.splat(0.0), s.splat(0.0), s.splat(0.0));
    let own = if own { r * B..(r + 1) * B } else { 0..0 };
    for j in own.step_by(W) {
        let (d2, _) = diffs(s, &zk, &p.z, j);
        let (u, _) = diffs(s, &wk, &p.w, j);
        let e = s.exp(s.sub(shk, exclude_self(s, d2, k, j)));
        rz = s.add(rz, e);
        rm = s.fma(e, u, rm);
        if R {
            rv = s.fma(e, reward_cost::<S, D, R>(s, p, rk, j), rv);
        }
    }
    let np = pairs.len() * B;
    let (tz, rest) = tmp.split_at_mut(np);
    let (tm, tv) = rest.split_at_mut(np);
    for (e, &(c, pair, _)) in pairs.iter().enumerate() {
        let shared = match pair {
            Pair::Shared { s: sh, fr, .. } => Some((s.splat(sh), s.splat(fac[k] * fr))),
            Pair::Apart => None,
        };
        for lane in (0..B).step_by(W) {
            let j = c * B + lane;
            let (d2, _) = diffs(s, &zk, &p.z, j);
            let (u, _) = diffs(s, &wk, &p.w, j);
            // The row's weight (in its own frame) and the column's (in the pair's frame when
            // shared, its own otherwise).
            let (er, ec) = match shared {
                Some((sv, alpha)) => {
                    let ex = s.exp(s.sub(sv, d2));
                    (s.mul(ex, alpha), ex)
                }
                None => (s.exp(s.sub(shk, d2)), s.exp(s.sub(s.load(at(shift, j)), d2))),
            };
            rz = s.add(rz, er);
            rm = s.fma(er, u, rm);
            let (cz, cm) = (at_mut(tz, e * B + lane), at_mut(tm, e * B + lane));
            s.store(s.add(s.load(cz), ec), cz);
            s.store(s.fma(ec, u, s.load(cm)), cm);
            if R {
                let v = reward_cost::<S, D, R>(s, p, rk, j);
                rv = s.fma(er, v, rv);
                let cv = at_mut(tv, e * B + lane);
                s.store(s.fma(ec, v, s.load(cv)), cv);
            }
        }
    }
    (rz, rm, rv)
}

/// Pass 2 for one group: each row's `gz` and `gw` (halved).
#[inline(always)]
pub(super) fn gradient_group<S: Simd, const D: usize, const R: bool>(
    s: S,
    q: &GradientInputs<D, R>,
    group: &Group,
) -> Part {
    let GradientInputs { p, visit, spread, rho, .. } = *q;
    let (nr, nt) = (group.rows.len() * B, group.touched.len() * B);
    let mut rows = vec![0.0; 2 * D * nr];
    let mut cols = vec![0.0; 2 * D * nt];
    // rho of the columns, carried to each block pair's shared frame, pair by pair.
    let mut rl = Vec::new();
    for r in group.rows.clone() {
        let pairs = pairs_of(visit, spread, group, r);
        rl.clear();
        rl.resize(pairs.len() * B, 0.0);
        for (e, &(c, pair, _)) in pairs.iter().enumerate() {
            if let Pair::Shared { fc, .. } = pair {
                for lane in 0..B {
                    rl[e * B + lane] = rho[c * B + lane] * fc;
                }
            }
        }
        let block = RowBlock { r, own: visit.own(r), pairs: &pairs };
        for k in p.rows(r) {
            let (gz, gw) = gradient_row(s, q, block, &rl, k, &mut cols);
            let i = k - group.rows.start * B;
            for c in 0..D {
                rows[c * nr + i] = s.hsum(gz[c]);
                rows[(D + c) * nr + i] = s.hsum(gw[c]);
            }
        }
    }
    Part { rows, cols }
}

/// `a = p_kl (mu_k - u) + p_lk (mu_l - u)` and `b = p_kl + p_lk`.
#[inline(always)]
fn ab<S: Simd>(s: S, pkl: S::V, plk: S::V, u: S::V, muk: S::V, mul: S::V) -> (S::V, S::V) {
    (s.fma(pkl, s.sub(muk, u), s.mul(plk, s.sub(mul, u))), s.add(pkl, plk))
}

/// Pass 2 for row `k` of `block` (its own block unless it does not meet itself), given the
/// columns' `rho` carried to each of its block pairs' shared frames (`rl`, pair by pair); the
/// column sides go to `cols` (`gz` then `gw`, `D` buffers each).
#[inline(always)]
fn gradient_row<S: Simd, const D: usize, const R: bool>(
    s: S,
    q: &GradientInputs<D, R>,
    block: RowBlock,
    rl: &[f64],
    k: usize,
    cols: &mut [f64],
) -> ([S::V; D], [S::V; D]) {
    let GradientInputs { p, cl, mu, rho, gamma, .. } = *q;
    let RowBlock { r, own, pairs } = block;
    let nt = cols.len() / (2 * D);
    let (zk, wk) = (splat(s, p.zk(k)), splat(s, p.wk(k)));
    let (rk, gam) = (s.splat(if R { p.r[k] } else { 0.0 }), s.splat(gamma));
    let (ck, muk) = (s.splat(cl[k]), s.splat(mu[k]));
    let mut gz = [s.splat(0.0); D];
    let mut gw = [s.splat(0.0); D];
    let own = if own { r * B..(r + 1) * B } else { 0..0 };
    for j in own.step_by(W) {
        let (d2, tz) = diffs(s, &zk, &p.z, j);
        let (u, tw) = diffs(s, &wk, &p.w, j);
        let d2 = exclude_self(s, d2, k, j);
        let pkl = s.exp(s.sub(ck, d2));
        let plk = s.exp(s.sub(s.load(at(cl, j)), d2));
        let (a, b) = ab(s, pkl, plk, pair_cost::<S, D, R>(s, p, rk, gam, u, j), muk, s.load(at(mu, j)));
        for c in 0..D {
            gz[c] = s.fma(a, tz[c], gz[c]);
            gw[c] = s.fma(b, tw[c], gw[c]);
        }
    }
    for (e, &(c, pair, off)) in pairs.iter().enumerate() {
        let shared = match pair {
            Pair::Shared { s: sh, fr, .. } => Some((s.splat(sh), s.splat(rho[k] * fr))),
            Pair::Apart => None,
        };
        for lane in (0..B).step_by(W) {
            let j = c * B + lane;
            let (d2, tz) = diffs(s, &zk, &p.z, j);
            let (u, tw) = diffs(s, &wk, &p.w, j);
            let (pkl, plk) = match shared {
                Some((sv, rk)) => {
                    let ex = s.exp(s.sub(sv, d2));
                    (s.mul(rk, ex), s.mul(s.load(at(rl, e * B + lane)), ex))
                }
                None => (s.exp(s.sub(ck, d2)), s.exp(s.sub(s.load(at(cl, j)), d2))),
            };
            let (a, b) = ab(s, pkl, plk, pair_cost::<S, D, R>(s, p, rk, gam, u, j), muk, s.load(at(mu, j)));
            let o = off + lane;
            for c in 0..D {
                gz[c] = s.fma(a, tz[c], gz[c]);
                gw[c] = s.fma(b, tw[c], gw[c]);
                let oz = at_mut(&mut cols[c * nt..], o);
                s.store(s.fnma(a, tz[c], s.load(oz)), oz);
                let ow = at_mut(&mut cols[(D + c) * nt..], o);
                s.store(s.fnma(b, tw[c], s.load(ow)), ow);
            }
        }
    }
    (gz, gw)
}

/// Adds the groups' parts into `values` totals per padded point: row sides first, then the
/// column buffers in group order.
fn merge(parts: &[Part], groups: &[Group], len: usize, values: usize) -> Vec<f64> {
    let mut total = vec![0.0; values * len];
    for (part, group) in parts.iter().zip(groups) {
        let (nr, r0) = (group.rows.len() * B, group.rows.start * B);
        for v in 0..values {
            total[v * len + r0..v * len + r0 + nr].copy_from_slice(&part.rows[v * nr..(v + 1) * nr]);
        }
    }
    for (part, group) in parts.iter().zip(groups) {
        let nt = group.touched.len() * B;
        for v in 0..values {
            for (i, &c) in group.touched.iter().enumerate() {
                let dst = &mut total[v * len + c as usize * B..v * len + (c as usize + 1) * B];
                for (t, &x) in dst.iter_mut().zip(&part.cols[v * nt + i * B..v * nt + (i + 1) * B]) {
                    *t += x;
                }
            }
        }
    }
    total
}

/// The sums over the block pairs `visit` lists, for points already in block order. `visit`
/// builds the schedule from each point's smallest squared distance to another point of its
/// block of [`B`] (consecutive points; infinite for a block of one), which the shifts need too.
pub(super) fn run_visit(p: &Projected, visit: impl FnOnce(&[f64]) -> Visit) -> Sums {
    run_extra(p, |own| (visit(own), None::<NoExtra>))
}

/// Sums the kernel adds to the block pairs' (the fast kernel's grid), for rows whose shift is 0.
pub(super) trait Extra {
    /// Adds to each row's `Z_i` and `sum_j K_ij u_ij` (padded length; rows in block order).
    fn stats(&mut self, zs: &mut [f64], ms: &mut [f64]);
    /// Adds to each row's halved `gz` then `gw` (value-major, `2 d` values of `len` each),
    /// given every row's `c_i = shift_i - ln Z_i` and `mu_i`.
    fn gradient(&mut self, c: &[f64], mu: &[f64], g: &mut [f64], len: usize);
    /// Ordered pairs these sums stand for.
    fn pairs(&self) -> usize {
        0
    }
    /// Points these sums cover.
    fn points(&self) -> usize {
        0
    }
}

/// No extra sums.
pub(super) struct NoExtra;
impl Extra for NoExtra {
    fn stats(&mut self, _: &mut [f64], _: &mut [f64]) {}
    fn gradient(&mut self, _: &[f64], _: &[f64], _: &mut [f64], _: usize) {}
}

/// [`run_visit`] where the schedule also gives the extra sums added after each pass.
pub(super) fn run_extra<E: Extra>(p: &Projected, schedule: impl FnOnce(&[f64]) -> (Visit, Option<E>)) -> Sums {
    match p.d {
        1 => run_with::<1, E>(p, schedule, isa::detect()),
        2 => run_with::<2, E>(p, schedule, isa::detect()),
        3 => run_with::<3, E>(p, schedule, isa::detect()),
        4 => run_with::<4, E>(p, schedule, isa::detect()),
        5..=MAX_BLOCK_D => {
            // One compiled width for d = 5..8: the missing coordinates are zeros, which add
            // exactly nothing to any distance (an FMA of 0 * 0 onto a sum leaves its bits) and
            // get zero gradients, dropped here. It costs the distances' extra lanes, not an
            // engine per width.
            let (n, d) = (p.n, p.d);
            let widen = |v: &[f64]| {
                let mut out = v.to_vec();
                out.resize(MAX_BLOCK_D * n, 0.0);
                out
            };
            let q = Projected { n, d: MAX_BLOCK_D, z: widen(&p.z), w: widen(&p.w), reward: p.reward.clone() };
            let s = run_with::<MAX_BLOCK_D, E>(&q, schedule, isa::detect());
            let narrow = |g: &[f64]| g.chunks_exact(MAX_BLOCK_D).flat_map(|row| row[..d].iter().copied()).collect();
            Sums { gz: narrow(&s.gz), gw: narrow(&s.gw), ..s }
        }
        _ => unreachable!("the block kernels handle d <= {MAX_BLOCK_D}"),
    }
}

/// [`run_extra`] for `d = D` on the back end `isa`.
pub(super) fn run_with<const D: usize, E: Extra>(
    p: &Projected,
    schedule: impl FnOnce(&[f64]) -> (Visit, Option<E>),
    isa: Isa,
) -> Sums {
    let pad = Padded::<D>::new(p);
    let (n, len, nb) = (pad.n, pad.len, pad.nb);

    // Pass 0: each row's nearest point in its own block, the schedule, the shifts. Padding
    // gets shift 0: its weights are 0 through its distance alone.
    let own: Vec<f64> = (0..nb).into_par_iter().flat_map_iter(|r| isa::own_rows(isa, &pad, r)).collect();
    let (visit, mut extra) = schedule(&own);
    let visit = &visit;
    let mut shift: Vec<f64> =
        (0..nb).into_par_iter().flat_map_iter(|r| isa::shift_rows(isa, &pad, visit, &own, r)).collect();
    shift.resize(len, 0.0);
    let spread = Spread::new(&shift, nb, n);
    let plan = plan(visit, nb, D);

    let fac = spread.factors(&shift, n, len);
    let (c, mu, u, v) = match &p.reward {
        None => stats_pass::<D, false, E>(&pad, visit, &spread, &plan, &shift, &fac, &mut extra, 0.0, isa),
        Some(rw) => {
            assert!(extra.is_none(), "the extra sums carry no reward channel");
            stats_pass::<D, true, E>(&pad, visit, &spread, &plan, &shift, &fac, &mut extra, rw.gamma, isa)
        }
    };
    let rho = spread.factors(&c, n, len);

    let gamma = p.reward.as_ref().map_or(0.0, |rw| rw.gamma);
    let parts: Vec<Part> = if p.reward.is_some() {
        let inputs = GradientInputs::<D, true> { p: &pad, visit, spread: &spread, cl: &c, mu: &mu, rho: &rho, gamma };
        plan.par_iter().map(|g| isa::gradient_group(isa, &inputs, g)).collect()
    } else {
        let inputs = GradientInputs::<D, false> { p: &pad, visit, spread: &spread, cl: &c, mu: &mu, rho: &rho, gamma };
        plan.par_iter().map(|g| isa::gradient_group(isa, &inputs, g)).collect()
    };
    let mut g = merge(&parts, &plan, len, 2 * D);
    if let Some(e) = extra.as_mut() {
        e.gradient(&c, &mu, &mut g, len);
    }
    let mut gz = vec![0.0; n * D];
    let mut gw = vec![0.0; n * D];
    for i in 0..n {
        for d in 0..D {
            gz[i * D + d] = 2.0 * g[d * len + i];
            gw[i * D + d] = 2.0 * g[(D + d) * len + i];
        }
    }
    let pairs = extra.as_ref().map_or(0, |e| e.pairs())
        + match visit {
            Visit::All => n * n.saturating_sub(1),
            Visit::Some { later, own, .. } => {
                let real = |r: usize| pad.rows(r).len();
                (0..nb)
                    .map(|r| {
                        usize::from(own[r]) * real(r) * (real(r) - 1)
                            + 2 * later[r].iter().map(|&c| real(r) * real(c as usize)).sum::<usize>()
                    })
                    .sum()
            }
        };
    let grid_points = extra.as_ref().map_or(0, |e| e.points());
    Sums { u, v, gz, gw, pairs, grid_points }
}

/// Pass 1 and what follows from it: each padded row's `c_i = shift_i - ln Z_i`
/// and the `mu_i` pass 2 uses (`mu_i + gamma nu_i` with rewards), `U = sum_i mu_i` and
/// `V = sum_i nu_i` (0 without rewards).
#[allow(clippy::too_many_arguments)]
fn stats_pass<const D: usize, const R: bool, E: Extra>(
    pad: &Padded<D>,
    visit: &Visit,
    spread: &Spread,
    plan: &[Group],
    shift: &[f64],
    fac: &[f64],
    extra: &mut Option<E>,
    gamma: f64,
    isa: Isa,
) -> (Vec<f64>, Vec<f64>, f64, f64) {
    let (n, len) = (pad.n, pad.len);
    let inputs = StatsInputs::<D, R> { p: pad, visit, spread, shift, fac };
    let parts: Vec<Part> = plan.par_iter().map(|g| isa::stats_group(isa, &inputs, g)).collect();
    let mut stats = merge(&parts, plan, len, 2 + usize::from(R));
    let (zs, rest) = stats.split_at_mut(len);
    let (ms, vs) = rest.split_at_mut(len);
    if let Some(e) = extra.as_mut() {
        e.stats(zs, ms);
    }
    // Padding gets c = -inf (weight 0 from its side), mu = 0 and rho = 0.
    let mut c = vec![f64::NEG_INFINITY; len];
    let mut mu = vec![0.0; len];
    for i in 0..n {
        c[i] = shift[i] - zs[i].ln();
        mu[i] = ms[i] / zs[i];
    }
    let u = mu[..n].iter().sum();
    let mut v = 0.0;
    if R {
        // nu_i = sum_j p_ij (r_i - r_j)^2; pass 2 sees the combined expectation.
        for i in 0..n {
            let nu = vs[i] / zs[i];
            v += nu;
            mu[i] = gamma.mul_add(nu, mu[i]);
        }
    }
    (c, mu, u, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::simd::Scalar;

    #[test]
    fn every_instruction_set_gives_the_same_bits_at_d_8() {
        let p = crate::kernel::tests::rewarded(clustered(157, 8), 3.0);
        let generic = run_with::<8, NoExtra>(&p, |_| (Visit::All, None), Isa::Generic);
        assert_eq!(run_with::<8, NoExtra>(&p, |_| (Visit::All, None), isa::detect()), generic);
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(t) = crate::kernel::simd::Avx512::detect() {
                assert_eq!(run_with::<8, NoExtra>(&p, |_| (Visit::All, None), Isa::Avx512(t)), generic);
            }
            if let Some(t) = crate::kernel::simd::Avx2::detect() {
                assert_eq!(run_with::<8, NoExtra>(&p, |_| (Visit::All, None), Isa::Avx2(t)), generic);
            }
        }
    }

    #[test]
    fn widths_five_to_seven_are_the_eight_wide_engine_on_zero_padded_coordinates() {
        // The padded run's bits equal a run compiled for that width.
        let p = crate::kernel::tests::rewarded(clustered(200, 6), 2.0);
        let dedicated = run_with::<6, NoExtra>(&p, |_| (Visit::All, None), isa::detect());
        assert_eq!(run_visit(&p, |_| Visit::All), dedicated);
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let p = clustered(157, 2);
        let generic = run_with::<2, NoExtra>(&p, |_| (Visit::All, None), Isa::Generic);
        assert_eq!(run_with::<2, NoExtra>(&p, |_| (Visit::All, None), isa::detect()), generic);
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(t) = crate::kernel::simd::Avx512::detect() {
                assert_eq!(run_with::<2, NoExtra>(&p, |_| (Visit::All, None), Isa::Avx512(t)), generic);
            }
            if let Some(t) = crate::kernel::simd::Avx2::detect() {
                assert_eq!(run_with::<2, NoExtra>(&p, |_| (Visit::All, None), Isa::Avx2(t)), generic);
            }
        }
        // The reward path too.
        let p = crate::kernel::tests::rewarded(p, 3.0);
        let generic = run_with::<2, NoExtra>(&p, |_| (Visit::All, None), Isa::Generic);
        assert_eq!(run_with::<2, NoExtra>(&p, |_| (Visit::All, None), isa::detect()), generic);
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(t) = crate::kernel::simd::Avx512::detect() {
                assert_eq!(run_with::<2, NoExtra>(&p, |_| (Visit::All, None), Isa::Avx512(t)), generic);
            }
            if let Some(t) = crate::kernel::simd::Avx2::detect() {
                assert_eq!(run_with::<2, NoExtra>(&p, |_| (Visit::All, None), Isa::Avx2(t)), generic);
            }
        }
    }

    /// Points in three groups: a dense cloud (shared frames), a cluster far away and isolated
    /// outliers (wide spreads, so their block pairs take one `exp` per side).
    fn clustered(n: usize, d: usize) -> Projected {
        let mut p = crate::kernel::tests::random_projected(n, d, 2.0, 5);
        for i in 0..n {
            let off = match i % 9 {
                0 | 4 => 40.0,
                7 if i >= n - n / 5 => 15.0 * i as f64,
                _ => 0.0,
            };
            p.z[i] += off;
        }
        p
    }

    #[test]
    fn shared_and_separate_frames_match_the_reference() {
        for (n, d) in [(300, 2), (129, 1), (200, 3), (150, 4), (200, 6), (140, 8)] {
            let p = clustered(n, d);
            assert!(n > B);
            let (a, b) = (crate::kernel::exact(&p), crate::kernel::reference(&p));
            assert!((a.u - b.u).abs() <= 1e-12 * b.u.abs(), "n={n} d={d}: {} vs {}", a.u, b.u);
            let pr = crate::kernel::tests::rewarded(p.clone(), 5.0);
            let (ar, br) = (crate::kernel::exact(&pr), crate::kernel::reference(&pr));
            assert!((ar.v - br.v).abs() <= 1e-12 * br.v.abs(), "n={n} d={d}: {} vs {}", ar.v, br.v);
            let gmax = br.gz.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (x, y) in ar.gz.iter().zip(&br.gz) {
                assert!((x - y).abs() <= 1e-11 * gmax, "rewards, n={n} d={d}: {x} vs {y}");
            }
            let gmax = b.gz.iter().chain(&b.gw).fold(0.0f64, |m, v| m.max(v.abs()));
            for (x, y) in a.gz.iter().zip(&b.gz).chain(a.gw.iter().zip(&b.gw)) {
                assert!((x - y).abs() <= 1e-11 * gmax, "n={n} d={d}: {x} vs {y}");
            }
        }
        // Both kinds of block pair occur in the d = 2 case.
        let p = clustered(300, 2);
        let pad = Padded::<2>::new(&p);
        let own: Vec<f64> = (0..pad.nb).flat_map(|r| own_rows(Scalar, &pad, r)).collect();
        let mut shift: Vec<f64> = (0..pad.nb).flat_map(|r| shift_rows(Scalar, &pad, &Visit::All, &own, r)).collect();
        shift.resize(pad.len, 0.0);
        let spread = Spread::new(&shift, pad.nb, pad.n);
        let kinds: Vec<bool> = (0..pad.nb)
            .flat_map(|r| (r + 1..pad.nb).map(move |c| (r, c)))
            .map(|(r, c)| matches!(spread.pair(r, c), Pair::Shared { .. }))
            .collect();
        assert!(kinds.contains(&true) && kinds.contains(&false), "{kinds:?}");
    }

    #[test]
    fn plans_cover_every_row_block_once_with_equal_work() {
        for nb in [1, 2, 3, 7, 23, 100, 1000] {
            let groups = plan(&Visit::All, nb, 4);
            assert!(groups.len() <= MAX_GROUPS);
            let rows: Vec<usize> = groups.iter().flat_map(|g| g.rows.clone()).collect();
            assert_eq!(rows, (0..nb).collect::<Vec<_>>());
            let work: Vec<usize> = groups.iter().map(|g| g.rows.clone().map(|r| nb - r).sum()).collect();
            let (lo, hi) = (work.iter().min().unwrap(), work.iter().max().unwrap());
            assert!(hi - lo <= 2 * nb, "nb={nb}: {work:?}");
            for g in &groups {
                assert!(g.touched.windows(2).all(|t| t[0] < t[1]));
                assert!(g.rows.clone().all(|r| (r + 1..nb).all(|c| g.slot[c] != u32::MAX)));
            }
        }
    }
}
