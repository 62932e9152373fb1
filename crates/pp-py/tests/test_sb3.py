"""Stable-Baselines3 on the learned state: ``ProjectedObservation`` passes SB3's own
``check_env`` without warnings, runs in its ``DummyVecEnv`` and ``SubprocVecEnv`` (the map
pickled into the workers), stacked projected states included, and an agent learns on it for
a few steps. Skipped without ``stable_baselines3`` (``pip install "./crates/pp-py[rl]"``)."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")

import predictive_projections as pp  # noqa: E402
from gymnasium.wrappers import FlattenObservation, FrameStackObservation  # noqa: E402
from stable_baselines3 import DQN, PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv  # noqa: E402


def noisy_cartpole() -> gym.Env:
    return pp.NoisyMix(gym.make("CartPole-v1"), noise_dims=3, noise_var=4.0, seed=0)


@pytest.fixture(scope="module")
def state_map():
    data = pp.collect(noisy_cartpole(), episodes=40, seed=0)
    return pp.fit(data.states, data.next_states, data.actions, 4, max_evals=10)


class Projected:
    """A picklable factory of the projected environment (what SubprocVecEnv ships)."""

    def __init__(self, state_map, stack: int = 1) -> None:
        self.state_map, self.stack = state_map, stack

    def __call__(self) -> gym.Env:
        env = pp.ProjectedObservation(noisy_cartpole(), self.state_map)
        return FlattenObservation(FrameStackObservation(env, self.stack)) if self.stack > 1 else env


@pytest.mark.parametrize("stack", [1, 2])
def test_projected_observation_passes_sb3s_check_env(state_map, stack):
    env = Projected(state_map, stack)()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    assert env.observation_space.shape == (4 * stack,)


@pytest.mark.parametrize("vec", [DummyVecEnv, SubprocVecEnv])
def test_projected_observation_runs_in_sb3s_vec_envs(state_map, vec):
    venv = vec([Projected(state_map, 2)] * 2)
    try:
        venv.seed(3)
        obs = venv.reset()
        assert obs.shape == (2, 8) and obs.dtype == np.float64
        for _ in range(30):
            obs, rewards, dones, infos = venv.step(np.array([0, 1]))
            assert obs.shape == (2, 8) and np.all((obs >= 0) & (obs <= 1))
            assert rewards.shape == (2,) and all("true_state" in i for i in infos)
        assert venv.observation_space == Projected(state_map, 2)().observation_space
    finally:
        venv.close()


def test_sb3_agents_learn_on_the_projected_state(state_map):
    env = Projected(state_map, 2)
    settings = [(PPO, dict(n_steps=64, batch_size=32, n_epochs=1)), (DQN, dict(learning_starts=32, train_freq=16))]
    for algo, kw in settings:
        model = algo("MlpPolicy", DummyVecEnv([env]), seed=0, device="cpu", **kw)
        model.learn(total_timesteps=128)
        action, _ = model.predict(env().reset(seed=0)[0], deterministic=True)
        assert int(action) in (0, 1)


def test_the_ecosystem_pages_sb3_recipe_runs():
    """docs/ecosystem.md, "Stable-Baselines3 on the learned state"."""
    from test_docs import blocks, run

    code = blocks("docs/ecosystem.md")[2]
    ns = run("import gymnasium as gym\nimport predictive_projections as pp\n" + code, "docs/ecosystem.md")
    assert ns["agent"].num_timesteps >= 2000 and ns["projected"]().observation_space.shape == (8,)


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


def test_sb3_control_even_velocity_reads_the_newest_frames_step():
    """``sb3_control.EvenVelocity``: the map of two stacked frames splits into the older
    frame's part and the newest's (the map is affine), ``v`` is the newest part's step over
    the batch's step size near it, and the wrapper passes SB3's ``check_env``."""
    import os
    import sys

    pytest.importorskip("sklearn")
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "examples"))
    import sb3_control

    data = pp.collect(Bar(), episodes=20, seed=0)
    m = pp.fit(data.states, data.next_states, data.actions, 2, whitening=8, max_evals=10)
    s = data.states
    c, dc = sb3_control.newest_frame(m, s)
    older = m.transform(np.hstack([s[:, :16], np.zeros_like(s[:, 16:])]))
    assert np.allclose(m.transform(s), older + c - m.transform(np.zeros((1, 32), np.uint8)), atol=1e-9)
    env = sb3_control.EvenVelocity(Bar(), m, s)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (4,) and np.array_equal(obs[2:], np.zeros(2))  # the two frames are the same
    k = int(np.argmax((dc**2).sum(axis=1)))  # a batch state with a step
    near = np.argsort(((c - c[k]) ** 2).sum(axis=1), kind="stable")[: sb3_control.NEIGHBOURS]
    scale = sb3_control.VELOCITY_SCALE * np.sqrt((dc[near] ** 2).sum(axis=1).mean())
    obs = env.observation(s[k].reshape(2, 16))
    assert np.allclose(obs[:2], np.clip(m.transform(s[k : k + 1])[0], 0, 1))
    assert np.allclose(obs[2:], dc[k] / scale) and np.linalg.norm(obs[2:]) > 0


def test_sb3_control_last_action_appends_the_previous_action_one_hot():
    """``sb3_control.LastAction``: zeros after a reset, then the action just taken, one-hot,
    after the observation; it passes SB3's ``check_env``."""
    import os
    import sys

    pytest.importorskip("sklearn")
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "examples"))
    import sb3_control

    env = sb3_control.LastAction(FlattenObservation(Bar()))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (34,) and np.array_equal(obs[32:], [0, 0])
    for action in (1, 0, 1):
        obs, *_ = env.step(action)
        assert np.array_equal(obs[32:], np.eye(2)[action])
