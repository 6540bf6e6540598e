"""Street-traffic benchmark: 2,000 street-routed drones in Helsinki (worlds/helsinki_streets.yaml).

Each case runs in a fresh subprocess: a short warm-up run (numba cache, imports, city), then the
timed run, then the same traffic with only the dynamics (sensing, detection and the monitors at
a rate of once per run) as the baseline of the same process, as in ``tools/bench_engine.py``.
Printed per case: the real-time factor of the stepping (wall clock), the same from the process
CPU time (closer to what an idle machine gives when other jobs share it), the cost of the full
run over that of dynamics only (the inverse ratio of their real-time factors), the per-system
cost and the peak resident memory.

    python tools/bench_streets.py                       # Helsinki, 2,000 drones, 120 s
    python tools/bench_streets.py --cases helsinki:2000,city:2000 --sim-s 60
    python tools/bench_streets.py --set fleets.0.building_guard=false   # without the guard
    python tools/bench_streets.py --reps 3 --code /tmp/old-tree   # medians, beside another tree

With ``--reps`` every figure is the median of that many runs (the range in brackets) and the
per-system table holds medians of this tree's runs; ``--code`` runs the same cases (this
script, these worlds) on another source tree's ``airspace`` alternately with this one, case by
case.

Shared machines are noisy: compare ratios from one run, and rerun before trusting an absolute
figure.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import time
from functools import partial
from pathlib import Path

from _benchlib import add_pairing_args, alternate, run_child, span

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


def run_case(code: Path, case: str, sim_s: float, extra: list[str]) -> dict:
    """One case in a fresh process that imports airspace from source tree ``code`` (this
    script and its worlds, so that every tree runs the same cases)."""
    args = ["--child", case, "--sim-s", str(sim_s), *[f"--set={x}" for x in extra]]
    return run_child(__file__, args, code, f"case {case}")


def _line(label: str, runs: list[dict]) -> str:
    """The summary line of one case and code over its runs (medians, with the range)."""
    def med(f) -> float:
        return statistics.median(f(r) for r in runs)

    def full(k):
        return lambda r: r["full"][k]

    def base(k):
        return lambda r: r["base"][k]

    r0 = runs[0]
    n = f", median of {len(runs)} runs [range]" if len(runs) > 1 else ""
    return (f"{label}{r0['world']} {r0['agents']:,} drones, {r0['sim_s']:g} s{n}: "
            f"{med(full('rtf')):.1f}x real time{span(map(full('rtf'), runs))} (CPU time "
            f"{med(full('rtf_cpu')):.1f}x{span(map(full('rtf_cpu'), runs))}); dynamics only "
            f"{med(base('rtf')):.1f}x{span(map(base('rtf'), runs))} "
            f"(CPU {med(base('rtf_cpu')):.1f}x); "
            f"cost full / dynamics-only {med(lambda r: r['base']['rtf'] / r['full']['rtf']):.2f} "
            f"(CPU {med(lambda r: r['base']['rtf_cpu'] / r['full']['rtf_cpu']):.2f}); peak "
            f"airborne {r0['full']['peak_airborne']}, building collisions "
            f"{max(r['full']['collisions'] for r in runs)}, peak RSS "
            f"{max(r['peak_rss_mb'] for r in runs):.0f} MB, load average "
            f"{min(r['load'] for r in runs):.1f}-{max(r['load'] for r in runs):.1f}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", default="helsinki:2000")
    ap.add_argument("--sim-s", type=float, default=120.0)
    add_pairing_args(ap)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="scenario override for every run, e.g. fleets.0.building_guard=false")
    args = ap.parse_args()
    EXTRA[:] = args.set
    if args.child is not None:
        w, n = args.child.split(":")
        child(w, int(n), args.sim_s)
        return
    codes = [ROOT, *(c.resolve() for c in args.code)]
    results = []  # the medians' tables: the first code's runs
    for case in args.cases.split(","):
        runs = alternate(codes, args.reps,
                         partial(run_case, case=case, sim_s=args.sim_s, extra=args.set))
        for code in codes:
            label = f"{code}: " if len(codes) > 1 else ""
            print(_line(label, runs[code]), flush=True)
        mine = runs[ROOT]
        results.append({**mine[0], "full": {**mine[0]["full"], "timings_s": {
            k: statistics.median(r["full"]["timings_s"].get(k, 0.0) for r in mine)
            for k in mine[0]["full"]["timings_s"]}}})  # fmt: skip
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
