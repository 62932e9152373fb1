//! The greedy policy of a linear action-value function `Q(s, a) = phi(s, a)^T w`.
use crate::basis::{Basis, parse_json};
use crate::error::{LspiError, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// A policy over states of a fixed width: the seam between a learner ([`lspi`](crate::lspi()),
/// [`fqi`](crate::fqi())) and whoever runs its answer (an environment loop, the Python
/// package's `evaluate`).
pub trait Policy {
    /// The width of the states it takes.
    fn n_features(&self) -> usize;
    /// The number of actions (ids `0..n_actions`).
    fn n_actions(&self) -> usize;
    /// The action at `state` (`n_features` finite values; anything else is an error).
    fn act(&self, state: &[f64]) -> Result<usize>;
}

impl<B: Basis> Policy for GreedyPolicy<B> {
    fn n_features(&self) -> usize {
        self.basis.n_features()
    }

    fn n_actions(&self) -> usize {
        self.basis.n_actions()
    }

    fn act(&self, state: &[f64]) -> Result<usize> {
        GreedyPolicy::act(self, state)
    }
}

/// `pi(s) = argmax_a phi(s, a)^T w`, ties (and NaN values) going to the lowest action index.
///
/// Weight `a * k + j` (with `k = basis.block_len()`) multiplies feature `j` of action `a`'s
/// block. With all-zero weights every action ties, so the policy always takes action 0.
///
/// A state of the wrong width or with a non-finite value is an error
/// ([`LspiError::StateLength`], [`LspiError::NonFiniteState`]).
///
/// Serialises as `{"basis": .., "weights": [..]}`; deserialising validates like
/// [`GreedyPolicy::new`], and [`GreedyPolicy::from_json`] reads a saved policy with the
/// crate's error.
///
/// ```
/// use pp_lspi::{GreedyPolicy, TabularBasis};
/// // Two states, two actions: Q(0, .) = (1, 2), Q(1, .) = (3, 3).
/// let policy = GreedyPolicy::new(TabularBasis::new(2, 2)?, vec![1.0, 3.0, 2.0, 3.0])?;
/// assert_eq!(policy.act(&[0.0])?, 1);
/// assert_eq!(policy.act(&[1.0])?, 0); // a tie goes to the lowest action
/// assert_eq!(policy.q_values(&[0.0])?, vec![1.0, 2.0]);
/// assert!(policy.act(&[0.0, 1.0]).is_err()); // the basis takes one value
/// # Ok::<(), pp_lspi::LspiError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PolicyRepr<B>", bound(deserialize = "B: Basis + Deserialize<'de>"))]
pub struct GreedyPolicy<B> {
    basis: B,
    weights: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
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

impl<B: Basis + DeserializeOwned> GreedyPolicy<B> {
    /// Reads a policy saved as JSON (the [`Serialize`] form), validating the basis as its
    /// own deserialisation does and the weights like [`new`](Self::new). Text that is not
    /// JSON, lacks a field or holds an invalid basis gives [`LspiError::Json`] (whose message
    /// names the basis' problem); weights that do not fit the basis give
    /// [`LspiError::WeightCount`] or [`LspiError::NonFiniteWeight`].
    ///
    /// ```
    /// use pp_lspi::{GreedyPolicy, LspiError, TabularBasis};
    /// let json = r#"{"basis": {"n_states": 2, "n_actions": 2}, "weights": [1.0, 3.0, 2.0, 3.0]}"#;
    /// let policy = GreedyPolicy::<TabularBasis>::from_json(json)?;
    /// assert_eq!(policy.act(&[0.0])?, 1);
    /// let short = r#"{"basis": {"n_states": 2, "n_actions": 2}, "weights": [1.0]}"#;
    /// let err = GreedyPolicy::<TabularBasis>::from_json(short);
    /// assert_eq!(err, Err(LspiError::WeightCount { expected: 4, found: 1 }));
    /// # Ok::<(), LspiError>(())
    /// ```
    pub fn from_json(json: &str) -> Result<Self> {
        Self::try_from(parse_json::<PolicyRepr<B>>(json)?)
    }
}

impl<B: Basis> GreedyPolicy<B> {
    /// The greedy policy of `weights` (length `basis.n_basis_functions()`, all finite).
    pub fn new(basis: B, weights: Vec<f64>) -> Result<Self> {
        check_weights(&basis, &weights)?;
        Ok(Self { basis, weights })
    }

    /// The policy of all-zero weights (always action 0).
    pub fn zero(basis: B) -> Self {
        let weights = vec![0.0; basis.n_basis_functions()];
        Self { basis, weights }
    }

    /// The greedy action at `state` (`basis().n_features()` finite values).
    pub fn act(&self, state: &[f64]) -> Result<usize> {
        Ok(greedy_action(&self.block(state)?, &self.weights))
    }

    /// [`act`](Self::act) with a caller's feature buffer, reused from call to call (no
    /// allocation once it has grown to `basis().block_len()`, errors included); the same
    /// action and the same errors.
    pub fn act_with(&self, state: &[f64], scratch: &mut Vec<f64>) -> Result<usize> {
        self.basis.check_state(state)?;
        scratch.resize(self.basis.block_len(), 0.0);
        self.basis.block(state, scratch);
        Ok(greedy_action(scratch, &self.weights))
    }

    /// `Q(state, a)` for every action `a`.
    pub fn q_values(&self, state: &[f64]) -> Result<Vec<f64>> {
        let psi = self.block(state)?;
        Ok(self.weights.chunks_exact(psi.len()).map(|w| dot(&psi, w)).collect())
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

    fn block(&self, state: &[f64]) -> Result<Vec<f64>> {
        self.basis.check_state(state)?;
        let mut psi = vec![0.0; self.basis.block_len()];
        self.basis.block(state, &mut psi);
        Ok(psi)
    }
}

/// Checks that `weights` fit `basis` and are finite.
pub(crate) fn check_weights<B: Basis + ?Sized>(basis: &B, weights: &[f64]) -> Result<()> {
    if weights.len() != basis.n_basis_functions() {
        return Err(LspiError::WeightCount { expected: basis.n_basis_functions(), found: weights.len() });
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
        assert_eq!(policy.act(&[0.3]), Ok(0));
    }

    #[test]
    fn picks_the_largest_q() {
        let basis = TabularBasis::new(2, 3).unwrap();
        let policy = GreedyPolicy::new(basis, vec![0.0, 0.0, 5.0, -1.0, 2.0, 5.0]).unwrap();
        assert_eq!(policy.q_values(&[0.0]), Ok(vec![0.0, 5.0, 2.0]));
        assert_eq!(policy.act(&[0.0]), Ok(1));
        assert_eq!(policy.q_values(&[1.0]), Ok(vec![0.0, -1.0, 5.0]));
        assert_eq!(policy.act(&[1.0]), Ok(2));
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
            assert_eq!(GreedyPolicy::<RbfBasis>::from_json(&json).unwrap().act(&s), policy.act(&s));
        }
        let short = json.replace(",\"weights\":[", ",\"weights\":[1.0,");
        assert!(
            serde_json::from_str::<GreedyPolicy<RbfBasis>>(&short).unwrap_err().to_string().contains("expected 10")
        );
    }

    #[test]
    fn wrong_states_are_errors() {
        let basis = RbfBasis::grid(&[vec![0.0, 1.0], vec![0.0, 1.0]], 0.5, 3).unwrap();
        let policy = GreedyPolicy::zero(basis);
        let mut scratch = Vec::new();
        let short = LspiError::StateLength { expected: 2, found: 1 };
        assert_eq!(policy.act(&[0.5]), Err(short.clone()));
        assert_eq!(policy.act_with(&[0.5], &mut scratch), Err(short.clone()));
        assert_eq!(policy.q_values(&[0.5]), Err(short));
        let nan = LspiError::NonFiniteState { index: 0 };
        assert_eq!(policy.act(&[f64::NAN, 0.0]), Err(nan.clone()));
        assert_eq!(policy.act_with(&[f64::INFINITY, 0.0], &mut scratch), Err(nan));
        assert_eq!(policy.act_with(&[0.5, 0.5], &mut scratch), Ok(0));
    }

    #[test]
    fn corrupted_policy_json_is_a_typed_error() {
        let basis = r#"{"centres":[[0.0],[1.0]],"sigma":0.5,"n_actions":2}"#;
        let with = |weights: &str| format!(r#"{{"basis":{basis},"weights":{weights}}}"#);
        let load = |json: &str| GreedyPolicy::<RbfBasis>::from_json(json);
        assert!(load(&with("[0,1,2,3,4,5]")).is_ok());
        assert_eq!(load(&with("[0,1,2]")), Err(LspiError::WeightCount { expected: 6, found: 3 }));
        assert_eq!(load(&with("[]")), Err(LspiError::WeightCount { expected: 6, found: 0 }));
        assert!(matches!(load(&with("[0,1,2,3,4,1e999]")), Err(LspiError::Json(_))));
        assert!(matches!(load(&with("[0,1,2,3,4,null]")), Err(LspiError::Json(_))));
        // An invalid basis inside a policy: the basis' own message.
        let bad_basis = r#"{"basis":{"centres":[[0.0],[1.0,2.0]],"sigma":0.5,"n_actions":2},"weights":[0,0,0,0,0,0]}"#;
        match load(bad_basis) {
            Err(LspiError::Json(message)) => assert!(message.contains("centre 1 has 2 coordinates"), "{message}"),
            other => panic!("{other:?}"),
        }
        let neg_sigma = r#"{"basis":{"centres":[[0.0]],"sigma":-1,"n_actions":1},"weights":[0,0]}"#;
        assert!(matches!(load(neg_sigma), Err(LspiError::Json(m)) if m.contains("sigma")));
        for bad in ["", "{}", r#"{"basis":null,"weights":[]}"#, r#"{"weights":[0,0]}"#, &with("[0,1,2,3,4,5],\"x\":1")]
        {
            assert!(matches!(load(bad), Err(LspiError::Json(_))), "{bad}");
        }
        // The same checks through serde directly.
        assert!(serde_json::from_str::<GreedyPolicy<RbfBasis>>(&with("[0,1,2]")).is_err());
        let tabular = r#"{"basis":{"n_states":2,"n_actions":2},"weights":[0,0,0,0]}"#;
        assert!(GreedyPolicy::<TabularBasis>::from_json(tabular).is_ok());
    }
}
