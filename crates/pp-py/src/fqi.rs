//! Fitted Q iteration with extremely randomized trees and its forest policy.
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pp_lspi::{ForestPolicy, FqiParams, Policy};
use pyo3::prelude::*;

use crate::map::transitions;
use crate::rl::per_row;
use crate::{error, matrix, values};

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyForestPolicy>()?;
    m.add_function(wrap_pyfunction!(fqi, m)?)?;
    m.add_function(wrap_pyfunction!(forest_policy_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(forest_policy_join, m)?)?;
    Ok(())
}

/// The greedy policy of one forest per action (the Python class `ForestPolicy` wraps it).
#[pyclass(name = "NativeForestPolicy", module = "predictive_projections._native", frozen)]
pub struct PyForestPolicy {
    inner: ForestPolicy,
}

#[pymethods]
impl PyForestPolicy {
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(error)
    }

    #[getter]
    fn n_actions(&self) -> usize {
        self.inner.n_actions()
    }

    #[getter]
    fn n_features(&self) -> usize {
        self.inner.n_features()
    }

    #[getter]
    fn n_trees(&self) -> usize {
        self.inner.forests()[0].trees().len()
    }

    fn act(&self, z: PyReadonlyArray1<'_, f64>) -> PyResult<usize> {
        self.inner.act(values(&z, "z")?).map_err(error)
    }

    /// The greedy action of every row, without the GIL.
    fn act_batch<'py>(&self, py: Python<'py>, z: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let (n, c, v) = matrix(&z, "Z")?;
        let policy = &self.inner;
        let out = py.detach(|| -> pp_lspi::Result<Vec<i64>> {
            // Action ids are below the number of forests, which fits an i64.
            (0..n).map(|i| policy.act(&v[i * c..(i + 1) * c]).map(|a| a as i64)).collect()
        });
        Ok(PyArray1::from_vec(py, out.map_err(error)?))
    }

    /// `(n, n_actions)` action values of every row, without the GIL.
    fn q_values<'py>(&self, py: Python<'py>, z: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let policy = &self.inner;
        per_row(py, &z, policy.n_actions(), |_, row| policy.q_values(row))
    }
}

#[pyfunction]
fn forest_policy_from_json(s: &str) -> PyResult<PyForestPolicy> {
    Ok(PyForestPolicy { inner: ForestPolicy::from_json(s).map_err(error)? })
}

/// The policies' forests joined, action by action (`ForestPolicy::join`).
#[pyfunction]
fn forest_policy_join(policies: Vec<PyRef<'_, PyForestPolicy>>) -> PyResult<PyForestPolicy> {
    let all: Vec<&ForestPolicy> = policies.iter().map(|p| &p.inner).collect();
    Ok(PyForestPolicy { inner: ForestPolicy::join(&all).map_err(error)? })
}

/// One build's record: `(sweeps, change, converged, mean_leaves)`.
type Stage = (usize, f64, bool, f64);

/// Fitted Q iteration: `(policy, stages)`.
#[pyfunction]
#[pyo3(signature = (z, actions, rewards, z_next, terminal, n_actions, gamma, *, trees, min_leaf, rebuilds, max_sweeps, tolerance, seed))]
#[allow(clippy::too_many_arguments)]
fn fqi<'py>(
    py: Python<'py>,
    z: PyReadonlyArray2<'py, f64>,
    actions: PyReadonlyArray1<'py, i64>,
    rewards: PyReadonlyArray1<'py, f64>,
    z_next: PyReadonlyArray2<'py, f64>,
    terminal: PyReadonlyArray1<'py, bool>,
    n_actions: Option<usize>,
    gamma: f64,
    trees: usize,
    min_leaf: usize,
    rebuilds: usize,
    max_sweeps: usize,
    tolerance: f64,
    seed: u64,
) -> PyResult<(PyForestPolicy, Vec<Stage>)> {
    let params = FqiParams::new(gamma)
        .trees(trees)
        .min_leaf(min_leaf)
        .rebuilds(rebuilds)
        .max_sweeps(max_sweeps)
        .tolerance(tolerance)
        .seed(seed);
    params.check().map_err(error)?;
    let data = transitions(&z, &z_next, &actions, Some(&rewards), Some(&terminal), n_actions)?;
    let result = py.detach(|| pp_lspi::fqi(&data, &params)).map_err(error)?;
    let stages = result.stages.iter().map(|s| (s.sweeps, s.change, s.converged, s.mean_leaves)).collect();
    Ok((PyForestPolicy { inner: result.policy }, stages))
}
