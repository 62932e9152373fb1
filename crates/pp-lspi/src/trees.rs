//! Extremely randomized regression trees (Geurts, Ernst & Wehenkel 2006), the regressor of
//! fitted Q iteration ([`fqi`](crate::fqi())).
//!
//! A tree splits a node of at least `2 * min_leaf` samples by drawing up to `candidates`
//! input dimensions at random (among those not constant in the node), a cut point uniform
//! between the node's smallest and largest value in each, and keeping the candidate whose
//! children reduce the targets' squared error most; a candidate that leaves a child with fewer
//! than `min_leaf` samples does not count. Unlike the original, a node whose targets are all
//! equal is still split (the first valid candidate wins): fitted Q iteration keeps a tree's
//! structure fixed over many backups ([`Forest::refit`]), so the structure must resolve the
//! state space before the targets do. A leaf predicts the mean of its training targets; a
//! forest the mean of its trees' predictions, added in tree order.
//!
//! Tree `t` draws from its own generator, seeded from the forest's seed and `t`, so the trees
//! are built in parallel (rayon) and the forest is the same for any number of threads.
use crate::error::{LspiError, Result};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A node of a [`Tree`]: a split sends `x[feature] < threshold` to `left`, the rest to
/// `right`; a leaf holds its index into the tree's leaf values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum Node {
    Split { feature: u32, threshold: f64, left: u32, right: u32 },
    Leaf { leaf: u32 },
}

/// One regression tree: its nodes (the root first) and a value per leaf.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    nodes: Vec<Node>,
    values: Vec<f64>,
}

impl Tree {
    /// The index of the leaf `x` falls in.
    pub fn leaf(&self, x: &[f64]) -> usize {
        let mut i = 0;
        loop {
            match self.nodes[i] {
                Node::Split { feature, threshold, left, right } => {
                    i = if x[feature as usize] < threshold { left as usize } else { right as usize };
                }
                Node::Leaf { leaf } => return leaf as usize,
            }
        }
    }

    /// The tree's prediction at `x` (its leaf's value).
    pub fn predict(&self, x: &[f64]) -> f64 {
        self.values[self.leaf(x)]
    }

    /// The leaves' values.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// The number of leaves.
    pub fn n_leaves(&self) -> usize {
        self.values.len()
    }

    /// Checks a tree read from a file: child indices in range and pointing forward (so
    /// every walk ends in a leaf), leaf indices in range, finite thresholds and values,
    /// features below `width`.
    fn check(&self, width: usize) -> std::result::Result<(), String> {
        if self.nodes.is_empty() {
            return Err("a tree has no node".into());
        }
        for (i, node) in self.nodes.iter().enumerate() {
            match *node {
                Node::Split { feature, threshold, left, right } => {
                    let n = self.nodes.len();
                    if feature as usize >= width {
                        return Err(format!("node {i} splits on input {feature} of {width}"));
                    }
                    if !threshold.is_finite() {
                        return Err(format!("node {i} has a non-finite threshold"));
                    }
                    if left as usize <= i || right as usize <= i || left as usize >= n || right as usize >= n {
                        return Err(format!("node {i} has children {left}, {right} outside {}..{n}", i + 1));
                    }
                }
                Node::Leaf { leaf } => {
                    if leaf as usize >= self.values.len() {
                        return Err(format!("node {i} points at leaf {leaf} of {}", self.values.len()));
                    }
                }
            }
        }
        match self.values.iter().position(|v| !v.is_finite()) {
            Some(j) => Err(format!("leaf {j} has a non-finite value")),
            None => Ok(()),
        }
    }
}

/// Settings of a forest of extremely randomized trees (public fields; start from
/// [`new`](Self::new)).
///
/// ```
/// use pp_lspi::ExtraTreesParams;
/// let p = ExtraTreesParams { trees: 50, seed: 1, ..ExtraTreesParams::new(4) };
/// assert!(p.check().is_ok());
/// assert!(ExtraTreesParams { trees: 0, ..p }.check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtraTreesParams {
    /// Input width.
    pub width: usize,
    /// Trees in the forest (default 30; Ernst et al. use 50).
    pub trees: usize,
    /// The fewest training samples a leaf holds (default 2).
    pub min_leaf: usize,
    /// Input dimensions tried at each split (default: all of them, Ernst et al.'s choice for
    /// regression).
    pub candidates: usize,
    /// The seed of the forest's randomness.
    pub seed: u64,
}

/// The default number of trees of [`ExtraTreesParams`] and [`FqiParams`](crate::FqiParams).
pub const DEFAULT_TREES: usize = 30;
/// The default smallest leaf of [`ExtraTreesParams`] and [`FqiParams`](crate::FqiParams).
pub const DEFAULT_MIN_LEAF: usize = 2;

impl ExtraTreesParams {
    /// The defaults for inputs of `width` values.
    pub fn new(width: usize) -> Self {
        Self { width, trees: DEFAULT_TREES, min_leaf: DEFAULT_MIN_LEAF, candidates: width, seed: 0 }
    }

    /// Checks the settings: at least one input, tree and sample per leaf, and between 1 and
    /// `width` candidates.
    pub fn check(&self) -> Result<()> {
        if self.width == 0 {
            return Err(LspiError::ZeroCount("the input width of a forest"));
        }
        if self.trees == 0 {
            return Err(LspiError::ZeroCount("trees"));
        }
        if self.min_leaf == 0 {
            return Err(LspiError::ZeroCount("min_leaf"));
        }
        if self.candidates == 0 || self.candidates > self.width {
            return Err(LspiError::InvalidCandidates { candidates: self.candidates, width: self.width });
        }
        Ok(())
    }
}

/// A forest of extremely randomized regression trees over inputs of a fixed width.
///
/// ```
/// use pp_lspi::{ExtraTreesParams, Forest};
/// // y = x0 on [0, 1]: the forest's prediction follows it to within a leaf's width.
/// let x: Vec<f64> = (0..200).map(|i| i as f64 / 199.0).collect();
/// let (forest, _) = Forest::fit(&x, &x, &ExtraTreesParams::new(1))?;
/// assert!((forest.predict(&[0.25])? - 0.25).abs() < 0.05);
/// # Ok::<(), pp_lspi::LspiError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ForestRepr")]
pub struct Forest {
    width: usize,
    trees: Vec<Tree>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ForestRepr {
    width: usize,
    trees: Vec<Tree>,
}

impl TryFrom<ForestRepr> for Forest {
    type Error = String;
    fn try_from(r: ForestRepr) -> std::result::Result<Self, String> {
        if r.width == 0 || r.trees.is_empty() {
            return Err("a forest needs a positive width and at least one tree".into());
        }
        for (t, tree) in r.trees.iter().enumerate() {
            tree.check(r.width).map_err(|e| format!("tree {t}: {e}"))?;
        }
        Ok(Self { width: r.width, trees: r.trees })
    }
}

/// Where each training sample ended: `leaves[t][i]` is sample `i`'s leaf in tree `t`.
pub type LeafIndex = Vec<Vec<u32>>;

impl Forest {
    /// Fits a forest to the rows of `x` (row-major, `params.width` values per row) and the
    /// targets `y`, returning it with each training sample's leaf in each tree.
    ///
    /// Errors: invalid settings, no sample, `x` not a whole number of rows of `y.len()`, or a
    /// non-finite input or target.
    pub fn fit(x: &[f64], y: &[f64], params: &ExtraTreesParams) -> Result<(Self, LeafIndex)> {
        params.check()?;
        let w = params.width;
        if y.is_empty() {
            return Err(LspiError::NoPoints);
        }
        if x.len() != y.len() * w {
            return Err(LspiError::StateWidth { basis: w, data: x.len() / y.len().max(1) });
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(LspiError::NonFinitePoint { row: i / w });
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(LspiError::NonFiniteTarget { row: i });
        }
        let built: Vec<(Tree, Vec<u32>)> =
            (0..params.trees).into_par_iter().map(|t| build(x, y, params, tree_seed(params.seed, t))).collect();
        let (trees, leaves) = built.into_iter().unzip();
        Ok((Self { width: w, trees }, leaves))
    }

    /// One forest of all the trees of `forests`, in order (their predictions' mean, weighted
    /// by their tree counts).
    ///
    /// Errors: no forest, or forests of other widths than the first.
    pub fn join<'a>(forests: impl IntoIterator<Item = &'a Forest>) -> Result<Self> {
        let mut forests = forests.into_iter();
        let Some(first) = forests.next() else {
            return Err(LspiError::ZeroCount("the number of forests to join"));
        };
        let mut trees = first.trees.clone();
        for (i, f) in forests.enumerate() {
            if f.width != first.width {
                let (expected, found) = (first.width, f.width);
                return Err(LspiError::JoinMismatch {
                    what: "forest",
                    index: i + 1,
                    unit: "state values",
                    expected,
                    found,
                });
            }
            trees.extend_from_slice(&f.trees);
        }
        Ok(Self { width: first.width, trees })
    }

    /// The input width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The trees.
    pub fn trees(&self) -> &[Tree] {
        &self.trees
    }

    /// The mean of the trees' predictions at `x` (`width` finite values).
    pub fn predict(&self, x: &[f64]) -> Result<f64> {
        check_input(x, self.width)?;
        Ok(self.predict_unchecked(x))
    }

    pub(crate) fn predict_unchecked(&self, x: &[f64]) -> f64 {
        self.trees.iter().map(|t| t.predict(x)).sum::<f64>() / self.trees.len() as f64
    }

    /// Each tree's leaf at each row of `x` (row-major, `width` values per row, unchecked):
    /// `out[t][i]`.
    pub(crate) fn leaves_of(&self, x: &[f64]) -> LeafIndex {
        self.trees
            .par_iter()
            .map(|tree| x.chunks_exact(self.width).map(|row| tree.leaf(row) as u32).collect())
            .collect()
    }

    /// Keeps the structure and sets each leaf's value to the mean of the targets `y` of the
    /// training samples in it (`leaves` as [`fit`](Self::fit) returned them); a leaf with no
    /// sample keeps its value.
    pub fn refit(&mut self, leaves: &LeafIndex, y: &[f64]) {
        self.trees.par_iter_mut().zip(leaves).for_each(|(tree, of)| leaf_means(of, y, &mut tree.values));
    }
}

/// `values[l]` = the mean of `y[i]` over the samples `i` with `of[i] == l` (unchanged where
/// there is none).
pub(crate) fn leaf_means(of: &[u32], y: &[f64], values: &mut [f64]) {
    let mut sums = vec![0.0; values.len()];
    let mut counts = vec![0u32; values.len()];
    for (&l, &v) in of.iter().zip(y) {
        sums[l as usize] += v;
        counts[l as usize] += 1;
    }
    for ((value, s), c) in values.iter_mut().zip(sums).zip(counts) {
        if c > 0 {
            *value = s / c as f64;
        }
    }
}

pub(crate) fn check_input(x: &[f64], width: usize) -> Result<()> {
    if x.len() != width {
        return Err(LspiError::StateLength { expected: width, found: x.len() });
    }
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(LspiError::NonFiniteState { index }),
        None => Ok(()),
    }
}

/// A seed for tree `t` of a forest seeded with `seed` (SplitMix64 of the pair, so that
/// neighbouring seeds and trees give unrelated streams).
pub(crate) fn tree_seed(seed: u64, t: usize) -> u64 {
    let mut z = seed ^ (t as u64).wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Builds one tree (depth first, an explicit stack) and each sample's leaf.
fn build(x: &[f64], y: &[f64], params: &ExtraTreesParams, seed: u64) -> (Tree, Vec<u32>) {
    let w = params.width;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut idx: Vec<u32> = (0..y.len() as u32).collect();
    let mut leaf_of = vec![0u32; y.len()];
    let mut nodes = vec![Node::Leaf { leaf: 0 }];
    let mut values = Vec::new();
    let mut features: Vec<usize> = (0..w).collect();
    // (node, range of idx)
    let mut stack = vec![(0usize, 0usize, y.len())];
    while let Some((node, lo, hi)) = stack.pop() {
        let part = &mut idx[lo..hi];
        let split = if hi - lo >= 2 * params.min_leaf {
            best_split(x, y, w, part, params, &mut features, &mut rng)
        } else {
            None
        };
        match split {
            Some((feature, threshold)) => {
                // Partition: inputs below the cut first.
                let mut left_len = 0;
                for k in 0..part.len() {
                    if x[part[k] as usize * w + feature] < threshold {
                        part.swap(k, left_len);
                        left_len += 1;
                    }
                }
                let (left, right) = (nodes.len(), nodes.len() + 1);
                nodes.push(Node::Leaf { leaf: 0 });
                nodes.push(Node::Leaf { leaf: 0 });
                nodes[node] =
                    Node::Split { feature: feature as u32, threshold, left: left as u32, right: right as u32 };
                stack.push((right, lo + left_len, hi));
                stack.push((left, lo, lo + left_len));
            }
            None => {
                let leaf = values.len() as u32;
                let mean = part.iter().map(|&i| y[i as usize]).sum::<f64>() / part.len() as f64;
                for &i in part.iter() {
                    leaf_of[i as usize] = leaf;
                }
                values.push(mean);
                nodes[node] = Node::Leaf { leaf };
            }
        }
    }
    (Tree { nodes, values }, leaf_of)
}

/// The best of up to `candidates` random cuts of the node's samples `part`, or `None` when
/// no dimension varies or no cut leaves `min_leaf` samples on each side.
fn best_split(
    x: &[f64],
    y: &[f64],
    w: usize,
    part: &[u32],
    params: &ExtraTreesParams,
    features: &mut [usize],
    rng: &mut Xoshiro256PlusPlus,
) -> Option<(usize, f64)> {
    let n = part.len();
    let mut best: Option<(usize, f64, f64)> = None;
    let mut tried = 0;
    // Visit the dimensions in a random order (Fisher-Yates, drawn as it goes) until
    // `candidates` varying ones were tried.
    for k in 0..w {
        if tried == params.candidates {
            break;
        }
        let j = rng.random_range(k..w);
        features.swap(k, j);
        let f = features[k];
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &i in part {
            let v = x[i as usize * w + f];
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if lo >= hi {
            continue;
        }
        tried += 1;
        let cut = lo + (hi - lo) * rng.random_range(0.0..1.0);
        if cut <= lo {
            continue;
        }
        let (mut nl, mut sl, mut st) = (0usize, 0.0, 0.0);
        for &i in part {
            let v = y[i as usize];
            st += v;
            if x[i as usize * w + f] < cut {
                nl += 1;
                sl += v;
            }
        }
        let nr = n - nl;
        if nl < params.min_leaf || nr < params.min_leaf {
            continue;
        }
        // The reduction of the squared error is this score minus st^2 / n.
        let score = sl * sl / nl as f64 + (st - sl) * (st - sl) / nr as f64;
        if best.is_none_or(|b| score > b.2) {
            best = Some((f, cut, score));
        }
    }
    best.map(|(f, cut, _)| (f, cut))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> (Vec<f64>, Vec<f64>) {
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (a, b) = (i as f64 / (n - 1) as f64, j as f64 / (n - 1) as f64);
                x.extend([a, b]);
                y.push(if a > 0.5 { 1.0 } else { 0.0 } + b);
            }
        }
        (x, y)
    }

    #[test]
    fn fits_a_step_and_a_slope() {
        let (x, y) = grid(30);
        let (forest, leaves) = Forest::fit(&x, &y, &ExtraTreesParams { seed: 3, ..ExtraTreesParams::new(2) }).unwrap();
        assert_eq!(leaves.len(), DEFAULT_TREES);
        for (p, want) in [([0.2, 0.2], 0.2), ([0.8, 0.2], 1.2), ([0.3, 0.9], 0.9), ([0.9, 0.7], 1.7)] {
            let got = forest.predict(&p).unwrap();
            assert!((got - want).abs() < 0.15, "{p:?}: {got} vs {want}");
        }
        // Leaves hold at least min_leaf samples.
        for (tree, of) in forest.trees().iter().zip(&leaves) {
            let mut counts = vec![0; tree.n_leaves()];
            for &l in of {
                counts[l as usize] += 1;
            }
            assert!(counts.iter().all(|&c| c >= 2));
        }
    }

    #[test]
    fn constant_targets_still_split() {
        let (x, _) = grid(20);
        let y = vec![1.0; 400];
        let (forest, _) = Forest::fit(&x, &y, &ExtraTreesParams { min_leaf: 5, ..ExtraTreesParams::new(2) }).unwrap();
        assert!(forest.trees().iter().all(|t| t.n_leaves() > 20));
        assert_eq!(forest.predict(&[0.3, 0.3]).unwrap(), 1.0);
    }

    #[test]
    fn refit_keeps_the_structure() {
        let (x, y) = grid(20);
        let (mut forest, leaves) =
            Forest::fit(&x, &y, &ExtraTreesParams { trees: 5, ..ExtraTreesParams::new(2) }).unwrap();
        let doubled: Vec<f64> = y.iter().map(|v| 2.0 * v).collect();
        let before = forest.predict(&[0.7, 0.4]).unwrap();
        forest.refit(&leaves, &doubled);
        assert!((forest.predict(&[0.7, 0.4]).unwrap() - 2.0 * before).abs() < 1e-12);
    }

    #[test]
    fn the_same_seed_gives_the_same_forest_on_any_pool() {
        let (x, y) = grid(15);
        let p = ExtraTreesParams { seed: 9, ..ExtraTreesParams::new(2) };
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let (a, la) = one.install(|| Forest::fit(&x, &y, &p)).unwrap();
        let (b, lb) = Forest::fit(&x, &y, &p).unwrap();
        assert_eq!((a.clone(), la), (b, lb));
        let (c, _) = Forest::fit(&x, &y, &ExtraTreesParams { seed: 10, ..p }).unwrap();
        assert_ne!(a, c);
        let json = serde_json::to_string(&a).unwrap();
        assert_eq!(serde_json::from_str::<Forest>(&json).unwrap(), a);
    }

    #[test]
    fn bad_input_is_an_error() {
        let p = ExtraTreesParams::new(2);
        assert_eq!(Forest::fit(&[], &[], &p).unwrap_err(), LspiError::NoPoints);
        assert!(matches!(Forest::fit(&[0.0; 3], &[0.0, 1.0], &p), Err(LspiError::StateWidth { .. })));
        assert_eq!(Forest::fit(&[0.0, f64::NAN], &[1.0], &p).unwrap_err(), LspiError::NonFinitePoint { row: 0 });
        assert_eq!(Forest::fit(&[0.0, 0.0], &[f64::NAN], &p).unwrap_err(), LspiError::NonFiniteTarget { row: 0 });
        assert_eq!(
            ExtraTreesParams { candidates: 3, ..p }.check(),
            Err(LspiError::InvalidCandidates { candidates: 3, width: 2 })
        );
        assert_eq!(ExtraTreesParams { min_leaf: 0, ..p }.check(), Err(LspiError::ZeroCount("min_leaf")));
        let (forest, _) = Forest::fit(&[0.0, 0.0, 1.0, 1.0], &[0.0, 1.0], &p).unwrap();
        assert_eq!(forest.predict(&[0.0]), Err(LspiError::StateLength { expected: 2, found: 1 }));
        assert_eq!(forest.predict(&[0.0, f64::INFINITY]), Err(LspiError::NonFiniteState { index: 1 }));
        // A saved forest whose child points backwards (a cycle) is refused.
        let bad = r#"{"width":1,"trees":[{"nodes":[{"Split":{"feature":0,"threshold":0.5,"left":0,"right":0}}],"values":[]}]}"#;
        assert!(serde_json::from_str::<Forest>(bad).unwrap_err().to_string().contains("children"));
    }
}
