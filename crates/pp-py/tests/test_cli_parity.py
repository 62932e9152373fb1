"""The package gives the Rust library's answers, bit for bit: a map fitted from Python equals
the one `pp fit` writes for the same files."""

import json
import subprocess

import numpy as np

import predictive_projections as pp
from conftest import noisy_pendulum


def test_fit_matches_the_command(tmp_path, pp_binary):
    s, s2, a, _ = noisy_pendulum(1200, seed=7)
    for name, arr in (("s", s), ("s2", s2), ("a", a)):
        np.save(tmp_path / f"{name}.npy", arr)
    for flags, kw in (([], {}), (["--orthonormal", "false"], {"rows": "free"}),
                      (["--init", "linear", "--search", "false"], {"init": "linear", "search": False}),
                      (["--search-samples", "300", "--search-evals", "5", "--search-keep", "2", "--search-seed", "4"],
                       {"search": {"samples": 300, "evals": 5, "keep": 2, "seed": 4}}),
                      (["--orthonormal", "false", "--restarts", "1", "--seed", "3"], {"rows": "free", "restarts": 1, "seed": 3})):
        out = tmp_path / "map.json"
        subprocess.run(
            [pp_binary, "fit", "--states", str(tmp_path / "s.npy"), "--next-states", str(tmp_path / "s2.npy"),
             "--actions", str(tmp_path / "a.npy"), "--n-components", "2", "--out", str(out), *flags],
            check=True, capture_output=True,
        )
        cli = json.loads(out.read_text())
        ours = json.loads(pp.fit(s, s2, a, 2, **kw).to_json())
        for part in ("projection", "whitening", "scaling"):
            assert ours[part] == cli[part], (flags, part)
        assert ours["trace"]["params"] == cli["trace"]["params"], flags
        for key in ("values", "evaluations", "final_value", "stop"):
            assert ours["trace"][key] == cli["trace"][key], (flags, key)
        m = pp.StateMap.from_json(out.read_text())
        np.testing.assert_array_equal(m.transform(s), pp.StateMap.from_json(json.dumps(ours)).transform(s))
