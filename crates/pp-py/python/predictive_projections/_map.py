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
        arr = np.asarray(X)
        if arr.ndim == 1:
            return self._native.transform_one(np.ascontiguousarray(_arrays.floats(arr, "X")))
        return self._native.transform(_arrays.frames(arr, "X"))

    def principal_axes(self, states: Any) -> "StateMap":
        """The same state space turned to its principal axes: the new coordinates are the
        principal components of ``self.transform(states)`` (decreasing variance, signs
        fixed), scaled to the unit box. Distances change, the information does not. For
        learners that cut along coordinates, such as :func:`fqi`'s trees, which then cut
        along the directions the data spread most (:func:`control`'s ``axes``). The turned
        map has no :attr:`trace` (keep the fitted map for it).

        >>> import numpy as np, predictive_projections as pp
        >>> s = np.random.default_rng(0).normal(size=(300, 2)) * [3.0, 0.1]
        >>> x = s @ [[1.0, 1.0], [0.0, 1.0]]      # the columns s0 and s0 + s1: nearly one
        >>> m = pp.fit(x[:-1], x[1:], np.zeros(299, int), 2, whitening=False, init="identity", max_evals=1)
        >>> z = m.principal_axes(x).transform(x)
        >>> bool(abs(np.corrcoef(z[:, 1], s[:, 1])[0, 1]) > 0.99)   # the second axis is s1
        True
        >>> m.principal_axes(x).trace is None
        True
        """
        return type(self)(self._native.principal_axes(np.ascontiguousarray(self.transform(states), dtype=np.float64)))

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


def fit_defaults(n_components: int = 2) -> dict:
    """The fit's settings with every default, as the Rust library states them: the
    ``FitParams`` of ``pp fit`` and of :func:`fit` before any keyword (the form a fitted map's
    ``trace["params"]`` records).

    >>> import predictive_projections as pp
    >>> d = pp.fit_defaults(2)
    >>> d["max_evals"], d["rows"], d["whitening"], d["objective"]["mass"], d["search"]["judge"]["tolerance"]
    (150, 'orthonormal', 'all', 0.999, 2.5)
    """
    return json.loads(_native.default_fit_params(_arrays.count(n_components, "n_components", minimum=1)))


def _whitening(w: Any) -> Any:
    """The ``whitening`` keyword in the JSON form of ``KeepComponents`` (or ``None``: off)."""
    if w is False:
        return None
    if w == "all":
        return "all"
    if isinstance(w, bool) or isinstance(w, str):
        raise PredictiveProjectionError(
            f"whitening: pass \"all\" (every direction), an int (how many), a float (a variance "
            f"fraction) or False (no whitening); got {w!r}"
        )
    if isinstance(w, (int, np.integer)):
        return {"count": _arrays.count(w, "whitening", minimum=1)}
    return {"variance_fraction": _arrays.real(w, "whitening")}


def _solver(solver: Any) -> Any:
    """The ``whitening_solver`` keyword in the JSON form of ``PcaSolver``."""
    keys = {"seed", "oversampling", "power_iterations"}
    if solver in ("auto", "exact"):
        return solver
    if solver == "randomized":
        given: Any = {}
    elif isinstance(solver, dict) and set(solver) == {"randomized"}:
        given = solver["randomized"]
    else:
        given = None
    if not isinstance(given, dict) or set(given) - keys:
        raise PredictiveProjectionError(
            "whitening_solver: use \"auto\" (randomized for a count of components on frames at least 2048 wide), "
            "\"exact\", \"randomized\" or {\"randomized\": {\"seed\": k, \"oversampling\": p, \"power_iterations\": q}}; "
            f"got {solver!r}"
        )
    out = {"oversampling": _native.DEFAULT_OVERSAMPLING, "power_iterations": None, "seed": 0}
    for k, v in given.items():
        out[k] = None if (k == "power_iterations" and v is None) else _arrays.count(v, f"whitening_solver[{k!r}]")
    return {"randomized": out}


def _init(init: Any) -> tuple:
    """The ``init`` keyword as (the JSON form of ``Init``, the matrix of a given start)."""
    if isinstance(init, str):
        if init == "random":
            return {"random": {"seed": 0}}, None
        if init in ("identity", "linear"):
            return init, None
        raise PredictiveProjectionError(
            f"init: unknown start {init!r}: use \"identity\", \"linear\", \"random\", "
            "{\"random\": {\"seed\": k}} or a (d, D) array"
        )
    if isinstance(init, dict):
        if set(init) != {"random"} or not isinstance(init["random"], dict) or set(init["random"]) != {"seed"}:
            raise PredictiveProjectionError(f"init: a dict start is {{\"random\": {{\"seed\": k}}}}, got {init!r}")
        return {"random": {"seed": _arrays.count(init["random"]["seed"], "init['random']['seed']")}}, None
    # A given matrix travels as an array; the JSON holds a placeholder the extension replaces.
    return "identity", _arrays.matrix(init, "init")


def _fit_params(n_components: int, kw: dict) -> tuple:
    """``FitParams`` as JSON from the keywords of :func:`fit`, and the matrix of a given start.

    Only the settings the caller gave travel (``None`` leaves a setting to the Rust library,
    which fills in its default and resolves those that depend on others, such as the search,
    which follows the rows: ``FitParams::check``)."""
    p: dict = {"n_components": n_components}
    obj: dict = {}
    if kw["mass"] is not None:
        obj["mass"] = _arrays.real(kw["mass"], "mass")
    if kw["method"] is not None:
        if not isinstance(kw["method"], str):
            raise PredictiveProjectionError(f"method: expected a string, got {kw['method']!r}")
        obj["method"] = kw["method"]
    if kw["tolerance"] is not None:
        obj["tolerance"] = _arrays.real(kw["tolerance"], "tolerance")
    if kw["reward_weight"] is not None:
        obj["reward_weight"] = _arrays.real(kw["reward_weight"], "reward_weight")
    if obj:
        p["objective"] = obj
    if kw["whitening"] is not None:
        p["whitening"] = _whitening(kw["whitening"])
    if kw["whitening_solver"] is not None:
        p["whitening_solver"] = _solver(kw["whitening_solver"])
    if kw["max_evals"] is not None:
        p["max_evals"] = _arrays.count(kw["max_evals"], "max_evals", minimum=1)
    if kw["direction_tol"] is not None:
        tol = kw["direction_tol"]
        p["direction_tol"] = None if tol is False else _arrays.real(tol, "direction_tol")
    if kw["rows"] is not None:
        if kw["rows"] not in ("free", "gram_schmidt", "orthonormal"):
            raise PredictiveProjectionError(
                f"rows: use \"free\" (the paper's fit), \"gram_schmidt\" (orthonormalised after the fit) "
                f"or \"orthonormal\" (orthonormal during the fit); got {kw['rows']!r}"
            )
        p["rows"] = kw["rows"]
    for name in ("restarts", "seed"):
        if kw[name] is not None:
            p[name] = _arrays.count(kw[name], name)
    if kw["reward_start"] is not None:
        p["reward_start"] = _arrays.flag(kw["reward_start"], "reward_start")
    if kw.get("action_echo") is not None:
        echo = kw["action_echo"]
        p["action_echo"] = None if echo is False else _arrays.real(echo, "action_echo")
    matrix = None
    if kw["init"] is not None:
        p["init"], matrix = _init(kw["init"])
    sr = kw["search"]
    if sr is False:
        p["search"] = None
    elif sr is True:
        p["search"] = {}
    elif sr is not None:
        keys = {"candidates", "samples", "evals", "keep", "seed", "paper_first"}
        if not isinstance(sr, dict) or set(sr) - keys:
            raise PredictiveProjectionError(
                f"search: expected None, True, False or a dict of {', '.join(sorted(keys))}; got {sr!r}"
            )
        p["search"] = {
            k: _arrays.flag(v, f"search[{k!r}]") if k == "paper_first" else _arrays.count(v, f"search[{k!r}]")
            for k, v in sr.items()
        }
    ws = kw["warm_start"]
    if ws is False:
        p["warm_start"] = None
    elif ws is not None and ws is not True:
        if not isinstance(ws, dict):
            raise PredictiveProjectionError(
                f"warm_start: expected None, True, False or a dict of samples, refine_evals, seed; got {ws!r}"
            )
        unknown = set(ws) - {"samples", "refine_evals", "seed"}
        if unknown:
            raise PredictiveProjectionError(f"warm_start: unknown key(s) {sorted(unknown)}; use samples, refine_evals, seed")
        p["warm_start"] = {k: _arrays.count(v, f"warm_start[{k!r}]") for k, v in ws.items()}
    return json.dumps(p), matrix


def fit(
    states: Any,
    next_states: Any,
    actions: Any,
    n_components: int = 2,
    *,
    mass: Optional[float] = None,
    method: Optional[str] = None,
    tolerance: Optional[float] = None,
    whitening: Union[None, str, int, float, bool] = None,
    whitening_solver: Union[None, str, dict] = None,
    max_evals: Optional[int] = None,
    direction_tol: Union[None, float, bool] = None,
    rows: Optional[str] = None,
    restarts: Optional[int] = None,
    seed: Optional[int] = None,
    init: Any = None,
    warm_start: Union[None, bool, dict] = None,
    search: Union[None, bool, dict] = None,
    rewards: Any = None,
    reward_weight: Optional[float] = None,
    reward_start: Optional[bool] = None,
    action_echo: Union[None, float, bool] = None,
    progress: bool = False,
    callback: Optional[Callable[[int, float], Optional[bool]]] = None,
) -> StateMap:
    """Fits a predictive projection: a ``d x D`` matrix ``A`` under which soft nearest
    neighbours in the projected states predict the projected next states (Sprague 2009).

    ``states`` and ``next_states`` are ``(n, D)``, ``actions`` ``(n,)`` integer ids (integral
    floats accepted). float64, float32 and uint8 states are read in place, never copied
    whole to float64: camera frames (``uint8``) and memory-mapped logs (``np.load(path,
    mmap_mode="r")``) are whitened a block of rows at a time, so the fit's memory is the
    caller's array plus the ``(n, k)`` whitened copy it works on. The keywords build the Rust library's one ``FitParams`` value (the form
    ``pp fit`` uses and a fitted map's ``trace["params"]`` records); ``None`` keeps the
    library's default, read from Rust (:func:`fit_defaults` lists them all): ``mass``
    {mass} (the neighbour mass kept by truncation), ``method`` ``"auto"`` (or ``"exact"``,
    ``"truncated"``, ``"fast"``), ``tolerance`` {tolerance} (the fast kernel's),
    ``whitening`` ``"all"`` (every non-null principal direction; an int keeps that many, a
    float a variance fraction, False fits on the raw states), ``whitening_solver`` ``"auto"``
    (the exact eigendecomposition, or for an int ``whitening`` on frames at least 2048 wide
    the seeded randomized range finder; ``"exact"``, ``"randomized"`` or ``{{"randomized":
    {{"seed": k}}}}`` choose), ``max_evals`` {max_evals},
    ``direction_tol`` {direction_tol} (False: off), ``rows`` ``"{rows}"`` (orthonormal during
    the fit, with one learned width: ``A`` cannot lose a dimension; where the default search
    keeps the paper's answer, ``A`` is that fit's, with free rows, and ``search=False`` fits
    with orthonormal rows always; ``"free"`` is the paper's unconstrained fit,
    ``"gram_schmidt"`` orthonormalises its rows after it; either turns the default search off
    unless ``search`` is given), ``restarts`` {restarts} (random
    orthonormal restarts, the lowest objective kept), ``seed`` 0 (the restarts'),
    ``init`` ``"identity"`` (or ``"linear"``, ``{{"random": {{"seed": k}}}}`` with ``"random"``
    short for seed 0, or a ``(d, D')`` array), ``warm_start`` a {warm_samples}-sample first
    stage on large data (False: off; a dict of ``samples``, ``refine_evals``, ``seed``),
    ``search`` the paper's fit first (the default: fit the paper's way, then screen the
    ``init``, linear, TICA and {search_candidates} random starts on a {search_samples}-sample
    subsample, and keep the paper's answer unless a screened start beats its row space
    clearly, in which case that start is fitted on all the data; False fits from ``init``
    alone; True with other rows screens without the paper's fit; a dict of ``candidates``,
    ``samples``, ``evals``, ``keep``, ``seed``, ``paper_first`` changes those settings).
    ``pp.fit(..., rows="free")`` is the paper's fit exactly. ``action_echo`` (off)
    takes a share in (0, 1]: the directions of the next states whose variance lies at least
    that much between the actions' means (what the action alone sets, such as the torque
    arrow Gymnasium's Pendulum-v1 draws; 0.9 leaves it out) are left out before the fit; ``trace["action_echo"]``
    records the shares (docs/algorithm.md, "Directions the action alone sets").

    ``rewards`` (``(n,)``) turns on the reward term (docs/extensions.md): the soft-neighbour
    prediction error of the rewards, normalised by their variance, weighted by
    ``reward_weight`` ({reward_weight}); ``reward_start`` ({reward_start}) adds the reward-led
    start (a first stage with the reward term weighing {lead_factor:g} times more, then the
    fit), which keeps the fit off reward-irrelevant but predictable directions.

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
    >>> m = pp.fit(states, next_states, a, n_components=2)
    >>> m.transform(states).shape, m.transform(states[0]).shape
    ((600, 2), (2,))
    >>> z = np.c_[m.transform(states), np.ones(600)]          # the learned state predicts x:
    >>> residual = np.linalg.lstsq(z, x, rcond=None)[1]
    >>> bool(np.all(residual / (600 * x.var(axis=0)) < 0.01))
    True

    On this task the paper's fit (``rows="free"``) keeps only one of the two directions
    (``A`` loses rank, as the paper's §2 warns); the default's screen rejects that answer and
    fits a screened start with orthonormal rows, which cannot lose one. docs/results.md
    measures both on every task.
    """
    if rewards is None:
        if reward_weight is not None:
            raise PredictiveProjectionError("reward_weight: the reward term needs rewards=(n,) array")
        r = None
    else:
        r = _arrays.vector(rewards, "rewards")
        if reward_weight is None:
            reward_weight = _native.DEFAULT_REWARD_WEIGHT
    d = _arrays.count(n_components, "n_components", minimum=1)
    params, init_matrix = _fit_params(d, dict(
        mass=mass, method=method, tolerance=tolerance, whitening=whitening, whitening_solver=whitening_solver,
        max_evals=max_evals,
        direction_tol=direction_tol, rows=rows, restarts=restarts, seed=seed, init=init,
        warm_start=warm_start, search=search, reward_weight=reward_weight, reward_start=reward_start,
        action_echo=action_echo,
    ))
    if callback is not None and not callable(callback):
        raise PredictiveProjectionError(f"callback: expected a callable (evaluation, value) -> bool, got {callback!r}")
    s = _arrays.frames(states, "states", allow_1d_column=True)
    s2 = _arrays.frames(next_states, "next_states", allow_1d_column=True)
    if s.dtype != s2.dtype:
        # One dtype for both, the narrower one widened (the values are the same).
        wide = np.promote_types(s.dtype, s2.dtype)
        s, s2 = s.astype(wide, copy=False), s2.astype(wide, copy=False)
    a = _arrays.actions(actions)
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
        native = _native.fit(s, s2, a, params, init_matrix=init_matrix, rewards=r, observer=observer)
    finally:
        if bar is not None:
            if last[1]:
                bar.update(*last, final=True)
            bar.close()
    return StateMap(native)


def baseline(
    method: str,
    states: Any,
    next_states: Any,
    actions: Any,
    n_components: int = 2,
    *,
    whitening: Union[str, int, float] = "all",
) -> StateMap:
    """A closed-form linear baseline as a :class:`StateMap` (milliseconds, one
    eigendecomposition): ``"linear"`` (the linear predictive projection: per action, least
    squares of the whitened next state on the state; the directions it predicts best; a small
    ridge where one action's states do not span every whitened direction),
    ``"tica"`` (time-lagged CCA: the slowest linear features) or ``"pca"`` (the leading
    principal components of the states). ``whitening`` chooses the components kept before
    ``"linear"`` and ``"tica"`` as in :func:`fit` (``"all"``, an int count, a float variance
    fraction; on pixels a count such as 30 keeps the directions that carry the image).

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
    if whitening is False:
        raise PredictiveProjectionError("whitening: the baselines whiten; pass \"all\", an int or a float")
    w = None if method == "pca" and whitening == "all" else json.dumps(_whitening(whitening))
    return StateMap(_native.baseline(method, s, s2, a, _arrays.count(n_components, "n_components", minimum=1), w))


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
    if not isinstance(method, str):
        raise PredictiveProjectionError(f"method: expected a string, got {method!r}")
    params = {"mass": _arrays.real(mass, "mass"), "method": method}
    if tolerance is not None:
        params["tolerance"] = _arrays.real(tolerance, "tolerance")
    return _native.objective(s, s2, a, m, params=json.dumps(params), whiten=bool(whiten))


def _fit_doc_defaults() -> dict:
    """The defaults quoted in :func:`fit`'s docstring, from the Rust library."""
    p = fit_defaults(2)
    return dict(
        mass=p["objective"]["mass"], tolerance=p["objective"]["tolerance"], max_evals=p["max_evals"],
        direction_tol=p["direction_tol"], rows=p["rows"], restarts=p["restarts"],
        warm_samples=p["warm_start"]["samples"], reward_weight=_native.DEFAULT_REWARD_WEIGHT,
        reward_start=p["reward_start"], lead_factor=_native.REWARD_LEAD_FACTOR,
        search_candidates=_search_defaults()["candidates"], search_samples=_search_defaults()["samples"],
    )


def _search_defaults() -> dict:
    """The search's settings with every default (``FitParams::search``), from the Rust library."""
    return json.loads(_native.default_search())


if fit.__doc__ is not None:  # None under python -OO
    fit.__doc__ = fit.__doc__.format(**_fit_doc_defaults())
