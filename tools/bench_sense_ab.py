"""A/B benchmark of the sensing systems: this checkout against another one (CPU time).

The same traffic (``worlds/city.yaml``, ``--agents`` aircraft, guidance ``none``, the default
sensors) runs in a fresh subprocess per repeat, alternating between the checkouts
(A, B, A, B, ...), each after a warm-up run in the same process. Time is **process CPU time**:
the child replaces ``time.perf_counter`` with ``time.process_time`` before the engine is
imported, so the World's per-system timings are CPU seconds and a busy machine (other work on
the other core) inflates them far less than wall time. Sensing is the sum of the SENSE systems
that build the tracks: ``sense_tracks`` in a checkout before the sensor seam,
``sense_candidates`` + one system per sensor + ``merge_observations`` after it. Printed: per
repeat and checkout, the sensing and whole-step CPU milliseconds per simulated second, then
the median of each and the ratios B / A.

    python tools/bench_sense_ab.py --other /path/to/older/checkout
    python tools/bench_sense_ab.py --other ../old --agents 1000 --sim-s 20 --repeats 4
    python tools/bench_sense_ab.py --this ../new --other ../old   # two fixed checkouts
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _benchlib import package_roots

ROOT = Path(__file__).resolve().parents[1]
SENSING = ("sense_tracks", "sense_candidates", "sense_visual", "sense_transponder",
           "sense_radar", "sense_remote_id", "merge_observations")  # fmt: skip


def child(agents: int, sim_s: float) -> None:
    time.perf_counter = time.process_time  # the World's timings become CPU time
    from airspace import runner
    from airspace.config import schema

    world = Path.cwd() / "worlds" / "city.yaml"
    base = ["fleets.0.guidance=none"]
    runner.run(schema.load(world, [*base, "fleets.0.count=100", "run.duration_s=3"]), None)
    scn = schema.load(world, [*base, f"fleets.0.count={agents}", f"run.duration_s={sim_s}"])
    t0 = time.process_time()
    s = runner.run(scn, None)
    cpu = time.process_time() - t0
    sense = sum(v for k, v in s.timings_s.items() if k in SENSING)
    print(json.dumps({"sense_s": sense, "step_s": sum(s.timings_s.values()), "run_cpu_s": cpu,
                      "los": s.los_events, "timings_s": s.timings_s}))  # fmt: skip


def run_one(checkout: Path, agents: int, sim_s: float) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(str(p) for p in package_roots(checkout))
    env["NUMBA_CACHE_DIR"] = str(checkout / ".numba_cache")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(agents), "--sim-s",
           str(sim_s)]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=checkout, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--other", type=Path, help="checkout B")
    ap.add_argument("--this", type=Path, default=ROOT, help="checkout A (default: this one)")
    ap.add_argument("--agents", type=int, default=1000)
    ap.add_argument("--sim-s", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.child, args.sim_s)
        return
    if args.other is None:
        ap.error("--other: the checkout to compare against is required")
    sides = {"A": args.this.resolve(), "B": args.other.resolve()}
    res: dict[str, list[dict]] = {"A": [], "B": []}
    for i in range(args.repeats):
        for name, path in sides.items():
            r = run_one(path, args.agents, args.sim_s)
            res[name].append(r)
            print(f"repeat {i + 1} {name}: sensing {1000 * r['sense_s'] / args.sim_s:7.1f} "
                  f"CPU ms/sim s, all systems {1000 * r['step_s'] / args.sim_s:7.1f}, "
                  f"run {r['run_cpu_s']:.1f} CPU s, los {r['los']}", flush=True)  # fmt: skip
    med = {n: {k: statistics.median(r[k] for r in rs) for k in ("sense_s", "step_s")}
           for n, rs in res.items()}  # fmt: skip
    print(f"A = {sides['A']}\nB = {sides['B']}")
    for k, label in (("sense_s", "sensing"), ("step_s", "all systems")):
        a, b = med["A"][k], med["B"][k]
        print(f"median {label}: A {1000 * a / args.sim_s:.1f}, B {1000 * b / args.sim_s:.1f} "
              f"CPU ms/sim s; A / B = {a / b:.2f}")
    for n in ("A", "B"):  # per-system medians of the sensing systems
        names = sorted({k for r in res[n] for k in r["timings_s"] if k in SENSING})
        per = {k: statistics.median(r["timings_s"].get(k, 0) for r in res[n]) for k in names}
        cells = ", ".join(f"{k} {1000 * v / args.sim_s:.1f}" for k, v in per.items())
        print(f"{n}: {cells}")


if __name__ == "__main__":
    main()
