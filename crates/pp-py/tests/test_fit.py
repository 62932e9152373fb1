"""The fit, the baselines, the state map and the estimator."""

import importlib.util
import json
import pickle
import subprocess
import sys

import numpy as np
import pytest

import predictive_projections as pp
from predictive_projections import _native
from conftest import canonical_correlations, noisy_pendulum


def test_fit_recovers_the_noisy_pendulum(pendulum):
    s, s2, a, x = pendulum
    m = pp.fit(s, s2, a, n_components=2)
    z = m.transform(s)
    assert z.shape == (s.shape[0], 2)
    assert z.min() >= -1e-12 and z.max() <= 1 + 1e-12
    assert canonical_correlations(z, x).min() >= 0.99
    t = m.trace
    assert t["evaluations"] >= 1 and t["final_value"] < t["initial_value"]
    assert t["values"][0] == t["initial_value"]
    assert t["stop"] in STOPS and isinstance(t["stop_message"], str) and t["stop_message"]


# The snake_case identifiers of pp_core::FitStop, as the JSON writes them.
STOPS = {"budget", "converged", "line_search_failed", "direction_settled", "stopped"}


def json_stop_name(stop):
    """A stop reason as the JSON writes it: a string, or a one-key dict for one with fields."""
    return stop if isinstance(stop, str) else next(iter(stop))


def test_trace_stop_is_the_json_identifier(pendulum):
    s, s2, a, _ = pendulum
    budget = pp.fit(s, s2, a, 2, max_evals=4, warm_start=False)
    settled = pp.fit(s, s2, a, 2)
    stopped = pp.fit(s, s2, a, 2, callback=lambda evaluation, value: evaluation < 3)
    warm = pp.fit(s, s2, a, 2, warm_start={"samples": 500, "refine_evals": 2}, restarts=1, max_evals=30)
    cases = [(budget, "budget"), (settled, "direction_settled"), (stopped, "stopped")]
    for m, want in cases:
        t, doc = m.trace, json.loads(m.to_json())["trace"]
        assert t["stop"] == want == json_stop_name(doc["stop"])
        assert [st["stop"] for st in t["starts"]] == [json_stop_name(st["stop"]) for st in doc["starts"]]
    assert budget.trace["stop_message"] == "the budget is used up"
    assert stopped.trace["stop_message"] == "stopped by the caller"
    # The JSON keeps the direction rule's tolerance; the message says it in words.
    assert json.loads(settled.to_json())["trace"]["stop"] == {"direction_settled": {"tol": 1e-3}}
    assert settled.trace["stop_message"].startswith("the direction of A settled") and "1e-3" in settled.trace["stop_message"]
    t, doc = warm.trace, json.loads(warm.to_json())["trace"]
    assert t["warm_start"]["stop"] == json_stop_name(doc["warm_start"]["stop"]) in STOPS
    assert t["warm_start"]["stop_message"] and len(t["starts"]) == 2
    for st in t["starts"]:
        assert st["stop"] in STOPS and st["stop_message"]
    # The dict is the JSON's but for the identifiers and the added messages.
    for part in ("values", "evaluations", "final_value", "starts", "warm_start"):
        assert (part in t) == (part in doc)
    assert t["values"] == doc["values"] and t["evaluations"] == doc["evaluations"]


def test_orthonormal_fit_and_the_linear_baseline_recover_it(pendulum):
    s, s2, a, x = pendulum
    m = pp.fit(s, s2, a, 2, rows="orthonormal", init="linear", search=False)
    assert canonical_correlations(m.transform(s), x).min() >= 0.99
    assert m.trace["width"] > 0
    q = m.projection / m.trace["width"]
    np.testing.assert_allclose(q @ q.T, np.eye(2), atol=1e-10)
    lin = pp.baseline("linear", s, s2, a, 2)
    assert canonical_correlations(lin.transform(s), x).min() >= 0.99
    assert lin.trace is None


def test_fits_are_deterministic_and_seeded(pendulum):
    s, s2, a, _ = pendulum
    one = pp.fit(s, s2, a, 2, restarts=1, seed=5, max_evals=30)
    two = pp.fit(s, s2, a, 2, restarts=1, seed=5, max_evals=30)
    np.testing.assert_array_equal(one.projection, two.projection)
    assert len(one.trace["starts"]) == 2


def test_one_row_and_a_batch_agree(pendulum):
    s, s2, a, _ = pendulum
    m = pp.StateMap.principal_components(s, 2)
    np.testing.assert_array_equal(m.transform(s[3]), m.transform(s[3:4])[0])
    # Other dtypes and layouts are converted once, to the same answer.
    np.testing.assert_allclose(m.transform(np.asfortranarray(s)), m.transform(s), rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.transform(s.astype(np.float32)), m.transform(s.astype(np.float32).astype(np.float64)))
    assert m.transform(s.tolist()).shape == (s.shape[0], 2)


def test_round_trips(pendulum):
    s, s2, a, _ = pendulum
    m = pp.fit(s, s2, a, 2, max_evals=20)
    back = pp.StateMap.from_json(m.to_json())
    assert back == m and back.trace == m.trace
    np.testing.assert_array_equal(back.transform(s), m.transform(s))
    p = pickle.loads(pickle.dumps(m))
    assert p == m and p.n_features == s.shape[1] and p.n_components == 2
    assert json.loads(m.to_json())["projection"]
    assert m != pp.StateMap.principal_components(s, 2)
    assert "StateMap(" in repr(m)


def test_integral_float_actions_are_accepted(pendulum):
    s, s2, a, _ = pendulum
    m1 = pp.fit(s, s2, a, 2, max_evals=10)
    m2 = pp.fit(s, s2, a.astype(float), 2, max_evals=10)
    m3 = pp.fit(s, s2, list(a.astype(np.uint8)), 2, max_evals=10)
    np.testing.assert_array_equal(m1.projection, m2.projection)
    np.testing.assert_array_equal(m1.projection, m3.projection)


def test_every_fit_keyword_is_accepted(pendulum):
    s, s2, a, _ = pendulum
    m = pp.fit(
        s, s2, a, 2, mass=0.99, method="truncated", tolerance=1e-3, whitening=8,
        max_evals=15, direction_tol=False, rows="gram_schmidt", restarts=1, seed=3,
        init={"random": {"seed": 4}}, warm_start={"samples": 500, "refine_evals": 2},
    )
    np.testing.assert_allclose(m.projection @ m.projection.T, np.eye(2), atol=1e-10)
    assert m.trace["warm_start"]["samples"] == 500
    # The trace records the one settings value the keywords built, as Rust reads it.
    p = m.trace["params"]
    assert (p["rows"], p["whitening"], p["direction_tol"], p["restarts"], p["seed"]) == (
        "gram_schmidt", {"count": 8}, None, 1, 3)
    assert p["init"] == {"random": {"seed": 4}} and p["objective"]["mass"] == 0.99
    assert p["warm_start"] == {"samples": 500, "refine_evals": 2, "seed": 0}
    # "random" is Init::Random { seed: 0 }, whatever the restarts' seed.
    r0 = pp.fit(s, s2, a, 2, init="random", seed=7, max_evals=5)
    assert r0.trace["params"]["init"] == {"random": {"seed": 0}}
    np.testing.assert_array_equal(
        r0.projection, pp.fit(s, s2, a, 2, init={"random": {"seed": 0}}, max_evals=5).projection)
    raw = pp.fit(s, s2, a, 2, whitening=False, max_evals=5)
    assert raw.trace["params"]["whitening"] is None and raw.projection.shape == (2, 8)
    g = pp.fit(s, s2, a, 2, init=np.eye(2, 8), max_evals=5, warm_start=False, rows="free")
    assert g.trace["starts"][0]["init"] == "given"
    v = pp.fit(s, s2, a, 2, whitening=0.99, max_evals=5)
    assert v.projection.shape[1] <= 8


def test_the_search_screens_starts_and_is_traced(pendulum):
    s, s2, a, x = pendulum
    m = pp.fit(s, s2, a, 2, search={"candidates": 3, "evals": 5, "paper_first": False}, max_evals=30)
    t = m.trace
    plain = {**json.loads(_native.default_search()), "judge": None}
    assert t["params"]["search"] == {**plain, "candidates": 3, "evals": 5}
    screened = t["search"]["screened"]
    assert [c["init"] for c in screened[:3]] == ["identity", "linear", "tica"]
    assert [c["init"] for c in screened[3:]] == [{"candidate": {"index": i}} for i in (1, 2, 3)]
    assert t["starts"][0]["init"] == min(screened, key=lambda c: c["value"])["init"]
    assert canonical_correlations(m.transform(s), x).min() >= 0.99
    # The library's default searches with the paper's fit first, judged (the judge recorded
    # in the settings); True keeps it, and with other rows (which have no default search)
    # takes the plain search's defaults; False fits without it.
    judged = {**plain, "judge": pp.fit_defaults(2)["search"]["judge"]}
    assert judged["judge"] == {"tolerance": 2.5, "min_conditioning": 0.03, "echo_share": 0.9, "width_span": 4.0,
                               "width_tol": 0.02}
    assert pp.fit_defaults(2)["search"] == judged
    assert pp.fit(s, s2, a, 2, search=True, max_evals=3).trace["params"]["search"] == judged
    assert pp.fit(s, s2, a, 2, rows="free", max_evals=3).trace["params"]["search"] is None
    assert pp.fit(s, s2, a, 2, rows="free", search=True, max_evals=3).trace["params"]["search"] == plain
    assert pp.fit(s, s2, a, 2, search=False, max_evals=3).trace["search"] is None


def test_the_paper_first_search_keeps_the_paper_fit_where_it_finds_the_state(pendulum):
    s, s2, a, x = pendulum
    paper = pp.fit(s, s2, a, 2, rows="free", max_evals=30)
    m = pp.fit(s, s2, a, 2, search={"candidates": 3}, max_evals=30)
    verdict = m.trace["search"]["paper"]
    assert set(verdict) == {"value", "best_screened", "conditioning", "kept"}
    # Kept when no higher than the best screened start, or within 2.5 times it for an A whose
    # singular values are within a factor 1/0.03 of each other.
    tolerance = 2.5 if verdict["conditioning"] >= 0.03 else 1.0
    assert verdict["kept"] == (verdict["value"] <= tolerance * verdict["best_screened"])
    if verdict["kept"]:
        np.testing.assert_array_equal(m.projection, paper.projection)
    assert m.trace["params"]["search"]["judge"]["tolerance"] == 2.5
    with pytest.raises(pp.PredictiveProjectionError, match="search.judge"):
        pp.fit(s, s2, a, 2, rows="free", search={"paper_first": True}, max_evals=3)
    # Only a bool says yes or no: 1, "no" and None are refused, not read as truthy.
    for bad in (1, "no", None):
        with pytest.raises(pp.PredictiveProjectionError, match="expected True or False"):
            pp.fit(s, s2, a, 2, rows="orthonormal", search={"paper_first": bad}, max_evals=3)
    with pytest.raises(pp.PredictiveProjectionError, match="reward_start: expected True or False"):
        pp.fit(s, s2, a, 2, reward_start="yes", max_evals=3)


def test_the_action_echo_is_left_out_and_traced(pendulum):
    s, s2, a, x = pendulum
    # Append a drawn last action: s shows the previous action's value, s' this one's.
    rng = np.random.default_rng(5)
    prev = np.r_[rng.integers(0, 3), a[:-1]] % 3
    echo = np.array([-2.0, 0.0, 2.0])
    se, s2e = np.c_[s, echo[prev]], np.c_[s2, echo[a % 3]]
    m = pp.fit(se, s2e, a, 2, search=False, max_evals=30, action_echo=0.5)
    e = m.trace["action_echo"]
    assert set(e) == {"share", "dropped", "largest_kept"} and e["share"] == 0.5
    # One direction left out (the echo; the force's effect on the velocity stays, below 0.5).
    assert len(e["dropped"]) == 1 and e["dropped"][0] > 0.99 and 0.0 < e["largest_kept"] < 0.5
    assert m.trace["params"]["action_echo"] == 0.5
    np.testing.assert_allclose(m.projection @ m.projection.T / m.trace["width"] ** 2, np.eye(2), atol=1e-9)
    # Off by default and with False (the paper's fit keeps every direction; the default's
    # second judgement may leave the echo out, and its trace says so); the share must lie in
    # (0, 1].
    assert pp.fit(se, s2e, a, 2, max_evals=3).trace["params"]["action_echo"] is None
    assert pp.fit(se, s2e, a, 2, max_evals=3, rows="free").trace.get("action_echo") is None
    assert pp.fit(se, s2e, a, 2, max_evals=3, action_echo=False).trace["params"]["action_echo"] is None
    for bad in (0.0, 1.5):
        with pytest.raises(pp.PredictiveProjectionError, match="action_echo"):
            pp.fit(se, s2e, a, 2, max_evals=3, action_echo=bad)
    est = pp.PredictiveProjection(n_components=2, max_evals=5, action_echo=0.5).fit(se, s2e, a)
    assert est.state_map_.trace["action_echo"]["share"] == 0.5


def test_estimator_conventions(pendulum):
    s, s2, a, x = pendulum
    est = pp.PredictiveProjection(n_components=2, max_evals=40)
    z = est.fit_transform(s, s2, a)
    assert z.shape == (s.shape[0], 2)
    assert est.components_.shape == (2, 8) and est.n_iter_ >= 1 and est.n_features_in_ == 8
    assert est.get_params()["max_evals"] == 40
    est.set_params(max_evals=10, seed=1)
    assert est.max_evals == 10 and est.seed == 1
    with pytest.raises(pp.PredictiveProjectionError, match="unknown parameter"):
        est.set_params(nonsense=1)
    with pytest.raises(pp.PredictiveProjectionError, match="not fitted"):
        pp.PredictiveProjection().transform(s)
    p = pickle.loads(pickle.dumps(est))
    np.testing.assert_array_equal(p.transform(s), est.transform(s))


def test_estimator_parameters_are_the_fit_keywords():
    import inspect

    fit_keywords = [n for n, p in inspect.signature(pp.fit).parameters.items()
                    if p.kind is inspect.Parameter.KEYWORD_ONLY and n != "rewards"]
    est = pp.PredictiveProjection()
    assert sorted(est.get_params()) == sorted(["n_components"] + fit_keywords)
    assert list(inspect.signature(pp.PredictiveProjection).parameters) == ["n_components"] + fit_keywords


def unit_box(y, m):
    """The map's unit-box scaling of projected states ``y``, from its JSON."""
    box = json.loads(m.to_json())["scaling"]
    lo, hi = np.array(box["min"]), np.array(box["max"])
    return (y - lo) / (hi - lo)


@pytest.mark.parametrize("kw", [{}, {"whitening": 5}, {"whitening": False}, {"rows": "orthonormal", "init": "linear"}])
def test_components_are_in_the_callers_coordinates(pendulum, kw):
    s, s2, a, _ = pendulum
    est = pp.PredictiveProjection(2, max_evals=20, **kw).fit(s, s2, a)
    width = 5 if kw.get("whitening") == 5 else 8
    assert est.components_.shape == (2, 8) and est.mean_.shape == (8,)
    assert est.projection_.shape == (2, width)
    np.testing.assert_array_equal(est.projection_, est.state_map_.projection)
    # (X - mean_) @ components_.T is the learned state before the unit box: the map's
    # transform is that, scaled into the box.
    for X in (s, s2, s[:7] * 3.0 - 1.0):
        y = (X - est.mean_) @ est.components_.T
        np.testing.assert_allclose(unit_box(y, est.state_map_), est.transform(X), rtol=0, atol=1e-9)
    y = (s - est.mean_) @ est.components_.T
    np.testing.assert_allclose(y.min(axis=0), json.loads(est.state_map_.to_json())["scaling"]["min"], atol=1e-9)
    if kw.get("whitening", True) is not False:
        np.testing.assert_allclose(est.mean_, s.mean(axis=0), rtol=1e-12, atol=1e-12)
    else:
        np.testing.assert_array_equal(est.mean_, np.zeros(8))
        np.testing.assert_array_equal(est.components_, est.projection_)


def test_estimator_repr_shows_changed_parameters():
    assert repr(pp.PredictiveProjection()) == "PredictiveProjection()"
    # Parameters equal to the defaults (by value) are not shown; the others in name order.
    assert repr(pp.PredictiveProjection(2, progress=False, mass=None)) == "PredictiveProjection()"
    assert repr(pp.PredictiveProjection(n_components=3, mass=0.99)) == "PredictiveProjection(mass=0.99, n_components=3)"
    assert repr(pp.PredictiveProjection(n_components=1000)) == "PredictiveProjection(n_components=1000)"
    assert "warm_start={'samples': 500}" in repr(pp.PredictiveProjection(warm_start={"samples": 500}))


def test_sklearn_clone():
    base = pytest.importorskip("sklearn.base")
    est = pp.PredictiveProjection(n_components=3, mass=0.99, rows="orthonormal")
    c = base.clone(est)
    assert c is not est and c.get_params() == est.get_params()
    assert not hasattr(c, "state_map_")
    assert isinstance(est, base.BaseEstimator) and isinstance(est, base.TransformerMixin)


def test_sklearn_check_is_fitted(pendulum):
    validation = pytest.importorskip("sklearn.utils.validation")
    from sklearn.exceptions import NotFittedError

    s, s2, a, _ = pendulum
    est = pp.PredictiveProjection(max_evals=5)
    with pytest.raises(NotFittedError):
        validation.check_is_fitted(est)
    with pytest.raises(NotFittedError, match="not fitted"):
        est.transform(s)
    with pytest.raises(pp.PredictiveProjectionError):  # also the package's own error
        est.transform(s)
    est.fit(s, s2, a)
    validation.check_is_fitted(est)
    from sklearn.base import clone

    with pytest.raises(NotFittedError):
        validation.check_is_fitted(clone(est))


def test_estimator_without_sklearn():
    code = """
import sys; sys.modules["sklearn"] = None
import numpy as np, predictive_projections as pp
assert "sklearn" not in sys.modules or sys.modules["sklearn"] is None
est = pp.PredictiveProjection(n_components=3, mass=0.99)
assert repr(est) == "PredictiveProjection(mass=0.99, n_components=3)", repr(est)
assert repr(pp.PredictiveProjection(2, progress=False)) == "PredictiveProjection()"
assert est.get_params()["mass"] == 0.99 and len(est.get_params()) == 19
assert est.set_params(n_components=2, max_evals=5) is est and est.max_evals == 5
try:
    est.set_params(nonsense=1)
except pp.PredictiveProjectionError as e:
    assert "unknown parameter" in str(e)
else:
    raise AssertionError("set_params accepted an unknown name")
assert not est.__sklearn_is_fitted__()
rng = np.random.default_rng(0)
s = rng.normal(size=(200, 4)); s2 = 0.9 * s + 0.1 * rng.normal(size=(200, 4)); a = np.arange(200) % 2
try:
    est.transform(s)
except pp.PredictiveProjectionError as e:
    assert isinstance(e, AttributeError) and "not fitted" in str(e)
else:
    raise AssertionError("transform before fit")
est.fit(s, s2, a)
assert est.__sklearn_is_fitted__() and est.components_.shape == (2, 4)
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_importing_the_package_does_not_import_sklearn():
    code = "import sys, predictive_projections as pp; print('sklearn' in sys.modules); pp.PredictiveProjection; print('sklearn' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    first, second = out.stdout.split()
    assert first == "False"
    assert second == str(importlib.util.find_spec("sklearn") is not None)


def test_principal_components_keeps_the_largest_directions():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 3)) * [10.0, 1.0, 0.1]
    m = pp.StateMap.principal_components(x, 2)
    assert m.trace is None and m.n_features == 3 and m.n_components == 2
    z = m.transform(x)
    for j in range(2):
        assert abs(np.corrcoef(z[:, j], x[:, j])[0, 1]) > 0.99


def test_tica_is_a_state_map():
    s, s2, a, x = noisy_pendulum(800, seed=1)
    m = pp.baseline("tica", s, s2, a, 2)
    assert m.transform(s).shape == (800, 2)


def test_baselines_take_the_whitening_and_survive_rank_deficient_actions():
    s, s2, a, x = noisy_pendulum(800, seed=1)
    for method in ("linear", "tica"):
        assert pp.baseline(method, s, s2, a, 2, whitening=5).projection.shape == (2, 5)
        assert pp.baseline(method, s, s2, a, 2, whitening=0.999).projection.shape[0] == 2
    with pytest.raises(pp.PredictiveProjectionError, match="applies to"):
        pp.baseline("pca", s, s2, a, 2, whitening=5)
    with pytest.raises(pp.PredictiveProjectionError, match="whitening: pass"):
        pp.baseline("tica", s, s2, a, 2, whitening="most")
    # One action's states miss a direction the other's have (as pixels can): the least
    # squares of that action is singular, and the ridge solves it.
    flat = s.copy()
    flat[a == 0, 7] = 0.25
    z = pp.baseline("linear", flat, s2, a, 2).transform(flat)
    assert np.isfinite(z).all() and z.shape == (800, 2)


def test_the_reward_term(pendulum):
    s, s2, a, x = pendulum
    r = -(np.abs(x[:, 0]) > 0.5).astype(float)
    m = pp.fit(s, s2, a, 2, rewards=r, max_evals=30)
    assert m.trace["reward_error"] >= 0
    assert [st["init"] for st in m.trace["starts"]] == ["identity", "reward_led"]
    plain = pp.fit(s, s2, a, 2, max_evals=30)
    np.testing.assert_array_equal(pp.fit(s, s2, a, 2, rewards=r, reward_weight=0.0, max_evals=30).projection, plain.projection)
    with pytest.raises(pp.PredictiveProjectionError):
        pp.fit(s, s2, a, 2, reward_weight=10.0)
    with pytest.raises(pp.PredictiveProjectionError):
        pp.fit(s, s2, a, 2, rewards=np.ones(len(a)))
    with pytest.raises(pp.PredictiveProjectionError):
        pp.fit(s, s2, a, 2, rewards=r[:-1])
    est = pp.PredictiveProjection(2, max_evals=20).fit(s, s2, a, r)
    assert "reward_error" in est.state_map_.trace


def test_the_defaults_come_from_rust():
    d = pp.fit_defaults(3)
    assert d["n_components"] == 3
    assert d["max_evals"] == _native.DEFAULT_MAX_EVALS and d["restarts"] == _native.DEFAULT_RESTARTS
    assert d["objective"]["mass"] == _native.DEFAULT_MASS and d["direction_tol"] == _native.DEFAULT_DIRECTION_TOL
    # The docstring quotes them from there too.
    assert f"``max_evals`` {_native.DEFAULT_MAX_EVALS}" in pp.fit.__doc__
    assert "{" + "mass}" not in pp.fit.__doc__


@pytest.mark.parametrize("bad, message", [
    (dict(rows="sideways"), "rows: use"),
    (dict(whitening="most"), "whitening: pass"),
    (dict(init="spiral"), "init: unknown start"),
    (dict(init={"random": 3}), "init: a dict start"),
    (dict(max_evals=0), "max_evals: must be at least 1"),
    (dict(warm_start={"samples": 1}), "warm_start.samples"),
    (dict(search={"keep": 0}), "search.keep"),
    (dict(search={"width": 3}), "search: expected"),
    (dict(mass=2.0), "mass"),
])
def test_bad_settings_name_the_setting(pendulum, bad, message):
    s, s2, a, _ = pendulum
    with pytest.raises(pp.PredictiveProjectionError, match=message):
        pp.fit(s, s2, a, 2, **bad)
