#!/usr/bin/env python3
"""The figure of docs/gymnasium.md from the JSON files `gymnasium_classic.py --out` writes:
per task and method, each seed's smallest canonical correlation with the true state (left)
and mean return (right), with the mean over seeds as a bar. Plain SVG, no plotting library.

    python crates/pp-py/examples/gymnasium_classic.py --tasks CartPole-v1 --out cartpole.json
    python crates/pp-py/examples/gymnasium_figure.py cartpole.json [more.json ...] --out fig.svg

Results of several files for the same task (seed ranges run apart) are pooled.
"""

import argparse
import json
from collections import defaultdict

METHODS = ["pp", "pp_orthonormal", "pp_search", "pp_search_orthonormal", "linear", "tica", "pca", "random", "true"]
COLOURS = {
    "pp": "#1f77b4", "pp_orthonormal": "#2ca02c", "pp_search": "#17becf", "pp_search_orthonormal": "#9467bd",
    "linear": "#8c564b", "tica": "#e377c2", "pca": "#ff7f0e", "random": "#7f7f7f", "true": "#d62728",
}
LEFT, PANEL_W, GAP = 150, 300, 60


def row_height(n_methods: int) -> int:
    """A task's row: its title, one line per method, the axis and its labels."""
    return 75 + 24 * n_methods


def pooled(paths):
    tasks = defaultdict(lambda: defaultdict(list))
    for path in paths:
        with open(path, encoding="utf-8") as f:
            for task, methods in json.load(f)["results"].items():
                for method, runs in methods.items():
                    tasks[task][method] += runs
    return tasks


def panel(out, x0, y0, title, values_by_method, lo, hi, fmt, shown):
    """One panel: a horizontal axis from lo to hi, one line per method of ``shown``."""
    scale = lambda v: x0 + PANEL_W * (min(max(v, lo), hi) - lo) / (hi - lo)  # noqa: E731
    axis = y0 + len(shown) * 24
    out.append(f'<text x="{x0 + PANEL_W / 2}" y="{y0 - 8}" text-anchor="middle" font-size="12">{title}</text>')
    out.append(f'<line x1="{x0}" y1="{axis}" x2="{x0 + PANEL_W}" y2="{axis}" stroke="#000"/>')
    for t in (lo, (lo + hi) / 2, hi):
        out.append(f'<text x="{scale(t)}" y="{axis + 14}" text-anchor="middle" font-size="10">{fmt(t)}</text>')
    for k, method in enumerate(shown):
        vals = values_by_method.get(method, [])
        y = y0 + 12 + 24 * k
        if not vals:
            continue
        mean = sum(vals) / len(vals)
        out.append(f'<rect x="{x0}" y="{y - 7}" width="{scale(mean) - x0:.1f}" height="14" fill="{COLOURS[method]}" opacity="0.25"/>')
        for v in vals:
            out.append(f'<circle cx="{scale(v):.1f}" cy="{y}" r="2.5" fill="{COLOURS[method]}"/>')


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", help="JSON files written by gymnasium_classic.py --out")
    ap.add_argument("--out", required=True, help="the SVG to write")
    args = ap.parse_args()
    tasks = pooled(args.results)
    shown = {task: [m for m in METHODS if methods.get(m)] for task, methods in tasks.items()}
    height = sum(row_height(len(v)) for v in shown.values()) + 40
    width = LEFT + 2 * PANEL_W + GAP + 20
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif">',
           f'<rect width="{width}" height="{height}" fill="#fff"/>']
    y0 = 50
    for task, methods in tasks.items():
        n = max(len(v) for v in methods.values())
        out.append(f'<text x="6" y="{y0 - 28}" font-size="13" font-weight="bold">{task} ({n} seeds)</text>')
        for k, method in enumerate(shown[task]):
            out.append(f'<text x="{LEFT - 8}" y="{y0 + 16 + 24 * k}" text-anchor="end" font-size="11">{method}</text>')
        cc = {m: [min(r["cc"]) for r in runs] for m, runs in methods.items()}
        ret = {m: [r["return"] for r in runs] for m, runs in methods.items()}
        all_returns = [v for vs in ret.values() for v in vs]
        lo, hi = min(all_returns), max(all_returns)
        panel(out, LEFT, y0, "smallest canonical correlation with the true state", cc, 0.0, 1.0, lambda t: f"{t:.1f}", shown[task])
        panel(out, LEFT + PANEL_W + GAP, y0, "mean return of the learned policy", ret, lo, hi, lambda t: f"{t:.0f}", shown[task])
        y0 += row_height(len(shown[task]))
    out.append("</svg>")
    with open(args.out, "w", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
