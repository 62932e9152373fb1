//! The fit, the baselines, the objective and the state map.
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pp_core::{
    Control, FitParams, FitProgress, Init, ObjectiveParams, PpObjective, Search, StateMap, fit_rows, fit_view,
};
use pp_linalg::{KeepComponents, MatRef, Transitions, TransitionsView, Whitening};
use pyo3::prelude::*;

use crate::{actions, error, mat_to_numpy, matrix, to_mat, values, vec_to_numpy};

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyStateMap>()?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(default_fit_params, m)?)?;
    m.add_function(wrap_pyfunction!(default_search, m)?)?;
    m.add_function(wrap_pyfunction!(baseline, m)?)?;
    m.add_function(wrap_pyfunction!(principal_components, m)?)?;
    m.add_function(wrap_pyfunction!(objective, m)?)?;
    m.add_function(wrap_pyfunction!(state_map_from_json, m)?)?;
    Ok(())
}

/// Transitions from the arrays (one copy of the states into faer's layout), with zero rewards
/// and no terminal flags unless given, and `n_actions` one above the largest action id.
pub(crate) fn transitions(
    states: &PyReadonlyArray2<'_, f64>,
    next_states: &PyReadonlyArray2<'_, f64>,
    action_ids: &PyReadonlyArray1<'_, i64>,
    rewards: Option<&PyReadonlyArray1<'_, f64>>,
    terminal: Option<&PyReadonlyArray1<'_, bool>>,
    n_actions: Option<usize>,
) -> PyResult<Transitions> {
    let s = to_mat(states, "states")?;
    let s2 = to_mat(next_states, "next_states")?;
    let a = actions(action_ids)?;
    let n = s.nrows();
    let r = match rewards {
        Some(r) => values(r, "rewards")?.to_vec(),
        None => vec![0.0; n],
    };
    let t = match terminal {
        Some(t) => values(t, "terminal")?.to_vec(),
        None => vec![false; n],
    };
    let n_actions = n_actions.unwrap_or_else(|| a.iter().max().map_or(0, |&m| m + 1));
    Transitions::new(s, a, r, s2, t, n_actions).map_err(error)
}

/// A fitted state map (the Python class `StateMap` wraps it).
#[pyclass(name = "NativeStateMap", module = "predictive_projections._native", frozen)]
pub struct PyStateMap {
    pub(crate) inner: StateMap,
}

#[pymethods]
impl PyStateMap {
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    #[getter]
    fn n_features(&self) -> usize {
        self.inner.n_features()
    }

    #[getter]
    fn n_components(&self) -> usize {
        self.inner.n_components()
    }

    #[getter]
    fn projection<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        mat_to_numpy(py, self.inner.projection())
    }

    /// The trace as JSON (`None` for a map nothing was minimised for).
    fn trace_json(&self) -> PyResult<Option<String>> {
        self.inner.trace().map(|t| serde_json::to_string(t).map_err(error)).transpose()
    }

    /// The trace's stop reasons in words (`FitStop`'s `Display`), beside the snake_case
    /// identifiers of `trace_json`: the fit's, the warm-start stage's (`None` without one)
    /// and each start's, in order; `None` for a map nothing was minimised for.
    fn stop_messages(&self) -> Option<(String, Option<String>, Vec<String>)> {
        self.inner.trace().map(|t| {
            let warm = t.warm_start.as_ref().map(|w| w.stop.to_string());
            (t.stop.to_string(), warm, t.starts.iter().map(|s| s.stop.to_string()).collect())
        })
    }

    /// `(n, d)` from `(n, D)`, without the GIL: `float64` rows read in place, `float32` or
    /// `uint8` rows a block at a time (no `float64` copy of them).
    fn transform<'py>(&self, py: Python<'py>, x: Frames<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let map = &self.inner;
        let z = match &x {
            Frames::F64(a) => {
                let (n, c, v) = matrix(a, "X")?;
                py.detach(|| map.transform(MatRef::from_row_major_slice(v, n, c)))
            }
            Frames::F32(a) => {
                let rows = frame_values(a, "X")?;
                py.detach(|| map.transform_rows(&rows))
            }
            Frames::U8(a) => {
                let rows = frame_values(a, "X")?;
                py.detach(|| map.transform_rows(&rows))
            }
        }
        .map_err(error)?;
        mat_to_numpy(py, z.as_ref())
    }

    /// The same state space turned to the principal axes of `mapped` (this map's transform
    /// of its training states).
    fn principal_axes(&self, py: Python<'_>, mapped: PyReadonlyArray2<'_, f64>) -> PyResult<PyStateMap> {
        let (n, c, v) = matrix(&mapped, "mapped")?;
        let inner = py.detach(|| self.inner.principal_axes(MatRef::from_row_major_slice(v, n, c))).map_err(error)?;
        Ok(PyStateMap { inner })
    }

    /// One row.
    fn transform_one<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let z = self.inner.transform_one(values(&x, "x")?).map_err(error)?;
        Ok(vec_to_numpy(py, z))
    }
}

#[pyfunction]
fn state_map_from_json(s: &str) -> PyResult<PyStateMap> {
    Ok(PyStateMap { inner: StateMap::from_json(s).map_err(error)? })
}

/// The settings of a fit to `n_components` dimensions with every default resolved
/// (`FitParams::check`), as `FitParams` JSON: what a fitted map's trace records, so no default
/// is copied into the Python layer.
#[pyfunction]
fn default_fit_params(n_components: usize) -> PyResult<String> {
    Ok(FitParams::new(n_components).check().map_err(error)?.params().to_json())
}

/// The search's settings with every default (`Search::default()`, its judge left to the
/// fit's rows) as JSON.
#[pyfunction]
fn default_search() -> String {
    serde_json::to_string(&Search::default()).expect("the search's settings always serialise")
}

/// A 2-D array of states in an element type the fit reads in place.
#[derive(FromPyObject)]
pub(crate) enum Frames<'py> {
    F64(PyReadonlyArray2<'py, f64>),
    F32(PyReadonlyArray2<'py, f32>),
    U8(PyReadonlyArray2<'py, u8>),
}

impl Frames<'_> {
    fn dtype(&self) -> &'static str {
        match self {
            Self::F64(_) => "float64",
            Self::F32(_) => "float32",
            Self::U8(_) => "uint8",
        }
    }
}

/// `(rows, cols)` and the row-major values of a C-contiguous 2-D array of any element type.
fn frame_values<'a, T: numpy::Element + pp_linalg::Element>(
    a: &'a PyReadonlyArray2<'_, T>,
    what: &str,
) -> PyResult<pp_linalg::RowMajor<'a, T>> {
    let (n, c, v) = matrix(a, what)?;
    pp_linalg::RowMajor::new(v, n, c).map_err(error)
}

/// The fit. `params` is a `FitParams` as JSON (checked here, with errors that name the
/// setting); `init_matrix`, when given, is the start `Init::Given` (arrays travel apart from
/// the JSON). `states` and `next_states` are C-contiguous `float64`, `float32` or `uint8`
/// arrays of one dtype, read in place (a memory-mapped array too): `float64` through
/// `fit_view`, the others a block of rows at a time through `fit_rows`. `observer(evaluations,
/// max_evals, value)` runs after every evaluation of the objective with the GIL held, and a
/// false result, an exception from it or a pending signal (Ctrl-C) stops the fit.
#[pyfunction]
#[pyo3(signature = (states, next_states, actions, params, *, init_matrix=None, rewards=None, observer=None))]
fn fit(
    states: Frames<'_>,
    next_states: Frames<'_>,
    actions: PyReadonlyArray1<'_, i64>,
    params: &str,
    init_matrix: Option<PyReadonlyArray2<'_, f64>>,
    rewards: Option<PyReadonlyArray1<'_, f64>>,
    observer: Option<Py<PyAny>>,
) -> PyResult<PyStateMap> {
    let py = actions.py();
    let mut params = FitParams::from_json(params).map_err(error)?;
    if let Some(a) = &init_matrix {
        params = params.init(Init::Given(to_mat(a, "init")?));
    }
    params.check().map_err(error)?;
    let a = crate::actions(&actions)?;
    let n = a.len();
    let r = match &rewards {
        Some(r) => values(r, "rewards")?.to_vec(),
        None => vec![0.0; n],
    };
    let terminal = vec![false; n];
    let n_actions = a.iter().max().map_or(0, |&m| m + 1);
    let mut raised: Option<PyErr> = None;
    let mut watch = |p: &FitProgress| {
        Python::attach(|py| {
            let verdict = py.check_signals().and_then(|()| match &observer {
                Some(f) => {
                    let r = f.bind(py).call1((p.evaluations, p.max_evals, p.value))?;
                    Ok(r.is_none() || r.is_truthy()?)
                }
                None => Ok(true),
            });
            match verdict {
                Ok(true) => Control::Continue,
                Ok(false) => Control::Stop,
                Err(e) => {
                    raised = Some(e);
                    Control::Stop
                }
            }
        })
    };
    // The states are read in place (row-major views of the caller's arrays): the fit's only
    // copy is the whitened one it works on.
    let result = match (&states, &next_states) {
        (Frames::F64(s), Frames::F64(s2)) => {
            let (n, width, s) = matrix(s, "states")?;
            let (n2, width2, s2) = matrix(s2, "next_states")?;
            let data = TransitionsView::new(
                MatRef::from_row_major_slice(s, n, width),
                &a,
                &r,
                MatRef::from_row_major_slice(s2, n2, width2),
                &terminal,
                n_actions,
            )
            .map_err(error)?;
            py.detach(|| fit_view(data, &params, &mut watch))
        }
        (Frames::F32(s), Frames::F32(s2)) => {
            let (s, s2) = (frame_values(s, "states")?, frame_values(s2, "next_states")?);
            py.detach(|| fit_rows(&s, &s2, &a, &r, &params, &mut watch))
        }
        (Frames::U8(s), Frames::U8(s2)) => {
            let (s, s2) = (frame_values(s, "states")?, frame_values(s2, "next_states")?);
            py.detach(|| fit_rows(&s, &s2, &a, &r, &params, &mut watch))
        }
        (s, s2) => {
            return Err(error(format!(
                "states and next_states: one dtype for both (float64, float32 or uint8), got {} and {}",
                s.dtype(),
                s2.dtype()
            )));
        }
    };
    if let Some(e) = raised {
        return Err(e);
    }
    Ok(PyStateMap { inner: result.map_err(error)? })
}

/// A closed-form baseline: "linear", "tica" or "pca"; `whitening` the JSON of the
/// whitening's `KeepComponents` for "linear" and "tica" (every non-null direction when None).
#[pyfunction]
#[pyo3(signature = (method, states, next_states, actions, n_components, whitening=None))]
fn baseline(
    py: Python<'_>,
    method: &str,
    states: PyReadonlyArray2<'_, f64>,
    next_states: PyReadonlyArray2<'_, f64>,
    actions: PyReadonlyArray1<'_, i64>,
    n_components: usize,
    whitening: Option<&str>,
) -> PyResult<PyStateMap> {
    // The whitening travels as the JSON of `KeepComponents` ("all", {"count": k}, ...).
    let keep: KeepComponents = match whitening {
        Some(json) => serde_json::from_str(json).map_err(|e| error(format!("whitening: {e}")))?,
        None => KeepComponents::All,
    };
    if method == "pca" && whitening.is_some() {
        return Err(error(
            "whitening: applies to \"linear\" and \"tica\" (\"pca\" keeps the n_components leading components)",
        ));
    }
    let data = transitions(&states, &next_states, &actions, None, None, None)?;
    let inner = py
        .detach(|| match method {
            "linear" => Ok(StateMap::linear_predictive_with(&data, n_components, keep)),
            "tica" => Ok(StateMap::tica_with(&data, n_components, keep)),
            "pca" => Ok(StateMap::principal_components(&data, n_components)),
            other => Err(format!("method: unknown baseline '{other}': use \"linear\", \"tica\" or \"pca\"")),
        })
        .map_err(error)?
        .map_err(error)?;
    Ok(PyStateMap { inner })
}

/// The PCA baseline on states alone.
#[pyfunction]
fn principal_components(
    py: Python<'_>,
    states: PyReadonlyArray2<'_, f64>,
    n_components: usize,
) -> PyResult<PyStateMap> {
    let s = to_mat(&states, "states")?;
    let n = s.nrows();
    let data = Transitions::new(s.clone(), vec![0; n], vec![0.0; n], s, vec![false; n], 1).map_err(error)?;
    let inner = py.detach(|| StateMap::principal_components(&data, n_components)).map_err(error)?;
    Ok(PyStateMap { inner })
}

/// `(value, gradient)` of the objective at `a` with the settings `params` (an
/// `ObjectiveParams` as JSON, checked here), whitening the states first if asked (as
/// `pp objective` does).
#[pyfunction]
#[pyo3(signature = (states, next_states, actions, a, *, params, whiten))]
fn objective<'py>(
    states: PyReadonlyArray2<'py, f64>,
    next_states: PyReadonlyArray2<'py, f64>,
    actions: PyReadonlyArray1<'py, i64>,
    a: PyReadonlyArray2<'py, f64>,
    params: &str,
    whiten: bool,
) -> PyResult<(f64, Bound<'py, PyArray2<f64>>)> {
    let py = states.py();
    let params: ObjectiveParams =
        serde_json::from_str(params).map_err(|e| error(format!("objective settings: {e}")))?;
    let raw = transitions(&states, &next_states, &actions, None, None, None)?;
    let a = to_mat(&a, "A")?;
    let evaluation = py
        .detach(|| -> pp_core::Result<pp_core::Evaluation> {
            let data = if whiten {
                let w = Whitening::fit(raw.states(), KeepComponents::All)?;
                raw.try_map_states(|m| w.apply(m))?
            } else {
                raw
            };
            PpObjective::new(&data, &params)?.evaluate(a.as_ref())
        })
        .map_err(error)?;
    Ok((evaluation.value, mat_to_numpy(py, evaluation.gradient.as_ref())?))
}
