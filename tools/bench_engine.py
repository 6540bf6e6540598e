"""Engine benchmark: per-system cost and real-time factor (worlds/city.yaml, the scaling world).

For each case (200 and 2,000 aircraft on ``worlds/city.yaml``; 10,000 on the scaling world
``worlds/city_100k.yaml`` at its density, 9.5 km x 9.5 km, since 10,000 helicopters do not fit
conflict-free into city.yaml's 8 km with its separation) the scenario runs in a fresh
subprocess (so its peak memory is its own): a warm-up run first (numba cache loaded, city
built), then the timed run, then the same traffic with only the dynamics (sensing, detection
and monitors at a rate of once per run) as the in-process baseline. Printed per case: the
world and its peak airborne count, milliseconds of wall time per simulated second for every
system (full run / dynamics only), the real-time factors (every step of the run, the first one
too), the cost ratio full / dynamics-only (dynamics only's real-time factor over the full run's;
short runs, where the first step's spawning weighs most, can give less than 1), and the peak
resident memory of the process (warm-up and baseline included).

    python tools/bench_engine.py                  # all three cases
    python tools/bench_engine.py --cases 200 --sim-s 120
    python tools/bench_engine.py --reps 3 --code /tmp/old-tree   # medians, beside another tree
    python tools/bench_engine.py --cases 10000 --city-rates      # 10,000 at city.yaml's rates
    python tools/bench_engine.py --cases 200 --guidance avoidance --sim-s 600  # the main job

Every case flies ``guidance: none`` (the engine's own cost) unless ``--guidance`` names a plugin
for it: ``--cases 200 --guidance avoidance --sim-s 600`` is the main job of the quick start
(``worlds/city.yaml`` as shipped); its dynamics-only baseline still calls the plugin at every
step, on the tracks the single sensing step left.

With ``--reps`` every figure is the median of that many runs (the range in brackets), and the
per-system table holds medians of this tree's runs; ``--code`` runs the same cases (this
script, these worlds) on another source tree's ``airspace`` alternately with this one, case by
case, so that the drift of a shared machine's speed falls on both alike.

The machines this runs on are shared and noisy: compare ratios, and rerun before trusting an
absolute number.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time
from functools import partial
from pathlib import Path

from _benchlib import add_pairing_args, alternate, run_child, span

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    # agents: (sense, detect, monitor, encounters, clearance) every_s, simulated seconds
    200: ((0.5, 0.5, 0.2, 1.0, 2.0), 120.0),
    2000: ((0.5, 0.5, 0.2, 1.0, 2.0), 60.0),
    10000: ((1.0, 1.0, 0.5, 5.0, 10.0), 30.0),
}
#: The world of each case and its own overrides. 10,000 helicopters do not fit into
#: city.yaml's 8 km x 8 km with its 300 m / 60 m separation (departures are conflict-free, so
#: fewer than 2,000 get airborne there): that case flies the scaling world at its density, 111
#: aircraft per km^2 over 9.5 km x 9.5 km with a drone-sized 80 m / 20 m cylinder.
WORLDS = {
    200: ("city.yaml", []),
    2000: ("city.yaml", []),
    10000: ("city_100k.yaml", ["city.extent_m=[9490,9490]"]),
}


def _overrides(agents: int, rates, sim_s: float, case: int | None = None,
               guidance: str = "none") -> list[str]:  # fmt: skip
    """The overrides of ``agents`` aircraft in the world of ``case`` (default: ``agents``)."""
    sense, detect, monitor, enc, clear = rates
    return [
        *WORLDS[agents if case is None else case][1],
        f"fleets.0.count={agents}",
        f"fleets.0.guidance={guidance}",  # none: the engine's own cost
        f"run.duration_s={sim_s}",
        f"rates.sense_every_s={sense}",
        f"rates.detect_every_s={detect}",
        f"rates.monitor_every_s={monitor}",
        f"rates.encounter_every_s={enc}",
        f"rates.clearance_every_s={clear}",
    ]


#: ``--city-rates``: every case at the rates of ``worlds/city.yaml`` (the 200 case's)
CITY_RATES = CASES[200][0]


def _rates(agents: int, city_rates: bool):
    return CITY_RATES if city_rates else CASES[agents][0]


def child(agents: int, sim_s: float, city_rates: bool = False, guidance: str = "none") -> None:
    """Run one case in this process and print a JSON line."""
    from airspace import runner
    from airspace.config import schema

    rates = _rates(agents, city_rates)
    world = ROOT / "worlds" / WORLDS[agents][0]
    warm = schema.load(world, _overrides(min(agents, 200), rates, 5.0, case=agents,
                                         guidance=guidance))  # fmt: skip
    runner.run(warm, None)  # numba cache, imports
    full = schema.load(world, _overrides(agents, rates, sim_s, guidance=guidance))
    t0 = time.perf_counter()
    s_full = runner.run(full, None)
    wall_full = time.perf_counter() - t0
    off = (sim_s,) * 5
    base = schema.load(world, _overrides(agents, off, sim_s, guidance=guidance))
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
                "peak_airborne": s_full.peak_airborne,
                "world": WORLDS[agents][0],
            }
        )
    )


def run_case(code: Path, n: int, sim_s: float, city_rates: bool = False,
             guidance: str = "none") -> dict:  # fmt: skip
    """One case in a fresh process that imports airspace from source tree ``code`` (this
    script and its worlds, so that every tree runs the same cases)."""
    extra = (["--city-rates"] if city_rates else []) + ["--guidance", guidance]
    return run_child(__file__, ["--child", str(n), "--sim-s", str(sim_s), *extra], code,
                     f"case {n}")  # fmt: skip


def _median_run(runs: list[dict]) -> dict:
    """One result whose figures are the medians of ``runs`` (per system too)."""
    med = statistics.median
    out = dict(runs[0])
    for key in ("rtf", "rtf_dynamics_only", "peak_rss_mb"):
        out[key] = med(r[key] for r in runs)
    for key in ("timings_s", "timings_base_s"):
        out[key] = {k: med(r[key].get(k, 0.0) for r in runs) for k in runs[0][key]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", default="200,2000,10000")
    ap.add_argument("--sim-s", type=float, default=None, help="override simulated seconds")
    add_pairing_args(ap)
    ap.add_argument("--city-rates", action="store_true",
                    help="every case at worlds/city.yaml's rates (sense 0.5 s, monitor 0.2 s)")  # fmt: skip
    ap.add_argument("--guidance", default="none",
                    help="the fleet's guidance plugin (default none: the engine's own cost)")  # fmt: skip
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.child, args.sim_s or CASES[args.child][1], args.city_rates, args.guidance)
        return
    codes = [ROOT, *(c.resolve() for c in args.code)]
    results = []  # the table: medians of this tree's runs
    for n in (int(x) for x in args.cases.split(",")):
        sim_s = args.sim_s or CASES[n][1]
        runs = alternate(codes, args.reps, partial(run_case, n=n, sim_s=sim_s,
                                                   city_rates=args.city_rates,
                                                   guidance=args.guidance))  # fmt: skip
        for code in codes:
            rs = runs[code]
            f = [r["rtf"] for r in rs]
            b = [r["rtf_dynamics_only"] for r in rs]
            ratio = statistics.median(r["rtf_dynamics_only"] / r["rtf"] for r in rs)
            rng, brng = span(f), span(b)
            label = f"{code}: " if len(codes) > 1 else ""
            many = f", median of {len(rs)} runs" if len(rs) > 1 else ""
            air = max(r.get("peak_airborne", 0) for r in rs)
            world = rs[0].get("world", "city.yaml")
            print(f"{label}{n:>6} agents ({world}, peak airborne {air:,}){many}: "
                  f"{statistics.median(f):.1f}x real time{rng} "
                  f"(dynamics only {statistics.median(b):.1f}x{brng}, cost ratio {ratio:.1f}), "
                  f"peak RSS {max(r['peak_rss_mb'] for r in rs):.0f} MB", flush=True)  # fmt: skip
        results.append(_median_run(runs[ROOT]))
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
        "sense {}/detect {}/monitor {} s".format(*_rates(r["agents"], args.city_rates)[:3])
        for r in results
    )
    print(f"| rates | {rates} |")
    print(f"| guidance | {' | '.join(args.guidance for _ in results)} |")


if __name__ == "__main__":
    main()
