"""The Python examples in the docs run and do what their text says."""

import re

import numpy as np
import pytest

from conftest import REPO

# The snake_case identifiers of a fit's stop reason (pp_core::FitStop as the JSON writes it).
STOPS = {"budget", "converged", "line_search_failed", "direction_settled", "stopped"}


def blocks(page):
    text = (REPO / page).read_text()
    found = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert found, f"{page} has no Python examples"
    return found


def run(code, page):
    namespace = {"__name__": "__docs__"}
    exec(compile(code, page, "exec"), namespace)
    return namespace


def test_python_md_pipeline_balances_the_pendulum(capsys):
    """docs/python.md, "The pipeline": the paper's protocol learns a policy that balances
    the pendulum for the whole of every one of its 10 evaluation episodes."""
    code = blocks("docs/python.md")[0]
    ns = run(code, "docs/python.md")
    out = capsys.readouterr().out
    # About 4500 samples from 500 random episodes, each ending in a fall (reward -1).
    n = len(ns["actions"])
    assert 4000 < n < 5000 and ns["terminal"].sum() == 500
    np.testing.assert_array_equal(ns["rewards"], -ns["terminal"].astype(float))
    assert f"{n} samples, 500 falls" in out
    assert ns["m"].trace["stop"] in STOPS and f"stopped: {ns['m'].trace['stop']}" in out
    assert ns["result"].termination.startswith("converged")
    balanced = ns["balanced"]
    assert balanced.shape == (10,) and (balanced == 3000).all(), balanced
    assert "balanced 3000.0 steps on average over 10 episodes" in out


def test_python_md_frames_fit_from_a_memory_mapped_log(capsys, tmp_path, monkeypatch):
    """docs/python.md, "Frames": a uint8 log on disk, memory-mapped, fitted and mapped."""
    monkeypatch.chdir(tmp_path)
    code = blocks("docs/python.md")[1]
    ns = run(code, "docs/python.md")
    assert isinstance(ns["frames"], np.memmap) and ns["frames"].dtype == np.uint8
    assert capsys.readouterr().out.strip() == "(2001, 1) float64"
    # The learned coordinate is the bar's position (its offset from the centre of each 40-pixel cell).
    offset = 15 * np.sin(0.05 * np.arange(2001))
    assert abs(np.corrcoef(ns["z"][:, 0], offset)[0, 1]) > 0.95


def test_readme_quick_start_balances_the_pendulum(capsys):
    """README.md, "Quick start in Python": gym.make -> pp.collect -> pp.fit -> LSPI ->
    pp.evaluate prints 3000.0, every one of the 10 episodes balanced to the 3000-step limit."""
    pytest.importorskip("gymnasium")
    (code,) = blocks("README.md")
    ns = run(code, "README.md")
    out = capsys.readouterr().out
    # 8 mixed values in, the default fit's 2-D map out.
    assert ns["data"].states.shape[1] == 8 and ns["m"].n_components == 2
    assert ns["m"].trace["stop"] in STOPS
    assert ns["lspi"].termination.startswith("converged")
    lengths = ns["result"].lengths
    assert lengths.shape == (10,) and (lengths == 3000).all(), lengths
    assert out.strip().splitlines()[-1] == "3000.0"


def test_pp_py_readme_example_balances_the_pendulum(capsys):
    """crates/pp-py/README.md: the Gymnasium version prints 3000.0, every one of the 10
    episodes balanced to the environment's 3000-step limit."""
    pytest.importorskip("gymnasium")
    (code,) = blocks("crates/pp-py/README.md")
    ns = run(code, "crates/pp-py/README.md")
    out = capsys.readouterr().out
    assert ns["data"].states.shape[1] == 8 and ns["m"].n_components == 2
    steps = ns["steps"]
    assert steps.shape == (10,) and (steps == 3000).all(), steps
    assert out.strip().splitlines()[-1] == "3000.0"


@pytest.mark.parametrize("page", ["docs/gymnasium.md"])
def test_python_blocks_run(page):
    pytest.importorskip("gymnasium")
    for code in blocks(page):
        run(code, page)
