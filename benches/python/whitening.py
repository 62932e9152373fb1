"""Whitening at camera scale against scikit-learn, on the same array in the same run.

Frames: ``n`` synthetic grey 2 x 80 x 120 uint8 frames (D = 19,200; two moving blobs and a
fixed texture), the shape of two stacked 80 x 120 camera images. Timed, each in its own
process so that peak memory (the process's maximum resident set) belongs to one method:

* ``pp``: ``pp.fit(S, S2, a, 4, whitening=30, max_evals=1)`` on the uint8 array, read in
  place: the randomized whitening fitted on ``S``, applied to ``S`` and ``S2`` (``n x 30``
  each), one evaluation of the objective and the unit box;
* ``sklearn``: ``PCA(30, svd_solver="randomized", random_state=0)`` fitted on ``S`` and
  applied to ``S`` and ``S2``, given the array as float64 (what it converts uint8 to) or
  float32 (``--dtype float32``; scikit-learn keeps float32).

Reported: seconds and peak resident memory per method (and the resident memory just before
the timed work: the interpreter, the modules, the uint8 frames and, for scikit-learn, its
float copy of them), the size of the data, and the largest
principal angle between the two 30-dimensional subspaces (the two agree on the directions).

    python benches/python/whitening.py               # 6400 frames, ~1 minute
    python benches/python/whitening.py --n 800       # quick

Needs scikit-learn.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np

H, W = 80, 120


def frames(n: int, seed: int = 0) -> np.ndarray:
    """``n + 1`` frames of two stacked 80 x 120 grey images (uint8, flattened)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W]
    texture = rng.integers(0, 24, size=(H, W))
    out = np.empty((n + 1, 2 * H * W), dtype=np.uint8)
    t = np.arange(n + 2) * 0.07
    for i in range(n + 1):
        img = []
        for k in (i, i + 1):  # two consecutive images per frame, as a frame stack holds
            x1, y1 = 60 + 40 * np.sin(t[k]), 40 + 25 * np.cos(1.3 * t[k])
            x2, y2 = 60 + 35 * np.cos(0.7 * t[k] + 1), 40 + 20 * np.sin(0.9 * t[k])
            g = 150 * np.exp(-((xx - x1) ** 2 + (yy - y1) ** 2) / 60) + 90 * np.exp(-((xx - x2) ** 2 + (yy - y2) ** 2) / 150)
            img.append(np.clip(40 + g + texture, 0, 255))
        out[i] = np.concatenate(img, axis=None).astype(np.uint8)
    return out


def child(method: str, n: int, dtype: str) -> None:
    px = frames(n)
    s, s2 = px[:-1], px[1:]
    a = np.zeros(n, dtype=np.int64)
    if method == "pp":
        import predictive_projections as pp

        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        start = time.perf_counter()
        m = pp.fit(s, s2, a, 4, whitening=30, max_evals=1)
        seconds = time.perf_counter() - start
        comps = np.asarray(json.loads(m._native.to_json())["whitening"]["pca"]["components"], dtype=np.float64)
    else:
        from sklearn.decomposition import PCA

        x, x2 = s.astype(dtype), s2.astype(dtype)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        start = time.perf_counter()
        p = PCA(30, svd_solver="randomized", random_state=0).fit(x)
        p.transform(x), p.transform(x2)
        seconds = time.perf_counter() - start
        comps = p.components_.astype(np.float64)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    np.save(f"/tmp/whitening_bench_{method}.npy", comps)
    out = {"method": method, "seconds": seconds, "peak_mb": peak, "before_mb": before, "data_mb": px.nbytes / 2**20}
    print(json.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=6400, help="frames (default 6400)")
    ap.add_argument("--dtype", default="float64", choices=["float64", "float32"], help="scikit-learn's input")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, args.n, args.dtype)
        return
    rows = []
    for method in ("pp", "sklearn"):
        cmd = [sys.executable, __file__, "--child", method, "--n", str(args.n), "--dtype", args.dtype]
        rows.append(json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout))
    a, b = (np.load(f"/tmp/whitening_bench_{m}.npy") for m in ("pp", "sklearn"))
    qa, qb = np.linalg.qr(a.T)[0], np.linalg.qr(b.T)[0]
    cos = np.linalg.svd(qa.T @ qb, compute_uv=False)
    print(f"{args.n} x {2 * H * W} uint8 frames ({rows[0]['data_mb']:.0f} MB), 30 components; scikit-learn on {args.dtype}")
    print(f"{'method':<10} {'seconds':>8} {'peak MB':>8} {'before MB':>10} {'added MB':>9}")
    for r in rows:
        added = r["peak_mb"] - r["before_mb"]
        print(f"{r['method']:<10} {r['seconds']:>8.2f} {r['peak_mb']:>8.0f} {r['before_mb']:>10.0f} {added:>9.0f}")
    print(f"largest principal angle between the two subspaces: {np.degrees(np.arccos(min(1.0, cos.min()))):.2e} degrees")


if __name__ == "__main__":
    main()
