"""Stable-Baselines3 agents on a classic-control task seen through frames: on the true state,
on the frames themselves (SB3's CnnPolicy), and on the predictive projection of the frames.

The frames are docs/pixels.md's (``pixels.pixel_env``: Gymnasium's renderer, grey,
downsampled, the last two stacked; CartPole-v1 2 x 40 x 60, Pendulum-v1 2 x 40 x 40, sizes
NatureCNN takes). The agents:

* ``true``: SB3's MlpPolicy on the task's own observation;
* ``pixels``: SB3's CnnPolicy (NatureCNN) on the frames;
* ``pp``: a batch of random-action frames (``pp.collect``; Pendulum's random torques -2, 0,
  2), the fit with the library's defaults on their leading principal components (``PP``:
  CartPole-v1 ``pp.fit(S, S2, a, 8, whitening=30)``; Pendulum-v1 from spread starts, 4
  dimensions of 60 components, polished as control.py polishes), the map frozen, and MlpPolicy on
  the projected state with the map's velocity made even beside it (``EvenVelocity``;
  ``--no-pp-velocity`` gives ``pp.ProjectedObservation`` alone), the last ``--pp-stack``
  such states stacked (CartPole-v1 8, Pendulum-v1 2), on CartPole-v1 each with the previous
  action (``LastAction``). The batch counts in the environment steps: the agent gets
  ``--steps`` minus the batch.

The hyperparameters are rl-baselines3-zoo's for the task and algorithm (DQN and PPO on
CartPole-v1, SAC and PPO on Pendulum-v1), the same for the three agents.

    python crates/pp-py/examples/sb3_control.py --task CartPole-v1 --agent pp --algo dqn --steps 100000 --seed 0 --out results/sb3/cartpole-dqn-pp-0

Writes ``results.json`` under ``--out``: ``curve`` (``[env_steps, mean return]``, the mean
return of the training episodes finished in each window of ``EVERY`` agent steps),
``final_mean_return`` (20 evaluation episodes, deterministic actions, seeds of their own),
``env_steps`` (PP's batch counted), ``seconds`` and the settings. Needs ``stable-baselines3``
(``pip install "./crates/pp-py[rl]"``) and pygame; set ``SDL_VIDEODRIVER=dummy`` without a
display.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, Callable, Dict, List, Optional

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from gymnasium.wrappers import FlattenObservation, FrameStackObservation  # noqa: E402
from stable_baselines3 import DQN, PPO, SAC  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from control import fitted  # noqa: E402  (the same directory)
from pixels import TASKS, WHITENING, pixel_env  # noqa: E402
from sb3_state import canonical_correlations  # noqa: E402

import predictive_projections as pp  # noqa: E402

#: Agent steps between two points of the curve.
EVERY = 2500
EVAL_EPISODES = 20
#: Seeds of the evaluation episodes, apart from training's.
EVAL_SEED = 1_000_000


def linear(start: float) -> Callable[[float], float]:
    """The zoo's ``lin_<start>`` schedule."""
    return lambda progress: progress * start


#: rl-baselines3-zoo's hyperparameters (hyperparams/{dqn,ppo,sac}.yml), per task and algorithm;
#: ``n_envs`` is the number of environments the agent steps together.
ZOO: Dict[str, Dict[str, dict]] = {
    "CartPole-v1": {
        "dqn": dict(
            learning_rate=2.3e-3, batch_size=64, buffer_size=100_000, learning_starts=1000, gamma=0.99,
            target_update_interval=10, train_freq=256, gradient_steps=128, exploration_fraction=0.16,
            exploration_final_eps=0.04, policy_kwargs=dict(net_arch=[256, 256]), n_envs=1,
        ),
        "ppo": dict(
            n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20, ent_coef=0.0,
            learning_rate=linear(1e-3), clip_range=linear(0.2), n_envs=8,
        ),
    },
    "Pendulum-v1": {
        "sac": dict(learning_rate=1e-3, n_envs=1),
        "ppo": dict(
            n_steps=1024, gae_lambda=0.95, gamma=0.9, n_epochs=10, ent_coef=0.0, learning_rate=1e-3,
            clip_range=0.2, use_sde=True, sde_sample_freq=4, n_envs=4,
        ),
    },
}
ALGOS = {"dqn": DQN, "ppo": PPO, "sac": SAC}


def frames(task: str) -> gym.Env:
    """The task's frames with its own action space (Pendulum's continuous torque)."""
    return pixel_env(task, {**TASKS[task], "torques": None})


#: PP's batch, fit and agent's state per task (``--pp-episodes``, ``--pp-dims``,
#: ``--pp-whitening``, ``--pp-velocity``, ``--pp-stack`` and ``--pp-last-action`` override
#: them). CartPole-v1: 8 dimensions (4 lose a direction of the state, docs/ecosystem.md),
#: eight states stacked, each with the previous action.
#: Pendulum-v1 as control.py's frames: random episodes from spread starts (any angle,
#: velocities to +-8, where a swinging agent goes), 4 dimensions (two frames show the velocity
#: as the change of the angle's cosine and sine) of 60 whitening components, polished.
PP: Dict[str, dict] = {
    "CartPole-v1": dict(
        episodes=TASKS["CartPole-v1"]["episodes"], d=8, whitening=WHITENING, options=None, polish=False, velocity=True,
        stack=8, last_action=True,
    ),
    "Pendulum-v1": dict(
        episodes=50, d=4, whitening=60, options={"x_init": float(np.pi), "y_init": 8.0}, polish=True, velocity=True,
        stack=2, last_action=False,
    ),
}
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


def fit_map(task: str, seed: int, episodes: Optional[int], d: Optional[int], whitening: Optional[int]):
    """The random batch of frames and the fit on them (``PP``): (map, batch size, record, the
    batch's states)."""
    cfg, recipe = TASKS[task], PP[task]
    d, whitening = d or recipe["d"], whitening or recipe["whitening"]
    t = time.perf_counter()
    data = pp.collect(pixel_env(task, cfg), episodes=episodes or recipe["episodes"], seed=seed, options=recipe["options"])
    collected = time.perf_counter() - t
    if recipe["polish"]:
        m = fitted(d, seed, whitening)(data)
    else:
        m = pp.fit(data.states, data.next_states, data.actions, d, whitening=whitening, seed=seed)
    z = m.transform(data.states)
    x = data.true_states
    record = {
        "batch": len(data), "batch_seconds": collected, "fit_seconds": time.perf_counter() - t - collected,
        "canonical_correlations": canonical_correlations(z, x),
        "true_state_range": [x.min(axis=0).tolist(), x.max(axis=0).tolist()],
    }
    return m, len(data), record, data.states


def make_env(
    task: str, agent: str, state_map: Any, stack: int, batch_states: Any = None, last_action: bool = False
) -> Callable[[], gym.Env]:
    """The agent's environment; ``batch_states`` (PP's batch) adds ``EvenVelocity``,
    ``last_action`` ``LastAction``."""

    def build() -> gym.Env:
        if agent == "true":
            return gym.make(task)
        if agent == "pixels":
            return frames(task)
        env: gym.Env
        if batch_states is not None:
            env = EvenVelocity(frames(task), state_map, batch_states)
        else:
            env = pp.ProjectedObservation(frames(task), state_map)
        if last_action:
            env = LastAction(env)
        if stack > 1:
            env = FlattenObservation(FrameStackObservation(env, stack))
        return env

    return build


class Curve(BaseCallback):
    """``[env_steps, mean return of the training episodes finished in the window]`` every
    ``EVERY`` agent steps (the monitor's episode records); ``offset`` is PP's batch."""

    def __init__(self, offset: int) -> None:
        super().__init__()
        self.offset, self.points, self.window, self.next = offset, [], [], EVERY

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.window.append(float(info["episode"]["r"]))
        if self.num_timesteps >= self.next:
            if self.window:
                self.points.append([self.offset + self.num_timesteps, float(np.mean(self.window))])
                print(f"  {self.offset + self.num_timesteps} steps: {self.points[-1][1]:.1f}", flush=True)
            self.window, self.next = [], self.next + EVERY
        return True


def evaluate(model: Any, env: gym.Env, episodes: int, seed: int):
    """The returns of ``episodes`` deterministic episodes, and the observations and
    ``info["true_state"]`` (where given) of every step."""
    returns, seen, truth = [], [], []
    for e in range(episodes):
        obs, info = env.reset(seed=seed + e)
        total, done = 0.0, False
        while not done:
            seen.append(np.ravel(obs)), truth.append(info.get("true_state"))
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns, np.array(seen), None if truth[0] is None else np.array(truth)


def run(args) -> dict:
    if args.algo not in ZOO[args.task]:
        raise SystemExit(
            f"--algo {args.algo} does not fit {args.task}'s actions: choose one of {sorted(ZOO[args.task])}"
        )
    torch.set_num_threads(1)
    start = time.perf_counter()
    state_map, batch, fit_record, batch_states = None, 0, None, None
    velocity = PP[args.task]["velocity"] if args.pp_velocity is None else args.pp_velocity
    stack = args.pp_stack or PP[args.task]["stack"]
    last_action = args.agent == "pp" and (
        PP[args.task]["last_action"] if args.pp_last_action is None else args.pp_last_action
    )
    if last_action and not isinstance(gym.make(args.task).action_space, gym.spaces.Discrete):
        raise SystemExit(f"--pp-last-action needs discrete actions; {args.task}'s are continuous")
    if args.agent == "pp":
        state_map, batch, fit_record, states = fit_map(
            args.task, args.seed, args.pp_episodes, args.pp_dims, args.pp_whitening
        )
        batch_states = states if velocity else None
        print(f"  batch {batch} transitions, fit {fit_record['fit_seconds']:.1f} s, canonical correlations "
              f"{np.round(fit_record['canonical_correlations'], 3).tolist()}", flush=True)
    agent_steps = args.steps - batch
    if agent_steps <= 0:
        raise SystemExit(f"--steps {args.steps} leaves nothing after PP's batch of {batch} transitions")
    kw = dict(ZOO[args.task][args.algo])
    n_envs = kw.pop("n_envs")
    build = make_env(args.task, args.agent, state_map, stack, batch_states, last_action)
    venv = make_vec_env(build, n_envs=n_envs, seed=args.seed)
    policy = "CnnPolicy" if args.agent == "pixels" else "MlpPolicy"
    if args.algo == "dqn" and args.agent == "pixels":
        kw["buffer_size"] = min(kw["buffer_size"], agent_steps)  # frames: 9.6 KB a transition
    model = ALGOS[args.algo](policy, venv, seed=args.seed, verbose=0, device="cpu", **kw)
    curve = Curve(batch)
    model.learn(total_timesteps=agent_steps, callback=curve)
    trained = time.perf_counter() - start
    returns, seen, truth = evaluate(model, build(), EVAL_EPISODES, EVAL_SEED + args.seed)
    if fit_record is not None and truth is not None:
        # The map on the agent's own states: the newest projected state of each observation.
        d = state_map.n_components
        width = (2 * d if batch_states is not None else d) + (int(venv.action_space.n) if last_action else 0)
        newest = seen[:, -width : -width + d]
        fit_record["eval_canonical_correlations"] = canonical_correlations(newest, truth)
        fit_record["eval_true_state_range"] = [truth.min(axis=0).tolist(), truth.max(axis=0).tolist()]
    return {
        "task": args.task, "agent": args.agent, "algo": args.algo, "seed": args.seed,
        "steps": args.steps, "env_steps": batch + int(model.num_timesteps), "pp_batch": batch,
        "pp_stack": stack if args.agent == "pp" else None,
        "pp_velocity": velocity if args.agent == "pp" else None,
        "pp_last_action": last_action if args.agent == "pp" else None,
        "pp_dims": state_map.n_components if state_map is not None else None, "pp": fit_record,
        "curve": curve.points, "final_mean_return": float(np.mean(returns)), "final_returns": returns,
        "train_seconds": trained, "seconds": time.perf_counter() - start,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", choices=sorted(ZOO), default="CartPole-v1")
    p.add_argument("--agent", choices=["true", "pixels", "pp"], default="pp")
    p.add_argument("--algo", choices=sorted(ALGOS), default="dqn")
    p.add_argument("--steps", type=int, default=100_000, help="environment steps, PP's batch counted")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="directory for results.json")
    p.add_argument("--pp-stack", type=int, help="projected states stacked (pp; default PP's)")
    p.add_argument("--pp-episodes", type=int, help="episodes of the random batch (pp; default PP's)")
    p.add_argument("--pp-dims", type=int, help="dimension of the projection (pp; default PP's)")
    p.add_argument("--pp-whitening", type=int, help="principal components the fit keeps first (pp; default PP's)")
    p.add_argument("--pp-velocity", action=argparse.BooleanOptionalAction, default=None,
                   help="add the map's velocity made even, EvenVelocity (pp; default on)")
    p.add_argument("--pp-last-action", action=argparse.BooleanOptionalAction, default=None,
                   help="add the previous action, one-hot (pp, discrete actions; default PP's: on for CartPole-v1)")
    args = p.parse_args()
    print(f"{args.task} {args.agent} {args.algo} seed {args.seed}, {args.steps} steps", flush=True)
    result = run(args)
    print(f"final mean return {result['final_mean_return']:.1f} over {EVAL_EPISODES} episodes, "
          f"{result['env_steps']} env steps, {result['seconds']:.0f} s", flush=True)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "results.json"), "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
