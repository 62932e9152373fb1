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
    """Runs ``call`` while another Python thread counts; returns how many counts it made
    strictly inside the middle 60% of the call (the Python wrapper code before and after the
    native call holds the GIL, which the margins leave out) and the call's seconds."""
    stamps = []
    stop = threading.Event()
    running = threading.Event()

    def count():
        running.set()
        while not stop.is_set():
            stamps.append(time.perf_counter())

    t = threading.Thread(target=count)
    t.start()
    running.wait()
    t0 = time.perf_counter()
    call()
    t1 = time.perf_counter()
    stop.set()
    t.join()
    inside = [x for x in stamps if t0 + 0.2 * (t1 - t0) < x < t1 - 0.2 * (t1 - t0)]
    return len(inside), t1 - t0


# With the GIL held, the counting thread cannot run at all during the native call (0 counts);
# released, it counts hundreds of thousands of times a second. The thresholds sit far below
# that, for a loaded machine.


def test_the_gil_is_released_by_objective_and_fit():
    s, s2, a = big()
    n, _ = ticks_during(lambda: pp.objective(s, s2, a, np.eye(2, 4)))
    assert n > 100, f"another thread ran only {n} times during the objective"
    n, _ = ticks_during(lambda: pp.fit(s, s2, a, 2, max_evals=4, warm_start=False, mass=1.0, rows="free"))
    assert n > 100, f"another thread ran only {n} times during the fit"


def test_the_gil_is_released_by_transform_and_lspi():
    s, s2, a = big(200000)
    m = pp.StateMap.principal_components(s, 2)
    n, _ = ticks_during(lambda: m.transform(s))
    assert n > 10, f"another thread ran only {n} times during transform"
    # LSPI on 60,000 samples of a 2-D state, 3 actions, a 6 x 6 grid of RBFs.
    rng = np.random.default_rng(0)
    z = rng.uniform(size=(60000, 2))
    actions = rng.integers(0, 3, len(z))
    z2 = np.clip(z + 0.05 * np.c_[actions - 1, np.sin(6 * z[:, 0])], 0, 1)
    rewards = -np.linalg.norm(z2 - 0.5, axis=1)
    terminal = np.zeros(len(z), bool)
    basis = pp.RbfBasis.grid([np.linspace(0, 1, 6)] * 2, 0.2, 3)
    results = []
    n, _ = ticks_during(
        lambda: results.append(pp.lspi(z, actions, rewards, z2, terminal, basis, 0.9, ridge=1e-6, max_iterations=4))
    )
    assert n > 10, f"another thread ran only {n} times during lspi"
    assert len(results[0].iterations) >= 1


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
@pytest.mark.skipif(
    signal.getsignal(signal.SIGINT) is signal.SIG_IGN,
    reason="SIGINT is ignored in this process (started in the background by a non-interactive shell), "
    "so Python raises no KeyboardInterrupt",
)
def test_ctrl_c_stops_a_long_fit():
    # Deterministic rather than timed: the signal goes out once the fit is running (the
    # callback has seen three evaluations), and the fit must stop at the end of the
    # evaluation under way, whatever the machine's load. The callback sees every evaluation.
    s, s2, a = big(20000)
    seen = []
    running = threading.Event()
    sent_after = []

    def callback(evaluation, value):
        seen.append(evaluation)
        if len(seen) == 3:
            running.set()
        return True

    cancel = threading.Event()

    def interrupt():
        if running.wait(timeout=120) and not cancel.is_set():
            sent_after.append(len(seen))
            os.kill(os.getpid(), signal.SIGINT)

    sender = threading.Thread(target=interrupt)
    sender.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            pp.fit(s, s2, a, 2, max_evals=100000, direction_tol=False, warm_start=False, mass=1.0, callback=callback)
    finally:
        cancel.set()  # no signal after the fit has ended (an unexpected error)
        running.set()
        sender.join()
    assert sent_after, "the fit never reached its third evaluation"
    # At most the evaluation that was running when the signal went out (and one that may
    # have begun between counting and sending) ends before the fit notices.
    assert len(seen) - sent_after[0] <= 2, f"the fit ran {len(seen) - sent_after[0]} evaluations after Ctrl-C"
