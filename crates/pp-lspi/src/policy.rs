//! The greedy policy of a linear action-value function `Q(s, a) = phi(s, a)^T w`.
use crate::basis::Basis;
use crate::error::{LspiError, Result};
use serde::{Deserialize, Serialize};

/// `pi(s) = argmax_a phi(s, a)^T w`, ties (and NaN values) going to the lowest action index.
///
/// Weight `a * k + j` (with `k = basis.block_len()`) multiplies feature `j` of action `a`'s
/// block. With all-zero weights every action ties, so the policy always takes action 0.
///
/// Serialises as `{"basis": .., "weights": [..]}`; deserialising validates like
/// [`GreedyPolicy::new`].
///
/// ```
/// use pp_lspi::{GreedyPolicy, TabularBasis};
/// // Two states, two actions: Q(0, .) = (1, 2), Q(1, .) = (3, 3).
/// let policy = GreedyPolicy::new(TabularBasis::new(2, 2).unwrap(), vec![1.0, 3.0, 2.0, 3.0]).unwrap();
/// assert_eq!(policy.act(&[0.0]), 1);
/// assert_eq!(policy.act(&[1.0]), 0); // a tie goes to the lowest action
/// assert_eq!(policy.q_values(&[0.0]), vec![1.0, 2.0]);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PolicyRepr<B>", bound(deserialize = "B: Basis + Deserialize<'de>"))]
pub struct GreedyPolicy<B> {
    basis: B,
    weights: Vec<f64>,
}

#[derive(Deserialize)]
struct PolicyRepr<B> {
    basis: B,
    weights: Vec<f64>,
}

impl<B: Basis> TryFrom<PolicyRepr<B>> for GreedyPolicy<B> {
    type Error = LspiError;
    fn try_from(r: PolicyRepr<B>) -> Result<Self> {
        Self::new(r.basis, r.weights)
    }
}

impl<B: Basis> GreedyPolicy<B> {
    /// The greedy policy of `weights` (length `basis.n_features()`, all finite).
    pub fn new(basis: B, weights: Vec<f64>) -> Result<Self> {
        check_weights(&basis, &weights)?;
        Ok(Self { basis, weights })
    }

    /// The policy of all-zero weights (always action 0).
    pub fn zero(basis: B) -> Self {
        let weights = vec![0.0; basis.n_features()];
        Self { basis, weights }
    }

    /// The greedy action at `state`.
    ///
    /// # Panics
    /// If `state` does not have `basis().state_dim()` values (a programming error).
    pub fn act(&self, state: &[f64]) -> usize {
        greedy_action(&self.block(state), &self.weights)
    }

    /// [`act`](Self::act) with a caller's feature buffer, reused from call to call (no
    /// allocation once it has grown to `basis().block_len()`); the same action.
    ///
    /// # Panics
    /// If `state` does not have `basis().state_dim()` values (a programming error).
    pub fn act_with(&self, state: &[f64], scratch: &mut Vec<f64>) -> usize {
        self.check_state(state);
        scratch.resize(self.basis.block_len(), 0.0);
        self.basis.block(state, scratch);
        greedy_action(scratch, &self.weights)
    }

    /// `Q(state, a)` for every action `a`.
    ///
    /// # Panics
    /// If `state` does not have `basis().state_dim()` values (a programming error).
    pub fn q_values(&self, state: &[f64]) -> Vec<f64> {
        let psi = self.block(state);
        self.weights.chunks_exact(psi.len()).map(|w| dot(&psi, w)).collect()
    }

    /// The basis.
    pub fn basis(&self) -> &B {
        &self.basis
    }

    /// The weights, action block after action block.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The basis and the weights.
    pub fn into_parts(self) -> (B, Vec<f64>) {
        (self.basis, self.weights)
    }

    fn check_state(&self, state: &[f64]) {
        assert_eq!(
            state.len(),
            self.basis.state_dim(),
            "state has {} values but the policy's basis takes {}",
            state.len(),
            self.basis.state_dim()
        );
    }

    fn block(&self, state: &[f64]) -> Vec<f64> {
        self.check_state(state);
        let mut psi = vec![0.0; self.basis.block_len()];
        self.basis.block(state, &mut psi);
        psi
    }
}

/// Checks that `weights` fit `basis` and are finite.
pub(crate) fn check_weights<B: Basis + ?Sized>(basis: &B, weights: &[f64]) -> Result<()> {
    if weights.len() != basis.n_features() {
        return Err(LspiError::WeightCount { expected: basis.n_features(), found: weights.len() });
    }
    match weights.iter().position(|w| !w.is_finite()) {
        Some(index) => Err(LspiError::NonFiniteWeight { index }),
        None => Ok(()),
    }
}

/// `argmax_a psi^T w_a` over the action blocks of `weights`, the lowest index winning ties;
/// a NaN value never wins.
pub(crate) fn greedy_action(psi: &[f64], weights: &[f64]) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for (a, w) in weights.chunks_exact(psi.len()).enumerate() {
        let q = dot(psi, w);
        if q > best.1 {
            best = (a, q);
        }
    }
    best.0
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::{RbfBasis, TabularBasis};

    #[test]
    fn zero_weights_take_action_zero() {
        let basis = RbfBasis::grid(&[vec![0.0, 1.0]], 0.5, 3).unwrap();
        let policy = GreedyPolicy::zero(basis);
        assert_eq!(policy.weights().len(), 9);
        assert_eq!(policy.act(&[0.3]), 0);
    }

    #[test]
    fn picks_the_largest_q() {
        let basis = TabularBasis::new(2, 3).unwrap();
        let policy = GreedyPolicy::new(basis, vec![0.0, 0.0, 5.0, -1.0, 2.0, 5.0]).unwrap();
        assert_eq!(policy.q_values(&[0.0]), vec![0.0, 5.0, 2.0]);
        assert_eq!(policy.act(&[0.0]), 1);
        assert_eq!(policy.q_values(&[1.0]), vec![0.0, -1.0, 5.0]);
        assert_eq!(policy.act(&[1.0]), 2);
    }

    #[test]
    fn nan_never_wins() {
        assert_eq!(greedy_action(&[1.0], &[f64::NAN, 1.0]), 1);
        assert_eq!(greedy_action(&[f64::NAN], &[1.0, 1.0]), 0);
    }

    #[test]
    fn rejects_bad_weights() {
        let basis = TabularBasis::new(2, 2).unwrap();
        assert_eq!(GreedyPolicy::new(basis, vec![0.0; 3]), Err(LspiError::WeightCount { expected: 4, found: 3 }));
        assert_eq!(
            GreedyPolicy::new(basis, vec![0.0, f64::NAN, 0.0, 0.0]),
            Err(LspiError::NonFiniteWeight { index: 1 })
        );
    }

    #[test]
    fn serde_round_trip() {
        let basis = RbfBasis::grid(&[vec![0.2, 0.8], vec![0.1, 0.9]], 0.3, 2).unwrap();
        let weights: Vec<f64> = (0..10).map(|i| (i as f64 * 0.37).sin()).collect();
        let policy = GreedyPolicy::new(basis, weights).unwrap();
        let json = serde_json::to_string(&policy).unwrap();
        let back: GreedyPolicy<RbfBasis> = serde_json::from_str(&json).unwrap();
        assert_eq!(back, policy);
        let mut scratch = Vec::new();
        for s in [[0.0, 0.0], [0.5, 0.7], [1.0, 0.2]] {
            assert_eq!(back.act(&s), policy.act(&s));
            assert_eq!(policy.act_with(&s, &mut scratch), policy.act(&s));
        }
        let short = json.replace(",\"weights\":[", ",\"weights\":[1.0,");
        assert!(
            serde_json::from_str::<GreedyPolicy<RbfBasis>>(&short).unwrap_err().to_string().contains("expected 10")
        );
    }
}
