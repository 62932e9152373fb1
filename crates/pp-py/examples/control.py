"""Control of Gymnasium's classic tasks with ``pp.control``: fitted Q iteration with extremely
randomized trees (``pp.fqi``) on rounds of the policy's own data, from the task's own
observation (``true``), from it hidden behind ``pp.NoisyMix`` with the default ``pp.fit`` as
the state map (``noisy``), or from two stacked grey frames (``frames``, docs/pixels.md's
pipeline; the map fitted with 60 whitening components, or on CartPole-v1 its 30 principal
components with the previous action).

    python crates/pp-py/examples/control.py --task CartPole-v1 --observation true --seed 1 --out results/control
    python crates/pp-py/examples/control.py --quick --out results/control-quick   # the CI smoke run
    python crates/pp-py/examples/control.py --task Acrobot-v1 --learner lspi --seed 1   # the paper's LSPI
    python crates/pp-py/examples/control.py --task Acrobot-v1 --rounds 14 --seed 1      # more rounds (docs/control.md)

Writes ``DIR/results.json``: the task, observation, seed and learner settings; ``mean_return``
of the greedy policy over 20 episodes on reset seeds the training never used and
``random_return``, the uniformly random policy's on the same episodes; ``env_steps`` (every
step of every round of collection, evaluation not); ``seconds`` (collection and learning,
with ``stages``: collect, map, fqi); ``curve``: the greedy return after each round against the
steps so far (evaluation seconds not counted); ``kept``: the solve whose policy
``mean_return`` measures (``keep="best"``: the one whose own round returned most; its point
of ``curve`` is ``mean_return``). Pendulum-v1's torque is discrete: -2, 0, +2.
Needs ``gymnasium`` (and pygame and OpenCV for ``frames``; SDL_VIDEODRIVER=dummy).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, Dict

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import predictive_projections as pp  # noqa: E402

#: Per task: the state's dimension ``d``, the torques of a continuous action, the settings of
#: ``pp.control`` (tuned on seed 0 only), and what changes from frames (``frames``: the map's
#: dimension ``d``, ``pca`` for principal components instead of the fit, ``previous_action``
#: to show the last action in the observation, and settings of ``pp.control``).
TASKS: Dict[str, Dict[str, Any]] = {
    "CartPole-v1": {
        "d": 4, "torques": None,
        "control": {"gamma": 0.99, "episodes": 200, "rounds": 12, "round_episodes": 20, "epsilon": 0.1,
                    "min_leaf": 2, "max_env_steps": 50_000, "options": {"low": -0.2, "high": 0.2},
                    # The trees cut along the random batch's principal directions (found on seed 1:
                    # 500 from the first batch, against 383 after 33k steps on the raw state).
                    "state_map": "pca", "refit": False},
        # The fit loses the pole's angle on these frames (docs/pixels.md); the principal
        # components keep it, and the previous action gives the velocities the push the
        # frames do not show. 24 rounds: the data grow slowly while the episodes are short. The
        # policy kept is the one whose own round returned most (seed 1: the last solve's 181.9
        # is one draw of a curve that wanders between 155 and 203; the kept solve's 194.8).
        "frames": {"d": 30, "pca": True, "previous_action": True, "control": {"rounds": 24, "keep": "best"}},
    },
    "Acrobot-v1": {
        "d": 6, "torques": None,
        # Random actions held 4 steps: the random batch then reaches the goal (seeds 1-20: 18-28
        # of its 40 episodes; one at a time, none on seeds 7 and 19, where the trees saw no goal
        # and never left -500). The policy acts on the values of the last two solves averaged
        # (chosen from 1-4 on seeds 1-5: a single solve's return wanders between -92 and -124).
        "control": {"gamma": 0.99, "episodes": 40, "rounds": 6, "round_episodes": 50, "epsilon": 0.1, "hold": 4,
                    "min_leaf": 2, "trees": 50, "options": {"low": -1.0, "high": 1.0}, "average": 2},
    },
    "MountainCar-v0": {
        "d": 2, "torques": None,
        "control": {"gamma": 0.99, "episodes": 100, "rounds": 4, "round_episodes": 20, "epsilon": 0.1, "hold": 10,
                    "min_leaf": 2,
                    "options": {"low": -1.2, "high": 0.5}, "round_options": {"low": -1.2, "high": 0.5}},
    },
    "Pendulum-v1": {
        "d": 3, "torques": [-2.0, 0.0, 2.0],
        "control": {"gamma": 0.98, "episodes": 50, "rounds": 4, "round_episodes": 20, "epsilon": 0.1,
                    "min_leaf": 2, "options": {"x_init": float(np.pi), "y_init": 8.0}},
        # From frames, 4 dimensions: two frames show the angle's velocity as the change of its
        # cosine and sine, which a linear map keeps in two coordinates, not one.
        "frames": {"d": 4},
    },
}
#: The quick form: a tenth of the data, small forests.
QUICK = {"episodes": 10, "rounds": 1, "round_episodes": 3, "trees": 5, "max_sweeps": 200}
EVAL_EPISODES = 20
NOISE_DIMS, NOISE_VAR, FRAME_SHAPE, WHITENING = 6, 10.0, (40, 60), 60
#: The previous action's pixels (``PreviousAction``), and the polish after the default fit (``fitted``).
PREVIOUS_ACTION_PIXELS = 20
POLISH_TOL, POLISH_EVALS = 1e-6, 100


def make_env(task: str, observation: str, seed: int) -> gym.Env:
    cfg = TASKS[task]
    if observation == "frames":
        from gymnasium.wrappers import AddRenderObservation, FrameStackObservation, ResizeObservation

        env = gym.make(task, render_mode="rgb_array")
    else:
        env = gym.make(task)
    if cfg["torques"]:
        env = pp.DiscreteActions(env, cfg["torques"])
    if observation == "noisy":
        env = pp.NoisyMix(env, NOISE_DIMS, NOISE_VAR, seed=seed)
    elif observation == "frames":
        env = AddRenderObservation(env, render_only=True)
        env = FrameStackObservation(ResizeObservation(pp.Grayscale(env), FRAME_SHAPE), 2)
        if cfg.get("frames", {}).get("previous_action"):
            env = PreviousAction(env)
    return env


class PreviousAction(gym.ObservationWrapper):
    """The frames, flattened, and the previous action after them: ``PREVIOUS_ACTION_PIXELS``
    values of brightness ``255 a / (n - 1)`` (128 before the first step), as many as make it
    one of the principal components' leading directions."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.n = int(env.action_space.n)
        width = int(np.prod(env.observation_space.shape)) + PREVIOUS_ACTION_PIXELS
        self.observation_space = gym.spaces.Box(0, 255, (width,), np.uint8)
        self.previous: Any = None

    def reset(self, **kwargs: Any) -> Any:
        self.previous = None
        return super().reset(**kwargs)

    def step(self, action: Any) -> Any:
        self.previous = int(action)
        return super().step(action)

    def observation(self, obs: Any) -> np.ndarray:
        shown = 128 if self.previous is None else round(255 * self.previous / max(self.n - 1, 1))
        return np.concatenate([np.asarray(obs, np.uint8).ravel(), np.full(PREVIOUS_ACTION_PIXELS, shown, np.uint8)])


def fitted(d: int, seed: int, whitening: Any = None):
    """The state map of ``noisy`` and ``frames``: the default fit, then the same objective
    minimised on to a tight tolerance from its answer (no warm start, no search). The trees
    act on the velocity's sign and size, and the default's stop leaves a little of the noise
    in it (MountainCar-v0 behind NoisyMix, seed 5: the smallest canonical correlation with
    the true state 1 - 8e-4, return -152 from the random batch; polished 1 - 2e-5, -103)."""
    def make(data: Any) -> pp.StateMap:
        s, s2, a = data.states, data.next_states, data.actions
        m = pp.fit(s, s2, a, d, whitening=whitening, seed=seed)
        return pp.fit(s, s2, a, d, whitening=whitening, seed=seed, init=m.projection, warm_start=False,
                      search=False, direction_tol=POLISH_TOL, max_evals=POLISH_EVALS)
    return make


def random_policy(n: int, seed: int):
    rng = np.random.default_rng([seed, 99])
    return lambda obs: int(rng.integers(n))


def lspi_policy(env: gym.Env, task: str, seed: int, settings: Dict[str, Any]):
    """The paper's learner as docs/gymnasium.md runs it: one batch of random episodes, the
    observation scaled to the unit box, a random RBF cover (radius = width 0.3), LSPI."""
    data = pp.collect(env, settings["episodes"], seed=seed, options=settings["options"])
    lo, hi = data.states.min(axis=0), data.states.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    box = lambda x: (np.asarray(x, np.float64) - lo) / span  # noqa: E731
    z, z2 = box(data.states), box(data.next_states)
    basis = pp.RbfBasis(pp.random_cover(z, 0.3, seed=seed), sigma=0.3, n_actions=int(env.action_space.n))
    res = pp.lspi(z, data.actions, data.rewards, z2, data.terminal, basis, settings["gamma"], ridge=1e-6)
    policy = res.policy
    return (lambda obs: policy.act(box(obs))), len(data)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=list(TASKS), default="CartPole-v1")
    p.add_argument("--observation", choices=["true", "noisy", "frames"], default="true")
    p.add_argument("--learner", choices=["fqi", "lspi"], default="fqi", help="fqi: pp.control; lspi: the paper's LSPI")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", default="results/control")
    p.add_argument("--quick", action="store_true", help="the smoke run: seconds, not minutes")
    p.add_argument("--no-curve", action="store_true", help="skip the per-round evaluation")
    p.add_argument("--rounds", type=int, help="rounds of collection and solving (default the task's)")
    args = p.parse_args()
    cfg = TASKS[args.task]
    settings: Dict[str, Any] = {**cfg["control"], **(QUICK if args.quick else {})}
    label: Dict[str, Any] = {}  # what results.json says of a map that is a function
    if args.observation == "noisy":
        # One fit on the random batch from spread starts: refitting each round moved the
        # learned coordinates under the trees (Pendulum-v1, seed 0: -1497 to -186 round to round).
        # The trees cut along the fitted state's principal axes, not along its coordinates (any
        # linear mix of the true state's).
        settings.update(state_map=fitted(cfg["d"], args.seed), refit=False, axes="principal")
        label = {"state_map": f"pp.fit, polished (direction_tol={POLISH_TOL}, max_evals={POLISH_EVALS})",
                 "n_components": cfg["d"]}
    elif args.observation == "frames":
        fr = cfg.get("frames", {})
        d = fr.get("d", cfg["d"])
        if not args.quick:
            settings.update(fr.get("control", {}))
        if fr.get("pca"):
            settings.update(state_map="pca", n_components=d, refit=False)
        else:
            settings.update(state_map=fitted(d, args.seed, WHITENING), refit=False, axes="principal")
            label = {"state_map": f"pp.fit(whitening={WHITENING}), polished (direction_tol={POLISH_TOL}, "
                     f"max_evals={POLISH_EVALS})", "n_components": d}
        label.update(frame_shape=FRAME_SHAPE, previous_action=bool(fr.get("previous_action")))
    if args.rounds is not None:
        settings["rounds"] = args.rounds
    recorded = {**settings, **label}
    env = make_env(args.task, args.observation, args.seed)
    eval_seed = 2**40 + 1000 * args.seed  # training resets use seeds below seed * 100_000 + 100_000
    curve = []
    eval_seconds = 0.0

    def evaluate(policy: Any) -> float:
        return float(pp.evaluate(env, policy, EVAL_EPISODES, seed=eval_seed).mean)

    def on_round(r: int, res: Any) -> None:
        nonlocal eval_seconds
        if args.no_curve or args.quick:
            return
        t = time.perf_counter()
        curve.append([res.env_steps, evaluate(res.policy)])
        eval_seconds += time.perf_counter() - t
        print(f"  round {r}: {res.env_steps} steps, return {curve[-1][1]:.1f}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    if args.learner == "lspi":
        policy, env_steps = lspi_policy(env, args.task, args.seed, settings)
        rounds, stages, kept = [], [], None
    else:
        res = pp.control(env, seed=args.seed, callback=on_round, **settings)
        policy, env_steps, rounds, kept = res.policy, res.env_steps, res.rounds, res.kept
        stages = [s._asdict() for s in res.stages]
    seconds = time.perf_counter() - t0 - eval_seconds
    mean_return = evaluate(policy)
    random_return = float(pp.evaluate(env, random_policy(int(env.action_space.n), args.seed), EVAL_EPISODES, seed=eval_seed).mean)
    out = {
        "task": args.task, "observation": args.observation, "seed": args.seed, "learner": args.learner,
        "settings": recorded, "quick": args.quick, "torques": cfg["torques"],
        "mean_return": mean_return, "random_return": random_return, "eval_episodes": EVAL_EPISODES,
        "eval_seed": eval_seed, "env_steps": int(env_steps), "seconds": round(seconds, 2),
        "rounds": rounds, "kept": kept, "fqi_stages": stages, "curve": curve,
    }
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "results.json"), "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1)
    print(f"{args.task} {args.observation} {args.learner} seed {args.seed}: return {mean_return:.1f} "
          f"(random {random_return:.1f}), {env_steps} steps, {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
