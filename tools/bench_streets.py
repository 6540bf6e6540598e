"""Street-traffic benchmark: 2,000 street-routed drones in Helsinki (worlds/helsinki_streets.yaml).

Each case runs in a fresh subprocess: a short warm-up run (numba cache, imports, city), then the
timed run, then the same traffic with only the dynamics (sensing, detection and the monitors at
a rate of once per run) as the baseline of the same process, as in ``tools/bench_engine.py``.
Printed per case: the real-time factor of the stepping (wall clock), the same from the process
CPU time (closer to what an idle machine gives when other jobs share it), the ratio full /
dynamics-only, the per-system cost and the peak resident memory.

    python tools/bench_streets.py                       # Helsinki, 2,000 drones, 120 s
    python tools/bench_streets.py --cases helsinki:2000,city:2000 --sim-s 60
    python tools/bench_streets.py --set fleets.0.building_guard=false   # without the guard

Shared machines are noisy: compare ratios from one run, and rerun before trusting an absolute
figure.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORLDS = {"helsinki": "helsinki_streets.yaml", "city": "city_streets.yaml"}
RATES = ("sense_every_s", "detect_every_s", "monitor_every_s", "encounter_every_s",
         "clearance_every_s")  # fmt: skip


#: Extra ``--set`` overrides of every run of a case (``--set``), e.g. the guard switched off.
EXTRA: list[str] = []


def _overrides(agents: int, sim_s: float, off: bool) -> list[str]:
    out = [f"fleets.0.count={agents}", "fleets.0.guidance=none", f"run.duration_s={sim_s}",
           *EXTRA]  # fmt: skip
    if off:  # dynamics only: every periodic system once per run
        out += [f"rates.{r}={sim_s}" for r in RATES]
    return out


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def child(world: str, agents: int, sim_s: float) -> None:
    """Run one case in this process and print a JSON line."""
    from airspace import runner
    from airspace.config import schema

    path = ROOT / "worlds" / WORLDS[world]
    runner.run(schema.load(path, _overrides(min(agents, 100), 2.0, False)), None)  # warm-up
    res = {}
    for label, off in (("full", False), ("base", True)):
        scn = schema.load(path, _overrides(agents, sim_s, off))
        c0, t0 = _cpu(), time.perf_counter()
        s = runner.run(scn, None)
        cpu, wall = _cpu() - c0, time.perf_counter() - t0
        step_cpu = cpu * sum(s.timings_s.values()) / max(wall, 1e-9)  # CPU share of stepping
        res[label] = {"rtf": s.realtime_factor, "wall_s": wall, "cpu_s": cpu,
                      "rtf_cpu": sim_s / max(step_cpu, 1e-9), "timings_s": s.timings_s,
                      "collisions": s.collisions, "los_events": s.los_events,
                      "peak_airborne": s.peak_airborne}  # fmt: skip
    res.update(world=world, agents=agents, sim_s=sim_s,
               peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
               load=os.getloadavg()[0])  # fmt: skip
    print(json.dumps(res))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", default="helsinki:2000")
    ap.add_argument("--sim-s", type=float, default=120.0)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="scenario override for every run, e.g. fleets.0.building_guard=false")
    args = ap.parse_args()
    EXTRA[:] = args.set
    if args.child is not None:
        w, n = args.child.split(":")
        child(w, int(n), args.sim_s)
        return
    results = []
    for case in args.cases.split(","):
        cmd = [sys.executable, __file__, "--child", case, "--sim-s", str(args.sim_s),
               *[f"--set={x}" for x in args.set]]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        results.append(r)
        f, b = r["full"], r["base"]
        print(f"{r['world']} {r['agents']:,} drones, {r['sim_s']:g} s: {f['rtf']:.1f}x real time "
              f"(CPU time {f['rtf_cpu']:.1f}x); dynamics only {b['rtf']:.1f}x (CPU "
              f"{b['rtf_cpu']:.1f}x); ratio full / dynamics-only {f['rtf'] / b['rtf']:.2f} "
              f"(CPU {f['rtf_cpu'] / b['rtf_cpu']:.2f}); peak airborne {f['peak_airborne']}, "
              f"building collisions {f['collisions']}, peak RSS {r['peak_rss_mb']:.0f} MB, "
              f"load average {r['load']:.1f}", flush=True)  # fmt: skip
    names = {k for r in results for k in r["full"]["timings_s"]}
    names = sorted(names, key=lambda k: -max(r["full"]["timings_s"].get(k, 0) for r in results))
    print()
    print("| system | " + " | ".join(f"{r['world']} {r['agents']:,} [ms/sim s]"
                                      for r in results) + " |")  # fmt: skip
    print("|---|" + "---|" * len(results))
    for k in names:
        cells = [f"{1000 * r['full']['timings_s'].get(k, 0) / r['sim_s']:.1f}" for r in results]
        print(f"| {k} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
