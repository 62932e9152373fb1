"""The fit, the closed-form baselines, the objective and the state map."""

from __future__ import annotations

import json
import sys
import time
from typing import Any, Callable, Optional, Union

import numpy as np

from . import _arrays, _native
from ._native import PredictiveProjectionError
from ._saved import JsonBacked

#: The fit's defaults, read from the Rust library (``None`` in a keyword means these).
DEFAULTS = {
    "mass": _native.DEFAULT_MASS,
    "method": "auto",
    "tolerance": _native.DEFAULT_TOLERANCE,
    "whiten": True,
    "whitening": None,
    "max_evals": _native.DEFAULT_MAX_EVALS,
    "direction_tol": _native.DEFAULT_DIRECTION_TOL,
    "gram_schmidt": False,
    "orthonormal": _native.DEFAULT_ORTHONORMAL,
    "restarts": _native.DEFAULT_RESTARTS,
    "seed": 0,
    "init": "identity",
    "warm_start": {"samples": 5000, "refine_evals": 5, "seed": 0},
    "reward_weight": _native.DEFAULT_REWARD_WEIGHT,
    "reward_start": _native.DEFAULT_REWARD_START,
}


class StateMap(JsonBacked):
    """A fitted map from raw observations to the learned state space: whitening, the
    projection ``A`` and the scaling to the unit box.

    Made by :func:`fit`, :func:`baseline`, :meth:`principal_components` or
    :meth:`from_json`; compares equal to its JSON round trip and pickles.

    >>> import numpy as np, predictive_projections as pp
    >>> rng = np.random.default_rng(0)
    >>> states = rng.normal(size=(300, 4))
    >>> m = pp.StateMap.principal_components(states, 2)
    >>> (m.n_features, m.n_components)
    (4, 2)
    >>> z = m.transform(states)
    >>> bool(z.min() >= 0.0 and z.max() <= 1.0)
    True
    >>> m == pp.StateMap.from_json(m.to_json())
    True
    """

    __slots__ = ("_native",)
    _load = staticmethod(_native.state_map_from_json)

    def __init__(self, native: Any) -> None:
        if not isinstance(native, _native.NativeStateMap):
            raise TypeError("StateMap is made by pp.fit, pp.baseline, StateMap.principal_components or StateMap.from_json")
        self._native = native

    @classmethod
    def from_json(cls, s: str) -> "StateMap":
        """Reads a map saved by :meth:`to_json` (or by the ``pp`` command), checking that its
        parts agree; a malformed map raises :class:`PredictiveProjectionError`."""
        if not isinstance(s, str):
            raise PredictiveProjectionError(f"from_json: expected a JSON string, got {type(s).__name__}")
        return cls(_native.state_map_from_json(s))

    @classmethod
    def principal_components(cls, states: Any, n_components: int) -> "StateMap":
        """The PCA baseline: the first ``n_components`` principal components of ``states``,
        scaled to the unit box.

        >>> import numpy as np, predictive_projections as pp
        >>> x = np.random.default_rng(1).normal(size=(100, 3)) * [5.0, 1.0, 0.1]
        >>> z = pp.StateMap.principal_components(x, 1).transform(x)
        >>> bool(abs(np.corrcoef(z[:, 0], x[:, 0])[0, 1]) > 0.99)   # the direction of most variance
        True
        """
        s = _arrays.matrix(states, "states", allow_1d_column=True)
        return cls(_native.principal_components(s, _arrays.count(n_components, "n_components", minimum=1)))

    def transform(self, X: Any) -> np.ndarray:
        """Maps observations to the learned space: ``(n, D)`` gives ``(n, d)`` float64, one
        row ``(D,)`` gives ``(d,)``. Values of the training states lie in ``[0, 1]``."""
        arr = _arrays.floats(X, "X")
        if arr.ndim == 1:
            return self._native.transform_one(np.ascontiguousarray(arr))
        return self._native.transform(_arrays.matrix(arr, "X"))

    @property
    def projection(self) -> np.ndarray:
        """``A`` as a ``(d, D')`` array (``D'`` the width after whitening)."""
        return self._native.projection

    @property
    def n_components(self) -> int:
        """``d``, the dimension of the learned space."""
        return self._native.n_components

    @property
    def n_features(self) -> int:
        """``D``, the width of the observations the map takes."""
        return self._native.n_features

    @property
    def trace(self) -> Optional[dict]:
        """What the fit did (``None`` for a baseline), the ``trace`` of :meth:`to_json` as a
        dict: ``evaluations``, ``initial_value``, ``final_value``, ``values`` (after each line
        search), ``seconds``, ``stop``, ``starts`` (one entry per start), ``warm_start`` (the
        subsample stage, or ``None``), ``width`` (orthonormal fits) and the kernel counts.

        ``stop`` is why the fit stopped, as the JSON's snake_case identifier: ``"budget"``
        (``max_evals`` used up), ``"converged"``, ``"line_search_failed"``,
        ``"direction_settled"`` (the ``direction_tol`` rule) or ``"stopped"`` (the
        ``callback`` or Ctrl-C); ``stop_message`` says it in words (for
        ``direction_settled`` with the tolerance, which the JSON keeps as
        ``{"direction_settled": {"tol": ...}}``). Each start and the warm-start stage have
        their own ``stop`` and ``stop_message``.

        >>> import numpy as np, predictive_projections as pp
        >>> rng = np.random.default_rng(0)
        >>> s = rng.normal(size=(200, 3)); s2 = 0.9 * s + 0.1 * rng.normal(size=(200, 3))
        >>> t = pp.fit(s, s2, np.arange(200) % 2, 1, max_evals=3, warm_start=False).trace
        >>> t["stop"], t["stop_message"], t["starts"][0]["stop"]
        ('budget', 'the budget is used up', 'budget')
        """
        s = self._native.trace_json()
        messages = self._native.stop_messages()
        if s is None or messages is None:
            return None
        t = json.loads(s)
        fit_message, warm_message, start_messages = messages
        _name_stop(t, fit_message)
        if t.get("warm_start") is not None and warm_message is not None:
            _name_stop(t["warm_start"], warm_message)
        for start, message in zip(t.get("starts", []), start_messages):
            _name_stop(start, message)
        return t

    def __repr__(self) -> str:
        kind = "fitted" if self._native.trace_json() is not None else "closed-form"
        return f"StateMap(n_features={self.n_features}, n_components={self.n_components}, {kind})"


def _name_stop(part: dict, message: str) -> None:
    """Replaces ``part["stop"]``, a stop reason as the JSON writes it (a string, or a one-key
    dict for a reason with fields), by its snake_case identifier, and adds the sentence."""
    stop = part["stop"]
    if isinstance(stop, dict):
        (stop,) = stop.keys()
    part["stop"] = stop
    part["stop_message"] = message


class _ProgressBar:
    """A one-line progress bar on stderr: evaluations and the objective."""

    def __init__(self) -> None:
        self.last = 0.0
        self.shown = False

    def update(self, evaluations: int, max_evals: int, value: float, *, final: bool = False) -> None:
        now = time.monotonic()
        if not final and now - self.last < 0.1:
            return
        self.last = now
        width = 30
        done = min(width, int(width * evaluations / max(max_evals, 1)))
        bar = "#" * done + "-" * (width - done)
        sys.stderr.write(f"\rfit [{bar}] {evaluations}/{max_evals} evaluations, f = {value:.6f}")
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _fit_settings(**kw: Any) -> dict:
    """The fit's settings with ``None`` replaced by the defaults, checked and in the form the
    extension takes."""
    v = {k: (DEFAULTS[k] if kw[k] is None else kw[k]) for k in DEFAULTS}
    out: dict = {
        "mass": _arrays.real(v["mass"], "mass"),
        "tolerance": _arrays.real(v["tolerance"], "tolerance"),
        "whiten": bool(v["whiten"]),
        "max_evals": _arrays.count(v["max_evals"], "max_evals", minimum=1),
        "gram_schmidt": bool(v["gram_schmidt"]),
        "orthonormal": bool(v["orthonormal"]),
        "restarts": _arrays.count(v["restarts"], "restarts"),
        "seed": _arrays.count(v["seed"], "seed"),
    }
    if not isinstance(v["method"], str):
        raise PredictiveProjectionError(f"method: expected a string, got {v['method']!r}")
    out["method"] = v["method"]
    w = v["whitening"]
    out["whitening_count"] = out["whitening_fraction"] = None
    if isinstance(w, bool):
        raise PredictiveProjectionError("whitening: pass None (every direction), an int (how many) or a float (a variance fraction); to turn whitening off use whiten=False")
    if isinstance(w, (int, np.integer)):
        out["whitening_count"] = _arrays.count(w, "whitening", minimum=1)
    elif w is not None:
        out["whitening_fraction"] = _arrays.real(w, "whitening")
    tol = v["direction_tol"]
    out["direction_tol"] = None if tol is False else _arrays.real(tol, "direction_tol")
    init = v["init"]
    out["init_matrix"] = None
    if isinstance(init, str):
        out["init"] = init
    else:
        out["init"] = "given"
        out["init_matrix"] = _arrays.matrix(init, "init")
    ws = v["warm_start"]
    if ws is False:
        out["warm_start"] = False
        ws = DEFAULTS["warm_start"]
    else:
        out["warm_start"] = True
        if ws is True:
            ws = DEFAULTS["warm_start"]
        if not isinstance(ws, dict):
            raise PredictiveProjectionError(f"warm_start: expected None, True, False or a dict of samples, refine_evals, seed; got {ws!r}")
        unknown = set(ws) - set(DEFAULTS["warm_start"])
        if unknown:
            raise PredictiveProjectionError(f"warm_start: unknown key(s) {sorted(unknown)}; use samples, refine_evals, seed")
        ws = {**DEFAULTS["warm_start"], **ws}
    out["warm_start_samples"] = _arrays.count(ws["samples"], "warm_start['samples']")
    out["warm_start_refine_evals"] = _arrays.count(ws["refine_evals"], "warm_start['refine_evals']")
    out["warm_start_seed"] = _arrays.count(ws["seed"], "warm_start['seed']")
    out["reward_weight"] = _arrays.real(v["reward_weight"], "reward_weight")
    out["reward_start"] = bool(v["reward_start"])
    return out


def fit(
    states: Any,
    next_states: Any,
    actions: Any,
    n_components: int = 2,
    *,
    mass: Optional[float] = None,
    method: Optional[str] = None,
    tolerance: Optional[float] = None,
    whiten: Optional[bool] = None,
    whitening: Union[None, int, float] = None,
    max_evals: Optional[int] = None,
    direction_tol: Union[None, float, bool] = None,
    gram_schmidt: Optional[bool] = None,
    orthonormal: Optional[bool] = None,
    restarts: Optional[int] = None,
    seed: Optional[int] = None,
    init: Any = None,
    warm_start: Union[None, bool, dict] = None,
    rewards: Any = None,
    reward_weight: Optional[float] = None,
    reward_start: Optional[bool] = None,
    progress: bool = False,
    callback: Optional[Callable[[int, float], Optional[bool]]] = None,
) -> StateMap:
    """Fits a predictive projection: a ``d x D`` matrix ``A`` under which soft nearest
    neighbours in the projected states predict the projected next states (Sprague 2009).

    ``states`` and ``next_states`` are ``(n, D)``, ``actions`` ``(n,)`` integer ids (integral
    floats accepted). ``None`` in a keyword means the library's default:
    ``mass`` 0.999 (the neighbour mass kept by truncation), ``method`` ``"auto"`` (or
    ``"exact"``, ``"truncated"``, ``"fast"``), ``tolerance`` 1e-4 (the fast kernel's),
    ``whiten`` True, ``whitening`` every direction (an int keeps that many, a float a
    variance fraction), ``max_evals`` 150, ``direction_tol`` 1e-3 (False: off), ``gram_schmidt``
    False (orthonormalise the rows after the fit), ``orthonormal`` False (keep the rows
    orthonormal during the fit, with one learned width), ``restarts`` 0 (random orthonormal
    restarts, the lowest objective kept), ``seed`` 0, ``init`` ``"identity"`` (or
    ``"linear"``, ``"random"`` or a ``(d, D')`` array), ``warm_start`` a 5000-sample first stage on
    large data (False: off; a dict of ``samples``, ``refine_evals``, ``seed``).

    ``rewards`` (``(n,)``) turns on the reward term (docs/extensions.md): the soft-neighbour
    prediction error of the rewards, normalised by their variance, weighted by
    ``reward_weight`` (100); ``reward_start`` (True) adds the reward-led start (a first stage
    with the reward term weighing 10^4 times more, then the fit), which keeps the fit off
    reward-irrelevant but predictable directions.

    ``progress=True`` draws a progress bar on stderr; ``callback(evaluation, value)`` runs after
    every evaluation of the objective (``evaluation`` counts them, every start together;
    ``value`` is the lowest objective so far in the current stage) and may return False to
    stop (the map found so far is returned, its ``trace["stop"]`` is ``"stopped"``). Ctrl-C
    stops the fit with ``KeyboardInterrupt`` at the end of the current evaluation. The GIL is
    released while it runs.

    >>> import numpy as np, predictive_projections as pp
    >>> rng = np.random.default_rng(0)
    >>> x = rng.uniform(-1, 1, size=(600, 2))             # the true state
    >>> a = rng.integers(0, 2, size=600)                   # two actions
    >>> x2 = 0.95 * x + 0.1 * np.c_[2 * a - 1, 1 - 2 * a]  # their effect
    >>> states = np.c_[x, rng.normal(size=(600, 3))]       # plus noise dimensions
    >>> next_states = np.c_[x2, rng.normal(size=(600, 3))]
    >>> m = pp.fit(states, next_states, a, n_components=2, orthonormal=True)
    >>> m.transform(states).shape, m.transform(states[0]).shape
    ((600, 2), (2,))
    >>> z = np.c_[m.transform(states), np.ones(600)]          # the learned state predicts x:
    >>> residual = np.linalg.lstsq(z, x, rcond=None)[1]
    >>> bool(np.all(residual / (600 * x.var(axis=0)) < 0.01))
    True

    On this task the plain fit (the default) keeps only one of the two directions (``A``
    loses rank, as the paper's §2 warns); the orthonormal fit cannot. See
    docs/linear-baselines.md for when each wins.
    """
    settings = _fit_settings(
        mass=mass, method=method, tolerance=tolerance, whiten=whiten, whitening=whitening,
        max_evals=max_evals, direction_tol=direction_tol, gram_schmidt=gram_schmidt,
        orthonormal=orthonormal, restarts=restarts, seed=seed, init=init, warm_start=warm_start,
        reward_weight=reward_weight, reward_start=reward_start,
    )
    if rewards is None:
        if reward_weight is not None:
            raise PredictiveProjectionError("reward_weight: the reward term needs rewards=(n,) array")
        settings["reward_weight"] = 0.0
        r = None
    else:
        r = _arrays.vector(rewards, "rewards")
    if callback is not None and not callable(callback):
        raise PredictiveProjectionError(f"callback: expected a callable (evaluation, value) -> bool, got {callback!r}")
    s = _arrays.matrix(states, "states", allow_1d_column=True)
    s2 = _arrays.matrix(next_states, "next_states", allow_1d_column=True)
    a = _arrays.actions(actions)
    d = _arrays.count(n_components, "n_components", minimum=1)
    bar = _ProgressBar() if progress else None
    last = [0, 0, float("nan")]

    def observer(evaluations: int, max_evals: int, value: float) -> bool:
        last[:] = [evaluations, max_evals, value]
        if bar is not None:
            bar.update(evaluations, max_evals, value)
        if callback is not None and callback(evaluations, value) is False:
            return False
        return True

    try:
        native = _native.fit(s, s2, a, d, rewards=r, observer=observer, **settings)
    finally:
        if bar is not None:
            if last[1]:
                bar.update(*last, final=True)
            bar.close()
    return StateMap(native)


def baseline(method: str, states: Any, next_states: Any, actions: Any, n_components: int = 2) -> StateMap:
    """A closed-form linear baseline as a :class:`StateMap` (milliseconds, one
    eigendecomposition): ``"linear"`` (the linear predictive projection: per action, least
    squares of the whitened next state on the state; the directions it predicts best),
    ``"tica"`` (time-lagged CCA: the slowest linear features) or ``"pca"`` (the leading
    principal components of the states).

    >>> import numpy as np, predictive_projections as pp
    >>> rng = np.random.default_rng(0)
    >>> x = rng.uniform(-1, 1, size=(500, 2)); a = rng.integers(0, 2, size=500)
    >>> x2 = 0.9 * x + 0.1 * np.c_[2 * a - 1, 1 - 2 * a]
    >>> s, s2 = np.c_[x, rng.normal(size=(500, 2))], np.c_[x2, rng.normal(size=(500, 2))]
    >>> [pp.baseline(k, s, s2, a, 2).n_components for k in ("linear", "tica", "pca")]
    [2, 2, 2]
    """
    if not isinstance(method, str):
        raise PredictiveProjectionError(f"method: expected \"linear\", \"tica\" or \"pca\", got {method!r}")
    s = _arrays.matrix(states, "states", allow_1d_column=True)
    s2 = _arrays.matrix(next_states, "next_states", allow_1d_column=True)
    a = _arrays.actions(actions)
    return StateMap(_native.baseline(method, s, s2, a, _arrays.count(n_components, "n_components", minimum=1)))


def objective(
    states: Any,
    next_states: Any,
    actions: Any,
    A: Any,
    *,
    mass: float = 1.0,
    whiten: bool = False,
    method: str = "exact",
    tolerance: Optional[float] = None,
) -> "tuple[float, np.ndarray]":
    """The objective ``f(A)`` and its gradient ``df/dA`` (a ``(d, D)`` array): the expected
    squared error of predicting projected next states by soft nearest neighbours among the
    projected states of the same action, divided by ``||A||_F^2``. By default every pair is
    summed (``mass=1``, ``method="exact"``) on the states as given (``whiten=False``).

    >>> import numpy as np, predictive_projections as pp
    >>> rng = np.random.default_rng(0)
    >>> s, s2 = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    >>> a = np.repeat([0, 1], 25)
    >>> value, grad = pp.objective(s, s2, a, np.eye(2, 3))
    >>> bool(value > 0), grad.shape
    (True, (2, 3))
    """
    s = _arrays.matrix(states, "states", allow_1d_column=True)
    s2 = _arrays.matrix(next_states, "next_states", allow_1d_column=True)
    a = _arrays.actions(actions)
    m = _arrays.matrix(A, "A")
    tol = DEFAULTS["tolerance"] if tolerance is None else tolerance
    if not isinstance(method, str):
        raise PredictiveProjectionError(f"method: expected a string, got {method!r}")
    return _native.objective(
        s, s2, a, m, mass=_arrays.real(mass, "mass"), whiten=bool(whiten), method=method,
        tolerance=_arrays.real(tol, "tolerance"),
    )
