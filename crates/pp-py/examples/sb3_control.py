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
  action (``LastAction``) and the agent's observations normalised (SB3's ``VecNormalize``,
  ``--pp-normalize``). The batch counts in the environment steps: the agent gets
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
from typing import Any, Callable, Dict, List

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from gymnasium.wrappers import FlattenObservation, FrameStackObservation  # noqa: E402
from stable_baselines3 import DQN, PPO, SAC  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

from control import fitted  # noqa: E402  (the same directory)
from frames_state import EvenVelocity, LastAction  # noqa: E402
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


#: PP's batch, fit and agent's state per task (``--pp-episodes``, ``--pp-episode-steps``
#: (``max_steps``; ``None``: the task's own limit), ``--pp-dims``, ``--pp-whitening``,
#: ``--pp-velocity``, ``--pp-stack``, ``--pp-last-action`` and ``--pp-normalize`` override
#: them). CartPole-v1: 8 dimensions (4 lose a direction of the state, docs/ecosystem.md),
#: eight states stacked, each with the previous action, normalised by their running
#: statistics (without, seed 5 of 0-8 never learned to balance).
#: Pendulum-v1 as control.py's frames: random episodes from spread starts (any angle,
#: velocities to +-8, where a swinging agent goes), 4 dimensions (two frames show the velocity
#: as the change of the angle's cosine and sine) of 60 whitening components, polished.
PP: Dict[str, dict] = {
    "CartPole-v1": dict(
        episodes=TASKS["CartPole-v1"]["episodes"], max_steps=None, d=8, whitening=WHITENING, options=None,
        polish=False, velocity=True, stack=8, last_action=True, normalize=True,
    ),
    "Pendulum-v1": dict(
        episodes=50, max_steps=None, d=4, whitening=60, options={"x_init": float(np.pi), "y_init": 8.0},
        polish=True, velocity=True, stack=2, last_action=False, normalize=False,
    ),
}


def pp_settings(args) -> Dict[str, Any]:
    """The pp agent's batch, fit and state: the task's ``PP``, with the ``--pp-*`` flags given
    (a number flag of 0 keeps the default, but ``--pp-episode-steps 0`` is the task's own
    limit). ``pp_defaults`` in results.json is whether this equals ``PP[task]``."""
    recipe = PP[args.task]
    s = dict(recipe)
    for key, flag in (("episodes", args.pp_episodes), ("d", args.pp_dims), ("whitening", args.pp_whitening),
                      ("stack", args.pp_stack)):
        s[key] = flag or recipe[key]
    if args.pp_episode_steps is not None:
        s["max_steps"] = args.pp_episode_steps or None
    for key, flag in (("velocity", args.pp_velocity), ("last_action", args.pp_last_action),
                      ("normalize", args.pp_normalize)):
        if flag is not None:
            s[key] = flag
    return s


def fit_map(task: str, seed: int, settings: Dict[str, Any]):
    """The random batch of frames and the fit on them (``settings``, from ``pp_settings``):
    (map, batch size, record, the batch's states)."""
    d, whitening = settings["d"], settings["whitening"]
    t = time.perf_counter()
    data = pp.collect(
        pixel_env(task, TASKS[task]), episodes=settings["episodes"], max_steps=settings["max_steps"], seed=seed,
        options=settings["options"],
    )
    collected = time.perf_counter() - t
    if settings["polish"]:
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


def evaluate(model: Any, env: gym.Env, episodes: int, seed: int, scale: Any = None):
    """The returns of ``episodes`` deterministic episodes, and the observations (before
    ``scale``, the agent's normalisation where it has one) and ``info["true_state"]`` (where
    given) of every step."""
    returns, seen, truth = [], [], []
    for e in range(episodes):
        obs, info = env.reset(seed=seed + e)
        total, done = 0.0, False
        while not done:
            seen.append(np.ravel(obs)), truth.append(info.get("true_state"))
            action, _ = model.predict(obs if scale is None else scale(obs), deterministic=True)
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
    settings = pp_settings(args)
    velocity, stack = settings["velocity"], settings["stack"]
    last_action = args.agent == "pp" and settings["last_action"]
    if last_action and not isinstance(gym.make(args.task).action_space, gym.spaces.Discrete):
        raise SystemExit(f"--pp-last-action needs discrete actions; {args.task}'s are continuous")
    if args.agent == "pp":
        state_map, batch, fit_record, states = fit_map(args.task, args.seed, settings)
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
    normalize = args.agent == "pp" and settings["normalize"]
    if normalize:
        # Running means and variances of the agent's own observations (rewards as they are).
        venv = VecNormalize(venv, norm_obs=True, norm_reward=False)
    policy = "CnnPolicy" if args.agent == "pixels" else "MlpPolicy"
    if args.algo == "dqn" and args.agent == "pixels":
        kw["buffer_size"] = min(kw["buffer_size"], agent_steps)  # frames: 9.6 KB a transition
    model = ALGOS[args.algo](policy, venv, seed=args.seed, verbose=0, device="cpu", **kw)
    curve = Curve(batch)
    model.learn(total_timesteps=agent_steps, callback=curve)
    trained = time.perf_counter() - start
    scale = None
    if normalize:
        venv.training = False  # the statistics training ended with, frozen
        scale = venv.normalize_obs
    returns, seen, truth = evaluate(model, build(), EVAL_EPISODES, EVAL_SEED + args.seed, scale)
    if fit_record is not None and truth is not None:
        # The map on the agent's own states: the newest projected state of each observation.
        width = seen.shape[1] // stack  # the stacked states are flattened, the newest last
        newest = seen[:, -width : -width + state_map.n_components]
        fit_record["eval_canonical_correlations"] = canonical_correlations(newest, truth)
        fit_record["eval_true_state_range"] = [truth.min(axis=0).tolist(), truth.max(axis=0).tolist()]
    return {
        "task": args.task, "agent": args.agent, "algo": args.algo, "seed": args.seed,
        "steps": args.steps, "env_steps": batch + int(model.num_timesteps), "pp_batch": batch,
        "pp_stack": stack if args.agent == "pp" else None,
        "pp_velocity": velocity if args.agent == "pp" else None,
        "pp_last_action": last_action if args.agent == "pp" else None,
        "pp_normalize": normalize if args.agent == "pp" else None,
        "pp_dims": state_map.n_components if state_map is not None else None,
        "pp_defaults": args.agent == "pp" and settings == PP[args.task], "pp": fit_record,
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
    p.add_argument("--pp-episode-steps", type=int,
                   help="steps of each episode of the random batch, 0 for the task's own limit (pp; default PP's)")
    p.add_argument("--pp-dims", type=int, help="dimension of the projection (pp; default PP's)")
    p.add_argument("--pp-whitening", type=int, help="principal components the fit keeps first (pp; default PP's)")
    p.add_argument("--pp-velocity", action=argparse.BooleanOptionalAction, default=None,
                   help="add the map's velocity made even, EvenVelocity (pp; default on)")
    p.add_argument("--pp-last-action", action=argparse.BooleanOptionalAction, default=None,
                   help="add the previous action, one-hot (pp, discrete actions; default PP's: on for CartPole-v1)")
    p.add_argument("--pp-normalize", action=argparse.BooleanOptionalAction, default=None,
                   help="normalise the agent's observations by their running statistics, SB3's VecNormalize "
                        "(pp; default PP's: on for CartPole-v1)")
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
