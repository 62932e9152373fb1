//! The command's `.csv` reader on arbitrary bytes: an error or a matrix of finite values
//! (and action ids below the limit), never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use pp_cli::io::{Format, MAX_ACTIONS, parse_actions, parse_matrix};

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = parse_matrix(Format::Csv, data) {
        assert!(m.nrows() > 0 && m.ncols() > 0);
        assert!((0..m.nrows()).all(|i| (0..m.ncols()).all(|j| m[(i, j)].is_finite())));
    }
    if let Ok(a) = parse_actions(Format::Csv, data) {
        assert!(!a.is_empty() && a.iter().all(|&x| x < MAX_ACTIONS));
    }
});
