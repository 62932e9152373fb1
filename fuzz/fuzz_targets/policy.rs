//! Saved bases and policies on arbitrary text: an error, or a value whose features, actions
//! and action values work on states of its width without a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use pp_lspi::{Basis, GreedyPolicy, RbfBasis, TabularBasis};

fn exercise<B: Basis>(policy: &GreedyPolicy<B>, state: &[f64]) {
    let b = policy.basis();
    assert!(policy.act(state) < b.n_actions());
    assert_eq!(policy.q_values(state).len(), b.n_actions());
    assert_eq!(b.features(state, b.n_actions() - 1).len(), b.n_features());
}

fuzz_target!(|data: &[u8]| {
    if let Ok(basis) = serde_json::from_slice::<RbfBasis>(data) {
        let state = vec![0.5; basis.state_dim()];
        assert_eq!(basis.features(&state, 0).len(), basis.n_features());
    }
    if let Ok(policy) = serde_json::from_slice::<GreedyPolicy<RbfBasis>>(data) {
        exercise(&policy, &vec![0.5; policy.basis().state_dim()]);
    }
    if let Ok(policy) = serde_json::from_slice::<GreedyPolicy<TabularBasis>>(data) {
        exercise(&policy, &[0.0]);
    }
});
