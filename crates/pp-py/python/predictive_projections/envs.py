"""The paper's environments as Gymnasium environments (needs ``gymnasium``).

Importing this module registers:

* ``pp/Pendulum-v0``: the Lagoudakis & Parr inverted pendulum (observation ``[theta,
  theta_dot]``, ``Discrete(3)`` = -50, 0, +50 N plus uniform noise in [-10, 10] N, reward 0 and
  -1 on falling past horizontal, which terminates the episode);
* ``pp/NoisyPendulum-v0``: the paper's §3.1 observation: the state beside ``noise_dims``
  Gaussian noise dimensions of variance ``noise_var``, mixed by a random square matrix drawn
  from ``mix_seed`` (keywords; defaults the paper's :data:`PAPER_NOISE_DIMS` = 6 and
  :data:`PAPER_NOISE_VAR` = 10.0, and 0);
* ``pp/Create-v0``: the simulated iRobot Create in its 1.32 m enclosure (§3.2), observing its
  camera: ``observation="image"`` gives the ``(120, 160)`` ``uint8`` greyscale frame (BT.601
  luma), ``observation="rgb"`` the ``(120, 160, 3)`` colour frame, ``observation="processed"``
  the pipeline's 1200 values (3 channels x 20 x 20, planar) as ``float32`` in [0, 1];
  ``Discrete(3)`` = Left, Right, Forward; reward 1 per forward move without a bump; a bump
  terminates; ``render_mode="rgb_array"`` returns the colour frame.

The Rust environments run underneath: ``reset(seed=s)`` gives exactly the episode that the
Rust ``Env::reset(Some(s))`` gives under the same actions. ``info["true_state"]`` is the
simulator's state (``[theta, theta_dot]``, or the robot's ``[x, y, heading]``). The time
limits are the paper's: 3000 steps for the pendulums (its evaluation; it collects with 100,
which :func:`predictive_projections.collect` sets with ``max_steps``) and 50 for the robot.

>>> import gymnasium as gym
>>> import predictive_projections.envs  # registers the environments
>>> env = gym.make("pp/NoisyPendulum-v0")
>>> obs, info = env.reset(seed=1)
>>> obs.shape, info["true_state"].tolist()
((8,), [0.0, 0.0])
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _native

__all__ = ["PendulumEnv", "NoisyPendulumEnv", "CreateEnv", "PAPER_NOISE_DIMS", "PAPER_NOISE_VAR"]

#: The paper's number of noise dimensions beside the pendulum's state (§3.1), from the Rust
#: library (``pp_envs::PAPER_NOISE_DIMS``).
PAPER_NOISE_DIMS: int = _native.PAPER_NOISE_DIMS
#: The variance of each of the paper's noise dimensions (§3.1; ``pp_envs::PAPER_NOISE_VAR``).
PAPER_NOISE_VAR: float = _native.PAPER_NOISE_VAR

#: The largest finite float64: the bound of observations the simulator does not bound (a
#: Box with infinite bounds draws Gymnasium's checker's warnings).
_BIG = float(np.finfo(np.float64).max)


class _RustEnv(gym.Env):
    """A Gymnasium environment over a ``_native.NativeEnv``."""

    metadata: Dict[str, Any] = {"render_modes": [], "render_fps": 10}

    def __init__(self, native: Any, render_mode: Optional[str] = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported; expected one of {self.metadata['render_modes'] or 'none'}"
            )
        self.render_mode = render_mode
        self._env = native
        self._seeded = False
        self.action_space = spaces.Discrete(native.n_actions)

    def _info(self) -> Dict[str, Any]:
        s = self._env.true_state()
        return {} if s is None else {"true_state": s}

    def _obs(self, obs: np.ndarray) -> Any:
        return obs

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None) -> Tuple[Any, dict]:
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            # Gymnasium's convention: the first unseeded reset draws fresh entropy.
            seed = int(self.np_random.integers(0, 2**63))
        if seed is not None:
            if seed < 0 or seed >= 2**64:
                raise ValueError(f"seed must be in [0, 2**64), got {seed}")
            self._seeded = True
        obs = self._env.reset(None if seed is None else int(seed))
        return self._obs(obs), self._info()

    def step(self, action: Any) -> Tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated = self._env.step(int(action))
        return self._obs(obs), reward, terminated, truncated, self._info()


class PendulumEnv(_RustEnv):
    """The Lagoudakis & Parr pendulum (``pp/Pendulum-v0``)."""

    def __init__(self, render_mode: Optional[str] = None) -> None:
        super().__init__(_native.NativeEnv("pendulum"), render_mode)
        self.observation_space = spaces.Box(-_BIG, _BIG, (2,), np.float64)


class NoisyPendulumEnv(_RustEnv):
    """The noisy-mixed pendulum of the paper's §3.1 (``pp/NoisyPendulum-v0``)."""

    def __init__(
        self,
        noise_dims: int = PAPER_NOISE_DIMS,
        noise_var: float = PAPER_NOISE_VAR,
        mix_seed: int = 0,
        render_mode: Optional[str] = None,
    ) -> None:
        super().__init__(_native.NativeEnv("noisy_pendulum", noise_dims, noise_var, mix_seed), render_mode)
        self.observation_space = spaces.Box(-_BIG, _BIG, (self._env.n_features,), np.float64)

    @property
    def mixing(self) -> np.ndarray:
        """The mixing matrix (observation = ``mixing @ [state; noise]``)."""
        return self._env.mixing


class CreateEnv(_RustEnv):
    """The simulated Create robot with its camera (``pp/Create-v0``)."""

    metadata: Dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, observation: str = "image", render_mode: Optional[str] = None) -> None:
        if observation not in ("image", "rgb", "processed"):
            raise ValueError(f'observation must be "image", "rgb" or "processed", got {observation!r}')
        super().__init__(_native.NativeEnv("create"), render_mode)
        self._observation = observation
        h, w = self._env.frame_shape
        if observation == "image":
            self.observation_space = spaces.Box(0, 255, (h, w), np.uint8)
        elif observation == "rgb":
            self.observation_space = spaces.Box(0, 255, (h, w, 3), np.uint8)
        else:
            self.observation_space = spaces.Box(0.0, 1.0, (self._env.n_features,), np.float32)

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        if self._observation == "image":
            return self._env.grey_frame()
        if self._observation == "rgb":
            return self._env.frame()
        return np.clip(obs, 0.0, 1.0).astype(np.float32)

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode == "rgb_array":
            return self._env.frame()
        return None


def _register() -> None:
    for name, entry, steps in (
        ("pp/Pendulum-v0", "PendulumEnv", 3000),
        ("pp/NoisyPendulum-v0", "NoisyPendulumEnv", 3000),
        ("pp/Create-v0", "CreateEnv", 50),
    ):
        if name not in gym.registry:
            gym.register(id=name, entry_point=f"{__name__}:{entry}", max_episode_steps=steps)


_register()
