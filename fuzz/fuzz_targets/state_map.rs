//! A saved state map on arbitrary text: `StateMap::from_json` is an error, or a map whose
//! `transform` (and affine form) takes observations of its width without a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use pp_core::StateMap;
use pp_linalg::Mat;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(map) = StateMap::from_json(text) else { return };
    let (dim, d) = (map.n_features(), map.n_components());
    let x = Mat::from_fn(3, dim, |i, j| (i as f64 - 1.0) * 0.5 + j as f64 * 0.25);
    if let Ok(z) = map.transform(x.as_ref()) {
        assert_eq!((z.nrows(), z.ncols()), (3, d));
    }
    let _ = map.transform_one(&vec![0.5; dim]);
    let affine = map.affine();
    let mut z = vec![0.0; affine.n_components()];
    let _ = affine.apply(&vec![0.5; dim], &mut z);
    // A width the map does not take is an error, not a panic.
    assert!(map.transform(Mat::<f64>::zeros(1, dim + 1).as_ref()).is_err());
});
