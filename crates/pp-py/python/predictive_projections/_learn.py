"""From a Gymnasium environment to a policy in one call: :func:`control` (rounds of collection,
an optional state map, fitted Q iteration) and :class:`DiscreteActions` for tasks with a
continuous action (needs ``gymnasium``; the package imports this module on first use)."""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ._control import ForestPolicy, fqi
from ._gym import Transitions, collect
from ._map import StateMap, fit
from ._native import DEFAULT_MAX_SWEEPS, DEFAULT_MIN_LEAF, DEFAULT_REBUILDS, DEFAULT_TREES, PredictiveProjectionError

__all__ = ["Control", "control", "DiscreteActions"]

StateMapSpec = Union[None, str, StateMap, Callable[[Transitions], StateMap]]


class DiscreteActions(gym.ActionWrapper):
    """A ``Discrete(k)`` action space over ``k`` given values of a one-dimensional ``Box``
    action, such as Pendulum-v1's torques.

    >>> import gymnasium as gym, predictive_projections as pp
    >>> env = pp.DiscreteActions(gym.make("Pendulum-v1"), [-2.0, 0.0, 2.0])
    >>> env.action_space, env.action(2).tolist()
    (Discrete(3), [2.0])
    """

    def __init__(self, env: gym.Env, values: Sequence[float]) -> None:
        super().__init__(env)
        space = env.action_space
        if not (isinstance(space, spaces.Box) and int(np.prod(space.shape)) == 1):
            raise PredictiveProjectionError(f"DiscreteActions needs a one-dimensional Box action space, got {space}")
        vals = [float(v) for v in values]
        if not vals or not all(np.isfinite(vals)):
            raise PredictiveProjectionError(f"values: expected one or more finite numbers, got {values!r}")
        self.values = [np.full(space.shape, v, dtype=space.dtype) for v in vals]
        self.action_space = spaces.Discrete(len(vals))

    def action(self, action: Any) -> np.ndarray:
        return self.values[int(action)]


@dataclasses.dataclass
class Control:
    """What :func:`control` learned: ``policy``, what :func:`evaluate` takes (a
    :class:`ForestPolicy` on the observation, or a ``(StateMap, ForestPolicy)`` pair when a
    state map was used); ``state_map`` (or ``None``); ``data``, every transition collected;
    ``env_steps``, their number; ``rounds``, one dict per solve (``env_steps`` so far,
    ``samples``, the seconds of ``collect``, ``map`` and ``fqi``, and, where the solve's policy
    collected a round, ``round_return``, the mean return of that round's episodes);
    ``stages``, the kept solve's :class:`FqiStage` list; ``kept``, the solve whose policy
    this is (the last, unless ``keep="best"``)."""

    policy: Any
    state_map: Optional[StateMap]
    data: Transitions
    env_steps: int
    rounds: List[Dict[str, Any]]
    stages: list
    kept: int = -1


def _concat(a: Transitions, b: Transitions) -> Transitions:
    def cat(x: Optional[np.ndarray], y: Optional[np.ndarray]) -> Optional[np.ndarray]:
        return None if x is None or y is None else np.concatenate([x, y])

    return Transitions(*(cat(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(Transitions)))  # type: ignore[arg-type]


def control(
    env: Any,
    *,
    gamma: float = 0.99,
    episodes: int = 100,
    rounds: int = 5,
    round_episodes: int = 20,
    epsilon: float = 0.1,
    hold: int = 1,
    options: Optional[dict] = None,
    round_options: Optional[dict] = None,
    max_steps: Optional[int] = None,
    max_env_steps: Optional[int] = None,
    state_map: StateMapSpec = None,
    n_components: Optional[int] = None,
    refit: bool = True,
    axes: Optional[str] = None,
    trees: int = DEFAULT_TREES,
    min_leaf: int = DEFAULT_MIN_LEAF,
    rebuilds: int = DEFAULT_REBUILDS,
    max_sweeps: int = DEFAULT_MAX_SWEEPS,
    keep: str = "last",
    average: int = 1,
    seed: int = 0,
    callback: Optional[Callable[[int, "Control"], None]] = None,
) -> Control:
    """Learns a policy for ``env`` (a ``Discrete`` action space; wrap a continuous one in
    :class:`DiscreteActions`) by fitted Q iteration (:func:`fqi`) on data of its own visits:

    1. ``episodes`` episodes of uniformly random actions, each reset with ``options`` (spread
       the start states where the task allows it, e.g. CartPole's ``{"low": -0.2, "high":
       0.2}``);
    2. then ``rounds`` times: solve on everything collected, and collect ``round_episodes``
       more episodes with the greedy policy, exploring with probability ``epsilon`` (a random
       action held for ``hold`` steps), reset with ``round_options``;
    3. a last solve.

    ``max_env_steps`` caps the steps of all collection (the episode running when the budget
    ends is cut there, as a time limit cuts it). Episode ``e`` of round ``r`` (0: the random
    batch) resets with seed ``seed * 100_000 + 1000 * r + e``. ``max_steps`` cuts an episode
    (as in :func:`collect`). Truncation (a time limit) is not terminal.

    ``state_map``: ``None`` learns on the observation itself; a :class:`StateMap` maps every
    observation first; ``"pca"`` takes the principal components of the random batch
    (``n_components`` of them, default all: the trees then cut along the data's own
    directions, which on CartPole-v1 balances from the first batch); ``"fit"`` fits the default :func:`fit` with ``n_components`` on the
    collected data (again each round when ``refit``); a callable ``f(Transitions) ->
    StateMap`` is called the same way. ``axes="principal"`` turns the map (each time it is
    made) to the principal axes of the mapped batch (:meth:`StateMap.principal_axes`; with no
    map, the observation's own principal components): the trees cut along coordinates, and a
    fitted map's coordinates are any linear mix of the state's (MountainCar-v0 behind
    :class:`NoisyMix`, seeds 1-2: -144 and -151 on the fitted coordinates, -102 and -103 on
    their principal axes, -99 and -103 on the true state). ``trees``, ``min_leaf``, ``rebuilds`` and
    ``max_sweeps`` go to :func:`fqi`. ``keep="best"`` returns, instead of the last solve's
    policy, the policy of the solve whose own round of collection returned the most per
    episode (exploration included; the later solve on a tie; the last solve, which collects
    no round, is not a candidate unless no round was collected): the returns of a greedy
    policy wander from solve to solve once it is near its best (Acrobot-v1: between -92 and
    -124), and the round each policy collects measures it at no extra step. ``average=k``
    returns, for each solve, the greedy policy of the action values averaged over it and the
    ``k - 1`` solves before it (their forests joined: :meth:`ForestPolicy.join`), which
    averages out the noise that makes the returns wander; each round still collects with its
    own solve's policy, so the data do not change (a joined policy needs one state map for all
    its solves: ``refit=False``, or no map). The same ``seed`` gives the same policy. ``callback(i,
    result)`` is called after solve ``i`` (0 after the random batch) with the result so far,
    for example to evaluate each round.

    >>> import gymnasium as gym, predictive_projections as pp
    >>> env = gym.make("CartPole-v1")
    >>> res = pp.control(env, episodes=20, rounds=1, round_episodes=5, trees=5, seed=0)
    >>> ev = pp.evaluate(env, res.policy, episodes=3, seed=100)
    >>> res.env_steps == len(res.data), bool(ev.mean > 30)
    (True, True)
    """
    if state_map == "fit" and n_components is None:
        raise PredictiveProjectionError('state_map="fit" needs n_components (the dimension of the learned state)')
    if isinstance(state_map, str) and state_map not in ("fit", "pca"):
        raise PredictiveProjectionError(f'state_map: expected None, "fit", "pca", a StateMap or a callable, got {state_map!r}')
    if not (state_map is None or isinstance(state_map, (str, StateMap)) or callable(state_map)):
        raise PredictiveProjectionError(f"state_map: expected None, \"fit\", a StateMap or a callable, got {type(state_map).__name__}")
    if keep not in ("last", "best"):
        raise PredictiveProjectionError(f'keep: expected "last" or "best", got {keep!r}')
    if isinstance(average, bool) or not isinstance(average, (int, np.integer)) or average < 1:
        raise PredictiveProjectionError(f"average: expected an integer >= 1 (the solves whose values are averaged), got {average!r}")
    if average > 1 and refit and (isinstance(state_map, str) or callable(state_map) or axes == "principal"):
        raise PredictiveProjectionError(
            "average > 1 joins the forests of several solves, which needs one state map for all of them; "
            "pass refit=False (the map made once, from the random batch)"
        )
    if axes not in (None, "principal"):
        raise PredictiveProjectionError(f'axes: expected None or "principal", got {axes!r}')
    for name, v in (("rounds", rounds), ("round_episodes", round_episodes)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise PredictiveProjectionError(f"{name}: expected an integer >= 0, got {v!r}")
    n_actions = int(env.action_space.n) if isinstance(env.action_space, spaces.Discrete) else None

    def make_map(data: Transitions) -> Optional[StateMap]:
        if state_map is None or isinstance(state_map, StateMap):
            return state_map
        if state_map == "pca":
            return StateMap.principal_components(data.states, n_components or data.states.shape[1])
        if state_map == "fit":
            return fit(data.states, data.next_states, data.actions, int(n_components), seed=seed)  # type: ignore[arg-type]
        m = state_map(data)  # type: ignore[operator]
        if not isinstance(m, StateMap):
            raise PredictiveProjectionError(f"state_map returned {type(m).__name__}; expected a StateMap")
        return m

    budget = [None if max_env_steps is None else int(max_env_steps)]

    def gather(r: int, count: int, policy: Any, opts: Optional[dict], eps: float) -> Optional[Transitions]:
        """``count`` episodes of round ``r`` (episode ``e`` reset with seed ``seed * 100_000
        + 1000 * r + e``), the last cut where the step budget ends."""
        out: Optional[Transitions] = None
        for e in range(count):
            left = budget[0]
            if left is not None and left <= 0:
                break
            cap = max_steps if left is None else min(left, max_steps or left)
            part = collect(env, 1, cap, seed=seed * 100_000 + 1000 * r + e, policy=policy, options=opts,
                           epsilon=eps, hold=hold)
            if left is not None:
                budget[0] = left - len(part)
            out = part if out is None else _concat(out, part)
        return out

    t = time.perf_counter()
    first = gather(0, episodes, None, options, 1.0)
    if first is None:
        raise PredictiveProjectionError("max_env_steps is 0: no step to learn from")
    data = first
    seconds = {"collect": time.perf_counter() - t}
    history: List[Dict[str, Any]] = []
    result: Optional[Control] = None
    best: Optional[Control] = None
    m: Optional[StateMap] = None
    solved: List[ForestPolicy] = []
    for r in range(int(rounds) + 1):
        t = time.perf_counter()
        if m is None or refit:
            m = make_map(data)
            if axes == "principal":
                m = (StateMap.principal_components(data.states, data.states.shape[1]) if m is None
                     else m.principal_axes(data.states))
        seconds["map"] = time.perf_counter() - t
        z, z2 = (data.states, data.next_states) if m is None else (m.transform(data.states), m.transform(data.next_states))
        t = time.perf_counter()
        res = fqi(z, data.actions, data.rewards, z2, data.terminal, gamma, n_actions=n_actions, trees=trees,
                  min_leaf=min_leaf, rebuilds=rebuilds, max_sweeps=max_sweeps, seed=seed + r)
        seconds["fqi"] = time.perf_counter() - t
        solved.append(res.policy)
        del solved[: -int(average)]  # only the solves a later join takes stay in memory
        joined = res.policy if average == 1 else ForestPolicy.join(solved)
        own: Any = res.policy if m is None else (m, res.policy)
        policy: Any = joined if m is None else (m, joined)
        history.append({"round": r, "env_steps": len(data), "samples": len(data), **{k: round(v, 3) for k, v in seconds.items()}})
        result = Control(policy, m, data, len(data), history, res.stages, r)
        if callback is not None:
            callback(r, result)
        if r == rounds or (budget[0] is not None and budget[0] <= 0):
            break
        t = time.perf_counter()
        new = gather(r + 1, round_episodes, own, round_options, epsilon)
        if new is not None:
            data = _concat(data, new)
            episodes_seen = max(int((new.terminal | new.truncated).sum()), 1)
            history[-1]["round_return"] = float(new.rewards.sum()) / episodes_seen
            if best is None or history[-1]["round_return"] >= best.rounds[best.kept]["round_return"]:
                best = result
        seconds = {"collect": time.perf_counter() - t}
    assert result is not None
    if keep == "best" and best is not None:
        return dataclasses.replace(result, policy=best.policy, state_map=best.state_map, stages=best.stages, kept=best.kept)
    return result
