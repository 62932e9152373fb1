//! The extension module of the Python package `predictive_projections`.
//!
//! A thin layer over the crates: it takes C-contiguous `float64`/`int64` numpy arrays (states
//! for the fit and the state map also `float32`/`uint8`, read in place; the package's Python
//! code converts anything else once), releases the GIL for the numerical
//! work, and turns every library error into `PredictiveProjectionError`, a `ValueError`.
//! The Python API, its defaults and its documentation live in `python/predictive_projections`.
use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

mod envs;
mod fqi;
mod frames;
mod map;
mod rl;

create_exception!(
    predictive_projections,
    PredictiveProjectionError,
    PyValueError,
    "Bad input to predictive projections (a `ValueError`): the message says what was wrong and how to fix it."
);

/// The library's one-line message as a Python exception.
pub(crate) fn error(e: impl std::fmt::Display) -> PyErr {
    PredictiveProjectionError::new_err(e.to_string())
}

/// The values of a C-contiguous array (the Python layer makes every array contiguous).
pub(crate) fn values<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
    what: &str,
) -> PyResult<&'a [T]> {
    // `as_slice` also takes a Fortran-ordered array, whose values it would give in column order.
    let c_ordered = a.is_c_contiguous().then(|| a.as_slice().ok()).flatten();
    c_ordered.ok_or_else(|| error(format!("{what}: expected a C-contiguous array")))
}

/// `(rows, cols)` and the row-major values of a 2-D array.
pub(crate) fn matrix<'a, T: numpy::Element>(
    a: &'a PyReadonlyArray2<'_, T>,
    what: &str,
) -> PyResult<(usize, usize, &'a [T])> {
    let shape = a.shape();
    Ok((shape[0], shape[1], values(a, what)?))
}

/// A column-major faer matrix from a 2-D array (one copy).
pub(crate) fn to_mat(a: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<faer::Mat<f64>> {
    let (n, c, v) = matrix(a, what)?;
    Ok(pp_linalg::from_row_major(n, c, v))
}

/// Action ids from an `int64` array; the Python layer has already rejected fractional values.
pub(crate) fn actions(a: &PyReadonlyArray1<'_, i64>) -> PyResult<Vec<usize>> {
    values(a, "actions")?
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            usize::try_from(x).map_err(|_| {
                error(format!("actions: element [{i}] is {x}, which is negative; action ids are 0, 1, 2, ..."))
            })
        })
        .collect()
}

/// A numpy `(n, c)` array from row-major values.
pub(crate) fn to_numpy<'py>(py: Python<'py>, n: usize, c: usize, v: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let a = Array2::from_shape_vec((n, c), v).map_err(error)?;
    Ok(PyArray2::from_owned_array(py, a))
}

/// A numpy array from a faer matrix.
pub(crate) fn mat_to_numpy<'py>(py: Python<'py>, m: faer::MatRef<'_, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    to_numpy(py, m.nrows(), m.ncols(), pp_linalg::to_row_major(m))
}

/// A 1-D numpy array.
pub(crate) fn vec_to_numpy<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, v)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PredictiveProjectionError", m.py().get_type::<PredictiveProjectionError>())?;
    use pp_core::{FitParams, ObjectiveParams};
    // The defaults the settings' JSON states (no value copied here).
    let defaults: serde_json::Value =
        serde_json::from_str(&FitParams::new(1).to_json()).expect("the fit's settings are JSON");
    m.add("DEFAULT_MASS", ObjectiveParams::DEFAULT_MASS)?;
    m.add("DEFAULT_TOLERANCE", ObjectiveParams::DEFAULT_TOLERANCE)?;
    m.add("DEFAULT_MAX_EVALS", FitParams::DEFAULT_MAX_EVALS)?;
    m.add("DEFAULT_RESTARTS", defaults["restarts"].as_u64().unwrap_or_default())?;
    m.add("DEFAULT_DIRECTION_TOL", FitParams::DEFAULT_DIRECTION_TOL)?;
    m.add("DEFAULT_REWARD_WEIGHT", ObjectiveParams::DEFAULT_REWARD_WEIGHT)?;
    m.add("DEFAULT_REWARD_START", defaults["reward_start"].as_bool().unwrap_or(true))?;
    m.add("REWARD_LEAD_FACTOR", FitParams::REWARD_LEAD_FACTOR)?;
    m.add("DEFAULT_OVERSAMPLING", pp_linalg::DEFAULT_OVERSAMPLING)?;
    m.add("DEFAULT_EPSILON", pp_lspi::DEFAULT_EPSILON)?;
    m.add("DEFAULT_MAX_ITERATIONS", pp_lspi::DEFAULT_MAX_ITERATIONS)?;
    m.add("DEFAULT_RIDGE", pp_lspi::DEFAULT_RIDGE)?;
    m.add("DEFAULT_TREES", pp_lspi::DEFAULT_TREES)?;
    m.add("DEFAULT_MIN_LEAF", pp_lspi::DEFAULT_MIN_LEAF)?;
    m.add("DEFAULT_REBUILDS", pp_lspi::DEFAULT_REBUILDS)?;
    m.add("DEFAULT_MAX_SWEEPS", pp_lspi::DEFAULT_MAX_SWEEPS)?;
    m.add("DEFAULT_FQI_TOLERANCE", pp_lspi::DEFAULT_TOLERANCE)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    map::register(m)?;
    rl::register(m)?;
    fqi::register(m)?;
    envs::register(m)?;
    frames::register(m)?;
    Ok(())
}
