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


def test_sb3_control_settles_the_pp_settings_from_the_tasks_defaults_and_the_flags():
    """``sb3_control.pp_settings``: the task's ``PP`` with no flag, or with flags equal to it
    (a number flag of 0 keeps the default; ``--pp-episode-steps 0`` is the task's own limit,
    Pendulum-v1's default); any other flag changes it (``pp_defaults`` false, what
    sb3_figure.py labels a variant)."""
    import argparse
    import os
    import sys

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "examples"))
    import sb3_control

    recipe = sb3_control.PP["Pendulum-v1"]
    none = dict(task="Pendulum-v1", pp_episodes=None, pp_dims=None, pp_whitening=None, pp_stack=None,
                pp_episode_steps=None, pp_velocity=None, pp_last_action=None, pp_normalize=None)

    def settings(**flags):
        return sb3_control.pp_settings(argparse.Namespace(**{**none, **flags}))

    for same in ({}, {"pp_dims": recipe["d"]}, {"pp_episodes": 0}, {"pp_episode_steps": 0},
                 {"pp_velocity": recipe["velocity"]}, {"pp_normalize": recipe["normalize"]}):
        assert settings(**same) == recipe, same
    for other in ({"pp_dims": 6}, {"pp_episode_steps": 20}, {"pp_velocity": not recipe["velocity"]},
                  {"pp_stack": recipe["stack"] + 1}, {"pp_last_action": True}, {"pp_normalize": True}):
        assert settings(**other) != recipe, other
    assert settings(pp_episodes=500, pp_episode_steps=20)["max_steps"] == 20
    assert recipe == {**sb3_control.PP["Pendulum-v1"]}  # not changed in place
