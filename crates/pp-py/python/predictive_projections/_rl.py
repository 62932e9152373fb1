"""Basis functions, LSTDQ, least-squares policy iteration and the greedy policy."""

from __future__ import annotations

from typing import Any, List, Optional, Sequence

import numpy as np

from . import _arrays, _native
from ._saved import JsonBacked
from ._native import PredictiveProjectionError


class RbfBasis(JsonBacked):
    """Gaussian radial basis functions, one block per action: the features of ``(z, a)`` are
    ``[1, exp(-||z - c_1||^2 / (2 sigma^2)), ..., exp(-||z - c_k||^2 / (2 sigma^2))]`` in
    action ``a``'s block and zeros in the others (``n_actions * (k + 1)`` in all).

    >>> import numpy as np, predictive_projections as pp
    >>> basis = pp.RbfBasis(np.array([[0.0, 0.0], [1.0, 1.0]]), sigma=0.5, n_actions=3)
    >>> basis.n_basis_functions
    9
    >>> f = basis.features(np.array([[0.0, 0.0]]), np.array([1]))
    >>> np.round(f, 4).tolist()
    [[0.0, 0.0, 0.0, 1.0, 1.0, 0.0183, 0.0, 0.0, 0.0]]
    """

    __slots__ = ("_native",)
    _load = staticmethod(_native.rbf_basis_from_json)

    def __init__(self, centres: Any, sigma: float, n_actions: int) -> None:
        c = _arrays.matrix(centres, "centres")
        self._native = _native.NativeRbfBasis(
            c, _arrays.real(sigma, "sigma"), _arrays.count(n_actions, "n_actions", minimum=1)
        )

    @classmethod
    def grid(cls, levels: Sequence[Sequence[float]], sigma: float, n_actions: int) -> "RbfBasis":
        """RBFs on the Cartesian product of per-dimension ``levels`` (the last dimension
        varies fastest), as the paper places them on the robot's ``{.2, .4, .6, .8}^2``.

        >>> import predictive_projections as pp
        >>> b = pp.RbfBasis.grid([[0.2, 0.4, 0.6, 0.8]] * 2, sigma=0.03 ** 0.5, n_actions=3)
        >>> b.centres.shape, b.n_basis_functions
        ((16, 2), 51)
        """
        try:
            lv = [[float(v) for v in level] for level in levels]
        except (TypeError, ValueError) as e:
            raise PredictiveProjectionError(f"levels: expected one list of numbers per dimension ({e})") from None
        return cls._wrap(
            _native.NativeRbfBasis.grid(lv, _arrays.real(sigma, "sigma"), _arrays.count(n_actions, "n_actions", minimum=1))
        )

    @classmethod
    def from_json(cls, s: str) -> "RbfBasis":
        """Reads a basis saved by :meth:`to_json`, validating it."""
        return cls._wrap(_native.rbf_basis_from_json(s))

    def features(self, Z: Any, actions: Any) -> np.ndarray:
        """The ``(n, n_basis_functions)`` features of each row of ``Z`` under its action."""
        return self._native.features(_arrays.matrix(Z, "Z"), _arrays.actions(actions))

    @property
    def centres(self) -> np.ndarray:
        """The ``(k, d)`` centres."""
        return self._native.centres

    @property
    def sigma(self) -> float:
        """The common width."""
        return self._native.sigma

    @property
    def n_actions(self) -> int:
        """The number of actions (blocks)."""
        return self._native.n_actions

    @property
    def n_features(self) -> int:
        """``d``, the width of the states the basis takes."""
        return self._native.n_features

    @property
    def n_basis_functions(self) -> int:
        """``n_actions * (k + 1)``."""
        return self._native.n_basis_functions

    def __repr__(self) -> str:
        return f"RbfBasis(k={self.centres.shape[0]}, d={self.n_features}, sigma={self.sigma!r}, n_actions={self.n_actions})"


def random_cover(points: Any, radius: float, seed: int = 0) -> np.ndarray:
    """The paper's random cover: visit the rows of ``points`` in a seeded random order and keep
    a point as a centre unless a kept centre lies within ``radius``. Every point ends within
    ``radius`` of a centre; centres are at least ``radius`` apart. Returns ``(k, d)``.

    >>> import numpy as np, predictive_projections as pp
    >>> pts = np.random.default_rng(0).uniform(size=(500, 2))
    >>> c = pp.random_cover(pts, 0.25, seed=3)
    >>> d = np.linalg.norm(pts[:, None, :] - c[None, :, :], axis=2)
    >>> bool(d.min(axis=1).max() < 0.25)
    True
    """
    return _native.random_cover(
        _arrays.matrix(points, "points"), _arrays.real(radius, "radius"), _arrays.count(seed, "seed")
    )


class Acting:
    """What the package's policies share over their Rust value: :meth:`act` (also calling
    the policy), :meth:`act_batch` and :meth:`q_values`."""

    __slots__ = ()
    _native: Any

    def act(self, z: Any) -> int:
        """The greedy action at one state ``z`` (``(d,)``); ties go to the lowest id."""
        return self._native.act(_arrays.vector(z, "z"))

    __call__ = act

    def act_batch(self, Z: Any) -> np.ndarray:
        """The greedy action of every row of ``Z`` (``(n, d)``) as ``(n,)`` int64."""
        return self._native.act_batch(_arrays.matrix(Z, "Z"))

    def q_values(self, Z: Any) -> np.ndarray:
        """Action values: ``(n, n_actions)`` for ``(n, d)``, ``(n_actions,)`` for one row."""
        arr = _arrays.floats(Z, "Z")
        if arr.ndim == 1:
            return self._native.q_values(np.ascontiguousarray(arr.reshape(1, -1)))[0]
        return self._native.q_values(_arrays.matrix(arr, "Z"))


class GreedyPolicy(Acting, JsonBacked):
    """The greedy policy of linear action values ``Q(z, a) = w . phi(z, a)`` over an
    :class:`RbfBasis`. Calling it is :meth:`act`.

    >>> import numpy as np, predictive_projections as pp
    >>> basis = pp.RbfBasis(np.array([[0.0], [1.0]]), sigma=0.5, n_actions=2)
    >>> w = np.array([0.0, 1.0, 0.0,   0.0, 0.0, 1.0])   # action 0 near 0, action 1 near 1
    >>> policy = pp.GreedyPolicy(basis, w)
    >>> policy.act([0.1]), policy.act([0.9])
    (0, 1)
    >>> policy.act_batch(np.array([[0.1], [0.9]])).tolist()
    [0, 1]
    """

    __slots__ = ("_native",)
    _load = staticmethod(_native.policy_from_json)

    def __init__(self, basis: RbfBasis, weights: Any) -> None:
        if not isinstance(basis, RbfBasis):
            raise PredictiveProjectionError(f"basis: expected an RbfBasis, got {type(basis).__name__}")
        self._native = _native.NativeGreedyPolicy(basis._native, _arrays.vector(weights, "weights"))

    @classmethod
    def from_json(cls, s: str) -> "GreedyPolicy":
        """Reads a policy saved by :meth:`to_json` (or by the Rust library), validating it."""
        return cls._wrap(_native.policy_from_json(s))

    @property
    def weights(self) -> np.ndarray:
        """The weights, action block after action block."""
        return self._native.weights

    @property
    def basis(self) -> RbfBasis:
        """The basis."""
        return RbfBasis._wrap(self._native.basis)

    @property
    def n_actions(self) -> int:
        """The number of actions."""
        return self._native.n_actions

    def __repr__(self) -> str:
        return f"GreedyPolicy(n_actions={self.n_actions}, n_weights={self.weights.shape[0]})"


class LspiResult:
    """The outcome of :func:`lspi`: ``policy`` (the greedy policy of the last weights),
    ``termination`` (why it stopped, in words) and ``iterations`` (each LSTDQ solve's
    weights, in order)."""

    __slots__ = ("policy", "termination", "iterations")

    def __init__(self, policy: GreedyPolicy, termination: str, iterations: List[np.ndarray]) -> None:
        self.policy = policy
        self.termination = termination
        self.iterations = iterations

    def policy_at(self, i: int) -> GreedyPolicy:
        """The greedy policy of iteration ``i``'s weights (to choose among a cycle's)."""
        return GreedyPolicy(self.policy.basis, self.iterations[i])

    def __repr__(self) -> str:
        return f"LspiResult(termination={self.termination!r}, iterations={len(self.iterations)})"


def _samples(Z: Any, actions: Any, rewards: Any, Z_next: Any, terminal: Any) -> tuple:
    z = _arrays.matrix(Z, "Z", allow_1d_column=True)
    z2 = _arrays.matrix(Z_next, "Z_next", allow_1d_column=True)
    a = _arrays.actions(actions)
    r = _arrays.vector(rewards, "rewards")
    t = _arrays.flags(terminal, z.shape[0])
    return z, a, r, z2, t


def lstdq(
    Z: Any,
    actions: Any,
    rewards: Any,
    Z_next: Any,
    terminal: Any,
    basis: RbfBasis,
    gamma: float,
    *,
    weights: Any = None,
    ridge: float = 0.0,
) -> np.ndarray:
    """One LSTDQ solve (Lagoudakis & Parr 2003): the weights of the action values of the
    greedy policy of ``weights`` (``None``: all-zero weights, which always take action 0),
    from the samples ``(Z, actions, rewards, Z_next, terminal)``. A terminal sample's next
    state does not count. ``ridge`` adds ``ridge * I`` to the system.

    >>> import numpy as np, predictive_projections as pp
    >>> basis = pp.RbfBasis(np.array([[0.0]]), sigma=1.0, n_actions=1)
    >>> Z = np.zeros((1, 1))
    >>> w = pp.lstdq(Z, [0], [1.0], Z, [False], basis, 0.5)   # reward 1 forever
    >>> float(np.round(basis.features(Z, [0]) @ w, 9)[0])        # Q = 1 / (1 - 0.5)
    2.0
    """
    z, a, r, z2, t = _samples(Z, actions, rewards, Z_next, terminal)
    if not isinstance(basis, RbfBasis):
        raise PredictiveProjectionError(f"basis: expected an RbfBasis, got {type(basis).__name__}")
    w = None if weights is None else _arrays.vector(weights, "weights")
    return _native.lstdq(
        z, a, r, z2, t, basis._native, _arrays.real(gamma, "gamma"), weights=w, ridge=_arrays.real(ridge, "ridge")
    )


def lspi(
    Z: Any,
    actions: Any,
    rewards: Any,
    Z_next: Any,
    terminal: Any,
    basis: RbfBasis,
    gamma: float,
    *,
    max_iterations: int = 20,
    epsilon: float = 1e-5,
    ridge: float = 0.0,
    init: Any = "zero",
) -> LspiResult:
    """Least-squares policy iteration (Lagoudakis & Parr 2003) over the samples: LSTDQ for
    the greedy policy of the current weights, repeated until the weights change by less than
    ``epsilon``, a policy repeats (a cycle) or ``max_iterations`` solves ran. ``init`` is
    ``"zero"`` or starting weights.

    >>> import numpy as np, predictive_projections as pp
    >>> # A corridor on [0, 1]: action 1 moves right, 0 left; reward 1 near the right end.
    >>> s = np.repeat(np.linspace(0, 1, 21), 2); a = np.tile([0, 1], 21)
    >>> s2 = np.clip(s + np.where(a == 1, 0.05, -0.05), 0, 1)
    >>> basis = pp.RbfBasis.grid([[0.0, 0.25, 0.5, 0.75, 1.0]], sigma=0.2, n_actions=2)
    >>> res = pp.lspi(s[:, None], a, (s2 > 0.9) * 1.0, s2[:, None], np.zeros(42, bool), basis, 0.9, ridge=1e-6)
    >>> res.termination.startswith("converged"), res.policy.act([0.3])
    (True, 1)
    """
    z, a, r, z2, t = _samples(Z, actions, rewards, Z_next, terminal)
    if not isinstance(basis, RbfBasis):
        raise PredictiveProjectionError(f"basis: expected an RbfBasis, got {type(basis).__name__}")
    if isinstance(init, str):
        if init != "zero":
            raise PredictiveProjectionError(f"init: expected \"zero\" or an array of weights, got {init!r}")
        w0 = None
    else:
        w0 = _arrays.vector(init, "init")
    policy, termination, iterations = _native.lspi(
        z, a, r, z2, t, basis._native, _arrays.real(gamma, "gamma"),
        max_iterations=_arrays.count(max_iterations, "max_iterations", minimum=1),
        epsilon=_arrays.real(epsilon, "epsilon"), ridge=_arrays.real(ridge, "ridge"), init=w0,
    )
    return LspiResult(GreedyPolicy._wrap(policy), termination, list(iterations))
