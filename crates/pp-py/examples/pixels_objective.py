"""What the paper's objective makes of CartPole's state, seen through Gymnasium's own frames.

``pixels.py`` finds that no fit keeps all four of CartPole's coordinates (``x, x', theta,
theta'``) from two stacked 40 x 60 grey frames at d = 4: each keeps the positions and loses
some of the velocities. This script asks two questions of the same data:

1. Does a 4-D *linear* map of the frames exist that keeps all four? ``readout``: the least-
   squares read-out of the standardised true state from the 30 whitened principal components
   of the training frames, a 4 x 30 matrix (supervised: fitted with the true state, which no
   method sees). It is scored like every map of ``pixels.py``: the 10-NN R^2 of each true
   coordinate on the held-out half, as a ratio to the 30 components' own.
2. How does the fit's objective score it? For every map, the orthonormal objective of its row
   space at its best width on the training half (the measure the default fit's judge uses),
   divided by the number of samples: 0 for a row space whose next states the soft neighbours
   predict exactly, about 2 for one they cannot predict at all (the mean squared distance
   between two independent unit-variance rows). Beside it: the fits (``pp``, the library's
   default ``pp_paper_first``, ``pp_orthonormal_linear_start``, ``pp_search_orthonormal``),
   the orthonormal fit started from the readout (``from_readout``), that fit stopped after
   5-150 evaluations (how the objective falls from the readout and what the state does
   meanwhile), the paper's objective itself (free rows) run for 150 and 600 evaluations from
   ``[I 0]`` and from the readout, and the paper's fit and the default with the previous
   action folded into the partition (the two frames show the velocity of the step before;
   the unseen last action moves the current one).

Every map is fitted on the same 30 whitened components (``pp.fit(W, W2, a, 4,
whitening=False, ...)``), so the fits here start from the same ``[I 0]`` as ``pp.fit`` on the
frames with ``whitening=30`` but are not bit for bit ``pixels.py``'s maps.

    python crates/pp-py/examples/pixels_objective.py --seeds 4 --out results/pixels-objective
    python crates/pp-py/examples/pixels_objective.py --quick      # the CI smoke run

Writes ``results.json``, ``table.md`` and ``figure.svg`` under ``--out``. Needs
``gymnasium[classic-control]`` (pygame), scikit-learn and scipy; set ``SDL_VIDEODRIVER=dummy``
without a display. docs/pixels.md discusses the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Dict, List, Optional

import numpy as np
from scipy.optimize import minimize_scalar

from pixels import TASKS, WHITENING, knn_r2, pixel_env  # the same directory

import predictive_projections as pp

TASK = "CartPole-v1"
D = 4
#: The fits, on the 30 whitened components (names as in pixels.py and the suite).
FITS = {
    "pp": {"rows": "free"},
    "pp_paper_first": {},
    "pp_orthonormal_linear_start": {"rows": "orthonormal", "init": "linear", "search": False},
    "pp_search_orthonormal": {"search": {"paper_first": False}},
}
PATH_EVALS = [5, 10, 20, 40, 80, 150]
#: Budgets of the fits with free rows run without the stopping rule.
PLAIN_EVALS = [150, 600]
#: The truncation of the default fit, for the row-space values.
MASS = pp.fit_defaults()["objective"]["mass"]


def row_space_value(w: np.ndarray, w2: np.ndarray, groups: np.ndarray, a_map: np.ndarray) -> Dict[str, float]:
    """The orthonormal objective of ``a_map``'s row space at its best width, per sample (a
    grid over ``ln w``, then Brent's method around the grid's best point)."""
    sv = np.linalg.svd(a_map, compute_uv=False)
    if sv[-1] <= 1e-10 * sv[0]:
        return {"value": float("inf"), "width": float("nan")}  # lost a direction: no row space of rank d
    q, _ = np.linalg.qr(a_map.T)

    def f(log_width: float) -> float:
        return pp.objective(w, w2, groups, np.exp(log_width) * q.T, mass=MASS, method="truncated")[0]

    grid = np.linspace(-3.0, 8.0, 12)
    k = int(np.argmin([f(g) for g in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    best = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 0.01})
    return {"value": float(best.fun) / len(w), "width": float(np.exp(best.x))}


def one_seed(seed: int, args) -> dict:
    cfg = TASKS[TASK]
    t0 = time.perf_counter()
    data = pp.collect(pixel_env(TASK, cfg), args.episodes or cfg["episodes"], seed=seed)
    collect_s = time.perf_counter() - t0
    n = len(data)
    half = n // 2
    s, s2, a, x = data.states, data.next_states, data.actions, data.true_states
    tr, te = slice(0, half), slice(half, n)

    reference = pp.StateMap.principal_components(s[tr], WHITENING)
    z_tr, z_te, z2_tr = reference.transform(s[tr]), reference.transform(s[te]), reference.transform(s2[tr])
    ref_r2 = np.array(knn_r2(z_tr, x[tr], z_te, x[te]))
    # The whitened components: the reference's scores (each scaled to the unit box) standardised.
    mean, sd = z_tr.mean(axis=0), z_tr.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    w_tr, w_te, w2_tr = (z_tr - mean) / sd, (z_te - mean) / sd, (z2_tr - mean) / sd
    y = (x[tr] - x[tr].mean(axis=0)) / np.where(x[tr].std(axis=0) > 0, x[tr].std(axis=0), 1.0)
    readout = np.linalg.lstsq(w_tr, y, rcond=None)[0].T  # d x 30
    groups = a[tr]

    def ratios(a_map: np.ndarray):
        """The map's held-out 10-NN R^2 of each true coordinate, and its ratio to the reference's."""
        r2 = np.array(knn_r2(w_tr @ a_map.T, x[tr], w_te @ a_map.T, x[te]))
        return r2, r2 / np.where(ref_r2 > 0, ref_r2, np.nan)

    def score(name: str, a_map: np.ndarray, part: np.ndarray, secs: Optional[float] = None, **extra) -> dict:
        r2, ratio = ratios(a_map)
        row = {"r2": r2.tolist(), "ratio": ratio.tolist(), "min_ratio": float(np.nanmin(ratio)),
               **row_space_value(w_tr, w2_tr, part, a_map), "fit_s": secs, **extra}
        print(f"  seed {seed} {name}: ratio {' '.join(f'{v:.2f}' for v in ratio)}  objective per sample "
              f"{row['value']:.4f}", file=sys.stderr, flush=True)
        return row

    def fit(kw: dict, part: np.ndarray, max_evals: Optional[int] = None):
        t = time.perf_counter()
        m = pp.fit(w_tr, w2_tr, part, D, whitening=False, seed=seed, max_evals=max_evals or args.max_evals, **kw)
        return np.asarray(m.projection), time.perf_counter() - t, m.trace["evaluations"]

    maps: Dict[str, dict] = {"readout": score("readout", readout, groups)}
    for name, kw in FITS.items():
        if args.quick and name not in ("pp", "pp_orthonormal_linear_start"):
            continue
        a_map, secs, evals = fit(kw, groups)
        maps[name] = score(name, a_map, groups, secs, evaluations=evals)
    from_readout = {"rows": "orthonormal", "init": readout, "search": False}
    a_map, secs, evals = fit(from_readout, groups)
    maps["from_readout"] = score("from_readout", a_map, groups, secs, evaluations=evals)

    path = []
    for budget in ([2, 5] if args.quick else PATH_EVALS):
        a_map, _, evals = fit(from_readout, groups, max_evals=budget)
        path.append({"budget": budget, "evaluations": evals, **score(f"from_readout, {budget} evaluations", a_map, groups)})

    # The paper's objective itself (free rows), run for a fixed budget from [I 0] (the paper's
    # fit, longer) and from the readout: its value per sample (A's own, not a row space's).
    plain = []
    for start, init in (("identity", "identity"), ("readout", readout)):
        for budget in ([5] if args.quick else PLAIN_EVALS):
            a_map, _, _ = fit({"rows": "free", "init": init, "direction_tol": False}, groups, max_evals=budget)
            value = pp.objective(w_tr, w2_tr, groups, a_map, mass=MASS, method="truncated")[0] / len(w_tr)
            plain.append({"start": start, "budget": budget, "value": float(value),
                          "min_ratio": float(np.nanmin(ratios(a_map)[1]))})
            print(f"  seed {seed} free rows from {start}, {budget} evaluations: objective per sample {value:.5f}, "
                  f"min ratio {plain[-1]['min_ratio']:.2f}", file=sys.stderr, flush=True)

    # The previous action folded into the partition: group = action + n_actions * previous
    # (previous = n_actions at an episode's first step).
    n_actions = int(a.max()) + 1
    ends = np.asarray(data.terminal, bool)[tr] | np.asarray(data.truncated, bool)[tr]
    previous = np.r_[n_actions, np.where(ends[:-1], n_actions, groups[:-1])]
    with_previous = groups + n_actions * previous
    previous_rows: Dict[str, dict] = {
        "readout": row_space_value(w_tr, w2_tr, with_previous, readout),
    }
    for name in ("pp", "pp_paper_first") if not args.quick else ("pp",):
        a_map, secs, evals = fit(FITS[name], with_previous)
        previous_rows[name] = score(f"{name}, previous action in the partition", a_map, with_previous, secs,
                                    evaluations=evals)
    return {"n": n, "collect_s": collect_s, "reference_r2": ref_r2.tolist(), "maps": maps, "path": path,
            "plain": plain, "previous_action": previous_rows}


# ---- the tables ------------------------------------------------------------------------------

def fmt(v: float, digits: int = 2) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def per_seed(out: List[str], caption: str, head: str, rows, results: List[dict], seeds: List[int],
             digits: int) -> None:
    """A table with a column per seed, each cell ``objective per sample, min ratio`` of the
    entry ``pick(result)`` for each ``(label, pick)`` of ``rows``."""
    out += ["", caption, "", f"| {head} | " + " | ".join(f"seed {s}" for s in seeds) + " |",
            "|---|" + "---:|" * len(seeds)]
    for label, pick in rows:
        out.append(f"| {label} | " + " | ".join(
            f"{fmt(pick(r)['value'], digits)}, {fmt(pick(r).get('min_ratio'))}" for r in results) + " |")


def summarise(results: List[dict], seeds: List[int]) -> str:
    coords = TASKS[TASK]["coords"]
    out = [f"### {TASK}, seeds {', '.join(map(str, seeds))}: {np.mean([r['n'] for r in results]):.0f} transitions "
           f"(mean), {TASKS[TASK]['shape'][0]} x {TASKS[TASK]['shape'][1]} x 2 frames, d = {D}", "",
           "| map | " + " | ".join(f"ratio {c}" for c in coords) + " | min ratio, per seed | objective per sample "
           "(row space, best width), per seed |", "|---|" + "---:|" * (len(coords) + 2)]
    for name in results[0]["maps"]:
        rows = [r["maps"][name] for r in results if name in r["maps"]]
        ratio = np.mean([m["ratio"] for m in rows], axis=0)
        out.append(f"| {name} | " + " | ".join(fmt(v) for v in ratio) + " | "
                   + ", ".join(fmt(m["min_ratio"]) for m in rows) + " | "
                   + ", ".join(fmt(m["value"], 4) for m in rows) + " |")
    out += ["", "Ratio: the 10-NN R^2 of each true coordinate on the held-out half over the 30 components' own "
            "(mean over seeds); `readout` is supervised (not a method)."]
    per_seed(out, "The orthonormal fit from the readout, stopped after a budget of evaluations (per seed: "
             "objective per sample, min ratio):", "evaluations",
             [(str(step["budget"]), lambda r, k=k: r["path"][k]) for k, step in enumerate(results[0]["path"])],
             results, seeds, 4)
    per_seed(out, "The paper's objective (free rows, no stopping rule) from `[I 0]` and from the readout (per "
             "seed: the objective per sample at A, min ratio):", "start, evaluations",
             [(f"{step['start']}, {step['budget']}", lambda r, k=k: r["plain"][k])
              for k, step in enumerate(results[0]["plain"])], results, seeds, 5)
    per_seed(out, "The previous action in the partition (per seed: objective per sample under those groups, "
             "min ratio):", "map",
             [(name, lambda r, name=name: r["previous_action"][name]) for name in results[0]["previous_action"]],
             results, seeds, 4)
    out += ["", f"Seconds: render and collect {np.mean([r['collect_s'] for r in results]):.1f} per seed.", ""]
    return "\n".join(out)


# ---- the figure ------------------------------------------------------------------------------

COLOURS = {"readout": "#d62728", "from_readout": "#ff7f0e", "pp": "#1f77b4", "pp_paper_first": "#2ca02c",
           "pp_orthonormal_linear_start": "#9467bd", "pp_search_orthonormal": "#8c564b"}


def marker(name: str, ring: float = 6.5) -> str:
    """The circle's attributes: the paper's fit as a ring (where the default keeps its answer
    the two coincide), every other map as a dot."""
    c = COLOURS.get(name, "#000")
    return f'r="{ring:g}" fill="none" stroke="{c}" stroke-width="2"' if name == "pp" else f'r="4" fill="{c}"'


def figure(results: List[dict]) -> str:
    """Min ratio against the row space's objective per sample (log scale), every map and seed;
    the fit from the readout drawn as a path."""
    w, h, left, top, pw, ph = 720, 380, 60, 20, 400, 300
    pts = [m["value"] for r in results for m in list(r["maps"].values()) + r["path"] if np.isfinite(m["value"])]
    lo, hi = np.log10(min(pts)) - 0.1, np.log10(max(pts)) + 0.1

    def xy(value: float, ratio: float):
        return (left + (np.log10(value) - lo) / (hi - lo) * pw, top + ph - min(max(ratio, 0.0), 1.2) / 1.2 * ph)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">',
           f'<rect width="{w}" height="{h}" fill="#fff"/>',
           f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#999"/>']
    y85 = xy(10 ** lo, 0.85)[1]
    out.append(f'<line x1="{left}" y1="{y85:.1f}" x2="{left + pw}" y2="{y85:.1f}" stroke="#999" stroke-dasharray="4 3"/>')
    out.append(f'<text x="{left + pw - 4}" y="{y85 - 4:.1f}" text-anchor="end" fill="#666">0.85 (the target)</text>')
    for e in range(int(np.ceil(lo)), int(np.floor(hi)) + 1):
        xe = xy(10.0 ** e, 0)[0]
        out.append(f'<text x="{xe:.1f}" y="{top + ph + 14}" text-anchor="middle">{10.0 ** e:g}</text>')
    for r in (0.0, 0.4, 0.8, 1.2):
        out.append(f'<text x="{left - 6}" y="{xy(10 ** lo, r)[1] + 4:.1f}" text-anchor="end">{r:.1f}</text>')
    out.append(f'<text x="{left + pw / 2}" y="{h - 8}" text-anchor="middle">the objective of the map\'s row space '
               'per sample (best width; lower: better predicted)</text>')
    out.append(f'<text x="14" y="{top + ph / 2}" transform="rotate(-90 14 {top + ph / 2})" text-anchor="middle">'
               'smallest ratio to the 30 components\' R^2</text>')
    for r in results:
        steps = [r["maps"]["readout"]] + r["path"]  # the path starts at the readout's row space
        line = " ".join("%.1f,%.1f" % xy(p["value"], p["min_ratio"]) for p in steps if np.isfinite(p["value"]))
        out.append(f'<polyline points="{line}" fill="none" stroke="{COLOURS["from_readout"]}" stroke-opacity="0.5"/>')
        for name, m in r["maps"].items():
            if np.isfinite(m["value"]):
                cx, cy = xy(m["value"], m["min_ratio"])
                out.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" {marker(name)}/>')
    for k, name in enumerate(COLOURS):
        y = top + 12 + 16 * k
        out.append(f'<circle cx="{left + pw + 16}" cy="{y - 4}" {marker(name, ring=5)}/>')
        out.append(f'<text x="{left + pw + 26}" y="{y}">{name}</text>')
    out.append(f'<text x="{left + pw + 10}" y="{top + 12 + 16 * len(COLOURS) + 6}" fill="#666">line: from_readout '
               'after</text>')
    out.append(f'<text x="{left + pw + 10}" y="{top + 12 + 16 * len(COLOURS) + 20}" fill="#666">'
               f'{", ".join(str(p["budget"]) for p in results[0]["path"])} evaluations</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=4, help="seeds first-seed .. first-seed + seeds - 1")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--episodes", type=int, help="training episodes per seed (default: pixels.py's 280)")
    p.add_argument("--max-evals", type=int, help="the fits' budget of objective evaluations (default: the library's)")
    p.add_argument("--out", help="write results.json, table.md and figure.svg here")
    p.add_argument("--quick", action="store_true",
                   help="the smoke run: 1 seed, 28 x 42 frames, 20 episodes, 10 evaluations per fit, no search")
    args = p.parse_args()
    if args.quick:
        args.seeds, args.episodes, args.max_evals = 1, args.episodes or 20, args.max_evals or 10
        TASKS[TASK]["shape"] = (28, 42)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    start = time.perf_counter()
    results = []
    for seed in seeds:
        results.append(one_seed(seed, args))
        print(f"seed {seed} done [{time.perf_counter() - start:.0f} s]", file=sys.stderr, flush=True)
    table = summarise(results, seeds)
    print(table)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "results.json"), "w", encoding="utf-8") as f:
            json.dump({"args": {k: v for k, v in vars(args).items()}, "seeds": seeds, "results": results}, f)
        with open(os.path.join(args.out, "table.md"), "w", encoding="utf-8") as f:
            f.write(table + "\n")
        with open(os.path.join(args.out, "figure.svg"), "w", encoding="utf-8") as f:
            f.write(figure(results))
    ok = all(np.all(np.isfinite(m["r2"])) for r in results for m in r["maps"].values())
    if not ok:
        print("non-finite R^2", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
