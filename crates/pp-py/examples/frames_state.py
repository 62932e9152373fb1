"""The agent's state from two stacked frames, for any learner: the projected state with the
map's velocity made even across the state space (``EvenVelocity``), and the previous action
one-hot (``LastAction``). sb3_control.py gives them to Stable-Baselines3's agents;
docs/ecosystem.md measures them. Needs only gymnasium and numpy."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

#: ``EvenVelocity``'s neighbourhood (the batch's transitions nearest in the newest frame's
#: part of the map) and the scale of ``v`` (the batch's typical step there shows as 1/3).
NEIGHBOURS, VELOCITY_SCALE = 50, 3.0


def newest_frame(state_map: Any, states: np.ndarray):
    """Of stacked two-frame states ``[f_prev, f_new]`` (flattened): the map's part of the newest
    frame, ``c = map([0, f_new])``, and its change over the step, ``c - map([0, f_prev])``
    (the map is affine, so ``map(s) = map([f_prev, 0]) + c - map(0)``)."""
    n = states.shape[1] // 2
    zero = np.zeros((len(states), n), states.dtype)
    c = state_map.transform(np.hstack([zero, states[:, n:]]))
    return c, c - state_map.transform(np.hstack([zero, states[:, :n]]))


class EvenVelocity(gym.ObservationWrapper):
    """Two stacked frames -> ``[map(s), v]``: the projected state and the map's velocity made
    even across the state space. The map shows a velocity as the step ``dc`` of the newest
    frame's part ``c`` (``newest_frame``), with a gain that changes with the state (on
    Pendulum-v1's frames 1 rad/s moves it by 0.10 to 0.67 of the batch's spread depending on
    the angle, least near the top, where balancing happens). ``v`` is ``dc`` divided by
    ``VELOCITY_SCALE`` times the root mean square of ``dc`` over the random batch's
    ``NEIGHBOURS`` transitions nearest in ``c``: the batch's own step size where the
    state is. Learned from the batch alone, no true state."""

    def __init__(self, env: gym.Env, state_map: Any, batch_states: np.ndarray) -> None:
        super().__init__(env)
        self.state_map = state_map
        self.c, dc = newest_frame(state_map, batch_states)
        self.step_sq = (dc**2).sum(axis=1)
        d = state_map.n_components
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (2 * d,), np.float64)

    def observation(self, observation: Any) -> np.ndarray:
        s = np.asarray(observation, np.uint8).reshape(1, -1)
        z = np.clip(self.state_map.transform(s)[0], 0.0, 1.0)
        c, dc = newest_frame(self.state_map, s)
        near = np.argpartition(((self.c - c) ** 2).sum(axis=1), NEIGHBOURS)[:NEIGHBOURS]
        scale = VELOCITY_SCALE * np.sqrt(self.step_sq[near].mean())
        v = dc[0] / scale if scale > 0 else np.zeros_like(dc[0])
        return np.concatenate([z, np.clip(v, -10.0, 10.0)])


class LastAction(gym.Wrapper):
    """The observation (a flat Box) and the previous action after it, one-hot (zeros after a
    reset): what the agent last did, which two frames show only through the velocity."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.n = int(env.action_space.n)
        box = env.observation_space
        self.observation_space = gym.spaces.Box(
            np.r_[box.low, np.zeros(self.n)], np.r_[box.high, np.ones(self.n)], dtype=np.float64
        )

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        return np.r_[obs, np.zeros(self.n)], info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return np.r_[obs, np.eye(self.n)[int(action)]], reward, terminated, truncated, info
