"""Scaling curve: cost per aircraft from 1,000 to 100,000 aircraft at one traffic density.

Every case is ``worlds/city.yaml`` (procedural street-grid city, helicopters on random
origin-destination routes) with the city's side scaled so that the traffic density stays that
of 100,000 aircraft over 30 km x 30 km (111 per km^2): 1,000 aircraft fly over 3 km x 3 km,
10,000 over 9.5 km, 100,000 over 30 km (about 110,000 buildings). Guidance ``none`` (the engine's
own cost; plugins are measured by ``tools/bench_bluesky.py``), the rates of the 10,000-aircraft
case of ``tools/bench_engine.py`` (sensing and track conflicts every 1 s, separation monitor
every 0.5 s, encounter prediction every 5 s, building clearance every 10 s) and a separation
cylinder of 160 m / 32 m (see ``SEPARATION``). The CSV says how many aircraft were airborne.

Each case runs in a fresh subprocess (its peak memory is its own): the world is built, then
stepped for ``--sim-s`` simulated seconds; a small warm-up run before it loads the compiled
kernels. Written: ``--out`` (default ``tools/scaling``) ``scaling.csv`` (one row per case: real-time
factor, wall microseconds per aircraft per simulated second, per-system milliseconds per
simulated second, peak RSS) and ``scaling.png`` (cost per aircraft and real-time factor
against N).

    python tools/bench_scaling.py                           # 1k, 2k, 5k, 10k, 20k, 50k, 100k
    python tools/bench_scaling.py --ns 1000,10000 --sim-s 5

Runs are sized for a shared 2-core machine (seconds of simulated time); compare the per-aircraft
costs of one run, and read the load average the script prints.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DENSITY_PER_KM2 = 100_000 / 900.0
RATES = {  # every_s
    "sense_every_s": 1.0,
    "detect_every_s": 1.0,
    "monitor_every_s": 0.5,
    "encounter_every_s": 5.0,
    "clearance_every_s": 10.0,
}

# The smallest cylinder the NMAC one (500 ft / 100 ft) fits in: at 111 aircraft per km^2 in four
# cruise layers, city.yaml's 300 m / 60 m cylinder holds about eight others around a random
# point of the same layer, so most of the initial traffic could not depart free of conflict.
SEPARATION = {"horizontal_m": 160.0, "vertical_m": 32.0}


def side_m(n: int) -> float:
    """City side [m] holding ``n`` aircraft at the reference density (rounded to 10 m)."""
    return round(math.sqrt(n / DENSITY_PER_KM2) * 1000.0, -1)


def overrides(n: int, sim_s: float) -> list[str]:
    s = side_m(n)
    return [
        f"fleets.0.count={n}",
        "fleets.0.guidance=none",
        f"run.duration_s={sim_s}",
        f"city.extent_m=[{s},{s}]",
        *(f"rates.{k}={v}" for k, v in RATES.items()),
        *(f"separation.{k}={v}" for k, v in SEPARATION.items()),
    ]


def child(n: int, sim_s: float) -> dict:
    from airspace import runner
    from airspace.config import schema

    world = ROOT / "worlds" / "city.yaml"
    runner.run(schema.load(world, overrides(1000, 2.0)), None)  # compiled kernels, imports
    t0 = time.perf_counter()
    s = runner.run(schema.load(world, overrides(n, sim_s)), None)
    return {
        "agents": n,
        "side_m": side_m(n),
        "sim_s": s.sim_seconds,
        "rtf": s.realtime_factor,
        "build_s": s.build_seconds,
        "total_wall_s": time.perf_counter() - t0,
        "peak_airborne": s.peak_airborne,
        "timings_s": s.timings_s,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["agents"] for r in rows]
    us = [r["us_per_agent_sim_s"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(n, us, "o-")
    ax[0].set_xscale("log")
    ax[0].set_ylim(0, max(us) * 1.2)
    ax[0].set_xlabel("aircraft")
    ax[0].set_ylabel("wall µs per aircraft per simulated s")
    ax[0].set_title("cost per aircraft (flat = linear scaling)")
    ax[0].grid(alpha=0.3)
    ax[1].plot(n, [r["rtf"] for r in rows], "o-")
    ax[1].axhline(0.3, color="grey", ls="--", lw=1)
    ax[1].set_xscale("log")
    ax[1].set_yscale("log")
    ax[1].set_xlabel("aircraft")
    ax[1].set_ylabel("real-time factor")
    ax[1].set_title("real-time factor (dashed: 0.3x)")
    ax[1].grid(alpha=0.3, which="both")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--ns", default="1000,2000,5000,10000,20000,50000,100000")
    ap.add_argument("--sim-s", type=float, default=None,
                    help="simulated seconds per case (default 10 s, 5 s from 50,000)")  # fmt: skip
    ap.add_argument("--out", type=Path, default=ROOT / "tools" / "scaling")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child, args.sim_s)))
        return
    ns = [int(x) for x in args.ns.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"{stamp}, {os.cpu_count()} cores, load average {load0:.2f} at start", flush=True)
    rows = []
    for n in ns:
        sim_s = args.sim_s or (10.0 if n < 50_000 else 5.0)
        cmd = [sys.executable, __file__, "--child", str(n), "--sim-s", str(sim_s)]
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
        if out.returncode != 0:
            sys.exit(f"bench_scaling: N={n} failed:\n{out.stderr[-3000:]}")
        r = json.loads(out.stdout.strip().splitlines()[-1])
        r["us_per_agent_sim_s"] = 1e6 / (r["rtf"] * n)
        rows.append(r)
        top = sorted(r["timings_s"].items(), key=lambda kv: -kv[1])[:4]
        print(
            f"{n:>7,} aircraft, {r['side_m'] / 1000:.1f} km: {r['rtf']:.2f}x real time, "
            f"{r['us_per_agent_sim_s']:.1f} us/aircraft/sim s, build {r['build_s']:.0f} s, "
            f"peak RSS {r['peak_rss_mb']:.0f} MB; "
            + ", ".join(f"{k} {1000 * v / r['sim_s']:.0f}" for k, v in top)
            + " ms/sim s",
            flush=True,
        )
    load1 = os.getloadavg()[0]
    names = sorted({k for r in rows for k in r["timings_s"]})
    tmp = args.out / "scaling.csv.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["agents", "side_m", "sim_s", "realtime_factor", "us_per_agent_sim_s",
                    "peak_rss_mb", "build_s", *(f"{k}_ms_per_sim_s" for k in names)])  # fmt: skip
        for r in rows:
            w.writerow([r["agents"], r["side_m"], r["sim_s"], f"{r['rtf']:.4f}",
                        f"{r['us_per_agent_sim_s']:.2f}", f"{r['peak_rss_mb']:.0f}",
                        f"{r['build_s']:.1f}",
                        *(f"{1000 * r['timings_s'].get(k, 0.0) / r['sim_s']:.2f}"
                          for k in names)])  # fmt: skip
    os.replace(tmp, args.out / "scaling.csv")
    title = (f"worlds/city.yaml at {DENSITY_PER_KM2:.0f} aircraft/km², guidance none; {stamp}, "
             f"{os.cpu_count()} shared cores, load {load0:.1f}..{load1:.1f}")  # fmt: skip
    plot(rows, args.out / "scaling.png", title)
    print(f"load average {load1:.2f} at end; wrote {args.out}/scaling.csv and scaling.png")


if __name__ == "__main__":
    main()
