"""The Gymnasium side: the paper's environments as Gymnasium environments (checked with
Gymnasium's own checker, compared step by step with the Rust environments) and any Gymnasium
environment through the pipeline (collect, NoisyMix, ProjectedObservation, evaluate)."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import predictive_projections as pp  # noqa: E402
import predictive_projections.envs  # noqa: E402,F401
from predictive_projections import _native  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

from conftest import canonical_correlations  # noqa: E402

ENVS = [
    ("pp/Pendulum-v0", {}),
    ("pp/NoisyPendulum-v0", {}),
    ("pp/NoisyPendulum-v0", {"noise_dims": 2, "noise_var": 0.5, "mix_seed": 7}),
    ("pp/Create-v0", {}),
    ("pp/Create-v0", {"observation": "processed"}),
    ("pp/Create-v0", {"observation": "rgb"}),
    ("pp/Create-v0", {"render_mode": "rgb_array"}),
]


@pytest.mark.parametrize("name,kw", ENVS)
def test_check_env_passes_without_warnings(name, kw):
    env = gym.make(name, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_spaces_dtypes_and_limits():
    cases = {
        "pp/Pendulum-v0": ((2,), np.float64, 3000),
        "pp/NoisyPendulum-v0": ((8,), np.float64, 3000),
        "pp/Create-v0": ((120, 160), np.uint8, 50),
    }
    for name, (shape, dtype, limit) in cases.items():
        env = gym.make(name)
        assert env.observation_space.shape == shape and env.observation_space.dtype == dtype
        assert env.action_space == gym.spaces.Discrete(3)
        assert env.spec.max_episode_steps == limit
        obs, info = env.reset(seed=0)
        assert obs.dtype == dtype and obs in env.observation_space
        assert info["true_state"].shape == ((3,) if "Create" in name else (2,))
        for _ in range(20):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert obs in env.observation_space and isinstance(reward, float)
            if terminated or truncated:
                break
    env = gym.make("pp/Create-v0", observation="processed")
    assert env.observation_space == gym.spaces.Box(0.0, 1.0, (1200,), np.float32)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and 0.0 <= obs.min() and obs.max() <= 1.0
    env = gym.make("pp/Create-v0")
    assert env.observation_space == gym.spaces.Box(0, 255, (120, 160), np.uint8)
    env = gym.make("pp/Create-v0", observation="rgb")
    assert env.observation_space == gym.spaces.Box(0, 255, (120, 160, 3), np.uint8)


def rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out, rewards, terminal, states = [obs], [], [], [info["true_state"]]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append(obs), rewards.append(reward), terminal.append(terminated), states.append(info["true_state"])
        if terminated or truncated:
            break
    return np.array(out), rewards, terminal, np.array(states)


@pytest.mark.parametrize(
    "name,kind,kw",
    [
        ("pp/Pendulum-v0", "pendulum", {}),
        ("pp/NoisyPendulum-v0", "noisy_pendulum", {}),
        ("pp/NoisyPendulum-v0", "noisy_pendulum", {"noise_dims": 3, "noise_var": 2.0, "mix_seed": 5}),
        ("pp/Create-v0", "create", {"observation": "processed"}),
    ],
)
def test_same_seed_same_episode_as_rust(name, kind, kw):
    actions = list(np.random.default_rng(1).integers(0, 3, 60))
    native_kw = {k: v for k, v in kw.items() if k != "observation"}
    want_obs, want_r, want_t = _native.rust_rollout(kind, 42, actions, **native_kw)
    env = gym.make(name, **kw)
    obs, rewards, terminal, states = rollout(env, 42, actions)
    assert rewards == want_r and terminal == want_t
    if kind == "create":
        np.testing.assert_array_equal(obs, want_obs.astype(np.float32))
    else:
        np.testing.assert_array_equal(obs, want_obs)
    if kind == "noisy_pendulum":
        # The observation is the mix of the true state and the noise.
        k = native_kw.get("noise_dims", 6)
        x = env.unwrapped.mixing
        resid = obs - states @ x[:, :2].T
        assert np.linalg.matrix_rank(resid, tol=1e-8) <= k
    if kind == "pendulum":
        np.testing.assert_array_equal(obs, states)
    # Reproducible, and another seed differs.
    again = rollout(env, 42, actions)
    np.testing.assert_array_equal(again[0], obs)
    other = rollout(env, 43, actions)
    assert not np.array_equal(other[0][: len(obs)][1:3], obs[1:3])


def test_pendulum_falls_with_reward_minus_one_and_keeps_its_state():
    env = gym.make("pp/Pendulum-v0")
    env.reset(seed=0)
    for t in range(200):
        obs, reward, terminated, truncated, info = env.step(0)
        if terminated:
            break
        assert reward == 0.0
    assert terminated and reward == -1.0 and abs(obs[0]) > np.pi / 2
    np.testing.assert_array_equal(info["true_state"], obs)


def test_noisy_pendulum_true_state_is_the_pendulums_to_the_terminal_step():
    # The noisy pendulum passes its seed to the pendulum inside, so under the same seed and
    # actions its true states are the plain pendulum's observations, the fallen one included.
    plain, noisy = gym.make("pp/Pendulum-v0"), gym.make("pp/NoisyPendulum-v0")
    p_obs, _ = plain.reset(seed=4)
    _, info = noisy.reset(seed=4)
    np.testing.assert_array_equal(info["true_state"], p_obs)
    for t in range(200):
        p_obs, p_r, p_term, _, _ = plain.step(2)
        obs, r, term, _, info = noisy.step(2)
        np.testing.assert_array_equal(info["true_state"], p_obs)
        assert (r, term) == (p_r, p_term)
        if term:
            break
    assert term and abs(info["true_state"][0]) > np.pi / 2
    # The terminal observation is the mix of that state and the noise.
    x = noisy.unwrapped.mixing
    noise = np.linalg.lstsq(x[:, 2:], obs - x[:, :2] @ info["true_state"], rcond=None)
    np.testing.assert_allclose(x[:, 2:] @ noise[0], obs - x[:, :2] @ info["true_state"], atol=1e-9)
    # The native environment answers the same after termination.
    np.testing.assert_array_equal(noisy.unwrapped._env.true_state(), info["true_state"])


def test_the_papers_noise_setting_comes_from_the_rust_library():
    from predictive_projections import envs

    assert (envs.PAPER_NOISE_DIMS, envs.PAPER_NOISE_VAR) == (_native.PAPER_NOISE_DIMS, _native.PAPER_NOISE_VAR)
    assert (_native.PAPER_NOISE_DIMS, _native.PAPER_NOISE_VAR) == (6, 10.0)
    env = gym.make("pp/NoisyPendulum-v0")
    assert env.observation_space.shape == (2 + envs.PAPER_NOISE_DIMS,)
    assert _native.NativeEnv("noisy_pendulum").n_features == 2 + _native.PAPER_NOISE_DIMS
    assert pp.NoisyMix(gym.make("CartPole-v1")).observation_space.shape == (4 + envs.PAPER_NOISE_DIMS,)


def test_create_image_rgb_and_render_agree():
    env = gym.make("pp/Create-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    # The image observation is the frame's BT.601 luma, in integers.
    r, g, b = (frame[..., c].astype(np.int64) for c in range(3))
    luma = (77 * r + 150 * g + 29 * b + 128) >> 8
    assert obs.shape == (120, 160) and obs.dtype == np.uint8
    np.testing.assert_array_equal(obs, luma)
    rgb = gym.make("pp/Create-v0", observation="rgb")
    np.testing.assert_array_equal(rgb.reset(seed=3)[0], frame)
    obs, reward, terminated, _, info = env.step(2)
    assert reward in (0.0, 1.0) and (reward == 1.0) != terminated
    plain = gym.make("pp/Create-v0")
    plain.reset(seed=3)
    assert plain.render() is None
    with pytest.raises(ValueError, match="observation"):
        gym.make("pp/Create-v0", observation="pixels")
    with pytest.raises(pp.PredictiveProjectionError, match="noise variance"):
        gym.make("pp/NoisyPendulum-v0", noise_var=-1.0)


def test_deepcopy_continues_the_same_episode():
    import copy

    env = gym.make("pp/NoisyPendulum-v0")
    env.reset(seed=2)
    env.step(0)
    twin = copy.deepcopy(env)
    for a in [2, 1, 0, 2]:
        o1, r1, t1, _, i1 = env.step(a)
        o2, r2, t2, _, i2 = twin.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(i1["true_state"], i2["true_state"])
        assert (r1, t1) == (r2, t2)


def test_unseeded_first_reset_draws_entropy_and_later_resets_continue():
    a = gym.make("pp/NoisyPendulum-v0")
    b = gym.make("pp/NoisyPendulum-v0")
    oa, _ = a.reset()
    ob, _ = b.reset()
    assert not np.array_equal(oa, ob)
    first, _ = a.reset(seed=5)
    second, _ = a.reset()
    assert not np.array_equal(first, second)


def test_collect_pendulum_shapes_flags_and_determinism():
    env = gym.make("pp/NoisyPendulum-v0")
    data = pp.collect(env, episodes=20, max_steps=100, seed=3)
    n = len(data)
    assert data.states.shape == (n, 8) and data.next_states.shape == (n, 8)
    assert data.actions.dtype == np.int64 and set(np.unique(data.actions)) <= {0, 1, 2}
    assert data.true_states.shape == (n, 2) and data.next_true_states.shape == (n, 2)
    ends = data.terminal | data.truncated
    assert ends.sum() == 20 and ends[-1]
    assert not (data.terminal & data.truncated).any()
    np.testing.assert_array_equal(data.rewards, np.where(data.terminal, -1.0, 0.0))
    # Within an episode, each next state is the following state.
    inside = ~ends[:-1]
    np.testing.assert_array_equal(data.next_states[:-1][inside], data.states[1:][inside])
    again = pp.collect(gym.make("pp/NoisyPendulum-v0"), episodes=20, max_steps=100, seed=3)
    for field in ("states", "actions", "rewards", "next_states", "terminal", "truncated", "true_states"):
        np.testing.assert_array_equal(getattr(data, field), getattr(again, field))
    with pytest.raises(pp.PredictiveProjectionError, match="episodes"):
        pp.collect(env, episodes=0)


def test_collect_rejects_continuous_actions():
    with pytest.raises(pp.PredictiveProjectionError, match="Discrete"):
        pp.collect(gym.make("Pendulum-v1"), episodes=1)


def test_noisy_mix_hides_cartpole_and_keeps_the_true_state():
    env = pp.NoisyMix(gym.make("CartPole-v1"), noise_dims=3, noise_var=4.0, seed=1)
    assert env.observation_space.shape == (7,) and env.mixing.shape == (7, 7)
    data = pp.collect(env, episodes=10, seed=0)
    x = data.true_states
    assert x.shape == (len(data), 4)
    # obs = X [o; z]: solving for [o; z] recovers the true state exactly.
    full = np.linalg.solve(env.mixing, data.states.T).T
    np.testing.assert_allclose(full[:, :4], x, atol=1e-8)
    assert abs(np.var(full[:, 4:]) - 4.0) < 0.8
    again = pp.collect(pp.NoisyMix(gym.make("CartPole-v1"), noise_dims=3, noise_var=4.0, seed=1), episodes=10, seed=0)
    np.testing.assert_array_equal(again.states, data.states)
    with pytest.raises(pp.PredictiveProjectionError, match="Box"):
        pp.NoisyMix(gym.make("FrozenLake-v1"))


def test_projected_observation_and_evaluate_a_learned_pendulum_policy(pendulum):
    env = gym.make("pp/NoisyPendulum-v0")
    data = pp.collect(env, episodes=150, max_steps=100, seed=0)
    m = pp.baseline("pca", data.states, data.next_states, data.actions, n_components=2)
    assert canonical_correlations(m.transform(data.states), data.true_states).min() < 0.9  # PCA sees noise
    proj = pp.ProjectedObservation(gym.make("pp/NoisyPendulum-v0"), m)
    assert proj.observation_space == gym.spaces.Box(0.0, 1.0, (2,), np.float64)
    obs, info = proj.reset(seed=0)
    assert obs.shape == (2,) and obs in proj.observation_space and info["true_state"].shape == (2,)

    # A hand-made state-feedback policy on the true pendulum balances it.
    ev = pp.evaluate(gym.make("pp/Pendulum-v0"), lambda o: 2 if o[0] + 0.2 * o[1] > 0 else 0, episodes=3, max_steps=300)
    assert ev.mean == 0.0 and ev.lengths.tolist() == [300] * 3
    # Every policy form is accepted and gives one return per episode.
    basis = pp.RbfBasis(pp.random_cover(m.transform(data.states), 0.3), sigma=0.3, n_actions=3)
    res = pp.lspi(
        m.transform(data.states), data.actions, data.rewards, m.transform(data.next_states), data.terminal,
        basis, 0.95, ridge=1e-6,
    )
    for policy, target in [((m, res), env), ((m, res.policy), env), (res, proj), (res.policy, proj)]:
        ev = pp.evaluate(target, policy, episodes=4, seed=1, max_steps=50)
        assert ev.returns.shape == (4,) and ev.ci[0] <= ev.mean <= ev.ci[1]
    a = pp.evaluate(env, (m, res), episodes=4, seed=1, max_steps=50)
    b = pp.evaluate(env, (m, res), episodes=4, seed=1, max_steps=50)
    np.testing.assert_array_equal(a.returns, b.returns)
    with pytest.raises(pp.PredictiveProjectionError, match="action"):
        pp.evaluate(env, lambda o: 7, episodes=1)
    with pytest.raises(pp.PredictiveProjectionError, match="takes 8 values"):
        pp.ProjectedObservation(gym.make("CartPole-v1"), m)


def test_package_imports_without_gymnasium():
    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "import predictive_projections as pp\n"
        "try:\n    pp.collect\nexcept ImportError as e:\n    print('ok', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("ok") and "pip install gymnasium" in out.stdout
