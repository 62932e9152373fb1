"""Fitted Q iteration (pp.fqi), its ForestPolicy, and pp.control from a Gymnasium task."""

import pickle

import gymnasium as gym
import numpy as np
import pytest

import predictive_projections as pp


def corridor(n=21):
    """States 0..1 on a line; action 1 moves right, 0 left; reaching 1 ends the episode
    (reward 0), every other step costs 1: the optimal policy goes right everywhere and
    Q*(s, right) = -(1 - 0.9^k) / 0.1 with k steps to go."""
    s = np.repeat(np.linspace(0, 1, n)[:-1], 2)
    a = np.tile([0, 1], n - 1)
    s2 = np.clip(np.round(s + np.where(a == 1, 1, -1) / (n - 1), 12), 0, 1)
    done = s2 >= 1.0
    return s[:, None], a, np.where(done, 0.0, -1.0), s2[:, None], done


def test_corridor_values_and_policy():
    z, a, r, z2, t = corridor()
    res = pp.fqi(z, a, r, z2, t, 0.9, min_leaf=1, trees=5, tolerance=1e-10)
    assert all(s.converged for s in res.stages)
    assert res.policy.act_batch(z[::2]).tolist() == [1] * 20
    q = res.policy.q_values(np.array([[0.95], [0.9]]))[:, 1]
    np.testing.assert_allclose(q, [0.0, -1.0], atol=1e-6)
    assert res.policy.q_values([0.95]).shape == (2,)


def test_same_seed_same_policy_and_round_trips():
    z, a, r, z2, t = corridor()
    one = pp.fqi(z, a, r, z2, t, 0.9, trees=4, seed=3).policy
    two = pp.fqi(z, a, r, z2, t, 0.9, trees=4, seed=3).policy
    assert one == two
    assert pickle.loads(pickle.dumps(one)) == one
    assert pp.ForestPolicy.from_json(one.to_json()) == one
    assert (one.n_actions, one.n_features, one.n_trees) == (2, 1, 4)


def test_bad_input_raises():
    z, a, r, z2, t = corridor()
    with pytest.raises(pp.PredictiveProjectionError, match="gamma"):
        pp.fqi(z, a, r, z2, t, 1.0)
    with pytest.raises(pp.PredictiveProjectionError, match="never occurs"):
        pp.fqi(z, np.zeros_like(a), r, z2, t, 0.9, n_actions=2)
    with pytest.raises(pp.PredictiveProjectionError, match="trees"):
        pp.fqi(z, a, r, z2, t, 0.9, trees=0)
    with pytest.raises(pp.PredictiveProjectionError, match="non-finite"):
        pp.fqi(z, a, np.where(t, np.nan, r), z2, t, 0.9)
    policy = pp.fqi(z, a, r, z2, t, 0.9, trees=2).policy
    with pytest.raises(pp.PredictiveProjectionError, match="takes 1"):
        policy.act([0.1, 0.2])
    with pytest.raises(pp.PredictiveProjectionError, match="not finite"):
        policy.act([np.nan])
    with pytest.raises(pp.PredictiveProjectionError, match="JSON"):
        pp.ForestPolicy.from_json('{"forests": []}')


def test_collect_holds_random_actions():
    env = gym.make("MountainCar-v0")
    data = pp.collect(env, 2, max_steps=40, seed=0, hold=10)
    runs = data.actions.reshape(-1, 10)
    assert (runs == runs[:, :1]).all()
    # The default (hold=1) draws the same actions as before the keyword existed.
    plain = pp.collect(env, 2, max_steps=40, seed=0)
    rng = np.random.default_rng(0)
    assert plain.actions.tolist() == [int(rng.integers(3)) for _ in range(80)]
    with pytest.raises(pp.PredictiveProjectionError, match="hold"):
        pp.collect(env, 1, hold=0)
    with pytest.raises(pp.PredictiveProjectionError, match="epsilon"):
        pp.collect(env, 1, epsilon=1.5)


def test_control_keeps_the_policy_whose_round_returned_most():
    env = gym.make("CartPole-v1")
    kw = dict(episodes=20, rounds=3, round_episodes=5, trees=5, options={"low": -0.2, "high": 0.2}, seed=0)
    last = pp.control(env, **kw)
    assert last.kept == 3 and "round_return" not in last.rounds[-1]
    returns = [r["round_return"] for r in last.rounds[:-1]]
    # Each round's return is its episodes' mean: the rewards it collected over its episodes.
    ends = np.flatnonzero(last.data.terminal | last.data.truncated)
    assert len(ends) == 20 + 3 * 5
    for i in range(3):
        lo, hi = last.rounds[i]["env_steps"], last.rounds[i + 1]["env_steps"]
        assert returns[i] == pytest.approx(last.data.rewards[lo:hi].sum() / 5)
    best = pp.control(env, keep="best", **kw)
    want = max(range(3), key=lambda i: (returns[i], i))
    assert best.kept == want and best.data.actions.tolist() == last.data.actions.tolist()
    # The kept policy is that solve's: the callback saw it.
    seen = []
    pp.control(env, callback=lambda i, res: seen.append(res.policy), **kw)
    obs = last.data.states[::50]
    assert [best.policy.act(o) for o in obs] == [seen[want].act(o) for o in obs]
    with pytest.raises(pp.PredictiveProjectionError, match="keep"):
        pp.control(env, keep="first", **kw)


def test_control_averages_the_values_of_the_last_solves():
    env = gym.make("CartPole-v1")
    kw = dict(episodes=20, rounds=3, round_episodes=5, trees=5, options={"low": -0.2, "high": 0.2}, seed=0)
    own = []
    last = pp.control(env, callback=lambda i, res: own.append(res.policy), **kw)
    avg = pp.control(env, average=2, **kw)
    # The rounds collect with their own solve's policy: the data do not change.
    assert avg.data.actions.tolist() == last.data.actions.tolist()
    joined = pp.ForestPolicy.join(own[-2:])
    assert avg.policy == joined and joined.n_trees == 10
    z = last.data.states[::25]
    np.testing.assert_allclose(joined.q_values(z), (own[-1].q_values(z) + own[-2].q_values(z)) / 2, atol=1e-12)
    assert pp.ForestPolicy.join([own[0]]) == own[0]
    for bad in (0, True, 1.5):
        with pytest.raises(pp.PredictiveProjectionError, match="average"):
            pp.control(env, average=bad, **kw)
    with pytest.raises(pp.PredictiveProjectionError, match="refit=False"):
        pp.control(env, average=2, state_map="pca", **kw)
    with pytest.raises(pp.PredictiveProjectionError, match="at least 1"):
        pp.ForestPolicy.join([])
    with pytest.raises(pp.PredictiveProjectionError, match="ForestPolicy"):
        pp.ForestPolicy.join([own[0], 3])
    other = pp.fqi(*corridor(), 0.9, trees=2).policy
    with pytest.raises(pp.PredictiveProjectionError, match="policy 1 takes 1 state values but the first takes 4"):
        pp.ForestPolicy.join([own[0], other])


def test_control_learns_cartpole_from_a_small_budget():
    env = gym.make("CartPole-v1")
    res = pp.control(env, episodes=60, rounds=2, round_episodes=10, trees=10,
                     options={"low": -0.2, "high": 0.2}, seed=0)
    assert res.env_steps == len(res.data) == res.rounds[-1]["env_steps"]
    assert [r["round"] for r in res.rounds] == [0, 1, 2]
    learned = pp.evaluate(env, res.policy, 5, seed=10_000).mean
    random = pp.evaluate(env, lambda o: 0, 5, seed=10_000).mean
    assert learned > 4 * random
    again = pp.control(env, episodes=60, rounds=2, round_episodes=10, trees=10,
                       options={"low": -0.2, "high": 0.2}, seed=0)
    assert again.policy == res.policy


def test_control_with_a_fitted_state_map():
    env = pp.NoisyMix(gym.make("CartPole-v1"), 2, 1.0, seed=0)
    res = pp.control(env, episodes=20, rounds=1, round_episodes=3, trees=3, max_sweeps=50,
                     state_map="fit", n_components=4, seed=0)
    m, policy = res.policy
    assert isinstance(m, pp.StateMap) and isinstance(policy, pp.ForestPolicy)
    assert policy.n_features == 4
    assert pp.evaluate(env, res.policy, 2, seed=5).lengths.min() >= 1
    with pytest.raises(pp.PredictiveProjectionError, match="n_components"):
        pp.control(env, state_map="fit")
    with pytest.raises(pp.PredictiveProjectionError, match="state_map"):
        pp.control(env, state_map="tica")
    pca = pp.control(env, episodes=5, rounds=0, trees=2, max_sweeps=5, state_map="pca", seed=0)
    assert pca.state_map.n_components == 6 and pca.policy[1].n_features == 6


def test_control_on_principal_axes():
    env = pp.NoisyMix(gym.make("CartPole-v1"), 2, 1.0, seed=0)
    kw = dict(episodes=20, rounds=1, round_episodes=3, trees=3, max_sweeps=50, seed=0)
    res = pp.control(env, state_map="fit", n_components=4, refit=False, axes="principal", **kw)
    m = res.policy[0]
    assert m.trace is None
    # The trees' inputs are uncorrelated: the principal axes of the mapped random batch.
    first = res.data.states[: res.rounds[0]["env_steps"]]
    c = np.corrcoef(m.transform(first), rowvar=False)
    np.testing.assert_allclose(c, np.eye(4), atol=1e-9)
    # The same information as the fitted coordinates: one is a linear map of the other.
    fitted = pp.control(env, state_map="fit", n_components=4, refit=False, **kw).policy[0]
    z, w = fitted.transform(first), m.transform(first)
    x = np.c_[z, np.ones(len(z))]
    np.testing.assert_allclose(x @ np.linalg.lstsq(x, w, rcond=None)[0], w, atol=1e-9)
    # With no map, the observation's own principal components.
    raw = pp.control(env, axes="principal", **kw).state_map
    assert raw.n_components == 6
    with pytest.raises(pp.PredictiveProjectionError, match="axes"):
        pp.control(env, axes="pca")


def test_discrete_actions():
    env = pp.DiscreteActions(gym.make("Pendulum-v1"), [-2.0, 2.0])
    assert env.action_space.n == 2
    data = pp.collect(env, 1, max_steps=5, seed=0)
    assert len(data) == 5
    with pytest.raises(pp.PredictiveProjectionError, match="Box"):
        pp.DiscreteActions(gym.make("CartPole-v1"), [0.0])
    with pytest.raises(pp.PredictiveProjectionError, match="values"):
        pp.DiscreteActions(gym.make("Pendulum-v1"), [])
