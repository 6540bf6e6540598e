"""Whole simulator against whole simulator: BlueSky with MVP, airspace with ``mvp``, same density.

For each N (2,000 and 5,000 by default) one run of this script times, one after the other on the
same machine:

* **BlueSky** (``bluesky-simulator`` 1.1.1 from PyPI, run in its own virtual environment, never
  imported into this one): a headless, detached sim node (``bs.init(mode="sim",
  detached=True)``) stepped in fast time with ``bs.sim.step()`` (no real-time pacing), with
  conflict detection on (``ASAS ON``, ``CDMETHOD CSTATEBASED``: its compiled all-pairs detector,
  the fastest it ships; the default numpy ``STATEBASED`` needs ~5 GB per call at 5,000 aircraft)
  and MVP resolution (``RESO MVP``). The scenario is generated here and written as a ``.scn``
  file: N EC135 helicopters (OpenAP ``EC35``) in an 8 km x 8 km box, altitude U(150, 600) m,
  97 kt (50 m/s), each flying from a point on its leg to a destination 1.5 to 6 km away
  (``ADDWPT``); protected zone 300 m radius (``ZONER``) and 60 m half-height (``ZONEDH``),
  look-ahead 60 s (``DTLOOK``), step 0.1 s (``DT``), CD&R every 1 s (BlueSky's ``asas_dt``).
* **airspace**: ``worlds/city.yaml`` (the 8 km x 8 km procedural city with 8,000 buildings)
  with ``fleets.0.count=N`` and ``fleets.0.guidance=mvp``: the same number of aircraft over the
  same area, the same separation cylinder and look-ahead, step 0.1 s, and the city file's own
  rates (sensing, track conflict detection and guidance every 0.5 s, the safety monitors, line
  of sight through the buildings). So airspace does more work per simulated second than
  BlueSky here (buildings, sensors, tracks, monitors) and decides twice as often.

Both real-time factors count stepping only: BlueSky's after every aircraft of the scenario
exists; airspace's is the run's own ``realtime_factor`` (its compiles and the world build
excluded), measured after a warm-up run in the same process. Each simulator runs in a fresh
process of its own.

    python tools/bench_bluesky.py                       # N = 2,000 and 5,000, 20 s simulated
    python tools/bench_bluesky.py --ns 2000 --sim-s 10

BlueSky's environment: ``$AIRSPACE_BLUESKY_VENV`` or ``tools/.venv-bluesky``. When it has no
``python`` this script creates it (``python -m venv DIR``, then ``DIR/bin/python -m pip install
bluesky-simulator==1.1.1``; a few minutes, once) and says so. BlueSky's work folder (settings,
navdata cache, output) goes to ``DIR/bluesky-work``, not the home folder.

The machine is shared and noisy: both factors come from one run, so their ratio is the figure to
quote, with the load average the script prints.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENV = Path(os.environ.get("AIRSPACE_BLUESKY_VENV", ROOT / "tools" / ".venv-bluesky"))
BLUESKY = "bluesky-simulator==1.1.1"

# The shared scenario: an 8 km box (worlds/city.yaml's extent), the city's cruise band and speed.
BOX_M = 8000.0
ALT_M = (150.0, 600.0)
SPEED_MPS = 50.0
LEG_M = (1500.0, 6000.0)
R_H_M, H_M, LOOK_S, DT_S = 300.0, 60.0, 60.0, 0.1
LAT0, LON0 = 35.6812, 139.7671  # worlds/city.yaml's origin
RE_M = 6371000.0
FT, NM, KT = 0.3048, 1852.0, 1852.0 / 3600.0


# --------------------------------------------------------------------------- the scenario


def scenario_lines(n: int, seed: int) -> list[str]:
    """BlueSky scenario lines for ``n`` aircraft (numpy only: runs in either environment)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    half = BOX_M / 2
    o = rng.uniform(-half, half, (n, 2))
    length = rng.uniform(*LEG_M, n)
    course = rng.uniform(0.0, 2 * math.pi, n)
    d = o + length[:, None] * np.column_stack([np.cos(course), np.sin(course)])
    # Destinations outside the box are reflected back into it (the leg shortens, stays > 0).
    d = np.where(d > half, 2 * half - d, d)
    d = np.where(d < -half, -2 * half - d, d)
    s = rng.uniform(0.05, 0.95, n)  # where along its leg each aircraft starts (warm start)
    p = o + s[:, None] * (d - o)
    alt = rng.uniform(*ALT_M, n)
    hdg = np.degrees(np.arctan2(d[:, 0] - p[:, 0], d[:, 1] - p[:, 1])) % 360.0  # from north

    def latlon(xy):
        lat = LAT0 + np.degrees(xy[:, 1] / RE_M)
        lon = LON0 + np.degrees(xy[:, 0] / (RE_M * math.cos(math.radians(LAT0))))
        return lat, lon

    (plat, plon), (dlat, dlon) = latlon(p), latlon(d)
    t0 = "00:00:00.00>"
    out = [
        f"{t0}DT {DT_S}",
        f"{t0}ASAS ON",
        f"{t0}CDMETHOD CSTATEBASED",
        f"{t0}RESO MVP",
        f"{t0}ZONER {R_H_M / NM:.6f}",
        f"{t0}ZONEDH {H_M / FT:.4f}",
        f"{t0}DTLOOK {LOOK_S}",
    ]
    spd_kt = SPEED_MPS / KT
    for k in range(n):
        acid = f"AC{k:05d}"
        alt_ft = alt[k] / FT
        out.append(
            f"{t0}CRE {acid} EC35 {plat[k]:.7f} {plon[k]:.7f} {hdg[k]:.2f} {alt_ft:.1f} {spd_kt:.2f}"
        )
        out.append(f"{t0}ADDWPT {acid} {dlat[k]:.7f} {dlon[k]:.7f} {alt_ft:.1f} {spd_kt:.2f}")
    return out


# --------------------------------------------------------------------------- BlueSky side


def bluesky_child(n: int, sim_s: float, seed: int, workdir: Path) -> dict:
    """Run inside BlueSky's environment: load the scenario, step it, return the figures."""
    import contextlib
    import io

    workdir.mkdir(parents=True, exist_ok=True)
    scn = workdir / "scenario" / f"airspace_bench_{n}.scn"
    scn.parent.mkdir(parents=True, exist_ok=True)
    scn.write_text("\n".join(scenario_lines(n, seed)) + "\n")
    chatter = io.StringIO()
    with contextlib.redirect_stdout(chatter):  # BlueSky prints its start-up to stdout
        import bluesky as bs
        from bluesky import stack

        bs.init(mode="sim", detached=True, workdir=str(workdir))
        stack.stack(f"IC {scn}")
        t_load = time.perf_counter()
        for _ in range(1000):  # the scenario's commands are processed by the first steps
            bs.sim.step()
            if bs.traf.ntraf >= n:
                break
        t_load = time.perf_counter() - t_load
        cd, cr = bs.traf.cd._selected().__name__, bs.traf.cr._selected().__name__
        s0, steps, conf = bs.sim.simt, 0, 0
        t0 = time.perf_counter()
        while bs.sim.simt - s0 < sim_s - 1e-9:
            bs.sim.step()
            steps += 1
            conf = max(conf, len(bs.traf.cd.confpairs_unique))
        wall = time.perf_counter() - t0
    simulated = bs.sim.simt - s0
    import numpy as np

    return {
        "sim": "bluesky",
        "agents": int(bs.traf.ntraf),
        "sim_s": float(simulated),
        "wall_s": wall,
        "rtf": float(simulated) / wall,
        "steps": steps,
        "simdt_s": float(bs.sim.simdt),
        "cd": cd,
        "cr": cr,
        "peak_conflict_pairs": conf,
        "mean_gs_mps": float(np.mean(bs.traf.gs)),
        "load_s": t_load,
        "version": _version("bluesky-simulator"),
    }


# --------------------------------------------------------------------------- airspace side


def airspace_overrides(n: int, sim_s: float) -> list[str]:
    return [f"fleets.0.count={n}", "fleets.0.guidance=mvp", f"run.duration_s={sim_s}"]


def airspace_child(n: int, sim_s: float) -> dict:
    """Run ``worlds/city.yaml`` with ``n`` aircraft under mvp in this process."""
    import resource

    from airspace import runner
    from airspace.config import schema

    world = ROOT / "worlds" / "city.yaml"
    runner.run(schema.load(world, airspace_overrides(min(n, 200), 3.0)), None)  # warm-up
    s = runner.run(schema.load(world, airspace_overrides(n, sim_s)), None)
    return {
        "sim": "airspace",
        "agents": n,
        "sim_s": s.sim_seconds,
        "wall_s": s.sim_seconds / s.realtime_factor,
        "rtf": s.realtime_factor,
        "peak_airborne": s.peak_airborne,
        "los_events": s.los_events,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "version": _version("airspace"),
    }


# --------------------------------------------------------------------------- driver


def _version(dist: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def ensure_venv() -> Path:
    """BlueSky's python, creating its environment first if it has none."""
    python = VENV / "bin" / "python"
    if python.exists():
        return python
    print(
        f"bench_bluesky: creating BlueSky's environment in {VENV} (once, a few minutes):\n"
        f"  {sys.executable} -m venv {VENV}\n  {python} -m pip install {BLUESKY}\n"
        "  (set AIRSPACE_BLUESKY_VENV to put it elsewhere)",
        file=sys.stderr,
        flush=True,
    )
    subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    subprocess.run([str(python), "-m", "pip", "install", "-q", BLUESKY], check=True)
    return python


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def _child(cmd: list[str]) -> dict:
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
    if out.returncode != 0:
        sys.exit(f"bench_bluesky: {' '.join(cmd[:3])} ... failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--ns", default="2000,5000", help="aircraft counts")
    ap.add_argument("--sim-s", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--seed", type=int, default=1, help="seed of the BlueSky scenario")
    ap.add_argument("--bluesky-child", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--airspace-child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.bluesky_child is not None:
        r = bluesky_child(args.bluesky_child, args.sim_s, args.seed, VENV / "bluesky-work")
        print(json.dumps(r))
        return
    if args.airspace_child is not None:
        print(json.dumps(airspace_child(args.airspace_child, args.sim_s)))
        return

    python_bs = ensure_venv()
    ns = [int(x) for x in args.ns.split(",")]
    load0 = os.getloadavg()
    print(f"machine: {_machine()}")
    print(f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
          f"load average at start {load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f} (1/5/15 min)")  # fmt: skip
    rows = []
    for n in ns:
        common = ["--sim-s", str(args.sim_s), "--seed", str(args.seed)]
        a = _child([sys.executable, __file__, "--airspace-child", str(n), *common])
        print(f"  N={n:,}: airspace {a['rtf']:.2f}x real time", file=sys.stderr, flush=True)
        b = _child([str(python_bs), __file__, "--bluesky-child", str(n), *common])
        print(f"  N={n:,}: BlueSky  {b['rtf']:.3f}x real time", file=sys.stderr, flush=True)
        rows.append((n, a, b))
    load1 = os.getloadavg()
    print()
    print("| aircraft | BlueSky (CSTATEBASED + MVP) | airspace (mvp, city.yaml) | airspace / BlueSky |")
    print("|---|---|---|---|")
    for n, a, b in rows:
        print(f"| {n:,} | {b['rtf']:.3f}x real time ({b['sim_s']:.0f} s in {b['wall_s']:.0f} s) "
              f"| {a['rtf']:.2f}x ({a['sim_s']:.0f} s in {a['wall_s']:.0f} s) "
              f"| {a['rtf'] / b['rtf']:.1f} |")  # fmt: skip
    print()
    for n, a, b in rows:
        print(f"N={n:,}: BlueSky {b['version']} {b['cd']}+{b['cr']}, dt {b['simdt_s']} s, "
              f"{b['agents']} aircraft, up to {b['peak_conflict_pairs']} conflict pairs, mean "
              f"ground speed {b['mean_gs_mps']:.1f} m/s at the end; airspace {a['version']}, "
              f"peak airborne {a['peak_airborne']}, {a['los_events']} LoS events, peak RSS "
              f"{a['peak_rss_mb']:.0f} MB")  # fmt: skip
    print(f"load average at end {load1[0]:.2f} / {load1[1]:.2f} / {load1[2]:.2f}")
    print("Real-time factors count stepping only (world build, compiles, scenario load apart).")


if __name__ == "__main__":
    main()
