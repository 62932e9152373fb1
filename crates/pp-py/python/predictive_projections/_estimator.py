"""The fit as a scikit-learn estimator (scikit-learn is optional: without it the estimator
keeps the same conventions on its own)."""

from __future__ import annotations

import inspect
import json
from typing import Any, Optional, Tuple

import numpy as np

from ._map import StateMap, fit
from ._native import PredictiveProjectionError

try:
    from sklearn.base import BaseEstimator, TransformerMixin
    from sklearn.exceptions import NotFittedError as _SklearnNotFittedError
except ImportError:  # scikit-learn is not installed (or does not import): the plain class
    _BASES: Tuple[type, ...] = ()
    _HAVE_SKLEARN = False

    class NotFittedError(PredictiveProjectionError, AttributeError):
        """A :class:`PredictiveProjection` used before ``fit`` (an ``AttributeError`` and a
        :class:`PredictiveProjectionError`, as scikit-learn's ``NotFittedError`` is an
        ``AttributeError`` and a ``ValueError``)."""

else:
    _BASES = (TransformerMixin, BaseEstimator)
    _HAVE_SKLEARN = True

    class NotFittedError(PredictiveProjectionError, _SklearnNotFittedError):  # type: ignore[no-redef]
        """A :class:`PredictiveProjection` used before ``fit``: scikit-learn's
        ``NotFittedError`` and a :class:`PredictiveProjectionError`."""


# Every keyword of `fit` but the data (`rewards` is an argument of `PredictiveProjection.fit`).
_FIT_KEYWORDS = [
    name
    for name, p in inspect.signature(fit).parameters.items()
    if p.kind is inspect.Parameter.KEYWORD_ONLY and name != "rewards"
]


def _raw_linear_part(state_map: StateMap) -> Tuple[np.ndarray, np.ndarray]:
    """``(mean, M)`` with ``(X - mean) @ M.T`` the map's projection of raw ``X`` before the
    unit-box scaling: ``M = A W``, ``W = diag(variances)^-1/2 U`` the whitening (``mean`` 0
    and ``M = A`` without whitening), read from the map's JSON."""
    doc = json.loads(state_map.to_json())
    a = np.asarray(doc["projection"], dtype=np.float64)
    whitening = doc.get("whitening")
    if whitening is None:
        return np.zeros(a.shape[1]), a
    pca = whitening["pca"]
    u = np.asarray(pca["components"], dtype=np.float64)
    w = u / np.sqrt(np.asarray(pca["variances"], dtype=np.float64))[:, None]
    return np.asarray(pca["mean"], dtype=np.float64), a @ w


class PredictiveProjection(*_BASES):  # type: ignore[misc]
    """:func:`fit` with scikit-learn's conventions: the constructor stores the settings
    (``n_components`` and every keyword of :func:`fit`, ``None`` meaning the default),
    :meth:`fit` learns, :meth:`transform` maps. With scikit-learn installed it is a
    ``BaseEstimator`` and ``TransformerMixin`` (so ``get_params``/``set_params``,
    ``sklearn.base.clone``, the parameter ``repr`` and ``check_is_fitted`` are scikit-learn's
    own); without it the class gives the same methods itself.

    After fitting (every attribute in the coordinates of the caller's states ``X``, ``(n, D)``,
    except ``projection_``):

    * ``components_``, ``(d, D)``: the linear part of the map from raw ``X`` to the learned
      state before the unit-box scaling, the whitening folded in: that state is
      ``(X - mean_) @ components_.T`` (``components_ = A W``, with ``W = diag(v)^-1/2 U`` the
      whitening's ``D' x D`` matrix: ``U`` the principal directions, ``v`` their variances),
      and :meth:`transform` maps each of its ``d`` columns affinely onto ``[0, 1]`` over the
      training states (the unit box);
    * ``mean_``, ``(D,)``: the training states' mean, which the whitening subtracts (zeros
      with ``whitening=False``);
    * ``projection_``, ``(d, D')``: ``A`` itself, on the whitened coordinates (``D'`` the
      whitening's width; ``D' = D`` and ``projection_ == components_`` without whitening);
    * ``state_map_`` (the :class:`StateMap`), ``n_iter_`` (objective evaluations) and
      ``n_features_in_`` (``D``).

    >>> import numpy as np, predictive_projections as pp
    >>> rng = np.random.default_rng(0)
    >>> x = rng.uniform(-1, 1, size=(400, 2)); a = rng.integers(0, 2, size=400)
    >>> x2 = 0.9 * x + 0.1 * np.c_[2 * a - 1, 1 - 2 * a]
    >>> s, s2 = np.c_[x, rng.normal(size=(400, 2))], np.c_[x2, rng.normal(size=(400, 2))]
    >>> est = pp.PredictiveProjection(n_components=2, max_evals=50)
    >>> est
    PredictiveProjection(max_evals=50)
    >>> est.fit(s, s2, a).transform(s).shape
    (400, 2)
    >>> est.get_params()["max_evals"], est.components_.shape, est.projection_.shape
    (50, (2, 4), (2, 4))
    >>> y = (s - est.mean_) @ est.components_.T        # the learned state before the unit box
    >>> z = est.transform(s)
    >>> bool(np.allclose((y - y.min(axis=0)) / (y.max(axis=0) - y.min(axis=0)), z))
    True
    """

    def __init__(
        self,
        n_components: int = 2,
        *,
        mass: Optional[float] = None,
        method: Optional[str] = None,
        tolerance: Optional[float] = None,
        whitening: Any = None,
        whitening_solver: Any = None,
        max_evals: Optional[int] = None,
        direction_tol: Any = None,
        rows: Optional[str] = None,
        restarts: Optional[int] = None,
        seed: Optional[int] = None,
        init: Any = None,
        warm_start: Any = None,
        search: Any = None,
        reward_weight: Optional[float] = None,
        reward_start: Optional[bool] = None,
        action_echo: Any = None,
        progress: bool = False,
        callback: Any = None,
    ) -> None:
        self.n_components = n_components
        self.mass = mass
        self.method = method
        self.tolerance = tolerance
        self.whitening = whitening
        self.whitening_solver = whitening_solver
        self.max_evals = max_evals
        self.direction_tol = direction_tol
        self.rows = rows
        self.restarts = restarts
        self.seed = seed
        self.init = init
        self.warm_start = warm_start
        self.search = search
        self.reward_weight = reward_weight
        self.reward_start = reward_start
        self.action_echo = action_echo
        self.progress = progress
        self.callback = callback

    @classmethod
    def _param_names(cls) -> list:
        """The constructor's parameters, sorted (as scikit-learn lists them)."""
        params = inspect.signature(cls.__init__).parameters
        return sorted(name for name in params if name != "self")

    if not _HAVE_SKLEARN:

        def get_params(self, deep: bool = True) -> dict:
            """The constructor's settings by name."""
            return {name: getattr(self, name) for name in self._param_names()}

        def __repr__(self) -> str:
            # As scikit-learn's: the settings that differ from the constructor's defaults
            # (compared by repr, so arrays and NaN compare by value).
            defaults = {
                name: p.default for name, p in inspect.signature(type(self).__init__).parameters.items() if name != "self"
            }
            changed = [
                f"{name}={value!r}" for name, value in self.get_params().items() if repr(value) != repr(defaults[name])
            ]
            return f"{type(self).__name__}({', '.join(changed)})"

    def set_params(self, **params: Any) -> "PredictiveProjection":
        """Changes settings by name; an unknown name is a :class:`PredictiveProjectionError`."""
        valid = set(self._param_names())
        for name in params:
            if name not in valid:
                raise PredictiveProjectionError(
                    f"set_params: unknown parameter {name!r}; valid: {', '.join(sorted(valid))}"
                )
        if _HAVE_SKLEARN:
            super().set_params(**params)
        else:
            for name, value in params.items():
                setattr(self, name, value)
        return self

    def fit(self, states: Any, next_states: Any, actions: Any, rewards: Any = None) -> "PredictiveProjection":
        """Fits on the transitions ``(states, actions, next_states)`` (and ``rewards``, which
        turn the reward term on); returns ``self``."""
        kw = {name: getattr(self, name) for name in _FIT_KEYWORDS}
        state_map = fit(states, next_states, actions, self.n_components, rewards=rewards, **kw)
        trace = state_map.trace or {}
        self.state_map_ = state_map
        self.mean_, self.components_ = _raw_linear_part(state_map)
        self.projection_ = state_map.projection
        self.n_iter_ = int(trace.get("evaluations", 0))
        self.n_features_in_ = state_map.n_features
        return self

    def __sklearn_is_fitted__(self) -> bool:
        """Whether :meth:`fit` has run (what ``sklearn.utils.validation.check_is_fitted``
        asks)."""
        return getattr(self, "state_map_", None) is not None

    def _fitted(self) -> StateMap:
        if not self.__sklearn_is_fitted__():
            raise NotFittedError(
                f"this {type(self).__name__} is not fitted yet: call fit(states, next_states, actions) first"
            )
        return self.state_map_

    def transform(self, X: Any) -> np.ndarray:
        """Maps observations ``(n, D)`` to ``(n, d)`` in the unit box (one row ``(D,)`` to
        ``(d,)``). Before :meth:`fit`: ``NotFittedError`` (scikit-learn's, when installed;
        also a :class:`PredictiveProjectionError`)."""
        return self._fitted().transform(X)

    def fit_transform(self, states: Any, next_states: Any, actions: Any, rewards: Any = None) -> np.ndarray:
        """Fits, then maps ``states``."""
        return self.fit(states, next_states, actions, rewards).transform(states)
