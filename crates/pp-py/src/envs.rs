//! The paper's environments (the pendulum, the noisy-mixed pendulum, the simulated Create
//! robot) behind one class, for the Gymnasium environments of `predictive_projections.envs`.
use numpy::ndarray::{Array2, Array3};
use numpy::{PyArray1, PyArray2, PyArray3};
use pp_envs::create::SimCreate;
use pp_envs::{Env, NoisyMixed, PAPER_NOISE_DIMS, PAPER_NOISE_VAR, Pendulum, Step};
use pyo3::prelude::*;

use crate::{error, to_numpy};

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add("PAPER_NOISE_DIMS", PAPER_NOISE_DIMS)?;
    m.add("PAPER_NOISE_VAR", PAPER_NOISE_VAR)?;
    m.add_function(wrap_pyfunction!(rust_rollout, m)?)?;
    Ok(())
}

/// The environments the package exposes.
#[derive(Debug, Clone)]
enum Inner {
    Pendulum(Pendulum),
    Noisy(Box<NoisyMixed<Pendulum>>),
    Create(Box<SimCreate>),
}

impl Inner {
    fn env(&mut self) -> &mut dyn Env {
        match self {
            Inner::Pendulum(e) => e,
            Inner::Noisy(e) => e.as_mut(),
            Inner::Create(e) => e.as_mut(),
        }
    }

    fn env_ref(&self) -> &dyn Env {
        match self {
            Inner::Pendulum(e) => e,
            Inner::Noisy(e) => e.as_ref(),
            Inner::Create(e) => e.as_ref(),
        }
    }

    /// Whether a step is slow enough (the robot renders a frame) to release the GIL for it.
    fn slow(&self) -> bool {
        matches!(self, Inner::Create(_))
    }
}

/// Builds an environment by name: `"pendulum"`, `"noisy_pendulum"` or `"create"`.
fn build(kind: &str, noise_dims: usize, noise_var: f64, mix_seed: u64) -> PyResult<Inner> {
    match kind {
        "pendulum" => Ok(Inner::Pendulum(Pendulum::new())),
        "noisy_pendulum" => Ok(Inner::Noisy(Box::new(
            NoisyMixed::new(Pendulum::new(), noise_dims, noise_var, mix_seed).map_err(error)?,
        ))),
        "create" => Ok(Inner::Create(Box::new(SimCreate::new()))),
        other => Err(error(format!(
            "unknown environment {other:?}; expected \"pendulum\", \"noisy_pendulum\" or \"create\""
        ))),
    }
}

/// A Rust environment (the Python classes of `predictive_projections.envs` wrap it).
#[pyclass(name = "NativeEnv", module = "predictive_projections._native")]
pub struct PyEnv {
    inner: Inner,
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (kind, noise_dims=PAPER_NOISE_DIMS, noise_var=PAPER_NOISE_VAR, mix_seed=0))]
    fn new(kind: &str, noise_dims: usize, noise_var: f64, mix_seed: u64) -> PyResult<Self> {
        Ok(Self { inner: build(kind, noise_dims, noise_var, mix_seed)? })
    }

    /// A copy in the same state, random stream included (`copy.copy` / `copy.deepcopy`).
    fn __copy__(&self) -> Self {
        Self { inner: self.inner.clone() }
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.__copy__()
    }

    #[getter]
    fn n_actions(&self) -> usize {
        self.inner.env_ref().n_actions()
    }

    #[getter]
    fn n_features(&self) -> usize {
        self.inner.env_ref().n_features()
    }

    /// The length of `true_state`: 2 for the pendulums, 3 for the robot.
    #[getter]
    fn true_state_size(&self) -> usize {
        match self.inner {
            Inner::Create(_) => 3,
            _ => 2,
        }
    }

    /// `(height, width)` of the camera frame, for the robot; `None` otherwise.
    #[getter]
    fn frame_shape(&self) -> Option<(usize, usize)> {
        match &self.inner {
            Inner::Create(c) => {
                let p = c.pipeline();
                Some((p.in_height(), p.in_width()))
            }
            _ => None,
        }
    }

    /// The mixing matrix of the noisy pendulum; `None` otherwise.
    #[getter]
    fn mixing<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        match &self.inner {
            Inner::Noisy(e) => {
                let w = e.n_features();
                Ok(Some(to_numpy(py, w, w, e.mixing().to_vec())?))
            }
            _ => Ok(None),
        }
    }

    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let obs = if self.inner.slow() {
            let inner = &mut self.inner;
            py.detach(|| inner.env().reset(seed))
        } else {
            self.inner.env().reset(seed)
        }
        .map_err(error)?;
        Ok(PyArray1::from_vec(py, obs))
    }

    /// `(obs, reward, terminated, truncated)`.
    fn step<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, bool, bool)> {
        let n = self.inner.env_ref().n_actions();
        let action = usize::try_from(action)
            .ok()
            .filter(|&a| a < n)
            .ok_or_else(|| error(format!("action {action} is not an action id; expected 0..{}", n - 1)))?;
        let step = if self.inner.slow() {
            let inner = &mut self.inner;
            py.detach(|| inner.env().step(action))
        } else {
            self.inner.env().step(action)
        }
        .map_err(error)?;
        let Step { obs, reward, terminated, truncated } = step;
        Ok((PyArray1::from_vec(py, obs), reward, terminated, truncated))
    }

    /// The hidden state behind the last observation, also after a terminal step (`None`
    /// before the first reset): `Env::true_state`.
    fn true_state<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.env_ref().true_state().map(|s| PyArray1::from_vec(py, s))
    }

    /// The robot's last camera frame, `(height, width, 3)` `uint8`; `None` for the pendulums
    /// and before the first reset.
    fn frame<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray3<u8>>>> {
        let Inner::Create(c) = &self.inner else { return Ok(None) };
        let Some(f) = c.frame() else { return Ok(None) };
        let a = Array3::from_shape_vec((f.height(), f.width(), 3), f.data().to_vec()).map_err(error)?;
        Ok(Some(PyArray3::from_owned_array(py, a)))
    }

    /// The robot's last camera frame in greyscale (BT.601 luma, `Frame::grey`),
    /// `(height, width)` `uint8`; `None` for the pendulums and before the first reset.
    fn grey_frame<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<u8>>>> {
        let Inner::Create(c) = &self.inner else { return Ok(None) };
        let Some(f) = c.frame() else { return Ok(None) };
        let a = Array2::from_shape_vec((f.height(), f.width()), f.grey()).map_err(error)?;
        Ok(Some(PyArray2::from_owned_array(py, a)))
    }
}

/// One episode of a fresh Rust environment, without Python in the loop: `reset(Some(seed))`,
/// then `actions` until the episode terminates. Returns the observations (reset first), the
/// rewards and the terminal flags, for the tests that compare the Gymnasium environments
/// with the Rust ones.
#[allow(clippy::type_complexity)]
#[pyfunction]
#[pyo3(signature = (kind, seed, actions, noise_dims=PAPER_NOISE_DIMS, noise_var=PAPER_NOISE_VAR, mix_seed=0))]
fn rust_rollout<'py>(
    py: Python<'py>,
    kind: &str,
    seed: u64,
    actions: Vec<usize>,
    noise_dims: usize,
    noise_var: f64,
    mix_seed: u64,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Vec<f64>, Vec<bool>)> {
    let mut inner = build(kind, noise_dims, noise_var, mix_seed)?;
    let env = inner.env();
    let dim = env.n_features();
    let mut obs = env.reset(Some(seed)).map_err(error)?;
    let (mut rewards, mut terminal) = (Vec::new(), Vec::new());
    for a in actions {
        let step = env.step(a).map_err(error)?;
        obs.extend_from_slice(&step.obs);
        rewards.push(step.reward);
        terminal.push(step.terminated);
        if step.terminated {
            break;
        }
    }
    let rows = obs.len() / dim;
    Ok((to_numpy(py, rows, dim, obs)?, rewards, terminal))
}
