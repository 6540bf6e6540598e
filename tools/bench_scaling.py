"""Scaling curve: cost per aircraft from 1,000 to 100,000 aircraft at one traffic density.

Every case is ``worlds/city_100k.yaml`` (procedural street-grid city, helicopters on random origin-
destination routes, guidance ``none``, sensing and track conflicts every 1 s, separation monitor
every 0.5 s, encounter prediction every 5 s, building clearance every 10 s, a drone-sized 80 m / 20
m separation cylinder, see the file) with ``fleets.0.count=N`` and the city's side scaled so that
the traffic density stays that of the file, 100,000 aircraft over 30 km x 30 km (111 per km^2):
1,000 aircraft fly over 3 km x 3 km, 10,000 over 9.5 km, 100,000 over the file's 30 km (about
115,000 buildings). Constant density is what makes "cost per aircraft" comparable across N: at a
fixed area the neighbours within sensor and conflict range grow with N, and so would any pairwise
work, however well it scales.

Each case runs in a fresh subprocess (its peak memory is its own): a small warm-up run loads the
compiled kernels, then the world is built and stepped for ``--sim-s`` simulated seconds. Every step
is timed (wall and this process's CPU time); the first step, which spawns the initial traffic, is
reported apart, and the cost per aircraft is the CPU time of the other steps per airborne aircraft
per simulated second (the run is one step longer than ``--sim-s``, so those steps cover ``--sim-s``
with every periodic system as often as in any window of that length). Written to ``--out`` (default
``tools/scaling``): ``scaling.csv`` (one row per case: real-time factor of the whole run and after
the first step, CPU and wall microseconds per aircraft per simulated second, first step, world
build, per-system milliseconds per simulated second after the first step, peak RSS) and
``scaling.png`` (cost per aircraft, real-time factor and peak RSS against N). A Markdown table for
the README is printed at the end.

    python tools/bench_scaling.py                           # 1k, 2k, 5k, 10k, 20k, 50k, 100k
    python tools/bench_scaling.py --ns 1000,10000 --sim-s 5

Runs are sized for a shared 2-core machine (15 simulated seconds; the 100,000 case needs about 4
GB and a minute or two). Shorter windows read high at large N: the first sensing cycles of a
large run still grow the process's memory (at 100,000 aircraft each cycle handles some 5 million
observations, hundreds of MB, on pages the system must first hand out), so on one machine and
day (two runs of the 100,000 case, 2026-12-25) 5 s after the first step gave 0.26x real time and
39 µs per aircraft, and 15 s 0.34x and 29 µs; compare the per-aircraft costs of one run, and
read the load average the script prints. Targets: 100,000 aircraft at 0.3x real time or better
within 8 GB, the cost per aircraft not growing with N.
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
WORLD = ROOT / "worlds" / "city_100k.yaml"
N_REF, SIDE_REF_M = 100_000, 30_000.0  # the world file's count and side
DENSITY_PER_KM2 = N_REF / (SIDE_REF_M / 1000.0) ** 2


def side_m(n: int) -> float:
    """City side [m] holding ``n`` aircraft at the reference density (rounded to 10 m)."""
    return round(math.sqrt(n / DENSITY_PER_KM2) * 1000.0, -1)


def overrides(n: int, sim_s: float) -> list[str]:
    s = side_m(n)
    return [f"fleets.0.count={n}", f"run.duration_s={sim_s}", f"city.extent_m=[{s},{s}]"]


def child(n: int, sim_s: float) -> dict:
    """One case in this process: warm-up, then the timed run with every step timed."""
    from airspace import runner
    from airspace.config import schema
    from airspace.ecs import world as ecs_world

    runner.run(schema.load(WORLD, overrides(1000, 2.0)), None)  # compiled kernels, imports
    steps: list[tuple[float, float, int]] = []  # (wall, cpu, airborne after) per step
    after_first: dict[str, float] = {}  # the systems' wall seconds after the first step
    plain = ecs_world.World.step

    def timed(self) -> None:
        w0, c0 = time.perf_counter(), time.process_time()
        plain(self)
        steps.append((time.perf_counter() - w0, time.process_time() - c0, self.fleet.n))
        if len(steps) == 1:
            after_first.update(self.timings)

    ecs_world.World.step = timed
    t0 = time.perf_counter()
    dt = schema.load(WORLD, overrides(n, sim_s)).scenario.run.dt_s
    # one step more than sim_s: the steps after the first cover sim_s, with every periodic
    # system (sensing 1 s, encounters 5 s, ...) as often as in any window of that length
    resolved = schema.load(WORLD, [*overrides(n, sim_s), f"run.duration_s={sim_s + dt}"])
    try:
        s = runner.run(resolved, None)
    finally:
        ecs_world.World.step = plain
    rest = steps[1:]
    airborne = sum(x[2] for x in rest) / len(rest)
    cpu, wall = sum(x[1] for x in rest), sum(x[0] for x in rest)
    return {
        "agents": n,
        "side_m": side_m(n),
        "sim_s": s.sim_seconds,
        "rtf": s.realtime_factor,
        "airborne_mean": airborne,
        "first_step_s": steps[0][0],
        "window_sim_s": dt * len(rest),
        "cpu_us_per_agent_sim_s": 1e6 * cpu / (airborne * dt * len(rest)),
        "wall_us_per_agent_sim_s": 1e6 * wall / (airborne * dt * len(rest)),
        "build_s": s.build_seconds,
        "compile_s": s.compile_seconds,
        "total_wall_s": time.perf_counter() - t0,
        "peak_airborne": s.peak_airborne,
        "timings_s": s.timings_s,
        "steady_timings_s": {k: v - after_first.get(k, 0.0) for k, v in s.timings_s.items()},
        "steady_rtf": dt * len(rest) / wall,
        "first_step_timings_s": dict(after_first),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["agents"] for r in rows]
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    ax[0].plot(n, [r["cpu_us_per_agent_sim_s"] for r in rows], "o-", label="CPU")
    ax[0].plot(n, [r["wall_us_per_agent_sim_s"] for r in rows], "s--", label="wall", alpha=0.6)
    ax[0].set_ylim(0, max(max(r["cpu_us_per_agent_sim_s"], r["wall_us_per_agent_sim_s"])
                          for r in rows) * 1.2)  # fmt: skip
    ax[0].set_ylabel("µs per airborne aircraft per simulated s")
    ax[0].set_title("cost per aircraft (flat = linear scaling)")
    ax[0].legend()
    ax[1].plot(n, [r["steady_rtf"] for r in rows], "o-", label="after the first step")
    ax[1].plot(n, [r["rtf"] for r in rows], "s--", label="whole run", alpha=0.6)
    ax[1].legend()
    ax[1].axhline(0.3, color="grey", ls="--", lw=1)
    ax[1].set_yscale("log")
    ax[1].set_ylabel("real-time factor")
    ax[1].set_title("real-time factor (dashed: 0.3x)")
    ax[2].plot(n, [r["peak_rss_mb"] / 1024 for r in rows], "o-")
    ax[2].axhline(8.0, color="grey", ls="--", lw=1)
    ax[2].set_ylabel("peak RSS [GB]")
    ax[2].set_title("peak memory (dashed: 8 GB)")
    for a in ax:
        a.set_xscale("log")
        a.set_xlabel("aircraft")
        a.grid(alpha=0.3, which="both")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--ns", default="1000,2000,5000,10000,20000,50000,100000")
    ap.add_argument("--sim-s", type=float, default=None,
                    help="simulated seconds per case (default 15 s)")  # fmt: skip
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
        sim_s = args.sim_s or 15.0
        cmd = [sys.executable, __file__, "--child", str(n), "--sim-s", str(sim_s)]
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
        if out.returncode != 0:
            sys.exit(f"bench_scaling: N={n} failed:\n{out.stderr[-3000:]}")
        r = json.loads(out.stdout.strip().splitlines()[-1])
        r["load"] = os.getloadavg()[0]
        rows.append(r)
        top = sorted(r["steady_timings_s"].items(), key=lambda kv: -kv[1])[:5]
        print(
            f"{n:>7,} aircraft ({r['airborne_mean']:,.0f} airborne), {r['side_m'] / 1000:.1f} km: "
            f"{r['steady_rtf']:.2f}x real time after the first step ({r['rtf']:.2f}x in all), "
            f"{r['cpu_us_per_agent_sim_s']:.1f} CPU us/aircraft/sim s, "
            f"first step {r['first_step_s']:.1f} s, build {r['build_s']:.0f} s, peak RSS "
            f"{r['peak_rss_mb']:.0f} MB; "
            + ", ".join(f"{k} {1000 * v / r['window_sim_s']:.0f}" for k, v in top)
            + " ms/sim s",
            flush=True,
        )
    load1 = os.getloadavg()[0]
    names = sorted({k for r in rows for k in r["steady_timings_s"]})
    tmp = args.out / "scaling.csv.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["agents", "side_m", "sim_s", "airborne_mean", "realtime_factor",
                    "realtime_factor_after_first_step",
                    "cpu_us_per_agent_sim_s", "wall_us_per_agent_sim_s", "first_step_s",
                    "build_s", "peak_rss_mb", "load_1min", "first_step_top_s",
                    *(f"{k}_ms_per_sim_s" for k in names)])  # fmt: skip
        for r in rows:
            w.writerow([r["agents"], r["side_m"], r["sim_s"], f"{r['airborne_mean']:.0f}",
                        f"{r['rtf']:.4f}", f"{r['steady_rtf']:.4f}",
                        f"{r['cpu_us_per_agent_sim_s']:.2f}",
                        f"{r['wall_us_per_agent_sim_s']:.2f}", f"{r['first_step_s']:.2f}",
                        f"{r['build_s']:.1f}", f"{r['peak_rss_mb']:.0f}", f"{r['load']:.2f}",
                        " ".join(f"{k}={v:.2f}" for k, v in sorted(
                            r["first_step_timings_s"].items(), key=lambda kv: -kv[1])[:4]),
                        *(f"{1000 * r['steady_timings_s'].get(k, 0.0) / r['window_sim_s']:.2f}"
                          for k in names)])  # fmt: skip
    os.replace(tmp, args.out / "scaling.csv")
    title = (f"worlds/city_100k.yaml at {DENSITY_PER_KM2:.0f} aircraft/km², guidance none; "
             f"{stamp}, {os.cpu_count()} shared cores, load {load0:.1f}..{load1:.1f}")  # fmt: skip
    plot(rows, args.out / "scaling.png", title)
    print()
    print("| aircraft | city | airborne | real time after the first step (whole run) "
          "| CPU µs / aircraft / sim s | first step | world build | peak RSS |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['agents']:,} | {r['side_m'] / 1000:.1f} km | {r['airborne_mean']:,.0f} "
              f"| {r['steady_rtf']:.2f}x ({r['rtf']:.2f}x) | {r['cpu_us_per_agent_sim_s']:.0f} "
              f"| {r['first_step_s']:.1f} s "
              f"| {r['build_s']:.0f} s | {r['peak_rss_mb'] / 1024:.2f} GB |")  # fmt: skip
    print()
    print(f"load average {load1:.2f} at end; wrote {args.out}/scaling.csv and scaling.png")


if __name__ == "__main__":
    main()
