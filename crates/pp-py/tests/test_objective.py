"""The objective and its gradient: the repository's reference vectors and finite differences."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import predictive_projections as pp
from conftest import REPO

CASES = json.loads((REPO / "crates" / "pp-core" / "tests" / "data" / "objective.json").read_text())["cases"]


def stack(case):
    s, s2, a = [], [], []
    for k, part in enumerate(case["partitions"]):
        s += part["states"]
        s2 += part["next_states"]
        a += [k] * len(part["states"])
    return np.array(s), np.array(s2), np.array(a)


@pytest.mark.parametrize("case", CASES, ids=[f"case{i}" for i in range(len(CASES))])
def test_reference_vectors(case):
    s, s2, a = stack(case)
    value, grad = pp.objective(s, s2, a, np.array(case["A"]))
    assert value == pytest.approx(case["value"], rel=1e-10)
    np.testing.assert_allclose(grad, np.array(case["gradient"]), rtol=1e-10, atol=1e-10 * np.abs(grad).max())


@pytest.mark.parametrize("method", ["exact", "truncated", "fast", "auto"])
def test_methods_agree_at_full_mass(method):
    s, s2, a = stack(CASES[0])
    A = np.array(CASES[0]["A"])
    ref, gref = pp.objective(s, s2, a, A)
    value, grad = pp.objective(s, s2, a, A, method=method)
    assert value == pytest.approx(ref, rel=1e-12)
    np.testing.assert_allclose(grad, gref, rtol=1e-10, atol=1e-12)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(6, 40),
    dim=st.integers(2, 5),
    d=st.integers(1, 2),
    whiten=st.booleans(),
)
def test_gradient_matches_finite_differences(seed, n, dim, d, whiten):
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(n, dim))
    s2 = s @ rng.normal(size=(dim, dim)) * 0.5 + rng.normal(size=(n, dim)) * 0.3
    a = np.arange(n) % 2
    A = rng.normal(size=(d, dim))
    value, grad = pp.objective(s, s2, a, A, whiten=whiten)
    h = 1e-6
    fd = np.zeros_like(A)
    for i in range(d):
        for j in range(dim):
            e = np.zeros_like(A)
            e[i, j] = h
            fd[i, j] = (pp.objective(s, s2, a, A + e, whiten=whiten)[0] - pp.objective(s, s2, a, A - e, whiten=whiten)[0]) / (2 * h)
    scale = max(np.abs(fd).max(), 1e-3 * abs(value), 1e-8)
    assert np.abs(grad - fd).max() <= 1e-5 * scale
