//! Rendered frames: the grey conversion of `gymnasium.wrappers.GrayscaleObservation`, the same
//! pixels to the bit, without its three `float64` arrays the size of the frame.
use numpy::ndarray::{Array2, Axis, Zip};
use numpy::{PyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::error;

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(grayscale, m)?)?;
    Ok(())
}

/// Gymnasium's weights of red, green and blue.
const WEIGHTS: [f64; 3] = [0.2125, 0.7154, 0.0721];

/// One pixel's grey value as Gymnasium computes it: the products in `float64`, summed in
/// channel order, truncated to `uint8` (the weights sum to 1, so the sum stays in `[0, 255]`).
fn grey(r: u8, g: u8, b: u8) -> u8 {
    let v = (f64::from(r) * WEIGHTS[0] + f64::from(g) * WEIGHTS[1]) + f64::from(b) * WEIGHTS[2];
    v as u8
}

/// `(H, W, 3)` `uint8` RGB frame (any strides, as `env.render()` returns it) -> `(H, W)` grey.
#[pyfunction]
fn grayscale<'py>(py: Python<'py>, frame: PyReadonlyArray3<'py, u8>) -> PyResult<Bound<'py, PyArray2<u8>>> {
    let shape = frame.shape();
    if shape[2] != 3 {
        return Err(error(format!("grayscale: expected an RGB frame of shape (height, width, 3), got {shape:?}")));
    }
    let mut out = Array2::<u8>::zeros((shape[0], shape[1]));
    // `as_slice` also takes a Fortran-ordered array: only a C-ordered one is read as one slice.
    match (frame.is_c_contiguous().then(|| frame.as_slice().ok()).flatten(), out.as_slice_mut()) {
        (Some(rgb), Some(o)) => o.iter_mut().zip(rgb.chunks_exact(3)).for_each(|(o, p)| *o = grey(p[0], p[1], p[2])),
        _ => Zip::from(&mut out).and(frame.as_array().lanes(Axis(2))).for_each(|o, p| *o = grey(p[0], p[1], p[2])),
    }
    Ok(PyArray2::from_owned_array(py, out))
}
