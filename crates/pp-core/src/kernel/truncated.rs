//! The truncated kernel (docs/algorithm.md, "Truncated"): each row sums over (at least) the neighbours that carry
//! a fraction `mass` of its probability.
//!
//! For row `i` with nearest squared distance `s_i`, every point farther than
//! `R_i = s_i + ln((n - 1) / (1 - mass))` has weight `exp(-(d - s_i)) < (1 - mass) / (n - 1)`,
//! so all of them together carry less than `1 - mass` of the kept mass (which is at least 1,
//! the nearest neighbour's weight). Keeping any superset of `N_i = {j : d_ij <= R_i}` keeps the
//! bound `|mu_i - mu_i^exact| <= (1 - mass) max_j u_ij`.
//!
//! The points are ordered by a k-d split into blocks of 64 (each split at a multiple of 64
//! along the wider axis, so every block but the last is full and spatially compact). Block `r`
//! meets block `c` when their bounding boxes come within `max_{i in r} R_i` or
//! `max_{j in c} R_j` (with `R_i` computed from an upper bound of `s_i`: the nearest point in
//! `i`'s own block); the pairs are found through the k-d tree. The kept pairs are then whole,
//! symmetric block pairs, which the exact kernel's code evaluates as it evaluates every pair:
//! each unordered pair once, vectorised, in a fixed order (so the result does not depend on the
//! number of threads), with the same sets for the value and the gradient.
use super::engine::{B, Extra, MAX_BLOCK_D, NoExtra, Visit, run_extra};
use super::{Projected, Sums};

/// Points above which the k-d split runs its halves in parallel.
const PARALLEL_SPLIT: usize = 1 << 15;

/// The truncated kernel with probability mass `mass` in (0, 1]; `mass = 1` keeps every pair.
///
/// Per row, the relative change of `mu_i` is bounded by the dropped mass:
/// `|mu_i - mu_i^exact| <= (1 - mass) max_j |w_i - w_j|^2`. Projected dimensions above
/// [`MAX_BLOCK_D`] (8) keep every pair.
pub fn truncated(p: &Projected, mass: f64) -> Sums {
    if mass >= 1.0 || p.n < 2 || p.d > MAX_BLOCK_D {
        return super::exact(p);
    }
    blocked(p, mass, None, |_, _, _| (None::<NoExtra>, Vec::new()))
}

/// The truncated kernel's schedule (`mass = 1`: every block pair) over `p` in its k-d block
/// order, except the pairs of blocks within the same cluster, which `grid` sums instead.
/// `grid` sees the points in block order, the order (`perm[k]` is the caller's index of point
/// `k`) and each row's nearest squared distance within its block; it returns its sums and
/// each block's cluster (a range of blocks; empty: none; no entries: no clusters). `perm` is
/// the block order (by default [`order`]'s). For `2 <= n`, `d <= MAX_BLOCK_D`.
pub(super) fn blocked<E: Extra>(
    p: &Projected,
    mass: f64,
    perm: Option<Vec<u32>>,
    grid: impl FnOnce(&Projected, &[u32], &[f64]) -> (Option<E>, Vec<std::ops::Range<usize>>),
) -> Sums {
    let (n, d) = (p.n, p.d);
    let margin = if mass >= 1.0 { f64::INFINITY } else { ((n - 1) as f64 / (1.0 - mass)).ln() };
    let perm = perm.unwrap_or_else(|| {
        let mut perm: Vec<u32> = (0..n as u32).collect();
        order(p, &mut perm);
        perm
    });
    let q = permuted(p, &perm);
    let tree = Tree::new(&q);
    let sums = run_extra(&q, |own| {
        let reach: Vec<f64> =
            own.chunks(B).map(|c| c.iter().copied().fold(f64::NEG_INFINITY, f64::max) + margin).collect();
        let (extra, mut cluster) = grid(&q, &perm, own);
        cluster.resize(reach.len(), 0..0);
        (tree.visit(&reach, &cluster), extra)
    });
    // Back to the caller's order.
    let mut gz = vec![0.0; n * d];
    let mut gw = vec![0.0; n * d];
    for (k, &i) in perm.iter().enumerate() {
        let i = i as usize;
        gz[i * d..(i + 1) * d].copy_from_slice(&sums.gz[k * d..(k + 1) * d]);
        gw[i * d..(i + 1) * d].copy_from_slice(&sums.gw[k * d..(k + 1) * d]);
    }
    Sums { gz, gw, ..sums }
}

/// Orders `idx` (point indices) by the k-d split: the wider axis of the points' bounding box,
/// split at half the blocks (a multiple of [`B`] points), recursively down to one block.
/// Ties in a coordinate go by index, so the order is a function of the points alone.
pub(super) fn order(p: &Projected, idx: &mut [u32]) {
    if idx.len() <= B {
        return;
    }
    let (lo, hi) = bounds(p, idx);
    let axis = (0..p.d).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])).then(b.cmp(&a))).unwrap_or(0);
    let m = idx.len().div_ceil(B) / 2 * B;
    let x = p.zc(axis);
    idx.select_nth_unstable_by(m, |&a, &b| x[a as usize].total_cmp(&x[b as usize]).then(a.cmp(&b)));
    let (left, right) = idx.split_at_mut(m);
    if left.len() + right.len() >= PARALLEL_SPLIT {
        rayon::join(|| order(p, left), || order(p, right));
    } else {
        order(p, left);
        order(p, right);
    }
}

/// The bounding box of the points `idx` in the projected space (`p.d` coordinates used).
fn bounds(p: &Projected, idx: &[u32]) -> ([f64; MAX_BLOCK_D], [f64; MAX_BLOCK_D]) {
    let (mut lo, mut hi) = ([f64::INFINITY; MAX_BLOCK_D], [f64::NEG_INFINITY; MAX_BLOCK_D]);
    for c in 0..p.d {
        let x = p.zc(c);
        for &i in idx {
            lo[c] = lo[c].min(x[i as usize]);
            hi[c] = hi[c].max(x[i as usize]);
        }
    }
    (lo, hi)
}

fn permuted(p: &Projected, perm: &[u32]) -> Projected {
    let gather =
        |v: &[f64]| -> Vec<f64> { (0..p.d).flat_map(|c| perm.iter().map(move |&i| v[c * p.n + i as usize])).collect() };
    let q = Projected::new(p.n, p.d, gather(&p.z), gather(&p.w));
    match &p.reward {
        Some(rw) => q.with_rewards(perm.iter().map(|&i| rw.r[i as usize]).collect(), rw.gamma),
        None => q,
    }
}

/// The k-d tree over the blocks of points in [`order`]'s order: node `v` covers the blocks
/// `first..end`, split at half its blocks as the order was.
struct Tree {
    d: usize,
    nb: usize,
    nodes: Vec<Node>,
}

struct Node {
    blocks: std::ops::Range<usize>,
    lo: [f64; MAX_BLOCK_D],
    hi: [f64; MAX_BLOCK_D],
    children: Option<(usize, usize)>,
}

impl Tree {
    fn new(q: &Projected) -> Self {
        let nb = q.n.div_ceil(B);
        let mut tree = Self { d: q.d, nb, nodes: Vec::with_capacity(2 * nb) };
        tree.build(q, 0..nb);
        tree
    }

    fn build(&mut self, q: &Projected, blocks: std::ops::Range<usize>) -> usize {
        let id = self.nodes.len();
        self.nodes.push(Node {
            blocks: blocks.clone(),
            lo: [0.0; MAX_BLOCK_D],
            hi: [0.0; MAX_BLOCK_D],
            children: None,
        });
        let (lo, hi) = if blocks.len() == 1 {
            let idx: Vec<u32> = (blocks.start * B..(blocks.end * B).min(q.n)).map(|i| i as u32).collect();
            bounds(q, &idx)
        } else {
            let mid = blocks.start + blocks.len() / 2;
            let (a, b) = (self.build(q, blocks.start..mid), self.build(q, mid..blocks.end));
            self.nodes[id].children = Some((a, b));
            let (na, nb) = (&self.nodes[a], &self.nodes[b]);
            (std::array::from_fn(|c| na.lo[c].min(nb.lo[c])), std::array::from_fn(|c| na.hi[c].max(nb.hi[c])))
        };
        self.nodes[id].lo = lo;
        self.nodes[id].hi = hi;
        id
    }

    /// Squared distance between the boxes of nodes `a` and `b` (0 if they overlap).
    fn gap(&self, a: usize, b: usize) -> f64 {
        let (a, b) = (&self.nodes[a], &self.nodes[b]);
        (0..self.d)
            .map(|c| {
                let g = (a.lo[c] - b.hi[c]).max(b.lo[c] - a.hi[c]).max(0.0);
                g * g
            })
            .sum()
    }

    /// The blocks whose boxes lie within squared distance `reach` of leaf `leaf`'s box, except
    /// those in `skip`.
    fn within(&self, leaf: usize, reach: f64, skip: &std::ops::Range<usize>, node: usize, out: &mut Vec<u32>) {
        let blocks = &self.nodes[node].blocks;
        if (blocks.start >= skip.start && blocks.end <= skip.end) || self.gap(leaf, node) > reach {
            return;
        }
        match self.nodes[node].children {
            Some((a, b)) => {
                self.within(leaf, reach, skip, a, out);
                self.within(leaf, reach, skip, b, out);
            }
            None => out.push(self.nodes[node].blocks.start as u32),
        }
    }

    /// The block pairs to visit: `(r, c)` where the boxes come within `reach[r]` or
    /// `reach[c]`, unless both lie in the same cluster (`cluster[r]`, a range of blocks).
    fn visit(&self, reach: &[f64], cluster: &[std::ops::Range<usize>]) -> Visit {
        let leaves: Vec<usize> = {
            let mut leaf = vec![0; self.nb];
            for (id, node) in self.nodes.iter().enumerate() {
                if node.children.is_none() {
                    leaf[node.blocks.start] = id;
                }
            }
            leaf
        };
        let mut near: Vec<Vec<u32>> = vec![Vec::new(); self.nb];
        let mut found = Vec::new();
        for r in 0..self.nb {
            found.clear();
            self.within(leaves[r], reach[r], &cluster[r], 0, &mut found);
            for &c in &found {
                near[r].push(c);
                near[c as usize].push(r as u32);
            }
        }
        for list in &mut near {
            list.sort_unstable();
            list.dedup();
        }
        let later = near
            .iter()
            .enumerate()
            .map(|(r, list)| list.iter().copied().filter(|&c| c as usize > r).collect())
            .collect();
        let own = cluster.iter().map(|c| c.is_empty()).collect();
        Visit::Some { later, near, own }
    }
}
