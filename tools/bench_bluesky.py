"""Whole simulator against whole simulator: BlueSky with MVP, airspace with ``mvp``, same traffic.

For each N (2,000 and 5,000 by default) one run of this script generates one traffic sample and
flies it in both simulators, one after the other on the same machine, each in a fresh process:

* **The traffic** (:func:`traffic`, seeded): N helicopters in cruise over a square whose side
  keeps one density for every N, that of 2,000 aircraft over the 8 km x 8 km of
  ``worlds/city.yaml`` (31 per km^2: 8 km for 2,000, 12.6 km for 5,000; ``--box-km 8`` flies
  every N over city.yaml's own area instead), each at a uniform random point of the square
  with a destination that is a uniform random point at least 1.5 km away (so nobody arrives
  while the clock runs), at 50 m/s true airspeed. Altitudes follow airspace's quadrantal rule
  for random routes above the city's roofs: 210 m plus 75 m per 90 deg quadrant of the course,
  plus U(0, 30) m (210..465 m).
* **BlueSky** (``bluesky-simulator`` 1.1.1 from PyPI, in its own virtual environment, never
  imported into this one): a headless, detached sim node (``bs.init(mode="sim",
  detached=True)``) stepped in fast time with ``bs.sim.step()``, with conflict detection on
  (``ASAS ON``, ``CDMETHOD CSTATEBASED``: its compiled all-pairs detector, the fastest it ships)
  and MVP resolution (``RESO MVP``), flying the sample as a generated ``.scn`` file: ``CRE`` at
  the start point (heading, altitude, the calibrated airspeed of 50 m/s true at that altitude,
  OpenAP type ``EC35``) and ``ADDWPT`` at the destination; protected zone 300 m radius
  (``ZONER``) and 60 m vertical (``ZONEDH``), look-ahead 60 s (``DTLOOK``), step 0.1 s
  (``DT``), detection and resolution every 1 s (BlueSky's ``asas_dt``).
* **airspace**: the same sample as a ``flights`` fleet (start state and destination waypoint of
  every aircraft, guidance ``mvp``) over ``worlds/city.yaml``'s procedural city, its side set to
  the square's (8,000 buildings at 8 km, 20,000 at 12.6 km), with the city file's separation
  (300 m, 60 m, 60 s) and rates: sensing and track conflict detection every 0.5 s, guidance at
  every 0.1 s step, the safety monitors, line of sight through the buildings, the building
  guard; a second airspace run decides every 1 s (``decide_every_s``) as BlueSky resolves.
  So airspace does more per simulated second than BlueSky (buildings, sensors, tracks,
  monitors).

What differs: the aircraft models (BlueSky's OpenAP point mass flown by its autopilot in
calibrated airspeed; airspace's EC135 envelope with its course keeping), the resolution (both
are MVP; airspace's plugin acts on sensed tracks, BlueSky's on the true states of every pair in
conflict), and what surrounds it (airspace's city, sensors and monitors, see above). The sample
is not conflict-free: at these densities many pairs start inside each other's protected zone
(the same pairs in both simulators).

Both real-time factors count stepping only. BlueSky: after the scenario is loaded (every
aircraft exists), whole detection intervals (ten steps, one detection and resolution) are
stepped until ``--sim-s`` simulated seconds or ``--bluesky-wall-s`` wall seconds are reached
(at least two, or one that alone passes the budget; its MVP loops over the conflict pairs in
Python, so at these densities the wall budget decides: about 25 s per interval at 2,000 and
150 s at 5,000 on the 2-core machine). airspace:
the run's own ``realtime_factor`` (world build and compiles excluded) after a warm-up run in the
same process. The conflict figures show that BlueSky's detection and resolution are at work:
conflict pairs per detection (mean, peak), aircraft with a resolution in effect, losses of
separation.

    python tools/bench_bluesky.py                       # N = 2,000 and 5,000
    python tools/bench_bluesky.py --ns 2000 --sim-s 10 --bluesky-wall-s 60

BlueSky's environment: ``$AIRSPACE_BLUESKY_VENV`` or ``tools/.venv-bluesky``. When it has no
``python`` this script creates it (``python -m venv DIR``, then ``DIR/bin/python -m pip install
bluesky-simulator==1.1.1``; a few minutes, once) and says so. BlueSky's work folder (settings,
navdata cache, scenarios, output) goes to ``DIR/bluesky-work``, not the home folder.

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
WORLD = ROOT / "worlds" / "city.yaml"

# The shared traffic: worlds/city.yaml's 8 km box, its cruise speed and separation.
BOX_M = 8000.0  # city.yaml's side
DENSITY = 2000 / (BOX_M / 1000.0) ** 2  # 2,000 aircraft over it: 31 per km^2
MIN_LEG_M = 1500.0  # start to destination: nobody arrives within 30 s at 50 m/s
ALT_BASE_M, LAYER_M, ALT_JITTER_M = 210.0, 75.0, 30.0  # above the 150 m roofs + 60 m clearance
SPEED_MPS = 50.0
R_H_M, H_M, LOOK_S, DT_S = 300.0, 60.0, 60.0, 0.1
FT, NM, KT = 0.3048, 1852.0, 1852.0 / 3600.0


# --------------------------------------------------------------------------- the traffic


def box_m(n: int, density_per_km2: float) -> float:
    """Side [m] of the square that holds ``n`` aircraft at ``density_per_km2`` (10 m steps)."""
    return round(math.sqrt(n / density_per_km2) * 1000.0, -1)


def traffic(n: int, seed: int, box: float) -> dict:
    """``n`` aircraft in cruise over a ``box`` [m] square centred on the origin: start (n, 3)
    and destination (n, 2) [m], course [rad, CCW from east]."""
    import numpy as np

    rng = np.random.default_rng(seed)
    half = box / 2
    p = rng.uniform(-half, half, (n, 2))
    d = rng.uniform(-half, half, (n, 2))
    for _ in range(100):  # redraw destinations closer than MIN_LEG_M (vectorised)
        short = np.linalg.norm(d - p, axis=1) < MIN_LEG_M
        if not short.any():
            break
        d[short] = rng.uniform(-half, half, (int(short.sum()), 2))
    else:
        raise ValueError(f"a {box:.0f} m square leaves legs shorter than {MIN_LEG_M:.0f} m")
    course = np.arctan2(d[:, 1] - p[:, 1], d[:, 0] - p[:, 0])
    quadrant = np.floor(np.mod(course, 2 * np.pi) / (np.pi / 2)).astype(int) % 4
    z = ALT_BASE_M + LAYER_M * quadrant + rng.uniform(0.0, ALT_JITTER_M, n)
    return {"start": np.column_stack([p, z]), "dest": d, "course": course}


def write_scn(tr: dict, path: Path) -> None:
    """The traffic as a BlueSky scenario (headings from north, feet, knots CAS)."""
    import numpy as np

    from airspace.city.geodesy import LocalProjection
    from airspace.config import schema
    from airspace.interop.bluesky import tas_to_cas

    org = schema.load(WORLD).scenario.city.origin
    proj = LocalProjection(org.lat_deg, org.lon_deg)
    s, d = tr["start"], tr["dest"]
    ll0 = proj.to_latlon(s[:, 0], s[:, 1])
    ll1 = proj.to_latlon(d[:, 0], d[:, 1])
    hdg = np.mod(90.0 - np.degrees(tr["course"]), 360.0)
    cas_kt = tas_to_cas(np.full(len(s), SPEED_MPS), s[:, 2]) / KT
    alt_ft = s[:, 2] / FT
    t0 = "00:00:00.00>"
    out = [f"{t0}DT {DT_S}", f"{t0}ASAS ON", f"{t0}CDMETHOD CSTATEBASED", f"{t0}RESO MVP",
           f"{t0}ZONER {R_H_M / NM:.6f}", f"{t0}ZONEDH {H_M / FT:.4f}",
           f"{t0}DTLOOK {LOOK_S}"]  # fmt: skip
    for k in range(len(s)):  # writing a file, not a simulation step
        acid = f"AC{k:05d}"
        out.append(f"{t0}CRE {acid} EC35 {ll0[k, 0]:.7f} {ll0[k, 1]:.7f} {hdg[k]:.3f} "
                   f"{alt_ft[k]:.1f} {cas_kt[k]:.3f}")  # fmt: skip
        out.append(f"{t0}ADDWPT {acid} {ll1[k, 0]:.7f} {ll1[k, 1]:.7f} {alt_ft[k]:.1f} "
                   f"{cas_kt[k]:.3f}")  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text("\n".join(out) + "\n")
    os.replace(tmp, path)


def write_world(tr: dict, path: Path, sim_s: float, box: float) -> None:
    """The traffic as an airspace scenario: city.yaml with one ``flights`` fleet under mvp."""
    import numpy as np
    import yaml

    doc = yaml.safe_load(WORLD.read_text())
    s, d = tr["start"], tr["dest"]
    flights = [
        {"id": f"AC{k:05d}", "start_m": [float(v) for v in np.round(s[k], 3)],
         "start_speed_mps": SPEED_MPS,
         "start_heading_deg": float(np.round(np.degrees(tr["course"][k]), 6)),
         "waypoints": [[float(round(d[k, 0], 3)), float(round(d[k, 1], 3)),
                        float(round(s[k, 2], 3)), SPEED_MPS]]}
        for k in range(len(s))
    ]  # fmt: skip
    fleet = {"name": "traffic", "aircraft": "ec135", "guidance": "mvp",
             "routes": {"kind": "flights", "flights": flights}}  # fmt: skip
    doc["description"] = f"bench_bluesky: {len(s)} aircraft in cruise over city.yaml's city"
    doc["fleets"] = [fleet]
    doc["run"]["duration_s"] = sim_s
    doc["city"]["extent_m"] = [box, box]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120))
    os.replace(tmp, path)


# --------------------------------------------------------------------------- BlueSky side


def bluesky_child(scn: Path, sim_s: float, wall_budget_s: float, workdir: Path) -> dict:
    """Run inside BlueSky's environment: load the scenario, step it, return the figures."""
    import contextlib
    import io

    import numpy as np

    n = sum(1 for line in scn.read_text().splitlines() if ">CRE " in line)
    workdir.mkdir(parents=True, exist_ok=True)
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
        asas_dt = float(bs.settings.asas_dt)
        per = max(1, round(asas_dt / bs.sim.simdt))  # steps per detection interval

        def interval():
            for _ in range(per):
                bs.sim.step()
            cd, cr = bs.traf.cd, bs.traf.cr
            return len(cd.confpairs_unique), len(cd.lospairs_unique), int(np.sum(cr.active))

        s0, samples = bs.sim.simt, []
        t0, c0 = time.perf_counter(), time.process_time()
        while True:
            samples.append(interval())
            wall = time.perf_counter() - t0
            done = bs.sim.simt - s0 >= sim_s - 1e-9 or wall >= wall_budget_s
            if done and (len(samples) >= 2 or wall >= wall_budget_s):
                break
        cpu = time.process_time() - c0
        cd_name, cr_name = bs.traf.cd._selected().__name__, bs.traf.cr._selected().__name__
    simulated = float(bs.sim.simt - s0)
    conf = np.array(samples)
    return {
        "sim": "bluesky",
        "agents": int(bs.traf.ntraf),
        "sim_s": simulated,
        "wall_s": wall,
        "rtf": simulated / wall,
        "rtf_cpu": simulated / cpu,
        "simdt_s": float(bs.sim.simdt),
        "asas_dt_s": asas_dt,
        "cd": cd_name,
        "cr": cr_name,
        "conflict_pairs_mean": float(conf[:, 0].mean()),
        "conflict_pairs_peak": int(conf[:, 0].max()),
        "los_pairs_mean": float(conf[:, 1].mean()),
        "resolving_mean": float(conf[:, 2].mean()),
        "mean_gs_mps": float(np.mean(bs.traf.gs)),
        "load_s": t_load,
        "version": _version("bluesky-simulator"),
    }


# --------------------------------------------------------------------------- airspace side


def airspace_child(world: Path) -> dict:
    """Fly the generated world under mvp in this process (after a small warm-up run).

    Twice: with the city file's rates (guidance decides at every 0.1 s step), then deciding
    every 1 s as BlueSky resolves (``fleets.0.decide_every_s=1``).
    """
    import resource

    from airspace import runner
    from airspace.config import schema
    from airspace.ecs import world as ecs_world

    warm = ["fleets.0.count=200", "fleets.0.guidance=mvp", "run.duration_s=3"]
    runner.run(schema.load(WORLD, warm), None)  # imports, compiled kernels, the plugin
    cpu = [0.0]
    plain = ecs_world.World.step

    def timed(self) -> None:  # this process's CPU seconds in the steps
        c0 = time.process_time()
        plain(self)
        cpu[0] += time.process_time() - c0

    ecs_world.World.step = timed
    out = {}
    for key, extra in (("default", []), ("decide_1s", ["fleets.0.decide_every_s=1.0"])):
        resolved = schema.load(world, extra)
        cpu[0] = 0.0
        s = runner.run(resolved, None)
        out[key] = {
            "sim": "airspace",
            "agents": len(resolved.scenario.fleets[0].routes.flights),
            "sim_s": s.sim_seconds,
            "wall_s": s.sim_seconds / s.realtime_factor,
            "rtf": s.realtime_factor,
            "rtf_cpu": s.sim_seconds / cpu[0],
            "peak_airborne": s.peak_airborne,
            "los_events": s.los_events,
            "nmac_events": s.nmac_events,
            "arrivals": s.arrivals,
            "build_s": s.build_seconds,
            "top_systems_ms_per_sim_s": {
                k: round(1000 * v / s.sim_seconds, 1)
                for k, v in sorted(s.timings_s.items(), key=lambda kv: -kv[1])[:5]
            },
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "version": _version("airspace"),
        }
    return out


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
    ap.add_argument("--sim-s", type=float, default=20.0,
                    help="simulated seconds per run (airspace; BlueSky's upper bound)")  # fmt: skip
    ap.add_argument("--bluesky-wall-s", type=float, default=60.0,
                    help="BlueSky: stop after the detection interval that ends past this "
                         "wall time")  # fmt: skip
    ap.add_argument("--seed", type=int, default=1, help="seed of the traffic sample")
    ap.add_argument(
        "--density",
        type=float,
        default=DENSITY,
        help="aircraft per km^2: the square's side grows with N (default: 2,000 over "
        "city.yaml's 8 km x 8 km, 31.25 per km^2)",
    )
    ap.add_argument(
        "--box-km",
        type=float,
        default=None,
        help="one square side for every N instead (e.g. 8: city.yaml's area)",
    )
    ap.add_argument("--bluesky-child", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--airspace-child", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.bluesky_child is not None:
        r = bluesky_child(args.bluesky_child, args.sim_s, args.bluesky_wall_s,
                          VENV / "bluesky-work")  # fmt: skip
        print(json.dumps(r))
        return
    if args.airspace_child is not None:
        print(json.dumps(airspace_child(args.airspace_child)))
        return

    python_bs = ensure_venv()
    ns = [int(x) for x in args.ns.split(",")]
    load0 = os.getloadavg()
    print(f"machine: {_machine()}")
    print(f"date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
          f"load average at start {load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f} "
          "(1/5/15 min)")  # fmt: skip
    work = VENV / "bluesky-work" / "scenario"
    rows = []
    for n in ns:
        box = 1000.0 * args.box_km if args.box_km else box_m(n, args.density)
        tr = traffic(n, args.seed, box)
        scn = work / f"airspace_bench_{n}_{args.seed}_{box:.0f}.scn"
        yml = work / f"airspace_bench_{n}_{args.seed}_{box:.0f}.yaml"
        write_scn(tr, scn)
        write_world(tr, yml, args.sim_s, box)
        both = _child([sys.executable, __file__, "--airspace-child", str(yml)])
        a, a1 = both["default"], both["decide_1s"]
        print(f"  N={n:,}: airspace {a['rtf']:.2f}x real time ({a1['rtf']:.2f}x deciding every "
              "1 s)", file=sys.stderr, flush=True)  # fmt: skip
        b = _child([str(python_bs), __file__, "--bluesky-child", str(scn), "--sim-s",
                    str(args.sim_s), "--bluesky-wall-s", str(args.bluesky_wall_s)])  # fmt: skip
        print(f"  N={n:,}: BlueSky  {b['rtf']:.3f}x real time", file=sys.stderr, flush=True)
        rows.append((n, box, a, a1, b))
    load1 = os.getloadavg()
    print()
    print("| aircraft | area | BlueSky (CSTATEBASED + MVP, CD&R every 1 s) | airspace (mvp, "
          "city.yaml's city and rates, decides every 0.1 s) | airspace / BlueSky | airspace "
          "deciding every 1 s | its ratio |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for n, box, a, a1, b in rows:
        print(f"| {n:,} | {box / 1000:.1f} km x {box / 1000:.1f} km "
              f"| {b['rtf']:.3f}x real time ({b['sim_s']:.0f} s in {b['wall_s']:.0f} s) "
              f"| {a['rtf']:.2f}x ({a['sim_s']:.0f} s in {a['wall_s']:.1f} s) "
              f"| {a['rtf'] / b['rtf']:.0f} | {a1['rtf']:.2f}x "
              f"| {a1['rtf'] / b['rtf']:.0f} |")  # fmt: skip
    print()
    print("The same by CPU time (each process's own CPU seconds in the stepping; robust to the "
          "other work on a shared machine):")  # fmt: skip
    print()
    print("| aircraft | BlueSky | airspace | airspace / BlueSky | airspace deciding every 1 s "
          "| its ratio |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for n, _box, a, a1, b in rows:
        print(f"| {n:,} | {b['rtf_cpu']:.3f}x | {a['rtf_cpu']:.2f}x "
              f"| {a['rtf_cpu'] / b['rtf_cpu']:.0f} | {a1['rtf_cpu']:.2f}x "
              f"| {a1['rtf_cpu'] / b['rtf_cpu']:.0f} |")  # fmt: skip
    print()
    for n, _box, a, _a1, b in rows:
        print(f"N={n:,}: BlueSky {b['version']} {b['cd']}+{b['cr']}, dt {b['simdt_s']} s, CD&R "
              f"every {b['asas_dt_s']} s, {b['agents']} aircraft; per detection "
              f"{b['conflict_pairs_mean']:.0f} conflict pairs (peak {b['conflict_pairs_peak']}), "
              f"{b['los_pairs_mean']:.0f} LoS pairs, {b['resolving_mean']:.0f} aircraft "
              f"resolving; mean ground speed {b['mean_gs_mps']:.1f} m/s at the end")  # fmt: skip
        print(f"N={n:,}: airspace {a['version']}, {a['agents']} flights, peak airborne "
              f"{a['peak_airborne']}, {a['los_events']} LoS / {a['nmac_events']} NMAC events, "
              f"{a['arrivals']} arrivals, peak RSS {a['peak_rss_mb']:.0f} MB; top systems "
              f"(ms per simulated s): "
              + ", ".join(f"{k} {v}"
                          for k, v in a["top_systems_ms_per_sim_s"].items()))  # fmt: skip
    print(f"load average at end {load1[0]:.2f} / {load1[1]:.2f} / {load1[2]:.2f}")
    print("Real-time factors count stepping only (world build, compiles, scenario load apart); "
          "both simulators fly the same generated aircraft.")  # fmt: skip


if __name__ == "__main__":
    main()
