"""How much of CartPole's true state the states sb3_control.py's agents could see carry: on
its random batch of frames (pixels.py's 2 x 40 x 60, 280 episodes), the linear read-out of
the true state (x, x', theta, theta') from the default fit at ``d`` = 4 and 8 and from the
30 principal components the fit starts from, each alone and with the previous 1 or 3
states stacked as an agent would see them (``FrameStackObservation``: an episode's first
state repeated). Prints the canonical correlations and the R^2 of the least-squares
read-out per true coordinate.

    python crates/pp-py/examples/sb3_state.py --seed 0
"""

from __future__ import annotations

import argparse
import os
from typing import List

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np  # noqa: E402

from pixels import TASKS, WHITENING, pixel_env  # noqa: E402  (the same directory)

import predictive_projections as pp  # noqa: E402


def canonical_correlations(z: np.ndarray, x: np.ndarray) -> List[float]:
    """How much of the true state ``x`` a linear read-out of ``z`` recovers, largest first."""
    qz, _ = np.linalg.qr(z - z.mean(axis=0))
    qx, _ = np.linalg.qr(x - x.mean(axis=0))
    return [float(v) for v in np.linalg.svd(qz.T @ qx, compute_uv=False)]


def read_out_r2(z: np.ndarray, x: np.ndarray) -> List[float]:
    """R^2 per true coordinate of the least-squares affine read-out from ``z``."""
    design = np.c_[z, np.ones(len(z))]
    coef, *_ = np.linalg.lstsq(design, x, rcond=None)
    return [float(v) for v in 1 - (x - design @ coef).var(axis=0) / x.var(axis=0)]


def stacked(z: np.ndarray, first: np.ndarray, k: int) -> np.ndarray:
    """The last ``k`` states of each row, oldest first; ``first`` marks episodes' first rows."""
    cols, prev = [z], z
    for _ in range(k - 1):
        earlier = np.r_[prev[:1], prev[:-1]]
        earlier[first] = prev[first]
        cols.insert(0, earlier)
        prev = earlier
    return np.hstack(cols)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    cfg = TASKS["CartPole-v1"]
    data = pp.collect(pixel_env("CartPole-v1", cfg), episodes=cfg["episodes"], seed=args.seed)
    first = np.r_[True, (data.terminal | data.truncated)[:-1]]
    x = data.true_states
    maps = [("pca30", pp.StateMap.principal_components(data.states, WHITENING))]
    maps += [(f"pp d={d}", pp.fit(data.states, data.next_states, data.actions, d, whitening=WHITENING, seed=args.seed))
             for d in (4, 8)]
    print(f"{len(data)} transitions; R^2 per x, x', theta, theta'")
    print("| state | stacked | canonical correlations | read-out R^2 |\n|---|---:|---|---|")
    for name, m in maps:
        z = m.transform(data.states)
        for k in (1, 2, 4):
            zz = stacked(z, first, k)
            cc = " ".join(f"{v:.3f}" for v in canonical_correlations(zz, x))
            r2 = " ".join(f"{v:.2f}" for v in read_out_r2(zz, x))
            print(f"| {name} | {k} | {cc} | {r2} |", flush=True)


if __name__ == "__main__":
    main()
