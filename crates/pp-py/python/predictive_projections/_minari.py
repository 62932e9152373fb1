"""Minari datasets in and out: :meth:`Transitions.from_minari` reads a dataset's episodes as
transitions, :meth:`Transitions.to_minari` writes transitions (from :func:`collect`) as a
dataset. Needs ``minari`` (reading) and ``minari[create]`` (writing); the package imports
this module only when one of the two is called."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, List, Optional

import numpy as np
from gymnasium import spaces

from ._native import PredictiveProjectionError

if TYPE_CHECKING:  # pragma: no cover
    from ._gym import Transitions


def _minari() -> Any:
    try:
        import minari
    except ModuleNotFoundError as e:
        if e.name == "minari":
            raise ImportError(
                'Minari datasets need minari: pip install "minari[create,hdf5]" pillow '
                '(or the package\'s extra: pip install "predictive-projections[rl]")'
            ) from None
        raise
    return minari


def _rows(obs: np.ndarray, n: int) -> np.ndarray:
    """An episode's ``n + 1`` observations, flattened: uint8 stays uint8, else float64."""
    arr = np.asarray(obs)
    return np.asarray(arr, dtype=np.uint8 if arr.dtype == np.uint8 else np.float64).reshape(n + 1, -1)


def from_minari(cls: Any, dataset: Any) -> "Transitions":
    """See :meth:`Transitions.from_minari`."""
    minari = _minari()
    if isinstance(dataset, str):
        dataset = minari.load_dataset(dataset)
    if not isinstance(dataset, minari.MinariDataset):
        raise PredictiveProjectionError(
            f"dataset: expected a minari.MinariDataset or a dataset id, got {type(dataset).__name__}"
        )
    obs_space, act_space = dataset.observation_space, dataset.action_space
    if not isinstance(obs_space, spaces.Box):
        raise PredictiveProjectionError(
            f"the dataset's observation space is {obs_space}; from_minari reads Box observations (arrays). "
            "Record the environment behind gymnasium.wrappers.FlattenObservation, or build pp.Transitions "
            "from the one array of each observation that you mean to fit"
        )
    if not isinstance(act_space, spaces.Discrete):
        raise PredictiveProjectionError(
            f"the dataset's action space is {act_space}; predictive projections and LSPI need discrete "
            "action ids. Record the environment behind a gymnasium.ActionWrapper over a few fixed actions "
            "(a Discrete action space), or map the dataset's actions to ids 0..k-1 yourself "
            "(e.g. numpy.digitize) and build pp.Transitions from the arrays"
        )
    start = int(act_space.start)
    parts: List[List[np.ndarray]] = [[] for _ in range(8)]
    has_state = True
    for ep in dataset.iterate_episodes():
        n = len(ep.rewards)
        if n == 0:
            continue
        obs = _rows(ep.observations, n)
        term = np.asarray(ep.terminations, dtype=bool).reshape(n)
        trunc = np.asarray(ep.truncations, dtype=bool).reshape(n)
        # An episode the recording stopped in the middle of: its last next state is not
        # terminal, as after a time limit.
        trunc[-1] |= not term[-1]
        ends = np.flatnonzero(term | trunc)
        if ends[0] != n - 1:
            raise PredictiveProjectionError(
                f"episode {ep.id} of the dataset ends at step {int(ends[0])} (terminated or truncated) but has "
                f"{n} steps; an episode's steps after its end would be rows across an episode's end"
            )
        true_state = (ep.infos or {}).get("true_state")
        for part, value in zip(
            parts,
            (
                obs[:-1],
                np.asarray(ep.actions, dtype=np.int64).reshape(n) - start,
                np.asarray(ep.rewards, dtype=np.float64).reshape(n),
                obs[1:],
                term,
                trunc,
            ),
        ):
            part.append(value)
        if true_state is None:
            has_state = False
        elif has_state:
            ts = np.asarray(true_state, dtype=np.float64)
            ts = ts.reshape(ts.shape[0], -1)
            parts[6].append(ts[:-1])
            parts[7].append(ts[1:])
    if not parts[0]:
        raise PredictiveProjectionError(
            f"the dataset {dataset.id!r} has no steps (total_episodes={dataset.total_episodes}); "
            "record at least one step"
        )
    cat = [np.concatenate(p) for p in parts[:6]]
    return cls(
        *cat,
        np.concatenate(parts[6]) if has_state else None,
        np.concatenate(parts[7]) if has_state else None,
    )


def _episodes(data: "Transitions") -> List[slice]:
    """The row ranges of ``data``'s episodes: each ends at a terminal or truncated row, and
    within one each row's next state is the following row's state."""
    n = len(data)
    if n == 0:
        raise PredictiveProjectionError("the transitions are empty; a Minari dataset needs at least one step")
    ends = np.flatnonzero(np.asarray(data.terminal) | np.asarray(data.truncated))
    if ends.size == 0 or ends[-1] != n - 1:
        raise PredictiveProjectionError(
            "the last row neither terminates nor truncates an episode; a Minari dataset stores whole "
            "episodes (pp.collect marks each episode's last row)"
        )
    out, first = [], 0
    for last in ends:
        joined = np.all(data.next_states[first:last] == data.states[first + 1 : last + 1], axis=1)
        if not joined.all():
            row = first + int(np.flatnonzero(~joined)[0])
            raise PredictiveProjectionError(
                f"row {row}'s next state is not row {row + 1}'s state, and row {row} ends no episode: "
                "a Minari episode is a chain of steps (mark the row terminal or truncated where an episode ends)"
            )
        out.append(slice(first, int(last) + 1))
        first = int(last) + 1
    return out


def to_minari(
    data: "Transitions",
    dataset_id: str,
    *,
    observation_space: Optional[spaces.Box] = None,
    action_space: Optional[spaces.Discrete] = None,
    **kwargs: Any,
) -> Any:
    """See :meth:`Transitions.to_minari`."""
    minari = _minari()
    from minari.data_collector import EpisodeBuffer

    states = np.asarray(data.states)
    actions = np.asarray(data.actions)
    if observation_space is None:
        width = states.shape[1:]
        bound = 255 if states.dtype == np.uint8 else np.inf
        observation_space = spaces.Box(0 if states.dtype == np.uint8 else -bound, bound, width, states.dtype)
    if action_space is None:
        action_space = spaces.Discrete(int(actions.max()) + 1 if actions.size else 1)
    start = int(action_space.start) if isinstance(action_space, spaces.Discrete) else 0
    shape = observation_space.shape
    if int(np.prod(shape)) != states.shape[1]:
        raise PredictiveProjectionError(
            f"observation_space has shape {shape} ({int(np.prod(shape))} values) but the states have {states.shape[1]}"
        )
    buffers = []
    for i, rows in enumerate(_episodes(data)):
        obs = np.concatenate([states[rows], data.next_states[rows.stop - 1][None]])
        infos = None
        if data.true_states is not None and data.next_true_states is not None:
            infos = {"true_state": np.concatenate([data.true_states[rows], data.next_true_states[rows.stop - 1][None]])}
        buffers.append(
            EpisodeBuffer(
                id=i,
                observations=obs.reshape((obs.shape[0],) + tuple(shape)).astype(observation_space.dtype),
                actions=actions[rows] + start,
                rewards=list(np.asarray(data.rewards[rows], dtype=np.float64)),
                terminations=list(np.asarray(data.terminal[rows], dtype=bool)),
                truncations=list(np.asarray(data.truncated[rows], dtype=bool)),
                infos=infos,
            )
        )
    kwargs.setdefault("jpeg_encoding", False)  # frames as recorded, not JPEG-compressed
    return minari.create_dataset_from_buffers(
        dataset_id, buffers, observation_space=observation_space, action_space=action_space, **kwargs
    )
