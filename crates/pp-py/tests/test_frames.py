"""Frames in place: uint8 and float32 states through the fit and the state map without a
float64 copy, memory-mapped logs, the whitening's solver setting, and ``collect`` keeping
uint8 observations."""

import numpy as np
import pytest

import predictive_projections as pp


def bar_frames(n: int, width: int, seed: int = 0) -> np.ndarray:
    """``n + 1`` frames (uint8) of a bright bar drifting over a textured background."""
    rng = np.random.default_rng(seed)
    t = np.arange(n + 1)[:, None]
    j = np.arange(width)[None, :]
    centre = width / 2 * (1 + 0.8 * np.sin(0.05 * t + rng.uniform(0, 0.1)))
    bar = 150 * np.exp(-(((j - centre) / 3.0) ** 2))
    texture = (t * 31 + j * 17) % 7
    return (40 + bar + texture).astype(np.uint8)


@pytest.fixture(scope="module")
def frames():
    px = bar_frames(240, 24)
    actions = np.arange(240) % 2
    return px, actions


def test_uint8_float32_and_float64_frames_fit_the_same_map(frames):
    px, a = frames
    kw = dict(whitening=6, max_evals=8)
    m8 = pp.fit(px[:-1], px[1:], a, 2, **kw)
    m32 = pp.fit(px[:-1].astype(np.float32), px[1:].astype(np.float32), a, 2, **kw)
    assert np.array_equal(m8.projection, m32.projection)
    # float64 runs the in-memory whitening: the same map up to the rounding of block sums.
    m64 = pp.fit(px[:-1].astype(np.float64), px[1:].astype(np.float64), a, 2, **kw)
    z8, z64 = m8.transform(px[:-1]), m64.transform(px[:-1].astype(np.float64))
    assert z8.dtype == np.float64 and z8.shape == (240, 2)
    assert np.max(np.abs(z8 - z64)) < 1e-6
    # The map reads uint8 rows too, with the numbers of float64 rows.
    assert np.max(np.abs(m8.transform(px[:-1]) - m8.transform(px[:-1].astype(np.float64)))) < 1e-9


def test_a_memory_mapped_log_is_fitted_in_place(frames, tmp_path):
    px, a = frames
    path = tmp_path / "frames.npy"
    np.save(path, px)
    log = np.load(path, mmap_mode="r")
    assert isinstance(log, np.memmap) and not log.flags.writeable
    m = pp.fit(log[:-1], log[1:], a, 2, whitening=6, max_evals=8)
    assert np.array_equal(m.projection, pp.fit(px[:-1], px[1:], a, 2, whitening=6, max_evals=8).projection)


def test_mixed_dtypes_are_widened_and_other_dtypes_become_float64(frames):
    px, a = frames
    m = pp.fit(px[:-1], px[1:].astype(np.float32), a, 2, whitening=6, max_evals=5)
    assert m.transform(px[:3]).shape == (3, 2)
    m16 = pp.fit(px[:-1].astype(np.uint16), px[1:].astype(np.uint16), a, 2, whitening=6, max_evals=5)
    assert m16.n_features == 24


def test_wide_frames_are_whitened_by_the_randomized_solver():
    px = bar_frames(300, 2100)
    a = np.zeros(300, dtype=np.int64)
    m = pp.fit(px[:-1], px[1:], a, 2, whitening=8, max_evals=5, rows="free")
    assert m.trace["params"]["whitening_solver"] == "auto"
    exact = pp.fit(px[:-1], px[1:], a, 2, whitening=8, max_evals=5, whitening_solver="exact", rows="free")
    # The leading directions agree: the two maps' states from [I 0] (before any
    # minimisation; the paper's fit, which starts there) are the same up to the randomized
    # solver's precision (about 1e-6 here: the texture leaves no clear gap after the 8th
    # variance).
    first = pp.fit(px[:-1], px[1:], a, 2, whitening=8, max_evals=1, rows="free")
    first_exact = pp.fit(px[:-1], px[1:], a, 2, whitening=8, max_evals=1, whitening_solver="exact", rows="free")
    assert np.max(np.abs(first.transform(px[:-1]) - first_exact.transform(px[:-1]))) < 1e-4
    assert exact.trace["params"]["whitening_solver"] == "exact"
    seeded = pp.fit(px[:-1], px[1:], a, 2, whitening=8, max_evals=1, whitening_solver={"randomized": {"seed": 3}})
    assert seeded.trace["params"]["whitening_solver"] == {
        "randomized": {"oversampling": pp._native.DEFAULT_OVERSAMPLING, "power_iterations": None, "seed": 3}
    }


@pytest.mark.parametrize(
    "solver,message",
    [
        ("fast", "whitening_solver: use"),
        ({"randomized": {"sed": 1}}, "whitening_solver: use"),
        ({"randomized": {"seed": -1}}, "whitening_solver['seed']"),
    ],
)
def test_bad_solver_settings_are_named(frames, solver, message):
    px, a = frames
    with pytest.raises(pp.PredictiveProjectionError, match=message.replace("[", r"\[")):
        pp.fit(px[:-1], px[1:], a, 2, whitening=6, whitening_solver=solver)


def test_the_randomized_solver_needs_a_count_of_components(frames):
    px, a = frames
    with pytest.raises(pp.PredictiveProjectionError, match="whitening_solver"):
        pp.fit(px[:-1], px[1:], a, 2, whitening_solver="randomized")


def test_frames_of_the_wrong_shape_say_how_to_flatten(frames):
    px, a = frames
    stacked = px[:-1].reshape(240, 2, 12)
    with pytest.raises(pp.PredictiveProjectionError, match="reshape"):
        pp.fit(stacked, stacked, a, 2)


def test_collect_keeps_uint8_observations():
    gym = pytest.importorskip("gymnasium")

    class Frames(gym.Env):
        """A bar moving left or right on a 1 x 16 uint8 'camera'."""

        observation_space = gym.spaces.Box(0, 255, shape=(2, 16), dtype=np.uint8)
        action_space = gym.spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.x, self.t = 8, 0
            return self._obs(), {"true_state": np.array([self.x], float)}

        def _obs(self):
            img = np.full((2, 16), 20, np.uint8)
            img[:, self.x] = 220
            return img

        def step(self, action):
            self.x = int(np.clip(self.x + (1 if action else -1), 0, 15))
            self.t += 1
            return self._obs(), 0.0, False, self.t >= 20, {"true_state": np.array([self.x], float)}

    data = pp.collect(Frames(), episodes=3, seed=0)
    assert data.states.dtype == np.uint8 and data.states.shape == (60, 32)
    assert data.next_states.dtype == np.uint8
    assert data.true_states.shape == (60, 1)
    # Each stored frame is a copy, not a view of a buffer the environment reuses.
    assert np.array_equal(data.next_states[0], data.states[1])
    m = pp.fit(data.states, data.next_states, data.actions, 1, whitening=4, max_evals=5)
    assert m.transform(data.states).shape == (60, 1)


def test_gymnasium_pixel_wrappers_through_the_pipeline(monkeypatch):
    """Gymnasium's own renderer and pixel wrappers, chained as a user would, through
    collect (uint8 kept), the fit (whitening to a count), LSPI and evaluate on the pixel env."""
    gym = pytest.importorskip("gymnasium")
    pytest.importorskip("pygame")
    pytest.importorskip("cv2")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from gymnasium.wrappers import AddRenderObservation, FrameStackObservation, GrayscaleObservation, ResizeObservation

    env = gym.make("CartPole-v1", render_mode="rgb_array")
    env = FrameStackObservation(ResizeObservation(GrayscaleObservation(AddRenderObservation(env, render_only=True)), (20, 30)), 2)
    data = pp.collect(env, episodes=12, seed=0)
    assert data.states.dtype == np.uint8 and data.states.shape[1] == 2 * 20 * 30
    m = pp.fit(data.states, data.next_states, data.actions, 2, whitening=10, max_evals=10)
    z, z2 = m.transform(data.states), m.transform(data.next_states)
    assert z.shape == (len(data), 2) and np.all(np.isfinite(z))
    centres = pp.random_cover(z, 0.3, seed=0)
    basis = pp.RbfBasis(centres, sigma=0.3, n_actions=2)
    res = pp.lspi(z, data.actions, data.rewards, z2, data.terminal, basis, 0.95, ridge=1e-6)
    ev = pp.evaluate(env, (m, res), episodes=2, seed=100)
    assert len(ev.returns) == 2 and np.all(ev.lengths >= 1)
    env.close()


def test_grayscale_gives_gymnasiums_pixels_on_every_colour():
    """``pp.Grayscale`` against Gymnasium's ``GrayscaleObservation`` itself on all 2^24 RGB
    colours (one 4096 x 4096 frame, compared in bands), and on frames that are not
    C-ordered (Fortran-ordered, strided, transposed)."""
    gym = pytest.importorskip("gymnasium")
    from gymnasium.wrappers import GrayscaleObservation

    class Rgb(gym.Env):
        observation_space = gym.spaces.Box(0, 255, (256, 4096, 3), np.uint8)
        action_space = gym.spaces.Discrete(1)

    theirs, ours = GrayscaleObservation(Rgb()), pp.Grayscale(Rgb())
    assert ours.observation_space == theirs.observation_space
    c = np.arange(1 << 24, dtype=np.uint32).reshape(4096, 4096)
    rgb = np.stack([(c >> 16) & 255, (c >> 8) & 255, c & 255], axis=-1).astype(np.uint8)
    for band in np.split(rgb, 16):
        assert np.array_equal(ours.observation(band), theirs.observation(band))
    tile = rgb[:40, :60]
    for frame in (np.asfortranarray(tile), tile[::2, ::3], tile.transpose(1, 0, 2)):
        assert np.array_equal(ours.observation(frame), theirs.observation(frame))


def test_grayscale_rejects_what_is_not_an_rgb_frame():
    gym = pytest.importorskip("gymnasium")
    with pytest.raises(pp.PredictiveProjectionError, match="AddRenderObservation"):
        pp.Grayscale(gym.make("CartPole-v1"))
    from predictive_projections._native import grayscale

    with pytest.raises(pp.PredictiveProjectionError, match=r"\(height, width, 3\)"):
        grayscale(np.zeros((4, 5, 4), np.uint8))
