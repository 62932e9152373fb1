#!/usr/bin/env python3
"""The Python package against the Rust library and against the peers, in one run.

    python3 benches/python/bench.py                    # everything (about half an hour)
    python3 benches/python/bench.py --quick            # small sizes only (a minute)

Needs the package installed (`pip install ./crates/pp-py`), the `pp` command built
(`cargo build --release -p pp-cli`), and scikit-learn for the NCA column. Prints two
Markdown tables (docs/performance.md, section "From Python"):

1. fits: `pp.fit` from Python against `pp fit` on the same files (the noisy-mixed pendulum
   written by the command's own data generator below, pendulum size and a million
   transitions): seconds of the minimisation (the trace, the same work on both sides), the
   wall time of the whole call, and the peak memory of a process that does nothing else;
2. the objective and its gradient (exact, mass 1) at the pendulum and robot sizes and at
   20,000 and 60,000 samples: `pp.objective`, the numpy peer (benches/peers/numpy_peer.py)
   and scikit-learn's NCA (one iteration), each peer in its own process capped at 20 GB of
   address space and 15 minutes; a peer that fails says how.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[2]
PEER = REPO / "benches" / "peers" / "numpy_peer.py"
PP = os.environ.get("PP_BIN", str(REPO / "target" / "release" / "pp"))
CAP = 20_000_000_000


def noisy_pendulum(n, seed=0):
    """Transitions of the pendulum near upright behind 6 noise dimensions and a mix."""
    rng = np.random.default_rng(seed)
    x = np.c_[rng.uniform(-0.8, 0.8, n), rng.uniform(-2.0, 2.0, n)]
    a = rng.integers(0, 3, n)
    force = np.array([-50.0, 0.0, 50.0])[a] + rng.uniform(-10, 10, n)
    th, om = x[:, 0].copy(), x[:, 1].copy()
    for _ in range(20):
        s, c = np.sin(th), np.cos(th)
        acc = (9.8 * s - 0.1 * om * om * s * c - 0.1 * c * force) / (2 / 3 - 0.1 * c * c)
        th, om = th + 0.005 * om, om + 0.005 * acc
    mix = rng.normal(size=(8, 8))
    s = np.c_[x, rng.normal(scale=10**0.5, size=(n, 6))] @ mix.T
    s2 = np.c_[th, om, rng.normal(scale=10**0.5, size=(n, 6))] @ mix.T
    return np.ascontiguousarray(s), np.ascontiguousarray(s2), a


def peer_data(n, dim):
    """The data of docs/performance.md's peer comparison (D = dim, actions i % 3)."""
    rng = np.random.default_rng(7)
    s = rng.standard_normal((n, dim))
    s2 = 0.95 * s + 0.1 * np.roll(s, -1, axis=1) + 0.1 * rng.standard_normal((n, dim))
    return s, s2, np.arange(n) % 3


def child(code, *args, timeout=900):
    """Runs `code` in a fresh interpreter capped at CAP bytes; returns its last JSON line or
    the reason it failed."""
    pre = f"import resource; resource.setrlimit(resource.RLIMIT_AS, ({CAP}, {CAP}))\n"
    try:
        out = subprocess.run([sys.executable, "-c", pre + code, *map(str, args)], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"error": f"over {timeout} s"}
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["exit %d" % out.returncode])[-1]
        return {"error": last[:80]}
    return json.loads(out.stdout.strip().splitlines()[-1])


FIT_CHILD = """
import json, resource, sys, time
import numpy as np
import predictive_projections as pp
d = sys.argv[1]
s, s2, a = np.load(d + '/s.npy'), np.load(d + '/s2.npy'), np.load(d + '/a.npy')
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
m = pp.fit(s, s2, a, 2)
wall = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"wall": wall, "trace": m.trace["seconds"], "rss_before": before * 1024, "peak": peak * 1024,
                  "projection": m.projection.tolist()}))
"""

OBJECTIVE_CHILD = """
import json, sys, time
import numpy as np
sys.path.insert(0, sys.argv[3])
n, dim, which = int(sys.argv[1]), int(sys.argv[2]), sys.argv[4]
rng = np.random.default_rng(7)
s = rng.standard_normal((n, dim))
s2 = 0.95 * s + 0.1 * np.roll(s, -1, axis=1) + 0.1 * rng.standard_normal((n, dim))
a = np.arange(n) % 3
A = np.eye(2, dim)
import numpy_peer
t = time.perf_counter()
if which == "numpy":
    numpy_peer.objective(s, s2, a, A)
else:
    numpy_peer.sklearn_nca(s, a, 2, 1)
print(json.dumps({"seconds": time.perf_counter() - t, "peak": numpy_peer.peak_rss_bytes()}))
"""


def rust_fit(files):
    """`pp fit` on the files: (trace seconds, wall seconds, peak RSS bytes, projection)."""
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        r = subprocess.run(["/usr/bin/time", "-f", "%M", PP, "fit", "--states", f"{files}/s.npy", "--next-states", f"{files}/s2.npy",
                            "--actions", f"{files}/a.npy", "--n-components", "2", "--out", f"{out}/m.json"],
                           capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t
        m = json.loads(pathlib.Path(f"{out}/m.json").read_text())
    peak = int(r.stderr.strip().splitlines()[-1]) * 1024
    return m["trace"]["seconds"], wall, peak, m["projection"]


def fits(sizes, repeat):
    print("| data | n | minimisation, Rust (`pp fit`) | minimisation, Python | whole call, Rust (incl. reading files) | whole call, Python | peak memory, Rust | peak memory, Python (data loaded before: `rss_before`) | same A |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in sizes:
        s, s2, a = noisy_pendulum(n)
        with tempfile.TemporaryDirectory() as d:
            for name, arr in (("s", s), ("s2", s2), ("a", a)):
                np.save(f"{d}/{name}.npy", arr)
            # Alternate the two sides and keep each one's median, so a change in the machine's
            # load falls on both.
            runs = [(rust_fit(d), child(FIT_CHILD, d)) for _ in range(repeat)]
            med = lambda xs: float(np.median(xs))  # noqa: E731
            rt, rw = med([r[0][0] for r in runs]), med([r[0][1] for r in runs])
            rp, ra = runs[0][0][2], runs[0][0][3]
            py = {k: med([r[1][k] for r in runs]) for k in ("wall", "trace", "rss_before", "peak")}
            py["projection"] = runs[0][1]["projection"]
        data_mb = (s.nbytes + s2.nbytes) / 2**20
        print(f"| noisy pendulum ({data_mb:.0f} MiB of states) | {n} | {rt:.3f} s | {py['trace']:.3f} s | {rw:.3f} s | {py['wall']:.3f} s | "
              f"{rp / 2**20:.0f} MiB | {py['peak'] / 2**20:.0f} MiB ({py['rss_before'] / 2**20:.0f} MiB) | {py['projection'] == ra} |")


def objectives(sizes, skip_sklearn_above, skip_numpy_above):
    import predictive_projections as pp

    print("| size | n | D | `pp.objective` (Python) | numpy peer | scikit-learn NCA, 1 iteration |")
    print("|---|---|---|---|---|---|")
    for label, n, dim in sizes:
        s, s2, a = peer_data(n, dim)
        A = np.eye(2, dim)
        pp.objective(s, s2, a, A)
        reps = max(1, min(20, int(2e8 / (n * n))))
        t = time.perf_counter()
        for _ in range(reps):
            pp.objective(s, s2, a, A)
        ours = (time.perf_counter() - t) / reps
        cells = []
        for which, limit in (("numpy", skip_numpy_above), ("sklearn", skip_sklearn_above)):
            if n > limit:
                cells.append(f"not run (n above --{which}-max {limit})")
                continue
            r = child(OBJECTIVE_CHILD, n, dim, PEER.parent, which)
            cells.append(r["error"] if "error" in r else f"{r['seconds']:.3f} s, {r['peak'] / 2**30:.2f} GiB")
        print(f"| {label} | {n} | {dim} | {fmt(ours)} | {cells[0]} | {cells[1]} |")


def fmt(seconds):
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes only")
    ap.add_argument("--numpy-max", type=int, default=60_000, help="largest n for the numpy peer")
    ap.add_argument("--repeat", type=int, default=5, help="fits per side and size (medians reported)")
    ap.add_argument("--sklearn-max", type=int, default=20_000, help="largest n for NCA")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}; {time.strftime('%Y-%m-%d')}\n")
    fits([4400] if args.quick else [4400, 1_000_000], 1 if args.quick else args.repeat)
    print()
    sizes = [("pendulum", 4400, 8), ("robot", 6000, 25)]
    if not args.quick:
        sizes += [("", 20_000, 8), ("", 60_000, 8)]
    objectives(sizes, args.sklearn_max, args.numpy_max)


if __name__ == "__main__":
    main()
