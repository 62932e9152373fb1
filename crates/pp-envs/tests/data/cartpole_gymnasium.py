"""Generates cartpole_gymnasium.json, the fixture of tests/cartpole_gymnasium.rs.

Runs Gymnasium's own CartPole-v1 from given initial states under given action sequences and
records the float64 state after every step (the environment's internal `state`; the
observation it returns is the same state rounded to float32), the reward and the flags.

    python3 -m venv /tmp/gymvenv && /tmp/gymvenv/bin/pip install gymnasium
    /tmp/gymvenv/bin/python cartpole_gymnasium.py > cartpole_gymnasium.json

The fixture was generated with gymnasium 1.4.0 and numpy as pip installed it.
"""

import json

import gymnasium as gym
import numpy as np


def run(initial, actions):
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    env.unwrapped.state = np.array(initial, dtype=np.float64)
    steps = []
    for a in actions:
        _, reward, terminated, truncated, _ = env.step(a)
        steps.append(
            {
                "state": [float(v) for v in env.unwrapped.state],
                "reward": float(reward),
                "terminated": bool(terminated),
                "truncated": bool(truncated),
            }
        )
        if terminated or truncated:
            break
    return {"initial": initial, "actions": actions[: len(steps)], "steps": steps}


def main():
    rng = np.random.default_rng(2009)
    cases = [
        # Upright at rest, alternating pushes: a long episode.
        run([0.0, 0.0, 0.0, 0.0], [i % 2 for i in range(60)]),
        # Pushing one way until the pole falls past 12 degrees.
        run([0.01, -0.02, 0.03, 0.04], [1] * 60),
        # Near the track's end, driven off it.
        run([2.3, 0.5, 0.0, 0.0], [1] * 30),
        # A random start and random actions.
        run([float(v) for v in rng.uniform(-0.05, 0.05, 4)], [int(a) for a in rng.integers(0, 2, 80)]),
    ]
    print(json.dumps({"gymnasium": gym.__version__, "cases": cases}, indent=1))


if __name__ == "__main__":
    main()
