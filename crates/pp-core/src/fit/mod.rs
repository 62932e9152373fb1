//! The fit: whiten, plan the starts, minimise the objective from each, keep the lowest,
//! optionally orthonormalise, and scale the projected training states to the unit box
//! (paper §2).
//!
//! * [`params`]: the settings as one value, [`FitParams`] (serialisable, checked);
//! * [`trace`]: what a fit did, [`FitTrace`], recorded in the map it returns;
//! * the driver ([`fit`], [`fit_with_observer`], [`fit_view`]).
//!
//! ```
//! use pp_core::{FitParams, fit};
//! use pp_linalg::{Mat, Transitions};
//! // A slow rotation in the first two coordinates, noise in the third.
//! let n = 120;
//! let s = Mat::from_fn(n, 3, |i, j| match j { 0 => (i as f64 * 0.3).cos(), 1 => (i as f64 * 0.3).sin(), _ => ((i * 7919) % 13) as f64 / 13.0 });
//! let s2 = Mat::from_fn(n, 3, |i, j| s[((i + 1) % n, j)]);
//! let data = Transitions::new(s, vec![0; n], vec![0.0; n], s2, vec![false; n], 1).unwrap();
//! let params = FitParams::new(2).max_evals(30);
//! let map = fit(&data, &params).unwrap();
//! let z = map.transform(data.states()).unwrap();
//! assert_eq!((z.nrows(), z.ncols()), (n, 2));
//! let trace = map.trace().expect("a fitted map has a trace");
//! assert!(trace.final_value <= trace.initial_value);
//! assert_eq!(trace.params.as_ref(), Some(&params)); // how the map was made
//! ```
mod driver;
mod echo;
pub mod params;
#[cfg(test)]
pub(crate) mod tests;
pub mod trace;

pub use driver::{fit, fit_rows, fit_view, fit_with_observer, fit_with_progress};
pub use params::{
    DEFAULT_DIRECTION_TOL, DEFAULT_MAX_EVALS, DEFAULT_RESTARTS, DEFAULT_REWARD_START, DEFAULT_ROWS, DEFAULT_SEARCH,
    DEFAULT_WHITENING, FitParams, Init, PAPER_CONDITIONING, PAPER_ECHO_SHARE, PAPER_TOLERANCE, REWARD_LEAD_FACTOR,
    Rows, Search, WarmStart,
};
pub use trace::{
    ActionEchoTrace, FitProgress, FitStart, FitStartSummary, FitStop, FitTrace, PaperVerdict, ScreenedStart,
    SearchTrace, WarmStartTrace,
};
