#!/usr/bin/env python3
"""The predictive-projections objective and its gradient in plain numpy: the peer that
`pp objective` is compared with in docs/performance.md.

It reads the same files as `pp objective` (.npy, or header-less .csv) and evaluates, exactly
(every pair, no truncation), the objective of docs/algorithm.md, section "Objective":

    z_i = A s_i, w_i = A s'_i, per action partition
    p_ij = exp(-|z_i - z_j|^2) / Z_i (j != i),  u_ij = |w_i - w_j|^2,  mu_i = sum_j p_ij u_ij
    f(A) = sum_partitions sum_i mu_i / ||A||_F^2

and its gradient in the projected-space form of docs/algorithm.md, section "Gradient":

    gz_k = 2 sum_l [p_kl (mu_k - u_kl) + p_lk (mu_l - u_kl)] (z_k - z_l)
    gw_k = 2 sum_l [p_kl + p_lk] (w_k - w_l)
    df/dA = (sum_partitions Gz^T S + Gw^T S') / F - 2 U A / F^2,  U = sum mu_i, F = ||A||_F^2

The pairwise arrays are formed with BLAS products (`|z_i|^2 + |z_j|^2 - 2 z_i . z_j`) and
updated in place, so a partition of m samples holds two m x m arrays at a time; with
`--block-rows B` it holds B x m arrays instead and evaluates every weight twice (once per
pass), as the Rust kernels do. By default the states are PCA-whitened first, as `pp objective`
does (docs/algorithm.md, section "Whitening"); `--no-whiten` uses them as they are.

Examples:

    pp objective --states S.npy --next-states S2.npy --actions a.npy --matrix M.npy \\
        --mass 1 --no-whiten > pp.json
    python3 benches/peers/numpy_peer.py --states S.npy --next-states S2.npy --actions a.npy \\
        --matrix M.npy --no-whiten --check pp.json
    python3 benches/peers/numpy_peer.py ... --sklearn          # also time scikit-learn's NCA

It prints one JSON object on stdout (`value`, `gradient`, `seconds_per_evaluation`,
`peak_rss_bytes`, and `check` / `sklearn` when asked) and a short summary on stderr. With
`--check`, the exit status is 1 when the value or the gradient disagrees with `pp objective`'s
beyond `--rtol` (compare with `pp objective --mass 1`: the default mass 0.999 truncates).
"""

import argparse
import json
import resource
import sys
import time

import numpy as np

# Directions with variance below this fraction of the largest are dropped by the whitening
# (the same rule as pp_linalg::NULL_VARIANCE).
NULL_VARIANCE = 1e-10


def read_table(path):
    """A 2-D float array from a .npy file (1-D arrays become one column) or a .csv file."""
    lower = path.lower()
    if lower.endswith(".npy"):
        x = np.load(path, allow_pickle=False)
    elif lower.endswith(".csv"):
        x = np.loadtxt(path, delimiter=",", ndmin=2)
    else:
        sys.exit(f"error: {path}: expected a .npy or .csv file")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        sys.exit(f"error: {path}: expected a 1-D or 2-D array, got {x.ndim} dimensions")
    if not np.all(np.isfinite(x)):
        sys.exit(f"error: {path}: holds a value that is not finite")
    return x


def read_actions(path):
    """Integer action ids from an n x 1 or 1-D table (integral floats accepted)."""
    a = read_table(path)
    if a.shape[1] != 1:
        sys.exit(f"error: {path}: expected one column of action ids, got {a.shape[1]}")
    a = a[:, 0]
    if np.any(a < 0) or np.any(a != np.round(a)):
        sys.exit(f"error: {path}: action ids must be non-negative integers")
    return a.astype(np.int64)


def whitening(states):
    """PCA whitening fitted on `states`: returns (mean, T) with x -> (x - mean) @ T."""
    n = states.shape[0]
    mean = states.mean(axis=0)
    centred = states - mean
    cov = centred.T @ centred / max(n - 1, 1)
    lam, u = np.linalg.eigh(cov)
    order = np.argsort(-lam, kind="stable")
    lam, u = np.maximum(lam[order], 0.0), u[:, order]
    if lam[0] <= np.finfo(float).tiny:
        sys.exit("error: the states have no variance")
    keep = lam > NULL_VARIANCE * lam[0]
    lam, u = lam[keep], u[:, keep]
    # Each eigenvector's largest-magnitude entry positive, so the result does not depend on
    # the eigen-solver's signs.
    sign = np.sign(u[np.argmax(np.abs(u), axis=0), np.arange(u.shape[1])])
    u = u * sign
    return mean, u / np.sqrt(lam)


def squared_distances(rows, cols, sq_rows, sq_cols):
    """|r_i - c_j|^2 for all i, j, through one BLAS product, clipped at 0."""
    d2 = rows @ cols.T
    d2 *= -2.0
    d2 += sq_rows[:, None]
    d2 += sq_cols[None, :]
    np.maximum(d2, 0.0, out=d2)
    return d2


def weights(z, sq, lo, hi):
    """Rows lo..hi of the normalised probabilities p_ij (diagonal 0), and their Z_i.

    Each row's exponents are shifted by its smallest squared distance, so its largest weight
    is 1 (the shift cancels in p_ij; docs/algorithm.md, section "The log-sum-exp shift").
    """
    p = squared_distances(z[lo:hi], z, sq[lo:hi], sq)
    p[np.arange(hi - lo), np.arange(lo, hi)] = np.inf
    shift = p.min(axis=1)
    p -= shift[:, None]
    np.negative(p, out=p)
    np.exp(p, out=p)
    total = p.sum(axis=1)
    p /= total[:, None]
    return p, total


def partition_terms(s, s2, a, block):
    """U = sum_i mu_i and U's gradient with respect to A for one action partition."""
    m = s.shape[0]
    z, w = s @ a.T, s2 @ a.T
    zsq, wsq = np.einsum("ij,ij->i", z, z), np.einsum("ij,ij->i", w, w)
    block = m if block is None else max(1, min(block, m))
    starts = range(0, m, block)
    # Pass 1: mu_i per row (and, with one block, keep p and u for pass 2).
    mu = np.empty(m)
    kept = None
    for lo in starts:
        hi = min(lo + block, m)
        p, _ = weights(z, zsq, lo, hi)
        u = squared_distances(w[lo:hi], w, wsq[lo:hi], wsq)
        mu[lo:hi] = np.einsum("ij,ij->i", p, u)
        if block == m:
            kept = (p, u)
    # Pass 2: with M_kl = p_kl (mu_k - u_kl) and u symmetric,
    #   gz = 2 [(rowsum M + colsum M) z - (M + M^T) z],  gw = 2 [(1 + colsum p) w - (p + p^T) w].
    mz_rows, mz_cols = np.zeros(m), np.zeros(m)
    gz_mix, gw_mix = np.zeros_like(z), np.zeros_like(w)
    p_cols = np.zeros(m)
    for lo in starts:
        hi = min(lo + block, m)
        if kept is not None:
            p, u = kept
        else:
            p, _ = weights(z, zsq, lo, hi)
            u = squared_distances(w[lo:hi], w, wsq[lo:hi], wsq)
        # pass 2 term of the rows through p (before u is overwritten by M)
        gw_mix[lo:hi] += p @ w
        gw_mix += p.T @ w[lo:hi]
        p_cols += p.sum(axis=0)
        np.subtract(mu[lo:hi, None], u, out=u)
        u *= p  # now M for rows lo..hi
        mz_rows[lo:hi] = u.sum(axis=1)
        mz_cols += u.sum(axis=0)
        gz_mix[lo:hi] += u @ z
        gz_mix += u.T @ z[lo:hi]
        del p, u
        kept = None
    gz = 2.0 * ((mz_rows + mz_cols)[:, None] * z - gz_mix)
    gw = 2.0 * ((1.0 + p_cols)[:, None] * w - gw_mix)
    return mu.sum(), gz.T @ s + gw.T @ s2


def objective(s, s2, actions, a, block=None):
    """f(A) and df/dA summed over the action partitions."""
    f2 = float(np.sum(a * a))
    if f2 == 0.0:
        sys.exit("error: A is zero; the objective divides by ||A||_F^2")
    total, grad = 0.0, np.zeros_like(a)
    for action in np.unique(actions):
        rows = actions == action
        if rows.sum() < 2:
            sys.exit(f"error: action {action} occurs once; every action that occurs needs two samples")
        u, g = partition_terms(s[rows], s2[rows], a, block)
        total += u
        grad += g
    return total / f2, grad / f2 - 2.0 * total * a / (f2 * f2)


def peak_rss_bytes():
    """The process's peak resident memory so far (Linux reports kibibytes)."""
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(kib) * (1 if sys.platform == "darwin" else 1024)


def check(value, grad, path, rtol):
    """Relative differences to `pp objective`'s JSON output in `path` ('-': stdin)."""
    text = sys.stdin.read() if path == "-" else open(path, encoding="utf-8").read()
    theirs = json.loads(text)
    g2 = np.asarray(theirs["gradient"], dtype=np.float64)
    if g2.shape != grad.shape:
        sys.exit(f"error: {path}: gradient is {g2.shape}, ours {grad.shape}")
    value_rel = abs(value - theirs["value"]) / max(abs(theirs["value"]), np.finfo(float).tiny)
    grad_rel = float(np.linalg.norm(grad - g2) / max(np.linalg.norm(g2), np.finfo(float).tiny))
    return {
        "pp_value": theirs["value"],
        "value_relative_difference": value_rel,
        "gradient_relative_difference": grad_rel,
        "rtol": rtol,
        "agrees": bool(value_rel <= rtol and grad_rel <= rtol),
    }


def sklearn_nca(states, actions, d, max_iter):
    """Seconds of scikit-learn's NeighborhoodComponentsAnalysis on the same states."""
    try:
        from sklearn.neighbors import NeighborhoodComponentsAnalysis
    except ImportError:
        sys.exit("error: --sklearn needs scikit-learn (pip install scikit-learn)")
    nca = NeighborhoodComponentsAnalysis(n_components=d, max_iter=max_iter, init="identity")
    start = time.perf_counter()
    nca.fit(states, actions)
    return {"seconds": time.perf_counter() - start, "max_iter": max_iter, "n_iter": int(nca.n_iter_)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--states", required=True, help="n x D states (.npy or .csv)")
    ap.add_argument("--next-states", required=True, help="n x D next states")
    ap.add_argument("--actions", required=True, help="n action ids (n x 1 or 1-D)")
    ap.add_argument("--matrix", required=True, help="the projection A, d x D (d x k after whitening)")
    ap.add_argument("--no-whiten", action="store_true", help="use the raw states (as pp objective --no-whiten)")
    ap.add_argument("--repeat", type=int, default=1, help="evaluations to time (mean reported)")
    ap.add_argument("--block-rows", type=int, default=None, help="rows per block (default: whole partitions)")
    ap.add_argument("--check", metavar="PP_JSON", help="compare with pp objective's output ('-': stdin)")
    ap.add_argument("--rtol", type=float, default=1e-9, help="largest relative difference --check accepts")
    ap.add_argument("--sklearn", action="store_true", help="also time scikit-learn's NCA on the same states")
    ap.add_argument("--sklearn-max-iter", type=int, default=1, help="NCA iterations (default 1)")
    ap.add_argument("--no-numpy", action="store_true", help="skip the numpy evaluation (time NCA alone)")
    args = ap.parse_args()
    if args.repeat < 1:
        sys.exit("error: --repeat must be at least 1")

    s, s2 = read_table(args.states), read_table(args.next_states)
    actions = read_actions(args.actions)
    a = read_table(args.matrix)
    n = s.shape[0]
    if s2.shape != s.shape or actions.shape[0] != n:
        sys.exit(f"error: states {s.shape}, next states {s2.shape} and {actions.shape[0]} actions do not fit together")
    if not args.no_whiten:
        mean, t = whitening(s)
        s, s2 = (s - mean) @ t, (s2 - mean) @ t
    if a.shape[1] != s.shape[1] or not 1 <= a.shape[0] <= s.shape[1]:
        sys.exit(f"error: {args.matrix}: A is {a.shape[0]} x {a.shape[1]}, expected d x {s.shape[1]}")

    out = {}
    if not args.no_numpy:
        seconds = 0.0
        for _ in range(args.repeat):
            start = time.perf_counter()
            value, grad = objective(s, s2, actions, a, args.block_rows)
            seconds += time.perf_counter() - start
        out.update(value=value, gradient=grad.tolist(), seconds_per_evaluation=seconds / args.repeat)
        out["peak_rss_bytes"] = peak_rss_bytes()
        print(f"numpy peer: n = {n}, f = {float(value)!r}, {seconds / args.repeat:.4g} s per evaluation, "
              f"peak RSS {out['peak_rss_bytes'] / 2**20:.0f} MiB", file=sys.stderr)
        if args.check:
            out["check"] = check(value, grad, args.check, args.rtol)
            c = out["check"]
            print(f"against pp objective: value {c['value_relative_difference']:.2e}, gradient "
                  f"{c['gradient_relative_difference']:.2e} relative ({'agrees' if c['agrees'] else 'DISAGREES'} "
                  f"within {args.rtol:g})", file=sys.stderr)
    if args.sklearn:
        out["sklearn"] = sklearn_nca(s, actions, a.shape[0], args.sklearn_max_iter)
        out["peak_rss_bytes"] = peak_rss_bytes()
        print(f"sklearn NCA ({args.sklearn_max_iter} iteration(s)): {out['sklearn']['seconds']:.4g} s, "
              f"peak RSS so far {out['peak_rss_bytes'] / 2**20:.0f} MiB", file=sys.stderr)
    print(json.dumps(out))
    if "check" in out and not out["check"]["agrees"]:
        sys.exit(1)


if __name__ == "__main__":
    main()
