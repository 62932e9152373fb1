"""Steps per second through the Gymnasium API (``gym.make`` with its default wrappers: the
time limit, the order enforcer and the passive checker) for the paper's environments beside
Gymnasium's own CartPole-v1, in one run.

    python benches/python/gym_steps.py [--steps 200000] [--robot-steps 20000]

Each environment runs uniformly random actions (drawn beforehand), resetting when an episode
ends; the best of three repeats is reported.
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium as gym
import numpy as np

import predictive_projections.envs  # noqa: F401  (registers pp/*)


def steps_per_second(name: str, steps: int, **kw) -> float:
    env = gym.make(name, **kw)
    actions = np.random.default_rng(0).integers(0, env.action_space.n, steps).tolist()
    best = float("inf")
    for _ in range(3):
        env.reset(seed=0)
        start = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        best = min(best, time.perf_counter() - start)
    env.close()
    return steps / best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=200_000, help="steps per repeat for the cheap environments")
    p.add_argument("--robot-steps", type=int, default=20_000, help="steps per repeat for the camera robot")
    args = p.parse_args()
    rows = [
        ("CartPole-v1 (Gymnasium, pure Python)", "CartPole-v1", args.steps, {}),
        ("pp/Pendulum-v0", "pp/Pendulum-v0", args.steps, {}),
        ("pp/NoisyPendulum-v0", "pp/NoisyPendulum-v0", args.steps, {}),
        ("pp/Create-v0 (image, 160x120 grey)", "pp/Create-v0", args.robot_steps, {}),
        ("pp/Create-v0 (rgb, 160x120x3)", "pp/Create-v0", args.robot_steps, {"observation": "rgb"}),
        ("pp/Create-v0 (processed, 1200 float32)", "pp/Create-v0", args.robot_steps, {"observation": "processed"}),
    ]
    print(f"python {platform.python_version()}, gymnasium {gym.__version__}, {platform.machine()}")
    print("| environment | steps/s | us/step |")
    print("|---|---:|---:|")
    for label, name, steps, kw in rows:
        sps = steps_per_second(name, steps, **kw)
        print(f"| {label} | {sps:,.0f} | {1e6 / sps:.2f} |", flush=True)


if __name__ == "__main__":
    main()
