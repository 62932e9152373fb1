//! The fit: whiten, plan the starts, minimise the objective from each, keep the lowest,
//! optionally orthonormalise, and scale the projected training states to the unit box
//! (paper §2).
//!
//! * the driver ([`fit`], [`fit_view`], [`fit_rows`]): one plan, one executor;
//! * the directions the action alone sets ([`FitParams::action_echo`](crate::FitParams::action_echo));
//! * the direction stopping rule the fit runs on top of both minimisers.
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
//! // How the map was made: the settings with every default resolved.
//! assert_eq!(trace.params.as_ref(), Some(params.check().unwrap().params()));
//! ```
mod driver;
mod echo;
mod stop;
#[cfg(test)]
pub(crate) mod tests;

pub use driver::{fit, fit_rows, fit_view};
