//! Saved bases and policies on arbitrary text: `from_json` is an error, or a value whose
//! features, actions and action values work on states of its width (and reject other
//! widths) without a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use pp_lspi::{Basis, GreedyPolicy, RbfBasis, TabularBasis};

fn exercise<B: Basis>(policy: &GreedyPolicy<B>, state: &[f64]) {
    let b = policy.basis();
    assert!(policy.act(state).unwrap() < b.n_actions());
    assert_eq!(policy.q_values(state).unwrap().len(), b.n_actions());
    assert_eq!(b.features(state, b.n_actions() - 1).unwrap().len(), b.n_basis_functions());
    assert!(policy.act(&vec![0.0; state.len() + 1]).is_err());
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(basis) = RbfBasis::from_json(text) {
        let state = vec![0.5; basis.n_features()];
        assert_eq!(basis.features(&state, 0).unwrap().len(), basis.n_basis_functions());
    }
    if let Ok(basis) = TabularBasis::from_json(text) {
        assert_eq!(basis.features(&[0.0], 0).unwrap().len(), basis.n_basis_functions());
    }
    if let Ok(policy) = GreedyPolicy::<RbfBasis>::from_json(text) {
        exercise(&policy, &vec![0.5; policy.basis().n_features()]);
    }
    if let Ok(policy) = GreedyPolicy::<TabularBasis>::from_json(text) {
        exercise(&policy, &[0.0]);
    }
});
