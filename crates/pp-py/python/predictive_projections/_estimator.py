"""The fit as a scikit-learn style estimator."""

from __future__ import annotations

import inspect
from typing import Any, Optional

import numpy as np

from ._map import StateMap, fit
from ._native import PredictiveProjectionError

# Every keyword of `fit` but the data (`rewards` is an argument of `PredictiveProjection.fit`).
_FIT_KEYWORDS = [
    name
    for name, p in inspect.signature(fit).parameters.items()
    if p.kind is inspect.Parameter.KEYWORD_ONLY and name != "rewards"
]


class PredictiveProjection:
    """:func:`fit` with scikit-learn's conventions: the constructor stores the settings
    (``n_components`` and every keyword of :func:`fit`, ``None`` meaning the default),
    :meth:`fit` learns, :meth:`transform` maps. ``get_params``/``set_params`` work, and so
    does ``sklearn.base.clone`` when scikit-learn is installed (it is not needed otherwise).

    After fitting: ``state_map_`` (the :class:`StateMap`), ``components_`` (``A``, ``(d, D')``),
    ``n_iter_`` (objective evaluations), ``n_features_in_``.

    >>> import numpy as np, predictive_projections as pp
    >>> rng = np.random.default_rng(0)
    >>> x = rng.uniform(-1, 1, size=(400, 2)); a = rng.integers(0, 2, size=400)
    >>> x2 = 0.9 * x + 0.1 * np.c_[2 * a - 1, 1 - 2 * a]
    >>> s, s2 = np.c_[x, rng.normal(size=(400, 2))], np.c_[x2, rng.normal(size=(400, 2))]
    >>> est = pp.PredictiveProjection(n_components=2, max_evals=50)
    >>> est.fit(s, s2, a).transform(s).shape
    (400, 2)
    >>> est.get_params()["max_evals"], est.components_.shape
    (50, (2, 4))
    """

    def __init__(
        self,
        n_components: int = 2,
        *,
        mass: Optional[float] = None,
        method: Optional[str] = None,
        tolerance: Optional[float] = None,
        whiten: Optional[bool] = None,
        whitening: Any = None,
        max_evals: Optional[int] = None,
        direction_tol: Any = None,
        gram_schmidt: Optional[bool] = None,
        orthonormal: Optional[bool] = None,
        restarts: Optional[int] = None,
        seed: Optional[int] = None,
        init: Any = None,
        warm_start: Any = None,
        reward_weight: Optional[float] = None,
        reward_start: Optional[bool] = None,
        progress: bool = False,
        callback: Any = None,
    ) -> None:
        self.n_components = n_components
        self.mass = mass
        self.method = method
        self.tolerance = tolerance
        self.whiten = whiten
        self.whitening = whitening
        self.max_evals = max_evals
        self.direction_tol = direction_tol
        self.gram_schmidt = gram_schmidt
        self.orthonormal = orthonormal
        self.restarts = restarts
        self.seed = seed
        self.init = init
        self.warm_start = warm_start
        self.reward_weight = reward_weight
        self.reward_start = reward_start
        self.progress = progress
        self.callback = callback

    @classmethod
    def _param_names(cls) -> list:
        return ["n_components"] + _FIT_KEYWORDS

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's settings by name."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> "PredictiveProjection":
        """Changes settings by name; an unknown name is an error."""
        valid = set(self._param_names())
        for name, value in params.items():
            if name not in valid:
                raise PredictiveProjectionError(
                    f"set_params: unknown parameter {name!r}; valid: {', '.join(sorted(valid))}"
                )
            setattr(self, name, value)
        return self

    def fit(self, states: Any, next_states: Any, actions: Any, rewards: Any = None) -> "PredictiveProjection":
        """Fits on the transitions ``(states, actions, next_states)`` (and ``rewards``, which
        turn the reward term on); returns ``self``."""
        kw = {name: getattr(self, name) for name in _FIT_KEYWORDS}
        self.state_map_ = fit(states, next_states, actions, self.n_components, rewards=rewards, **kw)
        trace = self.state_map_.trace or {}
        self.components_ = self.state_map_.projection
        self.n_iter_ = int(trace.get("evaluations", 0))
        self.n_features_in_ = self.state_map_.n_features
        return self

    def _fitted(self) -> StateMap:
        m = getattr(self, "state_map_", None)
        if m is None:
            raise PredictiveProjectionError(
                "this PredictiveProjection is not fitted yet: call fit(states, next_states, actions) first"
            )
        return m

    def transform(self, X: Any) -> np.ndarray:
        """Maps observations ``(n, D)`` to ``(n, d)`` in the unit box."""
        return self._fitted().transform(X)

    def fit_transform(self, states: Any, next_states: Any, actions: Any, rewards: Any = None) -> np.ndarray:
        """Fits, then maps ``states``."""
        return self.fit(states, next_states, actions, rewards).transform(states)

    def __repr__(self) -> str:
        defaults = PredictiveProjection()
        changed = [f"{k}={v!r}" for k, v in self.get_params().items() if v is not getattr(defaults, k)]
        return f"PredictiveProjection({', '.join(changed)})"
