"""Benchmark airspace's conflict detection against BlueSky's own, on the same states.

Compares :func:`airspace.detect_conflicts` with BlueSky 1.1.1's C++ ``CStateBased`` and numpy
``StateBased`` detection (``bluesky-simulator`` from PyPI, imported, never copied), for
N = 200, 1,000 and 5,000 aircraft drawn as in the project's peer study of BlueSky: uniform in
a 20 km x 20 km box, altitude U(150, 600) m, ground speed U(40, 70) m/s, random heading, level
flight; look-ahead 60 s, rpz 150 m, hpz 30 m.

BlueSky is called the way ``ConflictDetection.update`` calls it,
``detect(ownship, intruder, rpz, hpz, dtlookahead)``, with one small object carrying the traffic
arrays its detection reads (``lat lon trk gs alt vs id ntraf``), so no sim node is started.
Its numpy ``StateBased`` runs with the Python geo helpers (``prefer_compiled`` is unset without
a settings file); the compiled helper of 1.1.1 returns wrong pairs (bluesky.md 4.3).

The box is placed at the equator by default. BlueSky's flat-earth distance scales east-west
offsets by the cosine of each pair's mean latitude, so away from the equator no planar frame
matches it exactly (at 52 N by ~0.4 %) and borderline pairs can differ; timings do not depend
on the latitude (``--lat0``).

Repetitions run round-robin over the methods in one process, so load on this shared machine
hits all methods alike; the table gives medians, minima in brackets, and ratios of medians.

Usage::

    python tools/bench_cd.py [--ns 200,1000,5000] [--reps 15,7,3] [--lat0 0.0] [--no-numpy]

Run with a Python that lacks BlueSky, it creates ``tools/.venv-bluesky`` (``python -m venv``,
``pip install bluesky-simulator==1.1.1 numba``, ``pip install --no-deps -e .`` of this repo: the
kernels need only numpy and numba) and re-executes itself there. ``AIRSPACE_BLUESKY_VENV``
overrides the venv's location.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
VENV = Path(os.environ.get("AIRSPACE_BLUESKY_VENV", REPO / "tools" / ".venv-bluesky"))
RE_M = 6371000.0  # BlueSky's earth radius in kwikdist [m]
R_H, H, LOOK = 150.0, 30.0, 60.0


def ensure_bluesky() -> None:
    """Re-exec inside tools/.venv-bluesky (creating it if needed) unless BlueSky imports."""
    try:
        import bluesky  # noqa: F401

        return
    except ImportError:
        pass
    if os.environ.get("AIRSPACE_BENCH_IN_VENV"):
        sys.exit("bench_cd: bluesky is still not importable inside tools/.venv-bluesky")
    python = VENV / "bin" / "python"
    if not python.exists():
        print(f"creating {VENV} (one time, a few minutes)", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        pip = [str(python), "-m", "pip", "install", "-q"]
        subprocess.run([*pip, "bluesky-simulator==1.1.1", "numba"], check=True)
        subprocess.run([*pip, "--no-deps", "-e", str(REPO)], check=True)
    env = {**os.environ, "AIRSPACE_BENCH_IN_VENV": "1"}
    os.execve(str(python), [str(python), __file__, *sys.argv[1:]], env)


class Traffic:
    """The traffic arrays BlueSky's detection reads, in its units (deg, m, m/s)."""

    def __init__(self, lat, lon, trk, gs, alt, vs):
        self.lat, self.lon, self.trk, self.gs, self.alt, self.vs = (
            np.ascontiguousarray(a, dtype=np.float64) for a in (lat, lon, trk, gs, alt, vs)
        )
        self.ntraf = len(lat)
        self.id = [f"AC{k:05d}" for k in range(self.ntraf)]


def draw(n: int, seed: int, lat0: float):
    """Return (Traffic, pos (n, 3), vel (n, 3)) for one seeded draw."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-10_000, 10_000, n), rng.uniform(-10_000, 10_000, n)
    alt, gs = rng.uniform(150, 600, n), rng.uniform(40, 70, n)
    trk = rng.uniform(0, 360, n)
    lat = lat0 + np.degrees(y / RE_M)
    lon = 4.37 + np.degrees(x / (RE_M * math.cos(math.radians(lat0))))
    traf = Traffic(lat, lon, trk, gs, alt, np.zeros(n))
    # Our frame, from the same lat/lon as BlueSky's kwikdist sees them.
    px = RE_M * np.radians(lon - 4.37) * math.cos(math.radians(lat0))
    py = RE_M * np.radians(lat - lat0)
    pos = np.column_stack([px, py, alt])
    t = np.radians(trk)
    vel = np.column_stack([gs * np.sin(t), gs * np.cos(t), np.zeros(n)])
    return traf, pos, vel


def unique_pairs(confpairs, ids) -> set[tuple[int, int]]:
    """Map BlueSky's ordered (id, id) conflict pairs to unique (row, row) pairs, row < row."""
    row = {a: k for k, a in enumerate(ids)}
    return {tuple(sorted((row[a], row[b]))) for a, b in confpairs}


def methods_for(traf, pos, vel, numpy_too: bool) -> dict:
    """Return the timed callables, by name, for one draw."""
    from bluesky.traffic.asas import cstatebased
    from bluesky.traffic.asas.statebased import StateBased

    import airspace

    n = traf.ntraf
    rpz, hpz, look = np.full(n, R_H), np.full(n, H), np.full(n, LOOK)
    methods = {
        "airspace": lambda: airspace.detect_conflicts(pos, vel, R_H, H, LOOK),
        "CStateBased": lambda: cstatebased.detect(traf, traf, rpz, hpz, look),
    }
    if numpy_too:
        # detect() does not read self; no ConflictDetection entity (and no sim) is needed.
        methods["StateBased"] = lambda: StateBased.detect(None, traf, traf, rpz, hpz, look)
    return methods


def main() -> None:
    """Run the benchmark and print the table."""
    ensure_bluesky()
    import numba

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ns", default="200,1000,5000")
    ap.add_argument("--reps", default="15,7,3", help="repetitions per N (last value repeats)")
    ap.add_argument("--lat0", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-numpy", action="store_true", help="skip numpy StateBased (slow, GBs)")
    args = ap.parse_args()
    ns = [int(s) for s in args.ns.split(",")]
    reps = [int(s) for s in args.reps.split(",")]
    reps += [reps[-1]] * (len(ns) - len(reps))

    print(
        f"python {sys.version.split()[0]}, numpy {np.__version__}, numba {numba.__version__}, "
        f"threads {numba.get_num_threads()}, load {os.getloadavg()[0]:.2f}"
    )
    print(f"lookahead {LOOK} s, rpz {R_H} m, hpz {H} m, box 20 km at lat0={args.lat0}")

    rows = []
    for n, rep in zip(ns, reps, strict=True):
        traf, pos, vel = draw(n, args.seed + n, args.lat0)
        methods = methods_for(traf, pos, vel, not args.no_numpy)
        results = {name: f() for name, f in methods.items()}  # warm-up, and the pair sets
        times = {name: [] for name in methods}
        for _ in range(rep):
            for name, f in methods.items():
                t0 = time.perf_counter()
                f()
                times[name].append(time.perf_counter() - t0)
        ours = results["airspace"]
        ours_set = set(zip(ours.i.tolist(), ours.j.tolist(), strict=True))
        c_set = unique_pairs(results["CStateBased"][0], traf.id)
        row = {"n": n, "rep": rep, "times": times, "pairs": len(ours_set), "c_pairs": len(c_set)}
        row["same_as_c"] = ours_set == c_set
        row["diff_c"] = len(ours_set ^ c_set)
        if "StateBased" in results:
            s_set = unique_pairs(results["StateBased"][0], traf.id)
            row["s_pairs"], row["diff_s"] = len(s_set), len(ours_set ^ s_set)
        rows.append(row)
        med = {k: statistics.median(v) for k, v in times.items()}
        print(
            f"  N={n}: " + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in med.items()),
            file=sys.stderr,
        )

    names = list(rows[0]["times"])
    print()
    head = ["N", "reps"] + [f"{k} [ms]" for k in names]
    head += [f"{k}/airspace" for k in names[1:]] + ["unique pairs", "= CStateBased"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for row in rows:
        med = {k: statistics.median(v) for k, v in row["times"].items()}
        cells = [f"{row['n']:,}", str(row["rep"])]
        cells += [f"{med[k] * 1e3:.3g} [{min(row['times'][k]) * 1e3:.3g}]" for k in names]
        cells += [f"{med[k] / med['airspace']:.1f}x" for k in names[1:]]
        cells.append(f"{row['pairs']:,}")
        same = "yes" if row["same_as_c"] else f"NO ({row['diff_c']} differ)"
        if "s_pairs" in row:
            diff = row["diff_s"]
            same += f"; StateBased {'equal' if diff == 0 else f'{diff} differ'}"
        cells.append(same)
        print("| " + " | ".join(cells) + " |")
    print()
    print("Times: median [min] per call. Ratios: median / median, same round-robin run.")
    for r in rows:
        n = r["n"]
        c_rate = n * (n - 1) / statistics.median(r["times"]["CStateBased"])
        a_rate = n * (n - 1) / 2 / statistics.median(r["times"]["airspace"])
        print(
            f"N={n}: CStateBased {c_rate:.2e} ordered pairs/s (it evaluates all N(N-1)); "
            f"airspace {a_rate:.2e} unique pairs/s equivalent (N(N-1)/2 over its time)"
        )


if __name__ == "__main__":
    main()
