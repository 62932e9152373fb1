"""The learning curves of sb3_control.py's runs as one plain SVG: a panel per task and
algorithm, a line per agent and seed (the mean return of the training episodes against the
environment steps, PP's batch counted), the final mean return over 20 evaluation episodes
in the legend.

    python crates/pp-py/examples/sb3_figure.py results/sb3/*/results.json --out docs/figures/sb3_control.svg
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from typing import Dict, List, Tuple

COLOURS = {"true": "#1b7837", "pixels": "#762a83", "pp": "#e08214"}
#: Dashes for a pp run whose settings differ from the example's defaults.
VARIANT_DASH = "5,3"


def label(r: dict) -> str:
    """The agent, and for pp the settings where they differ from the example's defaults
    (``pp_defaults`` in results.json)."""
    if r["agent"] != "pp" or r.get("pp_defaults"):
        return r["agent"]
    extra = ("" if r.get("pp_velocity") else " no velocity") + (" last action" if r.get("pp_last_action") else "")
    extra += " normalised" if r.get("pp_normalize") else ""
    return f"pp d={r.get('pp_dims')} stack={r.get('pp_stack')}{extra}"


W, H, PAD = 360, 220, 44


def panel(out: List[str], x0: int, runs: List[dict]) -> None:
    first = runs[0]
    points = [p for r in runs for p in r["curve"]]
    x_hi = max(r["steps"] for r in runs)
    y_lo, y_hi = min(0.0, min(p[1] for p in points)), max(p[1] for p in points)
    if first["task"] == "CartPole-v1":
        y_lo, y_hi = 0.0, 500.0
    sx = lambda v: x0 + PAD + (W - PAD - 10) * v / x_hi  # noqa: E731
    sy = lambda v: H - PAD + (PAD + 20 - H) * (v - y_lo) / (y_hi - y_lo)  # noqa: E731
    out.append(f'<text x="{x0 + W / 2}" y="14" text-anchor="middle">{first["task"]}, {first["algo"].upper()}</text>')
    out.append(f'<rect x="{sx(0):.0f}" y="{sy(y_hi):.0f}" width="{sx(x_hi) - sx(0):.0f}" height="{sy(y_lo) - sy(y_hi):.0f}" fill="none" stroke="#999"/>')
    for v in (y_lo, (y_lo + y_hi) / 2, y_hi):
        out.append(f'<text x="{sx(0) - 4:.0f}" y="{sy(v) + 4:.0f}" text-anchor="end">{v:.0f}</text>')
    for v in (0, x_hi / 2, x_hi):
        out.append(f'<text x="{sx(v):.0f}" y="{H - PAD + 14}" text-anchor="middle">{v / 1000:.0f}k</text>')
    out.append(f'<text x="{x0 + W / 2}" y="{H - 8}" text-anchor="middle">environment steps (PP\'s batch counted)</text>')
    legend: Dict[str, List[float]] = defaultdict(list)
    for r in runs:
        name = label(r)
        c, dash = COLOURS[r["agent"]], VARIANT_DASH if name != r["agent"] else "none"
        path = " ".join(f"{sx(s):.1f},{sy(v):.1f}" for s, v in r["curve"])
        out.append(f'<polyline points="{path}" fill="none" stroke="{c}" stroke-dasharray="{dash}" stroke-width="1.5"/>')
        legend[name].append(r["final_mean_return"])
    for i, (name, finals) in enumerate(sorted(legend.items())):
        y = sy(y_hi) + 14 + 14 * i
        text = ", ".join(f"{v:.0f}" for v in finals)
        c, dash = COLOURS[name.split()[0]], VARIANT_DASH if " " in name else "none"
        out.append(f'<line x1="{sx(0) + 8:.0f}" x2="{sx(0) + 22:.0f}" y1="{y - 4:.0f}" y2="{y - 4:.0f}" '
                   f'stroke="{c}" stroke-dasharray="{dash}" stroke-width="2"/>')
        out.append(f'<text x="{sx(0) + 26:.0f}" y="{y:.0f}">{name}: final {text}</text>')


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("results", nargs="+")
    p.add_argument("--out", required=True)
    args = p.parse_args()
    groups: Dict[Tuple[str, str], List[dict]] = defaultdict(list)
    for path in args.results:
        with open(path) as f:
            r = json.load(f)
        groups[(r["task"], r["algo"])].append(r)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W * len(groups)}" height="{H}" font-family="sans-serif" font-size="10">']
    for i, key in enumerate(sorted(groups)):
        panel(out, i * W, groups[key])
    out.append("</svg>")
    with open(args.out, "w") as f:
        f.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
