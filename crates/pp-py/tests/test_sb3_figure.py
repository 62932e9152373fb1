"""``examples/sb3_figure.py`` draws sb3_control.py's curves without SB3 installed: a panel
per task and algorithm, and a legend that names a ``pp`` run by the settings where they
differ from the example's defaults for its task (``pp_defaults`` in results.json)."""

import json
import os
import subprocess
import sys

EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "examples")


def result(agent, final, **pp):
    r = {"task": "CartPole-v1", "algo": "ppo", "agent": agent, "steps": 100_000, "final_mean_return": final,
         "curve": [[10_000, 20.0], [100_000, final]]}
    if agent == "pp":
        r.update({"pp_dims": 8, "pp_stack": 8, "pp_velocity": True, "pp_last_action": True, "pp_defaults": True, **pp})
    return r


def test_sb3_figure_labels_the_pp_runs_by_their_settings(tmp_path):
    runs = [result("true", 500.0), result("pp", 457.0), result("pp", 99.0, pp_stack=4, pp_velocity=False,
                                                                pp_last_action=False, pp_defaults=False)]
    paths = []
    for i, r in enumerate(runs):
        paths.append(str(tmp_path / f"{i}.json"))
        with open(paths[-1], "w") as f:
            json.dump(r, f)
    out = tmp_path / "curves.svg"
    subprocess.run([sys.executable, os.path.join(EXAMPLES, "sb3_figure.py"), *paths, "--out", str(out)], check=True)
    svg = out.read_text()
    assert svg.startswith("<svg") and svg.count("<polyline") == 3
    assert ">true: final 500<" in svg and ">pp: final 457<" in svg
    assert ">pp d=8 stack=4 no velocity: final 99<" in svg
