"""Any Gymnasium environment through the pipeline: :func:`collect`, :class:`NoisyMix`,
:class:`ProjectedObservation` and :func:`evaluate` (needs ``gymnasium``; the package imports
this module on first use of one of these names)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Dict, NamedTuple, Optional, Tuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ._map import StateMap
from ._native import PAPER_NOISE_DIMS, PAPER_NOISE_VAR, PredictiveProjectionError, grayscale
from ._control import FqiResult
from ._rl import GreedyPolicy, LspiResult

__all__ = ["Transitions", "Evaluation", "collect", "NoisyMix", "ProjectedObservation", "Grayscale", "evaluate"]

#: The largest finite float64, the bound of a mixed observation (Gaussian noise is unbounded;
#: infinite bounds draw warnings from Gymnasium's checker).
_BIG = float(np.finfo(np.float64).max)
#: The normal quantile of a two-sided 95% interval.
_Z95 = 1.959963984540054


@dataclasses.dataclass(frozen=True)
class Transitions:
    """Samples collected by :func:`collect`, one row per step: ``states`` and
    ``next_states`` ``(n, D)`` (observations, flattened; uint8 where the environment's
    observations are uint8, such as rendered frames, which the fit reads in place, else
    float64), ``actions`` ``(n,)`` int64
    (ids from 0), ``rewards`` ``(n,)`` float64, ``terminal`` ``(n,)`` bool (the MDP ended:
    the next state has no value) and ``truncated`` ``(n,)`` bool (a time limit cut the
    episode; the next state is not terminal). ``true_states`` and ``next_true_states`` are
    ``info["true_state"]`` before and after each step where the environment gives it, else
    ``None``. The arguments of :func:`~predictive_projections.fit` and
    :func:`~predictive_projections.lspi` are its fields."""

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_states: np.ndarray
    terminal: np.ndarray
    truncated: np.ndarray
    true_states: Optional[np.ndarray] = None
    next_true_states: Optional[np.ndarray] = None

    def __len__(self) -> int:
        """The number of samples."""
        return int(self.actions.shape[0])

    @classmethod
    def from_minari(cls, dataset: Any) -> "Transitions":
        """The transitions of a Minari dataset (a ``minari.MinariDataset`` or a local
        dataset's id), one row per step, episode by episode, no row crossing an episode's
        end (an episode's ``n + 1`` observations give ``n`` rows). ``terminal`` is the
        dataset's terminations and ``truncated`` its truncations (an episode that ends with
        neither, cut off by the recording, gets its last row marked truncated); ``Discrete``
        actions become ids from 0; observations are flattened, uint8 staying uint8 (else
        float64); ``infos["true_state"]``, where the dataset recorded it
        (``DataCollector(env, record_infos=True)``), fills ``true_states``. Needs ``minari``.

        Raises :class:`PredictiveProjectionError` for observations other than a ``Box``
        (``Dict``, ``Tuple``: flatten them), actions other than ``Discrete``, a dataset
        without steps and an episode that terminates or truncates before its last step."""
        from ._minari import from_minari

        return from_minari(cls, dataset)

    def to_minari(self, dataset_id: str, **kwargs: Any) -> Any:
        """Writes these transitions (whole episodes in order, as :func:`collect` gives them)
        as the local Minari dataset ``dataset_id`` and returns it (a ``minari.MinariDataset``;
        :meth:`from_minari` reads it back to the same rows). The observation space is a
        ``Box`` of the flattened states' width and dtype unless ``observation_space=`` says
        otherwise (e.g. the environment's own, to store frames in their shape); the action
        space ``Discrete(max id + 1)`` unless ``action_space=``; ``true_states`` go to
        ``infos["true_state"]``; other keywords go to
        ``minari.create_dataset_from_buffers`` (``author``, ``description``, ``env``...;
        frames are stored as recorded, ``jpeg_encoding=False``, unless it says otherwise).
        Needs ``minari[create]``."""
        from ._minari import to_minari

        return to_minari(self, dataset_id, **kwargs)


class Evaluation(NamedTuple):
    """What :func:`evaluate` measured: ``mean`` return, its 95% confidence interval ``ci``
    ``(low, high)`` (normal approximation, ``mean +- 1.96 sd / sqrt(n)``), the per-episode
    ``returns`` and episode ``lengths``."""

    mean: float
    ci: Tuple[float, float]
    returns: np.ndarray
    lengths: np.ndarray


def _discrete(env: Any) -> Tuple[int, int]:
    space = env.action_space
    if not isinstance(space, spaces.Discrete):
        raise PredictiveProjectionError(
            f"the environment's action space is {space}; predictive projections and LSPI need a Discrete action space"
        )
    return int(space.n), int(space.start)


def _flat(obs: Any) -> np.ndarray:
    """A copy of the observation, flattened: uint8 (camera frames) stays uint8, a quarter of
    the memory of float32 and an eighth of float64; anything else becomes float64."""
    arr = np.asarray(obs)
    return np.array(arr, dtype=np.uint8 if arr.dtype == np.uint8 else np.float64).ravel()


def _as_policy(policy: Any) -> Callable[[np.ndarray], int]:
    """``policy`` as a function from a flattened observation to an action id."""
    if isinstance(policy, (LspiResult, FqiResult)):
        policy = policy.policy
    if isinstance(policy, tuple) and len(policy) == 2 and isinstance(policy[0], StateMap):
        state_map, inner = policy
        act = _as_policy(inner)
        return lambda obs: act(state_map.transform(obs))
    if isinstance(policy, GreedyPolicy):
        return policy.act
    if callable(policy):
        return policy
    raise PredictiveProjectionError(
        f"policy: expected an LspiResult, an FqiResult, a GreedyPolicy, a ForestPolicy, a (StateMap, policy) pair or a callable, got {type(policy).__name__}"
    )


def _action(choice: Any, n: int) -> int:
    a = int(choice)
    if not 0 <= a < n:
        raise PredictiveProjectionError(f"the policy chose action {choice!r}; expected an id in 0..{n - 1}")
    return a


def collect(
    env: Any,
    episodes: int,
    max_steps: Optional[int] = None,
    seed: int = 0,
    policy: Any = None,
    *,
    options: Optional[dict] = None,
    epsilon: float = 0.0,
    hold: int = 1,
) -> Transitions:
    """Runs ``episodes`` episodes of ``env`` (any Gymnasium environment with a ``Discrete``
    action space and array observations) and returns the :class:`Transitions`.

    Actions are uniformly random (from a generator seeded with ``seed``) unless ``policy`` is
    given (as for :func:`evaluate`). The first reset is ``env.reset(seed=seed)``, later ones
    continue the environment's stream, so the same ``seed`` gives the same samples.
    ``max_steps`` ends an episode (marked ``truncated``) after that many steps; ``None`` runs
    until the environment terminates or truncates (its own time limit). ``options`` goes to
    every ``reset`` (for example MountainCar's ``{"low": -1.2, "high": 0.5}`` start range).
    With a ``policy``, ``epsilon`` is the chance of exploring at a step: a uniformly random
    action, then kept for ``hold`` steps in all (random actions are held so too when there is
    no policy); MountainCar's random walk reaches the goal far more often with ``hold=10``.

    >>> import gymnasium as gym, predictive_projections as pp
    >>> data = pp.collect(gym.make("CartPole-v1"), episodes=5, seed=0)
    >>> data.states.shape[1], bool(data.terminal[-1] or data.truncated[-1])
    (4, True)
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise PredictiveProjectionError(f"episodes: expected a positive integer, got {episodes!r}")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1
    ):
        raise PredictiveProjectionError(f"max_steps: expected a positive integer or None, got {max_steps!r}")
    if not (isinstance(epsilon, (int, float, np.floating)) and 0.0 <= float(epsilon) <= 1.0):
        raise PredictiveProjectionError(f"epsilon: expected a probability in [0, 1], got {epsilon!r}")
    if isinstance(hold, bool) or not isinstance(hold, (int, np.integer)) or hold < 1:
        raise PredictiveProjectionError(f"hold: expected a positive integer, got {hold!r}")
    n, start = _discrete(env)
    act = None if policy is None else _as_policy(policy)
    rng = np.random.default_rng(seed)
    explore = 1.0 if act is None else float(epsilon)
    s, a, r, s2, term, trunc, ts, ts2 = [], [], [], [], [], [], [], []
    has_state = True
    for e in range(int(episodes)):
        obs, info = env.reset(seed=seed, options=options) if e == 0 else env.reset(options=options)
        obs = _flat(obs)
        state = info.get("true_state")
        steps, held, random_action = 0, 0, 0
        while True:
            if held == 0 and explore > 0.0 and (explore >= 1.0 or rng.random() < explore):
                held, random_action = int(hold), int(rng.integers(n))
            if held > 0:
                held -= 1
                action = random_action
            else:
                action = _action(act(obs), n)
            nxt, reward, terminated, truncated, info = env.step(action + start)
            nxt = _flat(nxt)
            steps += 1
            cut = bool(truncated) or (max_steps is not None and steps >= max_steps and not terminated)
            nstate = info.get("true_state")
            s.append(obs), a.append(action), r.append(float(reward)), s2.append(nxt)
            term.append(bool(terminated)), trunc.append(cut)
            if state is None or nstate is None:
                has_state = False
            else:
                ts.append(np.asarray(state, np.float64).ravel()), ts2.append(np.asarray(nstate, np.float64).ravel())
            if terminated or cut:
                break
            obs, state = nxt, nstate
    return Transitions(
        np.stack(s),
        np.array(a, dtype=np.int64),
        np.array(r),
        np.stack(s2),
        np.array(term, dtype=bool),
        np.array(trunc, dtype=bool),
        np.array(ts) if has_state else None,
        np.array(ts2) if has_state else None,
    )


class NoisyMix(gym.Wrapper):
    """Hides a ``Box``-observation environment's observation ``o`` (``D`` values, flattened)
    among ``noise_dims`` Gaussian noise values ``z ~ N(0, noise_var)``, drawn afresh every step,
    and observes ``X [o; z]``, with ``X`` a ``(D + k) x (D + k)`` matrix of entries uniform in
    ``[-1, 1]`` drawn from ``seed``: what the paper does to the pendulum (§3.1), whose
    setting (six dimensions of variance 10, ``pp_envs::PAPER_NOISE_DIMS`` and
    ``PAPER_NOISE_VAR``) is the default.

    ``info["true_state"]`` is kept where the inner environment gives it, else it is the
    unmixed observation ``o``. ``reset(seed=s)`` also reseeds the noise (from ``s``).

    >>> import gymnasium as gym, predictive_projections as pp
    >>> env = pp.NoisyMix(gym.make("CartPole-v1"), noise_dims=6, noise_var=10.0, seed=0)
    >>> obs, info = env.reset(seed=1)
    >>> obs.shape, info["true_state"].shape
    ((10,), (4,))
    """

    def __init__(
        self, env: gym.Env, noise_dims: int = PAPER_NOISE_DIMS, noise_var: float = PAPER_NOISE_VAR, seed: int = 0
    ) -> None:
        super().__init__(env)
        if not isinstance(env.observation_space, spaces.Box):
            raise PredictiveProjectionError(
                f"NoisyMix needs a Box observation space, got {env.observation_space}"
            )
        if isinstance(noise_dims, bool) or not isinstance(noise_dims, (int, np.integer)) or noise_dims < 0:
            raise PredictiveProjectionError(f"noise_dims: expected an integer >= 0, got {noise_dims!r}")
        if not (isinstance(noise_var, (int, float, np.floating)) and math.isfinite(noise_var) and noise_var >= 0):
            raise PredictiveProjectionError(f"noise_var: expected a finite number >= 0, got {noise_var!r}")
        self._d = int(np.prod(env.observation_space.shape))
        self._k = int(noise_dims)
        self._sd = math.sqrt(float(noise_var))
        width = self._d + self._k
        self._rng = np.random.default_rng(seed)
        self.mixing = self._rng.uniform(-1.0, 1.0, size=(width, width))
        self.observation_space = spaces.Box(-_BIG, _BIG, (width,), np.float64)

    def _mix(self, obs: Any) -> Tuple[np.ndarray, np.ndarray]:
        o = _flat(obs)
        z = self._rng.normal(0.0, self._sd, self._k)
        return self.mixing @ np.concatenate([o, z]), o

    def _info(self, info: Dict[str, Any], o: np.ndarray) -> Dict[str, Any]:
        info = dict(info)
        info.setdefault("true_state", o)
        return info

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None) -> Tuple[np.ndarray, dict]:
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), 0x5EED])
        obs, info = self.env.reset(seed=seed, options=options)
        mixed, o = self._mix(obs)
        return mixed, self._info(info, o)

    def step(self, action: Any) -> Tuple[np.ndarray, Any, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        mixed, o = self._mix(obs)
        return mixed, reward, terminated, truncated, self._info(info, o)


class ProjectedObservation(gym.ObservationWrapper):
    """Observes ``state_map.transform(obs)`` (the observation flattened), a point of the
    learned ``d``-dimensional state space, clipped to the unit box that the observation space
    ``Box(0, 1, (d,), float64)`` declares (the training samples map inside it; a novel
    observation may land just outside).

    >>> import gymnasium as gym, numpy as np, predictive_projections as pp
    >>> data = pp.collect(gym.make("CartPole-v1"), episodes=20, seed=0)
    >>> m = pp.StateMap.principal_components(data.states, 2)
    >>> env = pp.ProjectedObservation(gym.make("CartPole-v1"), m)
    >>> env.observation_space.shape, env.reset(seed=0)[0].shape
    ((2,), (2,))
    """

    def __init__(self, env: gym.Env, state_map: StateMap) -> None:
        super().__init__(env)
        if not isinstance(state_map, StateMap):
            raise PredictiveProjectionError(f"state_map: expected a StateMap, got {type(state_map).__name__}")
        width = int(np.prod(env.observation_space.shape))
        if width != state_map.n_features:
            raise PredictiveProjectionError(
                f"the state map takes {state_map.n_features} values but the observation has {width}"
            )
        self.state_map = state_map
        self.observation_space = spaces.Box(0.0, 1.0, (state_map.n_components,), np.float64)

    def observation(self, observation: Any) -> np.ndarray:
        return np.clip(self.state_map.transform(_flat(observation)), 0.0, 1.0)


class Grayscale(gym.ObservationWrapper):
    """Gymnasium's ``GrayscaleObservation`` (``keep_dim=False``): an ``(H, W, 3)`` ``uint8``
    RGB observation becomes ``(H, W)`` grey, ``0.2125 R + 0.7154 G + 0.0721 B`` in ``float64``
    truncated to ``uint8``, the same pixels to the bit (the tests compare all 2^24 colours),
    computed in Rust a pixel at a time: about 0.6 ms for a 400 x 600 frame where Gymnasium's
    three frame-sized ``float64`` arrays take about 6.5 ms, the larger part of a rendered step.

    >>> import gymnasium as gym, predictive_projections as pp
    >>> from gymnasium.wrappers import AddRenderObservation
    >>> env = pp.Grayscale(AddRenderObservation(gym.make("CartPole-v1", render_mode="rgb_array"), render_only=True))
    >>> obs, _ = env.reset(seed=0)
    >>> obs.shape, obs.dtype
    ((400, 600), dtype('uint8'))
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space = env.observation_space
        if not (
            isinstance(space, spaces.Box)
            and len(space.shape) == 3
            and space.shape[-1] == 3
            and space.dtype == np.uint8
        ):
            raise PredictiveProjectionError(
                f"Grayscale needs an RGB frame observation (a uint8 Box of shape (height, width, 3)), "
                f"got {space}; wrap a render_mode='rgb_array' environment in "
                f"gymnasium.wrappers.AddRenderObservation first"
            )
        self.observation_space = spaces.Box(0, 255, space.shape[:2], np.uint8)

    def observation(self, observation: Any) -> np.ndarray:
        return grayscale(np.asarray(observation, np.uint8))


def evaluate(env: Any, policy: Any, episodes: int, seed: int = 0, max_steps: Optional[int] = None) -> Evaluation:
    """The undiscounted return of ``policy`` over ``episodes`` episodes of ``env`` (the
    first reset with ``seed``, later ones continuing its stream; each episode runs until the
    environment terminates or truncates, or ``max_steps`` steps).

    ``policy``: an :class:`LspiResult`, :class:`GreedyPolicy`, :class:`FqiResult` or
    :class:`ForestPolicy` (acting on the observation itself, e.g. under :class:`ProjectedObservation`), a ``(StateMap, policy)`` pair (acting
    on ``state_map.transform(obs)``), or any callable from the flattened observation to an
    action id.

    >>> import gymnasium as gym, predictive_projections as pp
    >>> balance = lambda obs: int(0.1 * obs[0] + 0.5 * obs[1] + 10 * obs[2] + 2 * obs[3] > 0)
    >>> ev = pp.evaluate(gym.make("CartPole-v1"), balance, episodes=3)
    >>> ev.mean, ev.lengths.tolist()
    (500.0, [500, 500, 500])
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise PredictiveProjectionError(f"episodes: expected a positive integer, got {episodes!r}")
    n, start = _discrete(env)
    act = _as_policy(policy)
    returns, lengths = [], []
    for e in range(int(episodes)):
        obs, _ = env.reset(seed=seed) if e == 0 else env.reset()
        total, steps = 0.0, 0
        while True:
            obs, reward, terminated, truncated, _ = env.step(_action(act(_flat(obs)), n) + start)
            total += float(reward)
            steps += 1
            if terminated or truncated or (max_steps is not None and steps >= max_steps):
                break
        returns.append(total)
        lengths.append(steps)
    r = np.array(returns)
    mean = float(r.mean())
    half = _Z95 * float(r.std(ddof=1)) / math.sqrt(len(r)) if len(r) > 1 else float("nan")
    return Evaluation(mean, (mean - half, mean + half), r, np.array(lengths, dtype=np.int64))
