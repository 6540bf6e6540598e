"""Engine benchmark: per-system cost and real-time factor on worlds/city.yaml.

For each case (200, 2,000 and 10,000 aircraft) the scenario runs in a fresh subprocess (so its
peak memory is its own): a warm-up run first (numba cache loaded, city built), then the timed
run, then the same traffic with only the dynamics (sensing, detection and monitors at a rate of
once per run) as the in-process baseline. Printed per case: milliseconds of wall time per
simulated second for every system (full run / dynamics only), the real-time factor, the ratio
full / dynamics-only, and the peak resident memory.

    python tools/bench_engine.py                  # all three cases
    python tools/bench_engine.py --cases 200 --sim-s 120

The machines this runs on are shared and noisy: compare ratios, and rerun before trusting an
absolute number.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    # agents: (sense, detect, monitor, encounters, clearance) every_s, simulated seconds
    200: ((0.5, 0.5, 0.2, 1.0, 2.0), 120.0),
    2000: ((0.5, 0.5, 0.2, 1.0, 2.0), 60.0),
    10000: ((1.0, 1.0, 0.5, 5.0, 10.0), 30.0),
}


def _overrides(agents: int, rates, sim_s: float) -> list[str]:
    sense, detect, monitor, enc, clear = rates
    return [
        f"fleets.0.count={agents}",
        "fleets.0.guidance=none",  # the engine's own cost; the main job's plugin is measured apart
        f"run.duration_s={sim_s}",
        f"rates.sense_every_s={sense}",
        f"rates.detect_every_s={detect}",
        f"rates.monitor_every_s={monitor}",
        f"rates.encounter_every_s={enc}",
        f"rates.clearance_every_s={clear}",
    ]


def child(agents: int, sim_s: float) -> None:
    """Run one case in this process and print a JSON line."""
    from airspace import runner
    from airspace.config import schema

    rates, _ = CASES[agents]
    world = ROOT / "worlds" / "city.yaml"
    warm = schema.load(world, _overrides(min(agents, 200), rates, 5.0))
    runner.run(warm, None)  # numba cache, imports
    full = schema.load(world, _overrides(agents, rates, sim_s))
    t0 = time.perf_counter()
    s_full = runner.run(full, None)
    wall_full = time.perf_counter() - t0
    off = (sim_s,) * 5
    base = schema.load(world, _overrides(agents, off, sim_s))
    t0 = time.perf_counter()
    s_base = runner.run(base, None)
    wall_base = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "agents": agents,
                "sim_s": sim_s,
                "rtf": s_full.realtime_factor,
                "rtf_dynamics_only": s_base.realtime_factor,
                "wall_full_s": wall_full,
                "wall_base_s": wall_base,
                "timings_s": s_full.timings_s,
                "timings_base_s": s_base.timings_s,
                "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                "los_events": s_full.los_events,
            }
        )
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", default="200,2000,10000")
    ap.add_argument("--sim-s", type=float, default=None, help="override simulated seconds")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.child, args.sim_s or CASES[args.child][1])
        return
    results = []
    for n in (int(x) for x in args.cases.split(",")):
        sim_s = args.sim_s or CASES[n][1]
        cmd = [sys.executable, __file__, "--child", str(n), "--sim-s", str(sim_s)]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
        results.append(json.loads(out.stdout.strip().splitlines()[-1]))
        r = results[-1]
        print(
            f"{n:>6} agents: {r['rtf']:.1f}x real time (dynamics only {r['rtf_dynamics_only']:.1f}x,"
            f" ratio {r['rtf_dynamics_only'] / r['rtf']:.1f}), peak RSS {r['peak_rss_mb']:.0f} MB",
            flush=True,
        )
    names = sorted(
        {k for r in results for k in r["timings_s"]},
        key=lambda k: -max(r["timings_s"].get(k, 0) / r["sim_s"] for r in results),
    )
    head = "| system | " + " | ".join(
        f"{r['agents']:,} agents [ms/sim s] full / dynamics only" for r in results
    ) + " |"
    print()
    print(head)
    print("|---|" + "---|" * len(results))

    def ms(r, key, k):
        return 1000 * r[key].get(k, 0) / r["sim_s"]

    for k in names:
        cells = [f"{ms(r, 'timings_s', k):.2f} / {ms(r, 'timings_base_s', k):.2f}" for r in results]
        print(f"| {k} | " + " | ".join(cells) + " |")
    tot = [f"{1000 * sum(r['timings_s'].values()) / r['sim_s']:.1f} / "
           f"{1000 * sum(r['timings_base_s'].values()) / r['sim_s']:.1f}" for r in results]
    print("| **all systems** | " + " | ".join(tot) + " |")
    wall = [f"{1000 / r['rtf']:.1f} / {1000 / r['rtf_dynamics_only']:.1f}" for r in results]
    print("| **stepping, wall** | " + " | ".join(wall) + " |")  # systems and the step loop
    print("| **real-time factor** | " + " | ".join(f"{r['rtf']:.1f}x" for r in results) + " |")
    print(
        "| dynamics only | " + " | ".join(f"{r['rtf_dynamics_only']:.1f}x" for r in results) + " |"
    )
    print("| peak RSS | " + " | ".join(f"{r['peak_rss_mb']:.0f} MB" for r in results) + " |")
    rates = " | ".join(
        "sense {}/detect {}/monitor {} s".format(*CASES[r["agents"]][0][:3]) for r in results
    )
    print(f"| rates | {rates} |")


if __name__ == "__main__":
    main()
