//! Basis functions, LSTDQ, LSPI and the greedy policy.
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pp_lspi::{Basis, GreedyPolicy, InitialPolicy, LspiParams, LstdqParams, RbfBasis, Termination};
use pyo3::prelude::*;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::map::transitions;
use crate::{actions, error, matrix, to_mat, to_numpy, values, vec_to_numpy};

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRbfBasis>()?;
    m.add_class::<PyGreedyPolicy>()?;
    m.add_function(wrap_pyfunction!(random_cover, m)?)?;
    m.add_function(wrap_pyfunction!(lstdq, m)?)?;
    m.add_function(wrap_pyfunction!(lspi, m)?)?;
    m.add_function(wrap_pyfunction!(rbf_basis_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(policy_from_json, m)?)?;
    Ok(())
}

/// Rows of a 2-D array as vectors.
fn rows(a: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Vec<Vec<f64>>> {
    let (_, c, v) = matrix(a, what)?;
    if c == 0 {
        return Ok(Vec::new());
    }
    Ok(v.chunks_exact(c).map(<[f64]>::to_vec).collect())
}

/// Radial basis functions per action (the Python class `RbfBasis` wraps it).
#[pyclass(name = "NativeRbfBasis", module = "predictive_projections._native", frozen)]
#[derive(Clone)]
pub struct PyRbfBasis {
    inner: RbfBasis,
}

#[pymethods]
impl PyRbfBasis {
    #[new]
    fn new(centres: PyReadonlyArray2<'_, f64>, sigma: f64, n_actions: usize) -> PyResult<Self> {
        let centres = rows(&centres, "centres")?;
        Ok(Self { inner: RbfBasis::new(centres, sigma, n_actions).map_err(error)? })
    }

    #[staticmethod]
    fn grid(levels: Vec<Vec<f64>>, sigma: f64, n_actions: usize) -> PyResult<Self> {
        Ok(Self { inner: RbfBasis::grid(&levels, sigma, n_actions).map_err(error)? })
    }

    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(error)
    }

    #[getter]
    fn sigma(&self) -> f64 {
        self.inner.sigma()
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
    fn n_basis_functions(&self) -> usize {
        self.inner.n_basis_functions()
    }

    #[getter]
    fn centres<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (k, d) = (self.inner.n_centres(), self.inner.n_features());
        let v = (0..k).filter_map(|i| self.inner.centre(i)).flatten().copied().collect();
        to_numpy(py, k, d, v)
    }

    /// `(n, n_basis_functions)` features of each row of `z` under its action.
    fn features<'py>(
        &self,
        py: Python<'py>,
        z: PyReadonlyArray2<'py, f64>,
        action_ids: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let a = actions(&action_ids)?;
        let n = z.shape()[0];
        if a.len() != n {
            return Err(error(format!("actions: {} action ids for {n} states; give one per row of Z", a.len())));
        }
        let basis = &self.inner;
        per_row(py, &z, basis.n_basis_functions(), |i, row| basis.features(row, a[i]))
    }
}

/// `f(i, row i)` for every row of `z`, without the GIL, stacked into an `(n, width)` array.
pub(crate) fn per_row<'py>(
    py: Python<'py>,
    z: &PyReadonlyArray2<'py, f64>,
    width: usize,
    f: impl Fn(usize, &[f64]) -> pp_lspi::Result<Vec<f64>> + Sync,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (n, c, v) = matrix(z, "Z")?;
    let out = py.detach(|| -> pp_lspi::Result<Vec<f64>> {
        let mut out = Vec::with_capacity(n * width);
        for i in 0..n {
            out.extend(f(i, &v[i * c..(i + 1) * c])?);
        }
        Ok(out)
    });
    to_numpy(py, n, width, out.map_err(error)?)
}

#[pyfunction]
fn rbf_basis_from_json(s: &str) -> PyResult<PyRbfBasis> {
    Ok(PyRbfBasis { inner: RbfBasis::from_json(s).map_err(error)? })
}

/// The random cover of `points` (Xoshiro256++ seeded with `seed`, as the examples use).
#[pyfunction]
fn random_cover<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    radius: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let p = to_mat(&points, "points")?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let centres = py.detach(|| pp_lspi::random_cover(p.as_ref(), radius, &mut rng)).map_err(error)?;
    let k = centres.len();
    to_numpy(py, k, p.ncols(), centres.into_iter().flatten().collect())
}

/// The greedy policy of weights over an RBF basis (the Python class `GreedyPolicy` wraps it).
#[pyclass(name = "NativeGreedyPolicy", module = "predictive_projections._native", frozen)]
pub struct PyGreedyPolicy {
    inner: GreedyPolicy<RbfBasis>,
}

#[pymethods]
impl PyGreedyPolicy {
    #[new]
    fn new(basis: &PyRbfBasis, weights: PyReadonlyArray1<'_, f64>) -> PyResult<Self> {
        let w = values(&weights, "weights")?.to_vec();
        Ok(Self { inner: GreedyPolicy::new(basis.inner.clone(), w).map_err(error)? })
    }

    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(error)
    }

    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_to_numpy(py, self.inner.weights().to_vec())
    }

    #[getter]
    fn basis(&self) -> PyRbfBasis {
        PyRbfBasis { inner: self.inner.basis().clone() }
    }

    #[getter]
    fn n_actions(&self) -> usize {
        self.inner.basis().n_actions()
    }

    fn act(&self, z: PyReadonlyArray1<'_, f64>) -> PyResult<usize> {
        self.inner.act(values(&z, "z")?).map_err(error)
    }

    /// The greedy action of every row, without the GIL.
    fn act_batch<'py>(&self, py: Python<'py>, z: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let (n, c, v) = matrix(&z, "Z")?;
        let policy = &self.inner;
        let out = py.detach(|| -> pp_lspi::Result<Vec<i64>> {
            let mut scratch = Vec::new();
            // Action ids are below 2^20 (the basis's size limit), so they fit an i64.
            (0..n).map(|i| policy.act_with(&v[i * c..(i + 1) * c], &mut scratch).map(|a| a as i64)).collect()
        });
        Ok(PyArray1::from_vec(py, out.map_err(error)?))
    }

    /// `(n, n_actions)` action values of every row, without the GIL.
    fn q_values<'py>(&self, py: Python<'py>, z: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let policy = &self.inner;
        per_row(py, &z, policy.basis().n_actions(), |_, row| policy.q_values(row))
    }
}

#[pyfunction]
fn policy_from_json(s: &str) -> PyResult<PyGreedyPolicy> {
    Ok(PyGreedyPolicy { inner: GreedyPolicy::from_json(s).map_err(error)? })
}

/// One LSTDQ solve for the greedy policy of `weights` (zero weights when `None`).
#[pyfunction]
#[pyo3(signature = (z, actions, rewards, z_next, terminal, basis, gamma, *, weights, ridge))]
#[allow(clippy::too_many_arguments)]
fn lstdq<'py>(
    py: Python<'py>,
    z: PyReadonlyArray2<'py, f64>,
    actions: PyReadonlyArray1<'py, i64>,
    rewards: PyReadonlyArray1<'py, f64>,
    z_next: PyReadonlyArray2<'py, f64>,
    terminal: PyReadonlyArray1<'py, bool>,
    basis: &PyRbfBasis,
    gamma: f64,
    weights: Option<PyReadonlyArray1<'py, f64>>,
    ridge: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let b = &basis.inner;
    let policy = match &weights {
        Some(w) => GreedyPolicy::new(b.clone(), values(w, "weights")?.to_vec()).map_err(error)?,
        None => GreedyPolicy::zero(b.clone()),
    };
    let params = LstdqParams::new(gamma).ridge(ridge);
    params.check().map_err(error)?;
    let data = transitions(&z, &z_next, &actions, Some(&rewards), Some(&terminal), Some(b.n_actions()))?;
    let solution = py
        .detach(|| {
            // The states' width is checked against the basis before the policy is asked, so
            // `act` cannot fail here; action 0 would be its answer to an empty block anyway.
            pp_lspi::lstdq(&data, b, |s: &[f64]| policy.act(s).unwrap_or(0), &params)
        })
        .map_err(error)?;
    Ok(vec_to_numpy(py, solution.weights))
}

/// The outcome of LSPI: `(policy, termination, iterations)`, each iteration's weights.
type LspiOutcome<'py> = (PyGreedyPolicy, String, Vec<Bound<'py, PyArray1<f64>>>);

/// Policy iteration.
#[pyfunction]
#[pyo3(signature = (z, actions, rewards, z_next, terminal, basis, gamma, *, max_iterations, epsilon, ridge, init))]
#[allow(clippy::too_many_arguments)]
fn lspi<'py>(
    py: Python<'py>,
    z: PyReadonlyArray2<'py, f64>,
    actions: PyReadonlyArray1<'py, i64>,
    rewards: PyReadonlyArray1<'py, f64>,
    z_next: PyReadonlyArray2<'py, f64>,
    terminal: PyReadonlyArray1<'py, bool>,
    basis: &PyRbfBasis,
    gamma: f64,
    max_iterations: usize,
    epsilon: f64,
    ridge: f64,
    init: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<LspiOutcome<'py>> {
    let init = match &init {
        Some(w) => InitialPolicy::Weights(values(w, "init")?.to_vec()),
        None => InitialPolicy::Zero,
    };
    let params = LspiParams::new(gamma).max_iterations(max_iterations).epsilon(epsilon).ridge(ridge).init(init);
    params.check().map_err(error)?;
    let b = basis.inner.clone();
    let data = transitions(&z, &z_next, &actions, Some(&rewards), Some(&terminal), Some(b.n_actions()))?;
    let result = py.detach(|| pp_lspi::lspi(&data, b, &params)).map_err(error)?;
    let termination = match result.termination {
        Termination::Converged { iterations } => format!("converged after {iterations} iterations"),
        Termination::MaxIterations => format!("stopped at max_iterations = {max_iterations}"),
        Termination::PolicyCycle { iterations, period } => {
            format!("policy cycle of period {period} after {iterations} iterations")
        }
    };
    let iterations = result.iterations.iter().map(|it| vec_to_numpy(py, it.weights.clone())).collect();
    Ok((PyGreedyPolicy { inner: result.policy }, termination, iterations))
}
