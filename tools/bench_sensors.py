"""Sensor benchmark: what each sensor of the seam costs on worlds/city.yaml.

One traffic (``--agents`` aircraft on random routes, no guidance, ``--sim-s`` simulated
seconds), flown in turn with the default sensors (visual and transponder), with an on-board
primary radar added to every aircraft, and with Remote ID added (every aircraft broadcasts and
receives). Each variant runs in a fresh subprocess after a warm-up; printed: milliseconds of wall
time per simulated second for each sensing system and for the whole step, and the ratio of the
whole step to the default sensors' in the same run.

    python tools/bench_sensors.py                       # 2,000 aircraft, 30 s
    python tools/bench_sensors.py --agents 500 --sim-s 20

The machines this runs on are shared and noisy: compare ratios from one run.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
T = "aircraft_types.ec135.sensors"
VARIANTS = {
    "default": [],
    "radar": [f"{T}.radar.enabled=true"],
    "remote_id": [f"{T}.remote_id.broadcast=true", f"{T}.remote_id.receiver=true"],
}
SENSING = ("sense_candidates", "sense_visual", "sense_transponder", "sense_radar",
           "sense_remote_id", "merge_observations")  # fmt: skip


def child(variant: str, agents: int, sim_s: float) -> None:
    from airspace import runner
    from airspace.config import schema

    world = ROOT / "worlds" / "city.yaml"
    base = [f"fleets.0.count={agents}", "fleets.0.guidance=none", *VARIANTS[variant]]
    runner.run(schema.load(world, [*base, "fleets.0.count=100", "run.duration_s=5"]), None)
    s = runner.run(schema.load(world, [*base, f"run.duration_s={sim_s}"]), None)
    print(json.dumps({"variant": variant, "timings_s": s.timings_s, "rtf": s.realtime_factor}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--agents", type=int, default=2000)
    ap.add_argument("--sim-s", type=float, default=30.0)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child, args.agents, args.sim_s)
        return
    res = []
    for v in VARIANTS:
        cmd = [sys.executable, __file__, "--child", v, "--agents", str(args.agents),
               "--sim-s", str(args.sim_s)]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
        res.append(json.loads(out.stdout.strip().splitlines()[-1]))
    ms = {r["variant"]: {k: 1e3 * v / args.sim_s for k, v in r["timings_s"].items()} for r in res}
    print(f"\n{args.agents} aircraft, {args.sim_s:g} s simulated; ms of wall time per simulated s")
    print("| system | " + " | ".join(VARIANTS) + " |\n|---|" + "---|" * len(VARIANTS))
    for k in SENSING:
        print(f"| {k} | " + " | ".join(f"{ms[v].get(k, 0.0):.1f}" for v in VARIANTS) + " |")
    tot = {v: sum(ms[v].values()) for v in VARIANTS}
    print("| **all systems** | " + " | ".join(f"{tot[v]:.0f}" for v in VARIANTS) + " |")
    print("| ratio to default | " + " | ".join(f"{tot[v] / tot['default']:.2f}" for v in VARIANTS)
          + " |")  # fmt: skip
    print("| real-time factor | " + " | ".join(f"{r['rtf']:.1f}x" for r in res) + " |")


if __name__ == "__main__":
    main()
