"""The paper's method on pixels: Gymnasium's classic-control tasks seen only through the
frames their own renderer (pygame) draws, chained from Gymnasium's wrappers as a user would:

    gym.make(task, render_mode="rgb_array")
      -> AddRenderObservation(render_only=True)   # the observation is the RGB frame
      -> pp.Grayscale                             # (H, W) uint8: GrayscaleObservation's pixels
      -> ResizeObservation((h, w))                # e.g. 40 x 60
      -> FrameStackObservation(2)                 # (2, h, w): the last two frames

A small wrapper under the rendering (``TrueState``) puts the simulator's state in
``info["true_state"]``, which ``pp.collect`` records; it is used only for scoring and for the
true-state LSPI reference, never by a method.

Per task and seed: random-action transitions; every method's map fitted on the first half
of them (``whitening=30``: 30 principal components of the frames first); a 10-nearest-neighbour
regressor (scikit-learn) from the projected first half to each true coordinate, scored by
R^2 on the projected second half, beside the same score of the 30 principal components
themselves (the reference: ``pp.StateMap.principal_components``, each component scaled to
the unit box; also reported, the unscaled component scores). Then LSPI (random RBF cover of the
projected samples, as docs/gymnasium.md) on the ``pp`` space, on the best variant's space, on
the least-squares linear read-out of the true state from the 30 components (``readout``: the
best any linear map of the whitened frames can give LSPI, learned with the true state) and on
the true state itself, each policy's return measured on the pixel task (``pp.evaluate``).

    python crates/pp-py/examples/pixels.py --out results/pixels     # every task, 1 seed
    python crates/pp-py/examples/pixels.py --quick                  # the CI smoke run

Writes ``results.json``, ``table.md`` and ``figure.svg`` under ``--out``. Needs
``gymnasium[classic-control]`` (pygame) and scikit-learn; set ``SDL_VIDEODRIVER=dummy``
without a display.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import struct
import sys
import time
import zlib
from typing import Callable, Dict, List, Optional

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium.wrappers import (  # noqa: E402
    AddRenderObservation,
    FrameStackObservation,
    ResizeObservation,
)
from sklearn.neighbors import KNeighborsRegressor  # noqa: E402

import predictive_projections as pp  # noqa: E402

#: Per task: the frame size (h, w), the projection's dimension, training episodes (uniformly
#: random actions; about 6000 transitions), the names of the true coordinates, the one the
#: figure colours by, the LSPI settings (RBF radius = width in the unit box, discount), the
#: reset options, and a discretisation of a continuous action space.
TASKS: Dict[str, dict] = {
    "CartPole-v1": {
        "shape": (40, 60), "d": 4, "episodes": 280, "coords": ["x", "x'", "theta", "theta'"], "colour": 2,
        "radius": 0.3, "gamma": 0.95, "options": None, "torques": None,
    },
    "Acrobot-v1": {
        "shape": (50, 50), "d": 4, "episodes": 12,
        "coords": ["cos t1", "sin t1", "cos t2", "sin t2", "t1'", "t2'"], "colour": 4,
        "radius": 0.3, "gamma": 0.97, "options": None, "torques": None,
    },
    "MountainCar-v0": {
        "shape": (40, 60), "d": 2, "episodes": 30, "coords": ["x", "x'"], "colour": 0,
        "radius": 0.15, "gamma": 0.99, "options": {"low": -1.2, "high": 0.5}, "torques": None,
    },
    "Pendulum-v1": {
        "shape": (40, 40), "d": 3, "episodes": 30, "coords": ["cos t", "sin t", "t'"], "colour": 2,
        "radius": 0.3, "gamma": 0.95, "options": None, "torques": [-2.0, 0.0, 2.0],
    },
}
METHODS = [
    "pp", "pp_search", "pp_orthonormal", "pp_orthonormal_linear_start", "pp_search_orthonormal",
    "pp_paper_first", "pp_paper_first_echo", "linear", "tica", "pca", "random",
]
FIT_KW = {
    "pp": {"rows": "free"},  # the paper's fit
    "pp_search": {"rows": "free", "search": True},
    "pp_orthonormal": {"rows": "orthonormal", "search": False},
    "pp_orthonormal_linear_start": {"rows": "orthonormal", "init": "linear", "search": False},
    "pp_search_orthonormal": {"rows": "orthonormal", "search": {"paper_first": False}},
    # The library's default (FitParams::new, pp.fit without keywords).
    "pp_paper_first": {"rows": "orthonormal", "search": {"paper_first": True}},
    # The same, the directions the action alone sets (Pendulum-v1's torque arrow) left out.
    "pp_paper_first_echo": {"rows": "orthonormal", "search": {"paper_first": True}, "action_echo": 0.9},
}
WHITENING, REFERENCE, K = 30, "pca30", 10


class TrueState(gym.Wrapper):
    """Puts the simulator's state in ``info["true_state"]``, in the form of the task's own
    observation (Acrobot and Pendulum: cosine and sine of the angles, then the velocities)."""

    def _state(self) -> np.ndarray:
        u = self.env.unwrapped
        if hasattr(u, "_get_ob"):  # Acrobot
            return np.asarray(u._get_ob(), np.float64)
        if hasattr(u, "_get_obs"):  # Pendulum
            return np.asarray(u._get_obs(), np.float64)
        return np.asarray(u.state, np.float64)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, "true_state": self._state()}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "true_state": self._state()}


class Torques(gym.ActionWrapper):
    """A discrete action space over the given torques of a ``Box`` action."""

    def __init__(self, env: gym.Env, torques: List[float]) -> None:
        super().__init__(env)
        self.torques = [np.array([t], np.float32) for t in torques]
        self.action_space = gym.spaces.Discrete(len(torques))

    def action(self, action):
        return self.torques[int(action)]


def base_env(task: str, cfg: dict, render: bool) -> gym.Env:
    env = gym.make(task, render_mode="rgb_array") if render else gym.make(task)
    if cfg["torques"]:
        env = Torques(env, cfg["torques"])
    return TrueState(env)


def pixel_env(task: str, cfg: dict) -> gym.Env:
    """The task as a user sees it through Gymnasium's wrappers: two stacked grey frames
    of ``cfg["shape"]``."""
    env = AddRenderObservation(base_env(task, cfg, render=True), render_only=True)
    env = pp.Grayscale(env)
    env = ResizeObservation(env, cfg["shape"])
    return FrameStackObservation(env, 2)


def unit_box(train: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    lo, hi = train.min(axis=0), train.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return lambda v: (np.asarray(v, np.float64) - lo) / span


def knn_r2(z_train: np.ndarray, y_train: np.ndarray, z_test: np.ndarray, y_test: np.ndarray) -> List[float]:
    """R^2 per true coordinate of a 10-NN regressor from the projected training half."""
    pred = KNeighborsRegressor(n_neighbors=K).fit(z_train, y_train).predict(z_test)
    ss = ((y_test - y_test.mean(axis=0)) ** 2).sum(axis=0)
    return [float(v) for v in 1.0 - ((y_test - pred) ** 2).sum(axis=0) / np.where(ss > 0, ss, 1.0)]


def pc_scores(train: np.ndarray, k: int) -> Callable[[np.ndarray], np.ndarray]:
    """The first ``k`` principal-component scores, unscaled (distances between them are the
    frames' distances within the 30-component subspace), from the Gram matrix in numpy."""
    mean = train.mean(axis=0, dtype=np.float64).astype(np.float32)
    xc = train.astype(np.float32) - mean
    vals, vecs = np.linalg.eigh((xc @ xc.T).astype(np.float64))
    vals, vecs = vals[::-1][:k], vecs[:, ::-1][:, :k]
    basis = (xc.T @ vecs.astype(np.float32)) / np.sqrt(np.maximum(vals, 1e-12)).astype(np.float32)
    return lambda v: (np.asarray(v, np.float32) - mean) @ basis


def fit_maps(s, s2, a, d: int, seed: int, methods: List[str], max_evals: Optional[int], reference):
    """Every method's map from the training half, as (callable, StateMap or None, seconds)."""
    maps = {}
    for name in methods:
        t = time.perf_counter()
        if name in FIT_KW:
            m = pp.fit(s, s2, a, d, whitening=WHITENING, seed=seed, max_evals=max_evals, **FIT_KW[name])
        elif name in ("linear", "tica"):
            m = pp.baseline(name, s, s2, a, d, whitening=WHITENING)
        elif name == "pca":
            m = pp.baseline("pca", s, s2, a, d)
        else:  # random: d random orthonormal directions of the 30 whitened components
            pcs = reference.transform(s)
            mean, sd = pcs.mean(axis=0), np.where(pcs.std(axis=0) > 0, pcs.std(axis=0), 1.0)
            q, _ = np.linalg.qr(np.random.default_rng([seed, 7]).normal(size=(WHITENING, d)))
            box = unit_box(((pcs - mean) / sd) @ q)
            project = lambda x, mean=mean, sd=sd, q=q, box=box: box(((reference.transform(x) - mean) / sd) @ q)  # noqa: E731
            maps[name] = (project, None, time.perf_counter() - t)
            continue
        maps[name] = (m.transform, m, time.perf_counter() - t)
        search = (m.trace or {}).get("search") or {}
        verdict = search.get("paper")
        if verdict:
            ratio = verdict["value"] / verdict["best_screened"]
            print(f"    {name}: the paper's answer scores {ratio:.2f}x the best screened start, conditioning "
                  f"{verdict['conditioning']:.3g}: {'kept' if verdict['kept'] else 'the search fitted'}", flush=True)
        second = (search.get("without_echo") or {}).get("paper")
        if second:
            shares = ", ".join(f"{v:.3f}" for v in search["echo"]["dropped"])
            print(f"    {name}: judged again without the {len(search['echo']['dropped'])} direction(s) the action "
                  f"alone sets (shares {shares}): {second['value'] / second['best_screened']:.2f}x: "
                  f"{'kept' if second['kept'] else 'the search fitted there'}", flush=True)
        echo = (m.trace or {}).get("action_echo")
        if echo:
            print(f"    {name}: {len(echo['dropped'])} direction(s) set by the action alone left out (shares "
                  f"{', '.join(f'{v:.3f}' for v in echo['dropped']) or '-'}; largest kept {echo['largest_kept']:.3f})",
                  flush=True)
    return maps


def lspi_on(z, z2, data, cfg, n_actions: int, seed: int):
    centres = pp.random_cover(z, cfg["radius"], seed=seed)
    basis = pp.RbfBasis(centres, sigma=cfg["radius"], n_actions=n_actions)
    res = pp.lspi(z, data.actions, data.rewards, z2, data.terminal, basis, cfg["gamma"], ridge=1e-6)
    return res, len(centres)


def random_policy(task: str, cfg: dict, n_actions: int, episodes: int, eval_seed: int) -> pp.Evaluation:
    """The uniformly random policy on the evaluation episodes (its actions seeded too)."""
    rng = np.random.default_rng(eval_seed)
    return pp.evaluate(base_env(task, cfg, render=False), lambda o: int(rng.integers(n_actions)), episodes, seed=eval_seed)


def one_seed(task: str, cfg: dict, seed: int, args) -> dict:
    times: Dict[str, float] = {}
    t = time.perf_counter()
    env = pixel_env(task, cfg)
    data = pp.collect(env, args.episodes or cfg["episodes"], seed=seed, options=cfg["options"])
    if args.transitions:
        data = pp.Transitions(*(None if v is None else v[: args.transitions] for v in (
            data.states, data.actions, data.rewards, data.next_states, data.terminal, data.truncated,
            data.true_states, data.next_true_states)))
    times["collect"] = time.perf_counter() - t
    n = len(data)
    half = n // 2
    s, s2, a, x = data.states, data.next_states, data.actions, data.true_states
    tr, te = slice(0, half), slice(half, n)

    t = time.perf_counter()
    reference = pp.StateMap.principal_components(s[tr], WHITENING)
    times["reference"] = time.perf_counter() - t
    zr_tr, zr_te = reference.transform(s[tr]), reference.transform(s[te])
    ref_r2 = knn_r2(zr_tr, x[tr], zr_te, x[te])
    t = time.perf_counter()
    raw = pc_scores(s[tr], WHITENING)
    raw_r2 = knn_r2(raw(s[tr]), x[tr], raw(s[te]), x[te])
    times["reference_unscaled"] = time.perf_counter() - t

    maps = fit_maps(s[tr], s2[tr], a[tr], cfg["d"], seed, args.methods, args.max_evals, reference)
    methods: Dict[str, dict] = {}
    heldout: Dict[str, np.ndarray] = {}
    for name, (project, m, secs) in maps.items():
        z_tr, z_te = project(s[tr]), project(s[te])
        r2 = knn_r2(z_tr, x[tr], z_te, x[te])
        methods[name] = {
            "r2": r2,
            "ratio": [v / r if r > 0 else float("nan") for v, r in zip(r2, ref_r2)],
            "fit_s": secs,
            "evaluations": (m.trace or {}).get("evaluations") if m is not None and m.trace else None,
        }
        heldout[name] = z_te
        print(f"  {task} seed {seed} {name}: R^2 {' '.join(f'{v:.2f}' for v in r2)}  [{secs:.1f} s]",
              file=sys.stderr, flush=True)
    # The best variant: the highest mean ratio to the reference over the coordinates.
    best = max([k for k in methods if k != "pp"] or ["pp"], key=lambda k: float(np.nanmean(methods[k]["ratio"])))

    # LSPI on all the transitions, projected by the maps fitted on the first half.
    n_actions = int(env.action_space.n)
    eval_seed = 1_000_000 + 1000 * seed
    control: Dict[str, dict] = {}
    spaces: Dict[str, tuple] = {}
    for name in dict.fromkeys(k for k in ("pp", best) if k in maps):
        project, m, _ = maps[name]
        spaces[name] = (project, m)
    # The linear read-out: least squares from the 30 components to the true state (supervised).
    pcs = zr_tr
    coef, *_ = np.linalg.lstsq(np.c_[pcs, np.ones(len(pcs))], x[tr], rcond=None)
    ro_box = unit_box(np.c_[pcs, np.ones(len(pcs))] @ coef)
    spaces["readout"] = (lambda v: ro_box(np.c_[np.atleast_2d(reference.transform(v)), np.ones(len(np.atleast_2d(v)))] @ coef), None)
    for name, (project, m) in spaces.items():
        t = time.perf_counter()
        z, z2 = project(s), project(s2)
        res, centres = lspi_on(z, z2, data, cfg, n_actions, seed)
        lspi_s = time.perf_counter() - t
        t = time.perf_counter()
        if m is not None:
            policy = (m, res)
        else:
            policy = lambda o, project=project, res=res: res.policy.act(project(o[None, :])[0])  # noqa: E731
        ev = pp.evaluate(pixel_env(task, cfg), policy, args.eval_episodes, seed=eval_seed)
        control[name] = {"return": ev.mean, "returns": ev.returns.tolist(), "centres": centres,
                         "lspi_s": lspi_s, "eval_s": time.perf_counter() - t, "termination": res.termination}
    # The true state through the same LSPI settings, evaluated on the task without rendering
    # (the same episodes: the same seeds, the same dynamics).
    t = time.perf_counter()
    box = unit_box(x)
    res, centres = lspi_on(box(x), box(data.next_true_states), data, cfg, n_actions, seed)
    lspi_s = time.perf_counter() - t
    t = time.perf_counter()
    ev = pp.evaluate(base_env(task, cfg, render=False), lambda o: res.policy.act(box(o)), args.eval_episodes, seed=eval_seed)
    control["true"] = {"return": ev.mean, "returns": ev.returns.tolist(), "centres": centres,
                       "lspi_s": lspi_s, "eval_s": time.perf_counter() - t, "termination": res.termination}
    rand = random_policy(task, cfg, n_actions, args.eval_episodes, eval_seed)
    control["random_policy"] = {"return": rand.mean, "returns": rand.returns.tolist()}
    print(f"  {task} seed {seed} LSPI: " + "  ".join(f"{k} {v['return']:.1f}" for k, v in control.items()),
          file=sys.stderr, flush=True)

    frame = s[half, s.shape[1] // 2:].reshape(cfg["shape"]).astype(np.uint8)  # the newer frame
    pick = np.random.default_rng(seed).choice(n - half, size=min(args.figure_points, n - half), replace=False)
    return {
        "n": n, "times": times, "reference": {"r2": ref_r2, "fit_s": times["reference"]},
        "reference_unscaled": {"r2": raw_r2, "fit_s": times["reference_unscaled"]}, "methods": methods,
        "best": best, "control": control,
        "figure": {
            "frame": frame.tolist(),
            "points": {k: heldout[k][pick, :2].tolist() for k in dict.fromkeys(("pp", best)) if k in heldout},
            "colour": x[te][pick, cfg["colour"]].tolist(),
        },
    }


# ---- the table -----------------------------------------------------------------------------

def mean_over(rows: List[dict], key: str) -> np.ndarray:
    return np.mean([r[key] for r in rows], axis=0)


def summarise(results: Dict[str, List[dict]], methods: List[str]) -> str:
    out = []
    for task, runs in results.items():
        cfg = TASKS[task]
        coords = cfg["coords"]
        out += [f"### {task}: {len(runs)} seed(s), {np.mean([r['n'] for r in runs]):.0f} transitions (mean), "
                f"{cfg['shape'][0]} x {cfg['shape'][1]} x 2 frames, d = {cfg['d']}", "",
                "| method | " + " | ".join(f"R^2 {c}" for c in coords) + " | ratio to reference (min) | fit s |",
                "|---|" + "---:|" * (len(coords) + 2)]
        ref = mean_over([r["reference"] for r in runs], "r2")
        out.append(f"| reference: 30 PCs | " + " | ".join(f"{v:.2f}" for v in ref) + " | 1.00 | "
                   f"{np.mean([r['reference']['fit_s'] for r in runs]):.1f} |")
        raw = mean_over([r["reference_unscaled"] for r in runs], "r2")
        out.append(f"| 30 PCs, unscaled scores (numpy) | " + " | ".join(f"{v:.2f} ({v / q:.2f})" for v, q in zip(raw, ref))
                   + f" | {np.min(raw / ref):.2f} | {np.mean([r['reference_unscaled']['fit_s'] for r in runs]):.1f} |")
        for m in methods:
            rows = [r["methods"][m] for r in runs if m in r["methods"]]
            if not rows:
                continue
            r2, ratio = mean_over(rows, "r2"), mean_over(rows, "ratio")
            out.append(f"| {m} | " + " | ".join(f"{v:.2f} ({q:.2f})" for v, q in zip(r2, ratio))
                       + f" | {np.nanmin(ratio):.2f} | {np.mean([x['fit_s'] for x in rows]):.1f} |")
        out += ["", "R^2 of a 10-NN regressor on the held-out half, (in brackets) its ratio to the reference's.", ""]
        out += ["| LSPI space | mean return | RBF centres | LSPI s | evaluation s |", "|---|---:|---:|---:|---:|"]
        names = list(dict.fromkeys(k for r in runs for k in r["control"]))
        names = [k for k in names if k not in ("readout", "true", "random_policy")] + ["readout", "true", "random_policy"]
        for k in names:
            rows = [r["control"][k] for r in runs if k in r["control"]]
            label = k
            if k not in ("readout", "true", "random_policy", "pp"):
                label = f"{k} (best variant" + (f", {len(rows)} of {len(runs)} seeds)" if len(rows) < len(runs) else ")")
            cen = [x.get("centres") for x in rows if x.get("centres") is not None]
            out.append(f"| {label} | {np.mean([x['return'] for x in rows]):.1f} | "
                       + (f"{np.mean(cen):.0f} | {np.mean([x['lspi_s'] for x in rows]):.1f} | "
                          f"{np.mean([x['eval_s'] for x in rows]):.1f} |" if cen else "- | - | - |"))
        t = {k: np.mean([r["times"][k] for r in runs]) for k in runs[0]["times"]}
        out += ["", f"Seconds: render and collect {t['collect']:.1f}; 30-PC reference {t['reference']:.1f}.", ""]
    return "\n".join(out)


# ---- the figure ------------------------------------------------------------------------------

def png_data_uri(grey: np.ndarray, scale: int = 2) -> str:
    """A greyscale PNG written by hand (zlib), as a data URI."""
    img = np.repeat(np.repeat(np.asarray(grey, np.uint8), scale, axis=0), scale, axis=1)
    raw = b"".join(b"\x00" + row.tobytes() for row in img)

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", img.shape[1], img.shape[0], 8, 0, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def colour(t: float) -> str:
    """Blue (0) to red (1) through light grey."""
    t = min(max(t, 0.0), 1.0)
    lo, mid, hi = np.array([40, 80, 200]), np.array([220, 220, 220]), np.array([200, 40, 40])
    c = lo + (mid - lo) * (2 * t) if t < 0.5 else mid + (hi - mid) * (2 * t - 1)
    return "#%02x%02x%02x" % tuple(int(v) for v in c)


def figure(results: Dict[str, List[dict]]) -> str:
    panel, gap, left, row_h = 200, 50, 150, 255
    width = left + 2 * (panel + gap) + 20
    height = 30 + row_h * len(results)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif">',
           f'<rect width="{width}" height="{height}" fill="#fff"/>']
    for row, (task, runs) in enumerate(results.items()):
        r, cfg = runs[0], TASKS[task]
        y0 = 30 + row_h * row
        f = np.array(r["figure"]["frame"])
        out.append(f'<text x="6" y="{y0}" font-size="13" font-weight="bold">{task}</text>')
        h, w = f.shape
        sc = min(130 / w, 130 / h)
        out.append(f'<image x="6" y="{y0 + 12}" width="{w * sc:.0f}" height="{h * sc:.0f}" '
                   f'style="image-rendering:pixelated" href="{png_data_uri(f)}"/>')
        out.append(f'<text x="6" y="{y0 + 28 + h * sc:.0f}" font-size="10">one {h} x {w} grey frame</text>')
        col = np.array(r["figure"]["colour"])
        lo, hi = col.min(), col.max()
        cname = cfg["coords"][cfg["colour"]]
        for k, (name, pts) in enumerate(r["figure"]["points"].items()):
            p = np.array(pts)
            x0 = left + k * (panel + gap)
            plo, phi = p.min(axis=0), p.max(axis=0)
            span = np.where(phi > plo, phi - plo, 1.0)
            q = (p - plo) / span
            r2 = r["methods"][name]["r2"][cfg["colour"]]
            out.append(f'<text x="{x0}" y="{y0 + 6}" font-size="11">{name}: z1, z2 (held-out half)</text>')
            out.append(f'<rect x="{x0}" y="{y0 + 12}" width="{panel}" height="{panel}" fill="none" stroke="#999"/>')
            for (u, v), c in zip(q, col):
                out.append(f'<circle cx="{x0 + 4 + u * (panel - 8):.1f}" cy="{y0 + 12 + panel - 4 - v * (panel - 8):.1f}" '
                           f'r="1.8" fill="{colour((c - lo) / (hi - lo) if hi > lo else 0.5)}"/>')
            out.append(f'<text x="{x0}" y="{y0 + 26 + panel}" font-size="10">10-NN R^2 of {cname} '
                       f'from the {cfg["d"]}-D state: {r2:.2f}</text>')
        out.append(f'<text x="6" y="{y0 + 44 + h * sc:.0f}" font-size="10">colour: {cname}</text>')
        out.append(f'<text x="6" y="{y0 + 58 + h * sc:.0f}" font-size="10" fill="{colour(0)}">blue {lo:.2f}</text>')
        out.append(f'<text x="6" y="{y0 + 72 + h * sc:.0f}" font-size="10" fill="{colour(1)}">red {hi:.2f}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def write(args, results: Dict[str, List[dict]]) -> None:
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "results.json"), "w", encoding="utf-8") as f:
        json.dump({"args": vars(args), "shapes": {t: TASKS[t]["shape"] for t in results}, "results": results}, f)
    with open(os.path.join(args.out, "table.md"), "w", encoding="utf-8") as f:
        f.write(summarise(results, args.methods) + "\n")
    with open(os.path.join(args.out, "figure.svg"), "w", encoding="utf-8") as f:
        f.write(figure(results))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--methods", nargs="+", default=METHODS, choices=METHODS)
    p.add_argument("--seeds", type=int, default=1, help="seeds 0 .. seeds - 1 (each draws different data)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--episodes", type=int, help="training episodes per seed (default: the task's, about 6000 transitions)")
    p.add_argument("--transitions", type=int, help="keep at most this many transitions")
    p.add_argument("--max-evals", type=int, help="the fits' budget of objective evaluations (default: the library's)")
    p.add_argument("--eval-episodes", type=int, default=10, help="evaluation episodes per LSPI policy")
    p.add_argument("--figure-points", type=int, default=500, help="held-out points per scatter panel")
    p.add_argument("--out", help="write results.json, table.md and figure.svg here")
    p.add_argument("--quick", action="store_true",
                   help="the smoke run: CartPole only, 28 x 42 frames, 20 episodes, 10 evaluations per fit, no search, "
                        "2 evaluation episodes")
    args = p.parse_args()
    if args.quick:
        args.tasks = ["CartPole-v1"]
        args.episodes = args.episodes or 20
        args.max_evals = args.max_evals or 10
        args.eval_episodes, args.figure_points = 2, 100
        args.methods = [m for m in args.methods if not m.startswith(("pp_search", "pp_paper_first"))]
        # Smaller frames (28 x 42 for CartPole): the exact PCA's cost grows with the cube of
        # the width; 2 x 28 x 42 = 2352 values stay on the fit's randomized whitening.
        for t in TASKS.values():
            t["shape"] = (round(0.7 * t["shape"][0]), round(0.7 * t["shape"][1]))
    results: Dict[str, List[dict]] = {t: [] for t in args.tasks}
    start = time.perf_counter()
    for task in args.tasks:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            results[task].append(one_seed(task, TASKS[task], seed, args))
            print(f"{task} seed {seed} done [{time.perf_counter() - start:.0f} s]", file=sys.stderr, flush=True)
            if args.out:  # after every seed, so that a long run keeps what it has
                write(args, {k: v for k, v in results.items() if v})
    table = summarise(results, args.methods)
    print(table)
    print(f"total {time.perf_counter() - start:.1f} s", file=sys.stderr)
    ok = all(np.all(np.isfinite(m["r2"])) for runs in results.values() for r in runs for m in r["methods"].values())
    if not ok:
        print("non-finite R^2", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
