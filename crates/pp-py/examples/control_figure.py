"""The figure and the table of docs/control.md from control.py's results: per task, the
greedy policy's return after each round against the environment steps so far (one line per
run, true state solid, noisy dashed), the random policy's return dotted; the table (printed)
has one row per task, observation and learner, the seeds' returns, steps and seconds.

    python crates/pp-py/examples/control_figure.py results/control/*/results.json --out docs/figures/control.svg
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Dict, List

TASKS = ["CartPole-v1", "Acrobot-v1", "MountainCar-v0", "Pendulum-v1"]
RANGE = {"CartPole-v1": (0, 500), "Acrobot-v1": (-500, 0), "MountainCar-v0": (-200, -80), "Pendulum-v1": (-1500, 0)}
DASH = {"true": "", "noisy": ' stroke-dasharray="4 2"', "frames": ' stroke-dasharray="1 2"'}


def table(results: List[dict]) -> str:
    """One markdown row per (task, observation, learner): mean return over the seeds (each
    seed's), the random policy's mean, the gain over random as a share of the true state's
    (fqi), steps and seconds (ranges over the seeds)."""
    groups: Dict[tuple, List[dict]] = {}
    for r in sorted(results, key=lambda r: (TASKS.index(r["task"]), r["observation"], r["learner"], r["seed"])):
        groups.setdefault((r["task"], r["observation"], r["learner"]), []).append(r)
    mean = lambda v: sum(v) / len(v)  # noqa: E731
    lines = ["| task | observation | learner | mean return (seeds) | random | gain vs true | env steps | seconds |",
             "|---|---|---|---|---:|---:|---|---|"]
    for (task, obs, learner), rs in groups.items():
        ret, rnd = mean([r["mean_return"] for r in rs]), mean([r["random_return"] for r in rs])
        true = groups.get((task, "true", "fqi"))
        gain = ""
        if true and obs != "true":
            t_ret, t_rnd = mean([r["mean_return"] for r in true]), mean([r["random_return"] for r in true])
            gain = f"{(ret - rnd) / (t_ret - t_rnd):.2f}" if t_ret != t_rnd else ""
        seeds = ", ".join(f"{r['seed']}: {r['mean_return']:.0f}" for r in rs)
        steps = [r["env_steps"] for r in rs]
        secs = [r["seconds"] for r in rs]
        lines.append(f"| {task} | {obs} | {learner} | {ret:.1f} ({seeds}) | {rnd:.1f} | {gain} | "
                     f"{min(steps)}-{max(steps)} | {min(secs):.0f}-{max(secs):.0f} |")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", nargs="+")
    p.add_argument("--out", required=True)
    args = p.parse_args()
    runs: Dict[str, List[dict]] = {t: [] for t in TASKS}
    all_runs = []
    for path in args.results:
        with open(path, encoding="utf-8") as f:
            r = json.load(f)
        all_runs.append(r)
        if r.get("curve") and r["task"] in runs:
            runs[r["task"]].append(r)
    print(table([r for rs in runs.values() for r in rs] + [r for r in all_runs if not r.get("curve")]))
    pw, ph, m = 200, 140, 36
    width, height = len(TASKS) * (pw + m) + m, ph + 2 * m
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="10">']
    for k, task in enumerate(TASKS):
        x0, y0 = m + k * (pw + m), m
        lo, hi = RANGE[task]
        xmax = max([c[0] for r in runs[task] for c in r["curve"]] + [1])
        sx = lambda v: x0 + pw * v / xmax  # noqa: E731
        sy = lambda v: y0 + ph * (1 - (min(max(v, lo), hi) - lo) / (hi - lo))  # noqa: E731
        out.append(f'<rect x="{x0}" y="{y0}" width="{pw}" height="{ph}" fill="none" stroke="#999"/>')
        out.append(f'<text x="{x0 + pw / 2}" y="{y0 - 8}" text-anchor="middle" font-size="11">{task}</text>')
        out.append(f'<text x="{x0 - 3}" y="{y0 + 4}" text-anchor="end">{hi}</text>')
        out.append(f'<text x="{x0 - 3}" y="{y0 + ph}" text-anchor="end">{lo}</text>')
        out.append(f'<text x="{x0 + pw}" y="{y0 + ph + 12}" text-anchor="end">{xmax // 1000}k steps</text>')
        for r in runs[task]:
            pts = " ".join(f"{sx(s):.1f},{sy(v):.1f}" for s, v in r["curve"])
            out.append(f'<polyline points="{pts}" fill="none" stroke="#1f77b4"{DASH.get(r["observation"], "")}/>')
        if runs[task]:
            rnd = sum(r["random_return"] for r in runs[task]) / len(runs[task])
            out.append(f'<line x1="{x0}" x2="{x0 + pw}" y1="{sy(rnd):.1f}" y2="{sy(rnd):.1f}" stroke="#d62728" stroke-dasharray="1 3"/>')
    out.append(f'<text x="{m}" y="{height - 8}">solid: true state; dashed: noisy (pp.NoisyMix, then pp.fit); blue dotted: frames; red dotted: random policy</text>')
    out.append("</svg>")
    with open(args.out, "w", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
