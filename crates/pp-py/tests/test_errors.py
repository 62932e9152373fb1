"""Every bad input is a PredictiveProjectionError (a ValueError) with the library's one-line
message; nothing reaches Python as a Rust panic."""

import numpy as np
import pytest

import predictive_projections as pp

Error = pp.PredictiveProjectionError


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(40, 4))
    s2 = s + rng.normal(size=(40, 4)) * 0.1
    a = np.arange(40) % 2
    return s, s2, a


def one_line(excinfo):
    msg = str(excinfo.value)
    assert msg and "\n" not in msg, msg
    assert "panic" not in msg.lower()
    return msg


def test_error_is_a_value_error():
    assert issubclass(Error, ValueError)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", ["states", "next_states"])
def test_non_finite_values(data, bad, where):
    s, s2, a = (x.copy() for x in data)
    (s if where == "states" else s2)[3, 1] = bad
    with pytest.raises(Error) as e:
        pp.fit(s, s2, a)
    assert "row 3" in one_line(e) or "[3" in one_line(e)
    with pytest.raises(Error):
        pp.objective(s, s2, a, np.eye(2, 4))
    with pytest.raises(Error):
        pp.baseline("linear", s, s2, a, 2)


def test_shape_mismatches(data):
    s, s2, a = data
    with pytest.raises(Error) as e:
        pp.fit(s, s2[:-1], a)
    one_line(e)
    with pytest.raises(Error):
        pp.fit(s, s2[:, :3], a)
    with pytest.raises(Error):
        pp.fit(s, s2, a[:-1])
    with pytest.raises(Error):
        pp.fit(s[None], s2, a)
    with pytest.raises(Error):
        pp.objective(s, s2, a, np.eye(2, 3))
    with pytest.raises(Error):
        pp.fit(s, s2, a, init=np.eye(2, 3))


@pytest.mark.parametrize(
    "bad, words",
    [(-1, "negative"), (0.5, "not an integer"), (np.nan, "not a finite"), (True, "booleans")],
)
def test_bad_actions(data, bad, words):
    s, s2, a = data
    a = a.astype(object if bad is True else float)
    if bad is True:
        a = np.array([True] * 40)
    else:
        a[5] = bad
    with pytest.raises(Error) as e:
        pp.fit(s, s2, a)
    assert words in one_line(e)


def test_an_action_with_one_sample(data):
    s, s2, a = data
    a = a.copy()
    a[7] = 2
    with pytest.raises(Error) as e:
        pp.fit(s, s2, a)
    one_line(e)
    with pytest.raises(Error):
        pp.objective(s, s2, a, np.eye(2, 4))


def test_too_many_components(data):
    s, s2, a = data
    for call in (lambda: pp.fit(s, s2, a, 5), lambda: pp.baseline("tica", s, s2, a, 5),
                 lambda: pp.StateMap.principal_components(s, 5), lambda: pp.fit(s, s2, a, 0)):
        with pytest.raises(Error) as e:
            call()
        one_line(e)


def test_empty_data():
    e0 = np.zeros((0, 4))
    with pytest.raises(Error) as e:
        pp.fit(e0, e0, np.zeros(0, int))
    one_line(e)
    with pytest.raises(Error):
        pp.StateMap.principal_components(e0, 1)
    with pytest.raises(Error):
        pp.objective(e0, e0, [], np.eye(1, 4))


def test_wrong_widths_to_transform_and_act(data):
    s, s2, a = data
    m = pp.StateMap.principal_components(s, 2)
    for bad in (s[:, :3], s[0, :3], np.zeros((2, 5))):
        with pytest.raises(Error) as e:
            m.transform(bad)
        one_line(e)
    with pytest.raises(Error):
        m.transform(np.full((2, 4), np.nan))
    basis = pp.RbfBasis(np.zeros((2, 2)) + [[0.0], [1.0]], 0.5, 3)
    policy = pp.GreedyPolicy(basis, np.zeros(basis.n_basis_functions))
    for call in (lambda: policy.act([0.1, 0.2, 0.3]), lambda: policy.act_batch(np.zeros((3, 3))),
                 lambda: policy.q_values(np.zeros((3, 1))), lambda: policy.act([np.nan, 0.0]),
                 lambda: basis.features(np.zeros((2, 3)), [0, 1]), lambda: basis.features(np.zeros((2, 2)), [0, 3])):
        with pytest.raises(Error) as e:
            call()
        one_line(e)
    with pytest.raises(Error):
        pp.GreedyPolicy(basis, np.zeros(4))


def test_bad_settings(data):
    s, s2, a = data
    for kw in ({"mass": 1.5}, {"mass": 0.0}, {"method": "magic"}, {"max_evals": 0}, {"restarts": -1},
               {"seed": -3}, {"init": "sideways"}, {"warm_start": {"sample": 3}}, {"warm_start": {"samples": 1}},
               {"tolerance": -1.0}, {"whitening": 0}, {"whitening": 1.5}, {"max_evals": 2.5}, {"callback": 3}):
        with pytest.raises(Error) as e:
            pp.fit(s, s2, a, **kw)
        one_line(e)
    with pytest.raises(Error):
        pp.baseline("nonsense", s, s2, a, 2)
    with pytest.raises(Error):
        pp.StateMap.from_json("{}")
    with pytest.raises(Error):
        pp.StateMap.from_json("not json")
    with pytest.raises(Error):
        pp.fit("states", s2, a)


def test_inconsistent_saved_map_is_rejected(data):
    import json

    m = pp.fit(*data, max_evals=5)
    doc = json.loads(m.to_json())
    doc["whitening"]["pca"]["mean"].append(0.0)
    with pytest.raises(Error) as e:
        pp.StateMap.from_json(json.dumps(doc))
    one_line(e)


def test_bad_lspi_input():
    basis = pp.RbfBasis([[0.0], [1.0]], 0.5, 2)
    z = np.linspace(0, 1, 10)[:, None]
    a = np.arange(10) % 2
    r = np.zeros(10)
    t = np.zeros(10, bool)
    for call in (lambda: pp.lstdq(z, a, r, z, t, basis, 1.5), lambda: pp.lspi(z, a, r, z, t, basis, 0.9, epsilon=0.0),
                 lambda: pp.lspi(z, a + 2, r, z, t, basis, 0.9), lambda: pp.lstdq(z, a, r[:-1], z, t, basis, 0.9),
                 lambda: pp.lstdq(z, a, r, z, t[:-1], basis, 0.9), lambda: pp.lspi(z, a, r, z, t, basis, 0.9, init=np.zeros(3)),
                 lambda: pp.RbfBasis([[0.0]], -1.0, 2), lambda: pp.RbfBasis.grid([[]], 0.5, 2),
                 lambda: pp.random_cover(z, -1.0), lambda: pp.lstdq(z, a, r, z, t, "basis", 0.9)):
        with pytest.raises(Error) as e:
            call()
        one_line(e)
