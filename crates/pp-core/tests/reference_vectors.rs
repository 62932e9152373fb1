//! The objective and gradient against values computed independently (exact, no whitening).
use pp_core::{Method, ObjectiveParams, PpObjective};
use pp_linalg::{Mat, Transitions};
use serde::Deserialize;

#[derive(Deserialize)]
struct Partition {
    states: Vec<Vec<f64>>,
    next_states: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct Case {
    description: String,
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    partitions: Vec<Partition>,
    value: f64,
    gradient: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct Cases {
    cases: Vec<Case>,
}

fn mat(rows: &[Vec<f64>]) -> Mat<f64> {
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

#[test]
fn objective_and_gradient_match_reference_vectors() {
    let cases: Cases = serde_json::from_str(include_str!("data/objective.json")).unwrap();
    assert_eq!(cases.cases.len(), 3);
    for case in &cases.cases {
        let mut b = Transitions::builder(case.a[0].len(), case.partitions.len());
        for (action, p) in case.partitions.iter().enumerate() {
            for (s, s2) in p.states.iter().zip(&p.next_states) {
                b.push(s, action, 0.0, s2, false).unwrap();
            }
        }
        let data = b.build().unwrap();
        let a = mat(&case.a);
        let want = mat(&case.gradient);
        for method in [Method::Exact, Method::Auto, Method::Truncated] {
            let e = PpObjective::new(&data, &ObjectiveParams::default().mass(1.0).method(method))
                .unwrap()
                .evaluate(a.as_ref())
                .unwrap();
            let rel = (e.value - case.value).abs() / case.value.abs();
            assert!(rel <= 1e-10, "{}: value {} vs {} ({rel:e})", case.description, e.value, case.value);
            let scale = case.gradient.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
            for i in 0..want.nrows() {
                for j in 0..want.ncols() {
                    let err = (e.gradient[(i, j)] - want[(i, j)]).abs() / scale;
                    assert!(
                        err <= 1e-10,
                        "{}: gradient[{i}][{j}] {} vs {} ({err:e})",
                        case.description,
                        e.gradient[(i, j)],
                        want[(i, j)]
                    );
                }
            }
        }
    }
}
