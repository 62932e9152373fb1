//! Every serde type of the crate checks itself when it is read: a file whose parts disagree,
//! or whose numbers cannot be right, is an error that says what disagrees, never a value that
//! panics or computes NaN later.
use pp_linalg::{KeepComponents, Mat, Pca, Transitions, UnitBox, Whitening};
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

/// A valid PCA of 3-D data keeping 2 components, as `to_json` would write it.
fn pca() -> Value {
    json!({
        "mean": [1.0, 2.0, 3.0],
        "components": [[1.0, 0.0, 0.0], [0.0, 0.6, 0.8]],
        "variances": [4.0, 1.0],
        "total_variance": 6.0,
        "dropped": 0
    })
}

/// `base` with `field` replaced by `value`.
fn with(mut base: Value, field: &str, value: Value) -> Value {
    base[field] = value;
    base
}

/// The error message of reading `v` as `T` (which must fail).
fn error<T: DeserializeOwned + std::fmt::Debug>(v: &Value) -> String {
    serde_json::from_str::<T>(&v.to_string()).unwrap_err().to_string()
}

fn assert_error<T: DeserializeOwned + std::fmt::Debug>(v: &Value, expected: &str) {
    let e = error::<T>(v);
    assert!(e.contains(expected), "expected {expected:?} in {e:?}");
}

#[test]
fn valid_values_read_back() {
    let p: Pca = serde_json::from_value(pca()).unwrap();
    assert_eq!((p.n_features(), p.n_components()), (3, 2));
    let back: Value = serde_json::to_value(&p).unwrap();
    assert_eq!(back, pca());
    let w: Whitening = serde_json::from_value(json!({ "pca": pca() })).unwrap();
    let y = w.apply(Mat::from_fn(1, 3, |_, j| [3.0, 2.0, 3.0][j]).as_ref()).unwrap();
    assert_eq!((y[(0, 0)], y[(0, 1)]), (1.0, 0.0));
    let b: UnitBox = serde_json::from_value(json!({ "min": [0.0, 5.0], "max": [1.0, 5.0] })).unwrap();
    assert_eq!(b.n_components(), 2);
}

#[test]
fn pca_shapes_must_agree() {
    // The mean one entry longer than the components are wide.
    assert_error::<Pca>(
        &with(pca(), "mean", json!([1.0, 2.0, 3.0, 4.0])),
        "PCA components width: found 3, expected 4 (one column per entry of the mean)",
    );
    assert_error::<Pca>(
        &with(pca(), "variances", json!([4.0, 1.0, 0.5])),
        "PCA variances length: found 3, expected 2 (one per component",
    );
    assert_error::<Pca>(&with(pca(), "variances", json!([4.0])), "PCA variances length: found 1, expected 2");
    assert_error::<Pca>(&with(pca(), "dropped", json!(2)), "PCA kept plus dropped directions: found 4, expected 3");
    assert_error::<Pca>(&with(pca(), "dropped", json!(u64::MAX)), "PCA kept plus dropped directions");
    assert_error::<Pca>(&with(pca(), "components", json!([])), "PCA components: the input is empty");
    let empty = with(with(pca(), "mean", json!([])), "components", json!([[], []]));
    assert_error::<Pca>(&empty, "PCA mean: the input is empty");
    // Ragged component rows are caught while the matrix is read.
    assert_error::<Pca>(
        &with(pca(), "components", json!([[1.0, 0.0, 0.0], [0.0, 1.0]])),
        "matrix row 1 has 2 values but row 0 has 3",
    );
}

#[test]
fn pca_numbers_must_be_possible() {
    for bad in [0.0, -1.0] {
        assert_error::<Pca>(
            &with(pca(), "variances", json!([4.0, bad])),
            &format!("PCA variances[1] is {bad}; it must be positive and finite"),
        );
    }
    assert_error::<Pca>(
        &with(pca(), "total_variance", json!(4.5)),
        "PCA total variance is 4.5; it must be finite and at least the sum of the kept variances",
    );
    assert_error::<Pca>(&with(pca(), "total_variance", json!(-1.0)), "PCA total variance is -1");
    // JSON has no NaN or infinity: a number too large for f64 is already a parse error.
    let text = pca().to_string().replace("[1.0,2.0,3.0]", "[1.0,2.0,1e999]");
    assert!(text.contains("1e999"), "{text}");
    assert!(serde_json::from_str::<Pca>(&text).is_err());
    // `null` where a number belongs (what serde_json writes for NaN).
    assert_error::<Pca>(&with(pca(), "variances", json!([4.0, null])), "invalid type: null");
    assert_error::<Pca>(&with(pca(), "components", json!([[1.0, 0.0, null], [0.0, 1.0, 0.0]])), "invalid type: null");
}

#[test]
fn whitening_checks_its_pca() {
    let corrupt = json!({ "pca": with(pca(), "mean", json!([1.0, 2.0, 3.0, 4.0])) });
    assert_error::<Whitening>(&corrupt, "PCA components width: found 3, expected 4");
    let corrupt = json!({ "pca": with(pca(), "variances", json!([4.0, -2.0])) });
    assert_error::<Whitening>(&corrupt, "PCA variances[1] is -2");
}

#[test]
fn unit_box_ranges_must_be_non_empty_and_agree() {
    assert_error::<UnitBox>(
        &json!({ "min": [0.0, 1.0], "max": [1.0] }),
        "unit-box maxima: found 1, expected 2 (one per minimum)",
    );
    assert_error::<UnitBox>(
        &json!({ "min": [0.0, 2.0], "max": [1.0, 1.5] }),
        "unit-box coordinate 1 has the range [2, 1.5], which is empty",
    );
    assert_error::<UnitBox>(&json!({ "min": [0.0, null], "max": [1.0, 1.5] }), "invalid type: null");
    assert!(serde_json::from_str::<UnitBox>(r#"{"min": [-1e999], "max": [1.0]}"#).is_err());
    assert_error::<UnitBox>(&json!({ "min": [0.0] }), "missing field `max`");
}

#[test]
fn transitions_are_checked_like_new() {
    let t = json!({
        "states": [[0.0, 1.0], [1.0, 2.0]],
        "actions": [0, 1],
        "rewards": [0.0, 1.0],
        "next_states": [[1.0, 2.0], [2.0, 3.0]],
        "terminal": [false, true],
        "n_actions": 2
    });
    let ok: Transitions = serde_json::from_value(t.clone()).unwrap();
    assert_eq!((ok.len(), ok.n_features()), (2, 2));
    assert_error::<Transitions>(&with(t.clone(), "actions", json!([0, 2])), "action 2 at row 1 is not below");
    assert_error::<Transitions>(&with(t.clone(), "rewards", json!([0.0])), "rewards: expected 2 rows, found 1");
    assert_error::<Transitions>(
        &with(t.clone(), "next_states", json!([[1.0], [2.0]])),
        "next states: expected 2 columns, found 1",
    );
    assert_error::<Transitions>(&with(t, "states", json!([])), "states: the input is empty");
}

#[test]
fn fitted_values_pass_their_checks() {
    // Full rank, rank deficient (a constant and a repeated column) and fewer samples than
    // columns: whatever `fit` returns must read back.
    let full = Mat::from_fn(60, 3, |i, j| ((i * 7 + j * 13) % 11) as f64 * (j + 1) as f64 + (i as f64 * 0.3).sin());
    let deficient = Mat::from_fn(40, 4, |i, j| match j {
        2 => 4.0,
        3 => full[(i, 0)],
        _ => full[(i, j)],
    });
    let wide = Mat::from_fn(3, 6, |i, j| ((i + 1) * (j + 2)) as f64 + (i * j * j) as f64);
    for x in [full, deficient, wide] {
        let w = Whitening::fit(x.as_ref(), KeepComponents::All).unwrap();
        let back: Whitening = serde_json::from_str(&serde_json::to_string(&w).unwrap()).unwrap();
        assert_eq!(back.pca().variances(), w.pca().variances());
        let b = UnitBox::fit(x.as_ref()).unwrap();
        assert_eq!(serde_json::from_str::<UnitBox>(&serde_json::to_string(&b).unwrap()).unwrap(), b);
    }
}
