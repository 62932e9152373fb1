"""``examples/frames_state.py``, the agent's state from two stacked frames that sb3_control.py
uses: ``EvenVelocity`` splits the map of the two frames into the older
frame's part and the newest's and divides the newest part's step by the batch's step size
near it; ``LastAction`` appends the previous action one-hot. Both pass Gymnasium's
``check_env``."""

import os
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import predictive_projections as pp  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402
from gymnasium.wrappers import FlattenObservation  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "examples"))
import frames_state  # noqa: E402


class Bar(gym.Env):
    """A bright bar moving left or right on a 16-pixel line, observed as the last two frames."""

    observation_space = gym.spaces.Box(0, 255, (2, 16), np.uint8)
    action_space = gym.spaces.Discrete(2)

    def _frame(self, x: int) -> np.ndarray:
        f = np.full(16, 30, np.uint8)
        f[x] = 220
        return f

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.prev = int(self.np_random.integers(4, 12))
        self.t = 0
        return np.stack([self._frame(self.prev), self._frame(self.x)]), {}

    def step(self, action):
        self.prev, self.x, self.t = self.x, int(np.clip(self.x + (1 if action else -1), 0, 15)), self.t + 1
        return np.stack([self._frame(self.prev), self._frame(self.x)]), 0.0, False, self.t >= 30, {}


def test_even_velocity_reads_the_newest_frames_step():
    """``frames_state.EvenVelocity``: the map of two stacked frames splits into the older
    frame's part and the newest's (the map is affine), ``v`` is the newest part's step over
    the batch's step size near it, and the wrapper passes Gymnasium's ``check_env``."""
    data = pp.collect(Bar(), episodes=20, seed=0)
    m = pp.fit(data.states, data.next_states, data.actions, 2, whitening=8, max_evals=10)
    s = data.states
    c, dc = frames_state.newest_frame(m, s)
    older = m.transform(np.hstack([s[:, :16], np.zeros_like(s[:, 16:])]))
    assert np.allclose(m.transform(s), older + c - m.transform(np.zeros((1, 32), np.uint8)), atol=1e-9)
    env = frames_state.EvenVelocity(Bar(), m, s)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")  # a wrapper, as meant
        check_env(env, skip_render_check=True)  # Bar renders nothing
    obs, _ = env.reset(seed=3)
    assert obs.shape == (4,) and np.array_equal(obs[2:], np.zeros(2))  # the two frames are the same
    k = int(np.argmax((dc**2).sum(axis=1)))  # a batch state with a step
    near = np.argsort(((c - c[k]) ** 2).sum(axis=1), kind="stable")[: frames_state.NEIGHBOURS]
    scale = frames_state.VELOCITY_SCALE * np.sqrt((dc[near] ** 2).sum(axis=1).mean())
    obs = env.observation(s[k].reshape(2, 16))
    assert np.allclose(obs[:2], np.clip(m.transform(s[k : k + 1])[0], 0, 1))
    assert np.allclose(obs[2:], dc[k] / scale) and np.linalg.norm(obs[2:]) > 0


def test_last_action_appends_the_previous_action_one_hot():
    """``frames_state.LastAction``: zeros after a reset, then the action just taken, one-hot,
    after the observation; it passes Gymnasium's ``check_env``."""
    env = frames_state.LastAction(FlattenObservation(Bar()))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")  # a wrapper, as meant
        check_env(env, skip_render_check=True)  # Bar renders nothing
    obs, _ = env.reset(seed=0)
    assert obs.shape == (34,) and np.array_equal(obs[32:], [0, 0])
    for action in (1, 0, 1):
        obs, *_ = env.step(action)
        assert np.array_equal(obs[32:], np.eye(2)[action])
