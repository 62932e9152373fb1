//! CartPole against trajectories of Gymnasium's own CartPole-v1 (`tests/data/cartpole_gymnasium.json`,
//! made by `tests/data/cartpole_gymnasium.py`).
use pp_envs::{Env, tasks::CartPole};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    initial: [f64; 4],
    actions: Vec<usize>,
    steps: Vec<Expected>,
}

#[derive(Deserialize)]
struct Expected {
    state: [f64; 4],
    reward: f64,
    terminated: bool,
    truncated: bool,
}

#[test]
fn trajectories_match_gymnasium() {
    let fixture: Fixture =
        serde_json::from_str(include_str!("data/cartpole_gymnasium.json")).expect("the fixture is valid JSON");
    assert_eq!(fixture.cases.len(), 4);
    let mut env = CartPole::new();
    for (c, case) in fixture.cases.iter().enumerate() {
        env.reset_to(case.initial).unwrap();
        assert_eq!(case.actions.len(), case.steps.len());
        for (t, (&a, want)) in case.actions.iter().zip(&case.steps).enumerate() {
            let got = env.step(a).unwrap();
            for (i, (g, w)) in got.obs.iter().zip(want.state).enumerate() {
                assert!((g - w).abs() <= 1e-12, "case {c} step {t} value {i}: {g} vs Gymnasium's {w}");
            }
            assert_eq!((got.reward, got.terminated, got.truncated), (want.reward, want.terminated, want.truncated));
        }
        assert!(case.steps.last().unwrap().terminated, "every case ends by termination");
    }
}
