#!/usr/bin/env bash
# `pp objective` (exact) against the numpy peer on the same files, back to back for each n:
#
#   benches/peers/compare.sh 1000 3000 10000        # PYTHON=... to choose the interpreter
#
# For each n it writes the data of docs/performance.md ("Beside numpy and scikit-learn") into a
# temporary directory, runs `pp objective --mass 1 --no-whiten` under /usr/bin/time (peak memory),
# then the peer with `--check` against pp's output (exit 1 if they disagree). Needs numpy.
set -euo pipefail
cd "$(dirname "$0")/../.."
PYTHON=${PYTHON:-python3}
cargo build --release -q -p pp-cli
PP=$PWD/target/release/pp
PEER=$PWD/benches/peers/numpy_peer.py
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
for n in "$@"; do
  "$PYTHON" - "$n" <<'PY'
import sys
import numpy as np
n = int(sys.argv[1])
rng = np.random.default_rng(7)
S = rng.standard_normal((n, 8))
S2 = 0.95 * S + 0.1 * np.roll(S, -1, axis=1) + 0.1 * rng.standard_normal((n, 8))
np.save("S.npy", S); np.save("S2.npy", S2); np.save("a.npy", np.arange(n) % 3); np.save("M.npy", np.eye(2, 8))
PY
  echo "== n = $n (load average $(cut -d' ' -f1 /proc/loadavg))"
  files=(--states S.npy --next-states S2.npy --actions a.npy --matrix M.npy --no-whiten)
  /usr/bin/time -f "pp: peak RSS %M KiB" "$PP" objective "${files[@]}" --mass 1 --repeat 2 > pp.json
  "$PYTHON" -c "import json; d = json.load(open('pp.json')); print('pp: f =', repr(d['value']), '|', d['seconds_per_evaluation'], 's per evaluation')"
  "$PYTHON" "$PEER" "${files[@]}" --repeat 1 --check pp.json > peer.json
done
