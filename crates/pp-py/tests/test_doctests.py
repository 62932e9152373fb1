"""The docstring examples run (against the installed package)."""

import doctest
import importlib

import pytest

MODULES = [
    "predictive_projections._map",
    "predictive_projections._rl",
    "predictive_projections._estimator",
    "predictive_projections._gym",
    "predictive_projections._control",
    "predictive_projections._learn",
    "predictive_projections.envs",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0
