"""Measure the JIT cost of airspace's pairwise kernels: cold compile and warm cache reload.

Each measurement is a fresh subprocess that imports numba and ``airspace.kernels.api`` and makes
the first call of every public kernel entry point (``cpa``, ``conflicts_for_pairs``,
``detect_conflicts``, ``pairs_within`` horizontal and 3D), timing each step. "Cold" points
``NUMBA_CACHE_DIR`` at an empty directory, so everything compiles; "warm" reuses the directory
that the cold run filled, so numba loads machine code from its ``cache=True`` files. Runs
alternate cold and warm so machine load hits both alike; the table gives medians [min].

Usage::

    python tools/bench_jit.py [--reps 3]

Target: warm total (import plus first calls) under 2 s.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

CHILD = r"""
import json, time
t0 = time.perf_counter()
import numba  # noqa: F401
t1 = time.perf_counter()
import numpy as np
from airspace.kernels import api
t2 = time.perf_counter()
rng = np.random.default_rng(0)
pos = rng.uniform(0, 2000, (50, 3))
vel = rng.uniform(-50, 50, (50, 3))
out = {"import numba": t1 - t0, "import airspace.kernels.api": t2 - t1}
calls = {
    "cpa": lambda: api.cpa(pos, vel, pos[::-1], vel[::-1]),
    "conflicts_for_pairs": lambda: api.conflicts_for_pairs(
        pos, vel, pos[::-1], vel[::-1], 150.0, 30.0, 60.0),
    "detect_conflicts": lambda: api.detect_conflicts(pos, vel, 150.0, 30.0, 60.0),
    "pairs_within": lambda: api.pairs_within(pos, 500.0),
    "pairs_within 3D": lambda: api.pairs_within(pos, 500.0, horizontal=False),
}
for name, f in calls.items():
    t = time.perf_counter()
    f()
    out[name] = time.perf_counter() - t
out["total"] = time.perf_counter() - t0
print(json.dumps(out))
"""


def run(cache_dir: str) -> dict[str, float]:
    """Time one fresh subprocess with the given numba cache directory; return its steps [s]."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    res = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, check=True, capture_output=True, text=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    """Alternate cold and warm runs and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    cold, warm, files = [], [], 0
    for _ in range(args.reps):
        with tempfile.TemporaryDirectory(prefix="airspace-numba-") as d:
            cold.append(run(d))
            warm.append(run(d))
            files = sum(len(f) for _, _, f in os.walk(d))
    print(
        f"python {sys.version.split()[0]}, load {os.getloadavg()[0]:.2f}, "
        f"{args.reps} cold + {args.reps} warm fresh subprocesses, {files} cache files"
    )
    print()
    print("| step | cold [s] | warm [s] | cold / warm |")
    print("|---|---|---|---|")
    for key in cold[0]:
        c = [r[key] for r in cold]
        w = [r[key] for r in warm]
        mc, mw = statistics.median(c), statistics.median(w)
        print(f"| {key} | {mc:.3f} [{min(c):.3f}] | {mw:.3f} [{min(w):.3f}] | {mc / mw:.0f}x |")
    print()
    print("Median [min] seconds. Target: warm total < 2 s.")


if __name__ == "__main__":
    main()
