"""Predictive projections (N. Sprague, IJCAI 2009) from Python: learn a small linear state
space from raw, noisy, high-dimensional observations in which ordinary reinforcement
learning (LSPI with radial basis functions) works, at the speed of the Rust library.

The pipeline: :func:`fit` (or a closed-form :func:`baseline`) gives a :class:`StateMap`;
``StateMap.transform`` maps observations into the unit box; :class:`RbfBasis`,
:func:`random_cover`, :func:`lstdq` and :func:`lspi` learn a :class:`GreedyPolicy` there;
:func:`fqi` (fitted Q iteration with extremely randomized trees) learns a
:class:`ForestPolicy` where a linear basis does not reach.
Every bad input raises :class:`PredictiveProjectionError` (a ``ValueError``).

:class:`PredictiveProjection` is the fit as a scikit-learn estimator (it derives from
scikit-learn's ``BaseEstimator`` when scikit-learn is installed, which is not needed
otherwise; the package imports its module, and so scikit-learn, on first use of the name).

With ``gymnasium`` installed: :func:`collect`, :class:`NoisyMix`,
:class:`ProjectedObservation`, :class:`Grayscale` and :func:`evaluate` take any Gymnasium
environment through the pipeline, :func:`control` goes from an environment to a policy in
one call (rounds of collection and :func:`fqi`, optionally through a state map), and
``import predictive_projections.envs`` registers the paper's environments
(``pp/Pendulum-v0``, ``pp/NoisyPendulum-v0``, ``pp/Create-v0``). The package imports
gymnasium only when one of these is used.
"""

from typing import Any

from ._native import VERSION as __version__
from ._native import PredictiveProjectionError
from ._map import StateMap, baseline, fit, fit_defaults, objective
from ._rl import GreedyPolicy, LspiResult, RbfBasis, lspi, lstdq, random_cover
from ._control import ForestPolicy, FqiResult, FqiStage, fqi

__all__ = [
    "PredictiveProjectionError",
    "StateMap",
    "fit",
    "fit_defaults",
    "baseline",
    "objective",
    "RbfBasis",
    "random_cover",
    "lstdq",
    "lspi",
    "LspiResult",
    "GreedyPolicy",
    "fqi",
    "FqiResult",
    "FqiStage",
    "ForestPolicy",
    "PredictiveProjection",
    "__version__",
    "collect",
    "evaluate",
    "NoisyMix",
    "ProjectedObservation",
    "Grayscale",
    "Transitions",
    "Evaluation",
    "control",
    "Control",
    "DiscreteActions",
]

_GYM_NAMES = ("collect", "evaluate", "NoisyMix", "ProjectedObservation", "Grayscale", "Transitions", "Evaluation")
_LEARN_NAMES = ("control", "Control", "DiscreteActions")


def __getattr__(name: str) -> Any:
    """The estimator and the Gymnasium helpers, imported on first use (importing
    scikit-learn takes seconds; gymnasium is an optional dependency)."""
    if name == "PredictiveProjection":
        from ._estimator import PredictiveProjection

        globals()["PredictiveProjection"] = PredictiveProjection
        return PredictiveProjection
    if name in _GYM_NAMES or name in _LEARN_NAMES:
        try:
            from . import _gym, _learn
        except ModuleNotFoundError as e:
            if e.name == "gymnasium":
                raise ImportError(
                    f"predictive_projections.{name} needs gymnasium: pip install gymnasium"
                ) from None
            raise
        return getattr(_gym if name in _GYM_NAMES else _learn, name)
    raise AttributeError(f"module 'predictive_projections' has no attribute {name!r}")


def __dir__() -> "list[str]":
    return sorted(set(globals()) | set(__all__))
