"""Predictive projections (N. Sprague, IJCAI 2009) from Python: learn a small linear state
space from raw, noisy, high-dimensional observations in which ordinary reinforcement
learning (LSPI with radial basis functions) works, at the speed of the Rust library.

The pipeline: :func:`fit` (or a closed-form :func:`baseline`) gives a :class:`StateMap`;
``StateMap.transform`` maps observations into the unit box; :class:`RbfBasis`,
:func:`random_cover`, :func:`lstdq` and :func:`lspi` learn a :class:`GreedyPolicy` there.
Every bad input raises :class:`PredictiveProjectionError` (a ``ValueError``).
"""

from ._native import VERSION as __version__
from ._native import PredictiveProjectionError
from ._map import StateMap, baseline, fit, objective
from ._rl import GreedyPolicy, LspiResult, RbfBasis, lspi, lstdq, random_cover
from ._estimator import PredictiveProjection

__all__ = [
    "PredictiveProjectionError",
    "StateMap",
    "fit",
    "baseline",
    "objective",
    "RbfBasis",
    "random_cover",
    "lstdq",
    "lspi",
    "LspiResult",
    "GreedyPolicy",
    "PredictiveProjection",
    "__version__",
]
