"""Fitted Q iteration with extremely randomized trees (Ernst et al. 2005) and its policy."""

from __future__ import annotations

from typing import Any, List, NamedTuple, Optional, Sequence

import numpy as np

from . import _arrays, _native
from ._native import PredictiveProjectionError
from ._rl import Acting, _samples
from ._saved import JsonBacked


class ForestPolicy(Acting, JsonBacked):
    """The greedy policy of action values given by one forest of extremely randomized trees
    per action, as :func:`fqi` learns it: ``act(z) = argmax_a Q_a(z)``, ties to the lowest
    id. Calling it is :meth:`act`; :func:`evaluate` takes it as it takes a
    :class:`GreedyPolicy`. Compares equal to its JSON round trip and pickles."""

    __slots__ = ("_native",)
    _load = staticmethod(_native.forest_policy_from_json)

    @classmethod
    def from_json(cls, s: str) -> "ForestPolicy":
        """Reads a policy saved by :meth:`to_json` (or by the Rust library), checking every tree."""
        if not isinstance(s, str):
            raise PredictiveProjectionError(f"from_json: expected a JSON string, got {type(s).__name__}")
        return cls._wrap(_native.forest_policy_from_json(s))

    @classmethod
    def join(cls, policies: Sequence["ForestPolicy"]) -> "ForestPolicy":
        """One policy whose forest for each action holds the trees of every policy's forest
        for it: its action values are the mean over all those trees, for policies of equal
        tree counts the mean of their action values (what :func:`control`'s ``average``
        returns). The policies must take the same width and actions."""
        items = list(policies) if not isinstance(policies, ForestPolicy) else [policies]
        bad = [type(p).__name__ for p in items if not isinstance(p, ForestPolicy)]
        if bad:
            raise PredictiveProjectionError(f"join: expected ForestPolicy values, got {bad[0]}")
        return cls._wrap(_native.forest_policy_join([p._native for p in items]))

    @property
    def n_actions(self) -> int:
        """The number of actions (one forest each)."""
        return self._native.n_actions

    @property
    def n_features(self) -> int:
        """``d``, the width of the states the policy takes."""
        return self._native.n_features

    @property
    def n_trees(self) -> int:
        """Trees per action."""
        return self._native.n_trees

    def __repr__(self) -> str:
        return f"ForestPolicy(n_actions={self.n_actions}, d={self.n_features}, trees={self.n_trees})"


class FqiStage(NamedTuple):
    """What one build of the forests and its sweeps did: ``sweeps`` run, the largest
    ``change`` of a target in the last one, whether they ``converged`` (else they stopped at
    ``max_sweeps``) and the ``mean_leaves`` per tree."""

    sweeps: int
    change: float
    converged: bool
    mean_leaves: float


class FqiResult(NamedTuple):
    """The outcome of :func:`fqi`: the ``policy`` and one :class:`FqiStage` per build."""

    policy: ForestPolicy
    stages: List[FqiStage]


def fqi(
    Z: Any,
    actions: Any,
    rewards: Any,
    Z_next: Any,
    terminal: Any,
    gamma: float,
    *,
    n_actions: Optional[int] = None,
    trees: int = _native.DEFAULT_TREES,
    min_leaf: int = _native.DEFAULT_MIN_LEAF,
    rebuilds: int = _native.DEFAULT_REBUILDS,
    max_sweeps: int = _native.DEFAULT_MAX_SWEEPS,
    tolerance: float = _native.DEFAULT_FQI_TOLERANCE,
    seed: int = 0,
) -> FqiResult:
    """Fitted Q iteration (Ernst, Geurts & Wehenkel 2005) over the samples ``(Z, actions,
    rewards, Z_next, terminal)``, the arguments of :func:`lspi`: one forest of ``trees``
    extremely randomized trees per action (leaves of at least ``min_leaf`` samples) regresses
    ``Q(z, a)``; ``rebuilds`` times the forests are grown on the current targets, then, the
    trees' structure fixed, the backup ``y = r + gamma max_a Q(z', a)`` (no next-state term
    where ``terminal``) is repeated until no target moves by more than ``tolerance`` times
    the largest one, or ``max_sweeps`` times. Every action in ``0..n_actions`` (default: up
    to the largest id) must occur. The result is the same for a seed on any number of threads.

    >>> import numpy as np, predictive_projections as pp
    >>> # A corridor on [0, 1]: action 1 moves right, 0 left; reaching 1 ends the episode.
    >>> s = np.repeat(np.linspace(0, 0.95, 20), 2); a = np.tile([0, 1], 20)
    >>> s2 = np.clip(s + np.where(a == 1, 0.05, -0.05), 0, 1)
    >>> done = s2 >= 1.0
    >>> res = pp.fqi(s[:, None], a, np.where(done, 0.0, -1.0), s2[:, None], done, 0.9, min_leaf=1)
    >>> res.policy.act_batch(np.array([[0.1], [0.5], [0.9]])).tolist()
    [1, 1, 1]
    """
    z, a, r, z2, t = _samples(Z, actions, rewards, Z_next, terminal)
    m = None if n_actions is None else _arrays.count(n_actions, "n_actions", minimum=1)
    policy, stages = _native.fqi(
        z, a, r, z2, t, m, _arrays.real(gamma, "gamma"),
        trees=_arrays.count(trees, "trees", minimum=1),
        min_leaf=_arrays.count(min_leaf, "min_leaf", minimum=1),
        rebuilds=_arrays.count(rebuilds, "rebuilds", minimum=1),
        max_sweeps=_arrays.count(max_sweeps, "max_sweeps"),
        tolerance=_arrays.real(tolerance, "tolerance"),
        seed=_arrays.count(seed, "seed"),
    )
    return FqiResult(ForestPolicy._wrap(policy), [FqiStage(*s) for s in stages])
