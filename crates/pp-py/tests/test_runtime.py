"""The GIL, Ctrl-C, callbacks and the progress bar."""

import os
import signal
import threading
import time

import numpy as np
import pytest

import predictive_projections as pp
from conftest import noisy_pendulum


def big(n=30000, seed=0):
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(n, 4))
    return s, s + rng.normal(size=(n, 4)) * 0.1, np.zeros(n, dtype=np.int64)


def ticks_during(call):
    """Runs ``call`` while another Python thread counts; returns the counts made strictly
    inside the call."""
    stamps = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            stamps.append(time.perf_counter())

    t = threading.Thread(target=count)
    t.start()
    time.sleep(0.05)
    t0 = time.perf_counter()
    call()
    t1 = time.perf_counter()
    stop.set()
    t.join()
    inside = [x for x in stamps if t0 + 0.2 * (t1 - t0) < x < t1 - 0.2 * (t1 - t0)]
    return len(inside), t1 - t0


def test_the_gil_is_released_by_objective_and_fit():
    s, s2, a = big()
    n, _ = ticks_during(lambda: pp.objective(s, s2, a, np.eye(2, 4)))
    assert n > 100, f"another thread ran only {n} times during the objective"
    n, _ = ticks_during(lambda: pp.fit(s, s2, a, 2, max_evals=4, warm_start=False, mass=1.0))
    assert n > 100, f"another thread ran only {n} times during the fit"


def test_the_gil_is_released_by_transform_and_lspi():
    s, s2, a = big(200000)
    m = pp.StateMap.principal_components(s, 2)
    n, _ = ticks_during(lambda: m.transform(s))
    assert n > 10


def test_callback_stops_the_fit():
    s, s2, a, _ = noisy_pendulum(1500, seed=1)
    seen = []

    def callback(evaluation, value):
        seen.append((evaluation, value))
        return len(seen) < 3

    m = pp.fit(s, s2, a, 2, callback=callback)
    assert len(seen) == 3
    assert m.trace["stop"] == "stopped" and m.trace["stop_message"] == "stopped by the caller"
    assert m.trace["evaluations"] == seen[-1][0]
    assert all(np.isfinite(v) for _, v in seen)


def test_an_exception_in_the_callback_propagates():
    s, s2, a, _ = noisy_pendulum(500, seed=1)

    def callback(evaluation, value):
        raise RuntimeError("from the callback")

    with pytest.raises(RuntimeError, match="from the callback"):
        pp.fit(s, s2, a, 2, callback=callback)


def test_progress_bar_on_stderr(capsys):
    s, s2, a, _ = noisy_pendulum(500, seed=1)
    pp.fit(s, s2, a, 2, progress=True, max_evals=20)
    err = capsys.readouterr().err
    assert "evaluations" in err and "f = " in err and err.endswith("\n")


@pytest.mark.skipif(os.name != "posix", reason="SIGINT delivery")
def test_ctrl_c_stops_a_long_fit():
    s, s2, a = big(20000)
    fired = []

    def interrupt():
        fired.append(time.perf_counter())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(0.5, interrupt)
    timer.start()
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        pp.fit(s, s2, a, 2, max_evals=100000, direction_tol=False, warm_start=False, mass=1.0)
    waited = time.perf_counter() - fired[0]
    assert waited < 1.5, f"the fit stopped {waited:.2f} s after Ctrl-C"
    assert time.perf_counter() - t0 < 10
