"""Minari datasets in and out: datasets recorded here with ``minari.DataCollector`` (in a
temporary ``MINARI_DATASETS_PATH``, no network) read by ``Transitions.from_minari`` (rows
equal to the episodes, flags, ids, dtypes, true states, typed errors), the default fit
recovering CartPole's state from a NoisyMix dataset, and ``Transitions.to_minari`` writing
``pp.collect``'s transitions back as a dataset."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
minari = pytest.importorskip("minari")

import predictive_projections as pp  # noqa: E402
from gymnasium import spaces  # noqa: E402
from minari import DataCollector  # noqa: E402

from conftest import canonical_correlations  # noqa: E402


@pytest.fixture(autouse=True)
def datasets_dir(tmp_path, monkeypatch):
    """Every dataset goes to a fresh local directory; Minari's metadata warnings (no author,
    no description) are noise here."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


def record(env, name: str, episodes: int, seed: int = 0, policy=None, **collector_kw):
    """``episodes`` episodes of ``env`` (random actions from ``seed`` unless ``policy``)
    recorded with ``DataCollector`` as the local dataset ``test/NAME-v0``."""
    env = DataCollector(env, **collector_kw)
    env.action_space.seed(seed)
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        while True:
            action = env.action_space.sample() if policy is None else policy(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    return env.create_dataset(f"test/{name}-v0")


def assert_rows_are_the_episodes(data, dataset, start: int = 0):
    """The transitions are the dataset's episodes, step by step, in order."""
    row = 0
    for ep in dataset.iterate_episodes():
        n = len(ep.rewards)
        obs = np.asarray(ep.observations).reshape(n + 1, -1)
        rows = slice(row, row + n)
        np.testing.assert_array_equal(data.states[rows], obs[:-1])
        np.testing.assert_array_equal(data.next_states[rows], obs[1:])
        np.testing.assert_array_equal(data.actions[rows], np.asarray(ep.actions) - start)
        np.testing.assert_array_equal(data.rewards[rows], ep.rewards)
        np.testing.assert_array_equal(data.terminal[rows], ep.terminations)
        np.testing.assert_array_equal(data.truncated[rows], ep.truncations)
        # Only an episode's last row ends it: no row crosses an episode's end.
        ends = data.terminal[rows] | data.truncated[rows]
        assert ends[-1] and not ends[:-1].any()
        row += n
    assert row == len(data) == dataset.total_steps


def test_a_noisy_cartpole_dataset_is_its_episodes_and_the_default_fit_recovers_the_state():
    env = pp.NoisyMix(gym.make("CartPole-v1"), noise_dims=6, noise_var=10.0, seed=0)
    dataset = record(env, "noisy-cartpole", episodes=100, record_infos=True)
    data = pp.Transitions.from_minari(dataset)
    assert_rows_are_the_episodes(data, dataset)
    assert data.states.dtype == np.float64 and data.states.shape == (len(data), 10)
    assert data.actions.dtype == np.int64 and data.terminal.any()
    # info["true_state"] before and after each step.
    row = 0
    for ep in dataset.iterate_episodes():
        n = len(ep.rewards)
        np.testing.assert_array_equal(data.true_states[row : row + n], ep.infos["true_state"][:-1])
        np.testing.assert_array_equal(data.next_true_states[row : row + n], ep.infos["true_state"][1:])
        row += n
    # The dataset's id reads the same dataset.
    again = pp.Transitions.from_minari("test/noisy-cartpole-v0")
    np.testing.assert_array_equal(again.states, data.states)

    m = pp.fit(data.states, data.next_states, data.actions, 4)
    assert canonical_correlations(m.transform(data.states), data.true_states).min() >= 0.99


def test_truncations_discrete_start_and_no_true_state():
    class Shifted(gym.ActionWrapper):
        """CartPole with actions 3 and 4."""

        def __init__(self, env):
            super().__init__(env)
            self.action_space = spaces.Discrete(2, start=3)

        def action(self, action):
            return int(action) - 3

    env = Shifted(gym.make("CartPole-v1", max_episode_steps=12))
    dataset = record(env, "short-cartpole", episodes=30, seed=4)
    data = pp.Transitions.from_minari(dataset)
    assert_rows_are_the_episodes(data, dataset, start=3)
    assert set(np.unique(data.actions)) == {0, 1}
    assert data.truncated.any() and data.terminal.any()
    assert data.true_states is None and data.next_true_states is None
    assert data.states.dtype == np.float64  # CartPole's float32, widened


class Frames(gym.Env):
    """A small uint8 'camera': a bright column that the action moves left or right."""

    observation_space = spaces.Box(0, 255, (2, 6, 8), np.uint8)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = int(self.np_random.integers(8)), 0
        return self._obs(), {}

    def _obs(self):
        img = np.full((2, 6, 8), 20, np.uint8)
        img[:, :, self.x] = 200
        return img

    def step(self, action):
        self.x = int(np.clip(self.x + (1 if action else -1), 0, 7))
        self.t += 1
        return self._obs(), 1.0, self.x in (0, 7), self.t >= 15, {}


def test_uint8_frames_stay_uint8():
    dataset = record(Frames(), "frames", episodes=8, jpeg_encoding=False)
    data = pp.Transitions.from_minari(dataset)
    assert data.states.dtype == np.uint8 and data.states.shape == (len(data), 96)
    assert_rows_are_the_episodes(data, dataset)


class DictObs(gym.Env):
    observation_space = spaces.Dict({"a": spaces.Box(-1, 1, (2,), np.float32)})
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return {"a": np.zeros(2, np.float32)}, {}

    def step(self, action):
        return {"a": np.zeros(2, np.float32)}, 0.0, True, False, {}


def test_bad_datasets_get_typed_errors():
    with pytest.raises(pp.PredictiveProjectionError, match="Box observations.*FlattenObservation"):
        pp.Transitions.from_minari(record(DictObs(), "dict", episodes=2))
    with pytest.raises(pp.PredictiveProjectionError, match="discrete.*ActionWrapper"):
        pp.Transitions.from_minari(record(gym.make("Pendulum-v1", max_episode_steps=5), "pendulum", episodes=2))
    empty = minari.create_dataset_from_buffers(
        "test/empty-v0", [], observation_space=spaces.Box(-1, 1, (3,)), action_space=spaces.Discrete(2)
    )
    with pytest.raises(pp.PredictiveProjectionError, match="no steps"):
        pp.Transitions.from_minari(empty)
    from minari.data_collector import EpisodeBuffer

    early = EpisodeBuffer(
        id=0, observations=np.zeros((3, 3), np.float32), actions=np.array([0, 1]), rewards=[0.0, 0.0],
        terminations=[True, False], truncations=[False, True],
    )
    broken = minari.create_dataset_from_buffers(
        "test/early-v0", [early], observation_space=spaces.Box(-1, 1, (3,)), action_space=spaces.Discrete(2)
    )
    with pytest.raises(pp.PredictiveProjectionError, match="episode 0 of the dataset ends at step 0"):
        pp.Transitions.from_minari(broken)
    with pytest.raises(pp.PredictiveProjectionError, match="MinariDataset"):
        pp.Transitions.from_minari(np.zeros(3))
    assert issubclass(pp.PredictiveProjectionError, ValueError)


FIELDS = ("states", "actions", "rewards", "next_states", "terminal", "truncated")


def test_collected_transitions_go_out_to_minari_and_back():
    env = pp.NoisyMix(gym.make("CartPole-v1", max_episode_steps=40), noise_dims=2, noise_var=1.0, seed=3)
    data = pp.collect(env, episodes=12, seed=5)
    dataset = data.to_minari("test/out-v0", author="tests")
    assert dataset.total_episodes == 12 and dataset.total_steps == len(data)
    assert dataset.observation_space.shape == (6,) and dataset.action_space == spaces.Discrete(2)
    back = pp.Transitions.from_minari("test/out-v0")
    for field in FIELDS + ("true_states", "next_true_states"):
        np.testing.assert_array_equal(getattr(back, field), getattr(data, field), err_msg=field)

    # Frames keep their shape and their bytes.
    frames = pp.collect(Frames(), episodes=5, seed=1)
    out = frames.to_minari("test/frames-out-v0", observation_space=Frames.observation_space)
    assert next(iter(out.iterate_episodes())).observations.shape[1:] == (2, 6, 8)
    back = pp.Transitions.from_minari(out)
    np.testing.assert_array_equal(back.states, frames.states)
    assert back.states.dtype == np.uint8

    # Rows that are not whole episodes in order are refused, saying why.
    with pytest.raises(pp.PredictiveProjectionError, match="last row"):
        pp.Transitions(*[getattr(data, f)[:-1] for f in FIELDS]).to_minari("test/cut-v0")
    shuffled = np.r_[1, 0, 2 : len(data)]
    with pytest.raises(pp.PredictiveProjectionError, match="next state is not"):
        pp.Transitions(*[getattr(data, f)[shuffled] for f in FIELDS]).to_minari("test/shuffled-v0")
    with pytest.raises(pp.PredictiveProjectionError, match="observation_space"):
        data.to_minari("test/wide-v0", observation_space=spaces.Box(-1, 1, (5,)))


def test_the_ecosystem_pages_minari_examples_run(capsys):
    """docs/ecosystem.md, "Minari in" and "Minari out": the recipe prints the rows and the
    smallest canonical correlation it states, and the written dataset reads back."""
    from test_docs import blocks, run

    code = blocks("docs/ecosystem.md")
    ns = run(code[0] + code[1], "docs/ecosystem.md")
    rows, smallest = capsys.readouterr().out.split()
    assert int(rows) == len(ns["data"]) > 2000 and float(smallest) >= 0.9999
    assert ns["back"].truncated.sum() + ns["back"].terminal.sum() >= 20
