"""Bases, LSTDQ against a plain numpy LSTDQ, LSPI and the greedy policy."""

import pickle

import numpy as np
import pytest

import predictive_projections as pp


def samples(n=300, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.uniform(size=(n, 2))
    a = rng.integers(0, 3, n)
    z2 = np.clip(z + 0.1 * np.c_[a - 1, np.sin(3 * z[:, 0])] + rng.normal(scale=0.02, size=(n, 2)), 0, 1)
    r = -np.linalg.norm(z2 - 0.5, axis=1)
    t = rng.uniform(size=n) < 0.05
    return z, a, r, z2, t


def numpy_lstdq(basis, z, a, r, z2, t, gamma, weights, ridge):
    phi = basis.features(z, a)
    if weights is None:
        nxt = np.zeros(len(z), dtype=np.int64)
    else:
        nxt = pp.GreedyPolicy(basis, weights).act_batch(z2)
    phi2 = basis.features(z2, nxt) * (~t)[:, None]
    A = phi.T @ (phi - gamma * phi2) + ridge * np.eye(phi.shape[1])
    return np.linalg.solve(A, phi.T @ r)


@pytest.mark.parametrize("ridge", [1e-6, 1e-2])
def test_lstdq_matches_numpy(ridge):
    z, a, r, z2, t = samples()
    basis = pp.RbfBasis.grid([[0.2, 0.5, 0.8]] * 2, 0.3, 3)
    w0 = pp.lstdq(z, a, r, z2, t, basis, 0.9, ridge=ridge)
    np.testing.assert_allclose(w0, numpy_lstdq(basis, z, a, r, z2, t, 0.9, None, ridge), rtol=1e-8, atol=1e-10)
    w1 = pp.lstdq(z, a, r, z2, t, basis, 0.9, weights=w0, ridge=ridge)
    np.testing.assert_allclose(w1, numpy_lstdq(basis, z, a, r, z2, t, 0.9, w0, ridge), rtol=1e-8, atol=1e-10)


def test_features_layout():
    basis = pp.RbfBasis([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], 0.7, 3)
    z = np.array([[0.2, 0.3], [0.9, 0.1]])
    f = basis.features(z, [2, 0])
    assert f.shape == (2, 12)
    for row, act in zip(range(2), [2, 0]):
        block = f[row, 4 * act: 4 * act + 4]
        expect = np.r_[1.0, np.exp(-np.sum((z[row] - basis.centres) ** 2, axis=1) / (2 * 0.7**2))]
        np.testing.assert_allclose(block, expect, rtol=1e-14)
        assert np.count_nonzero(np.delete(f[row], np.s_[4 * act: 4 * act + 4])) == 0


def test_lspi_and_the_policy():
    z, a, r, z2, t = samples()
    basis = pp.RbfBasis(pp.random_cover(z, 0.3, seed=1), 0.3, 3)
    res = pp.lspi(z, a, r, z2, t, basis, 0.9, ridge=1e-6)
    assert isinstance(res.termination, str) and len(res.iterations) >= 1
    np.testing.assert_array_equal(res.policy.weights, res.iterations[-1])
    batch = res.policy.act_batch(z)
    assert batch.dtype == np.int64
    assert batch.tolist() == [res.policy.act(row) for row in z]
    q = res.policy.q_values(z)
    assert q.shape == (len(z), 3)
    np.testing.assert_array_equal(np.argmax(q, axis=1), batch)
    np.testing.assert_allclose(res.policy.q_values(z[0]), q[0])
    assert res.policy(z[0]) == batch[0]
    assert res.policy_at(len(res.iterations) - 1) == res.policy
    back = pp.GreedyPolicy.from_json(res.policy.to_json())
    assert back == res.policy and pickle.loads(pickle.dumps(res.policy)) == res.policy
    assert pickle.loads(pickle.dumps(basis)) == basis == pp.RbfBasis.from_json(basis.to_json())


def test_random_cover_is_seeded():
    pts = np.random.default_rng(0).uniform(size=(400, 2))
    np.testing.assert_array_equal(pp.random_cover(pts, 0.2, seed=4), pp.random_cover(pts, 0.2, seed=4))
    assert not np.array_equal(pp.random_cover(pts, 0.2, seed=4), pp.random_cover(pts, 0.2, seed=5))
