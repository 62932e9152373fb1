"""Shared data for the tests: the noisy-mixed pendulum (written here in numpy from the
Lagoudakis & Parr constants, as any user's own data would be), canonical correlations, and
the repository's files."""

from __future__ import annotations

import os
import pathlib
import shutil

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]


def pendulum_step(x: np.ndarray, force: np.ndarray) -> np.ndarray:
    """One 0.1 s step of the inverted pendulum on a cart (20 Euler substeps)."""
    g, m, big_m, l = 9.8, 2.0, 8.0, 0.5
    alpha = 1.0 / (m + big_m)
    th, om = x[:, 0].copy(), x[:, 1].copy()
    h = 0.1 / 20
    for _ in range(20):
        s, c = np.sin(th), np.cos(th)
        acc = (g * s - alpha * m * l * om * om * s * c - alpha * c * force) / (4 * l / 3 - alpha * m * l * c * c)
        th, om = th + h * om, om + h * acc
    return np.c_[th, om]


def noisy_pendulum(n: int, seed: int, noise_dims: int = 6, noise_var: float = 10.0):
    """``n`` random transitions near upright, hidden behind white-noise dimensions and a
    random mix: ``(states, next_states, actions, true_states)``."""
    rng = np.random.default_rng(seed)
    x = np.c_[rng.uniform(-0.8, 0.8, n), rng.uniform(-2.0, 2.0, n)]
    a = rng.integers(0, 3, n)
    force = np.array([-50.0, 0.0, 50.0])[a] + rng.uniform(-10, 10, n)
    x2 = pendulum_step(x, force)
    dim = 2 + noise_dims
    mix = rng.normal(size=(dim, dim))
    noise = lambda: rng.normal(scale=np.sqrt(noise_var), size=(n, noise_dims))  # noqa: E731
    s = np.c_[x, noise()] @ mix.T
    s2 = np.c_[x2, noise()] @ mix.T
    return s, s2, a, x


def canonical_correlations(z: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Canonical correlations of the columns of ``z`` with those of ``x``, largest first."""
    qz, _ = np.linalg.qr(z - z.mean(axis=0))
    qx, _ = np.linalg.qr(x - x.mean(axis=0))
    return np.linalg.svd(qz.T @ qx, compute_uv=False)


@pytest.fixture(scope="session")
def pendulum():
    return noisy_pendulum(1500, seed=2009)


@pytest.fixture(scope="session")
def pp_binary():
    """The `pp` command built from this repository (``PP_BIN``, else target/release/pp);
    in CI (``CI`` set) its absence is a failure, elsewhere the test is skipped."""
    path = os.environ.get("PP_BIN") or str(REPO / "target" / "release" / "pp")
    if os.path.exists(path) or shutil.which(path):
        return path
    if os.environ.get("CI"):
        pytest.fail(f"the pp command is not at {path}: build it with `cargo build --release -p pp-cli`")
    pytest.skip("the pp command is not built (cargo build --release -p pp-cli)")
