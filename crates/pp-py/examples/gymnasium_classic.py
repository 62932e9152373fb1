"""The paper's method on Gymnasium's classic-control tasks: each task hidden behind
``pp.NoisyMix`` (six noise dimensions of variance 10 and a random mix, as the paper does to
the pendulum), then, on the same random-action samples and seeds, LSPI with the same RBF
settings on five state spaces:

* ``pp``: the paper's fit (``pp.fit(..., rows="free")``);
* ``pp_orthonormal``: the fit with orthonormal rows from the linear start
  (``rows="orthonormal", init="linear", search=False``; the plain fit can lose rank,
  docs/results.md);
* ``pca``: the first principal components of the mixed observations;
* ``pp_search``: the fit with the search over starts and free rows (``rows="free",
  search={"seed": seed}``);
* ``pp_search_orthonormal``: the search with orthonormal rows (``search={"seed": seed,
  "paper_first": False}``);
* ``pp_paper_first``: the library's default, the paper's fit first, kept unless a screened
  start of the search beats its row space clearly (``search={"seed": seed}``, the default's
  ``paper_first=True``);
* ``linear``, ``tica``: the closed-form linear predictive projection and TICA
  (``pp.baseline``);
* ``random``: a random orthonormal projection of the whitened observations;
* ``true``: the unmixed observation itself (the best any projection can do).

Reported per task and method: the canonical correlations of the projected training
observations with the true state (their smallest), and the learned greedy policy's mean
return over 100 evaluation episodes (the same episode seeds for every method), averaged over
the seeds with a 95% confidence interval across seeds.

    python crates/pp-py/examples/gymnasium_classic.py --seeds 20
    python crates/pp-py/examples/gymnasium_classic.py --quick    # the CI smoke run

Needs ``gymnasium`` (``pip install 'predictive-projections[gymnasium]'``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Callable, Dict, List

import gymnasium as gym
import numpy as np

import predictive_projections as pp

#: Per task: training episodes (uniformly random actions), the projection's dimension (the
#: unmixed observation's), the RBF radius (random cover, sigma the same) in the unit box,
#: the discount, the reset options of collection, and the range an episode's return can take
#: (the confidence intervals are clipped to it).
TASKS: Dict[str, dict] = {
    "CartPole-v1": {"episodes": 300, "d": 4, "radius": 0.3, "gamma": 0.95, "options": None, "returns": (0, 500)},
    "Acrobot-v1": {"episodes": 20, "d": 6, "radius": 0.3, "gamma": 0.97, "options": None, "returns": (-500, 0)},
}
METHODS = ["pp", "pp_orthonormal", "pp_search", "pp_search_orthonormal", "pp_paper_first"]
METHODS += ["linear", "tica", "pca", "random", "true"]
NOISE_DIMS, NOISE_VAR = 6, 10.0


def canonical_correlations(z: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Canonical correlations of the columns of ``z`` with those of ``x``, largest first."""
    qz, _ = np.linalg.qr(z - z.mean(axis=0))
    qx, _ = np.linalg.qr(x - x.mean(axis=0))
    return np.linalg.svd(qz.T @ qx, compute_uv=False)


def unit_box(train: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The affine map that sends the training rows' range to [0, 1] per column."""
    lo, hi = train.min(axis=0), train.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return lambda v: (v - lo) / span


def random_projection(states: np.ndarray, d: int, seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """Whitens with the training covariance, then projects on ``d`` random orthonormal
    directions, scaled to the unit box."""
    mean = states.mean(axis=0)
    vals, vecs = np.linalg.eigh(np.cov(states - mean, rowvar=False))
    white = vecs / np.sqrt(np.maximum(vals, 1e-12))
    q, _ = np.linalg.qr(np.random.default_rng([seed, 7]).normal(size=(states.shape[1], d)))
    proj = white @ q
    box = unit_box((states - mean) @ proj)
    return lambda v: box((v - mean) @ proj)


def evaluate_batch(task: str, mix_seed: int, project, policy, episodes: int, eval_seed: int, use_true: bool):
    """Returns of ``policy`` on ``episodes`` episodes of the mixed task, run in lockstep so
    that the projection and the policy act on all live episodes at once (the episodes are
    those of ``pp.evaluate`` with seeds ``eval_seed + i``)."""
    envs = [pp.NoisyMix(gym.make(task), NOISE_DIMS, NOISE_VAR, seed=mix_seed) for _ in range(episodes)]
    obs, states = [], []
    for i, env in enumerate(envs):
        o, info = env.reset(seed=eval_seed + i)
        obs.append(o), states.append(info["true_state"])
    returns = np.zeros(episodes)
    alive = list(range(episodes))
    while alive:
        x = np.array([states[i] if use_true else obs[i] for i in alive])
        actions = policy.act_batch(project(x))
        still = []
        for i, a in zip(alive, actions):
            o, r, terminated, truncated, info = envs[i].step(int(a))
            returns[i] += r
            obs[i], states[i] = o, info["true_state"]
            if not (terminated or truncated):
                still.append(i)
        alive = still
    return returns


def one_seed(task: str, cfg: dict, seed: int, args) -> Dict[str, dict]:
    env = pp.NoisyMix(gym.make(task), NOISE_DIMS, NOISE_VAR, seed=seed)
    episodes = args.episodes or (max(2, cfg["episodes"] // 10) if args.quick else cfg["episodes"])
    data = pp.collect(env, episodes, seed=seed, options=cfg["options"])
    s, s2, a, x = data.states, data.next_states, data.actions, data.true_states
    d = cfg["d"]
    maps: Dict[str, Callable[[np.ndarray], np.ndarray]] = {}
    times: Dict[str, float] = {}
    for name in args.methods:
        t = time.perf_counter()
        if name == "pp":
            m = pp.fit(s, s2, a, d, seed=seed, rows="free", max_evals=args.max_evals)
            maps[name] = m.transform
        elif name == "pp_orthonormal":
            m = pp.fit(s, s2, a, d, seed=seed, rows="orthonormal", init="linear", search=False, max_evals=args.max_evals)
            maps[name] = m.transform
        elif name == "pp_search":
            m = pp.fit(s, s2, a, d, seed=seed, rows="free", search={"seed": seed}, max_evals=args.max_evals)
            maps[name] = m.transform
        elif name == "pp_search_orthonormal":
            search = {"seed": seed, "paper_first": False}
            m = pp.fit(s, s2, a, d, seed=seed, rows="orthonormal", search=search, max_evals=args.max_evals)
            maps[name] = m.transform
        elif name == "pp_paper_first":
            search = {"seed": seed, "paper_first": True}
            m = pp.fit(s, s2, a, d, seed=seed, rows="orthonormal", search=search, max_evals=args.max_evals)
            maps[name] = m.transform
        elif name in ("linear", "tica"):
            maps[name] = pp.baseline(name, s, s2, a, n_components=d).transform
        elif name == "pca":
            maps[name] = pp.baseline("pca", s, s2, a, n_components=d).transform
        elif name == "random":
            maps[name] = random_projection(s, d, seed)
        else:
            maps[name] = unit_box(x)
        times[name] = time.perf_counter() - t
    out = {}
    for name, project in maps.items():
        use_true = name == "true"
        z, z2 = project(x if use_true else s), project(data.next_true_states if use_true else s2)
        cc = canonical_correlations(z, x)
        centres = pp.random_cover(z, cfg["radius"], seed=seed)
        basis = pp.RbfBasis(centres, sigma=cfg["radius"], n_actions=int(env.action_space.n))
        res = pp.lspi(z, a, data.rewards, z2, data.terminal, basis, cfg["gamma"], ridge=1e-6)
        rets = evaluate_batch(task, seed, project, res.policy, args.eval_episodes, 1_000_000 + 1000 * seed, use_true)
        out[name] = {
            "cc": cc.tolist(),
            "return": float(rets.mean()),
            "ci": float(1.96 * rets.std(ddof=1) / math.sqrt(len(rets))),
            "centres": int(len(centres)),
            "fit_s": times[name],
        }
    return out


def summarise(results: Dict[str, Dict[str, List[dict]]]) -> str:
    lines = [
        "| task | method | min canonical corr. (median [min, max]) | mean return (95% CI over seeds) | seeds |",
        "|---|---|---|---|---:|",
    ]
    for task, per_method in results.items():
        for name in per_method:
            rows = per_method[name]
            if not rows:
                continue
            mins = np.array([min(r["cc"]) for r in rows])
            rets = np.array([r["return"] for r in rows])
            half = 1.96 * rets.std(ddof=1) / math.sqrt(len(rets)) if len(rets) > 1 else float("nan")
            lo, hi = TASKS[task]["returns"]
            low, high = max(rets.mean() - half, lo), min(rets.mean() + half, hi)
            lines.append(
                f"| {task} | {name} | {np.median(mins):.3f} [{mins.min():.3f}, {mins.max():.3f}] "
                f"| {rets.mean():.1f} [{low:.1f}, {high:.1f}] | {len(rows)} |"
            )
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--first-seed", type=int, default=0, help="run seeds first_seed .. first_seed + seeds - 1")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--methods", nargs="+", default=METHODS, choices=METHODS)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--max-evals", type=int, default=150, help="the fit's budget of objective evaluations")
    p.add_argument("--episodes", type=int, help="training episodes per seed (default: the task's)")
    p.add_argument(
        "--quick", action="store_true", help="the smoke run: 2 seeds, a tenth of the data, 10 evaluation episodes, 10 evaluations"
    )
    p.add_argument("--out", help="write the per-seed results as JSON here")
    args = p.parse_args()
    if args.quick:
        args.seeds, args.eval_episodes, args.max_evals = 2, 10, 10
    results: Dict[str, Dict[str, List[dict]]] = {t: {m: [] for m in args.methods} for t in args.tasks}
    start = time.perf_counter()
    for task in args.tasks:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            r = one_seed(task, TASKS[task], seed, args)
            for m in args.methods:
                results[task][m].append(r[m])
            summary = "  ".join(f"{m} {r[m]['return']:.0f} (cc {min(r[m]['cc']):.2f})" for m in args.methods)
            print(f"{task} seed {seed}: {summary}  [{time.perf_counter() - start:.0f} s]", file=sys.stderr, flush=True)
            if args.out:
                with open(args.out, "w") as f:
                    json.dump({"args": vars(args), "results": results}, f)
    print(summarise(results))
    for task in args.tasks:
        for m in args.methods:
            for r in results[task][m]:
                if not (np.all(np.isfinite(r["cc"])) and math.isfinite(r["return"])):
                    print(f"non-finite result for {task} {m}", file=sys.stderr)
                    return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
