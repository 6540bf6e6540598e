"""Cost of replayed background traffic against the same traffic flown as explicit flights.

N straight recorded tracks (10 s samples, 10 min) are replayed as a ``replay`` fleet; the
baseline flies the same N aircraft from the same starts as a ``flights`` fleet with course
keeping. Both runs use an empty city and the same rates, so the difference is the replay
system (one ``np.searchsorted`` over all samples per step) against course keeping and the
integrator; sensing, detection and the safety monitors run in both. Each configuration runs
``--reps`` times round-robin in one process; the table gives medians of the wall time per
simulated step, the share of the ``timed_traffic`` system, and the ratio replay / flights.

Usage::

    python tools/bench_replay.py [--ns 200,1000] [--steps 300] [--reps 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _recording(path: Path, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    start = rng.uniform(-8000, 8000, (n, 2))
    hdg = rng.uniform(0, 2 * np.pi, n)
    v = rng.uniform(30, 60, n)
    t = np.arange(0.0, 601.0, 10.0)
    rows = ["t_s,agent_id,x_m,y_m,z_m"]
    for i in range(n):
        x = start[i, 0] + v[i] * np.cos(hdg[i]) * t
        y = start[i, 1] + v[i] * np.sin(hdg[i]) * t
        rows.extend(f"{tt},{i},{xx:.3f},{yy:.3f},{200 + 3 * (i % 50)}"
                    for tt, xx, yy in zip(t, x, y, strict=True))  # fmt: skip
    path.write_text("\n".join(rows) + "\n")
    return np.column_stack([start, v, hdg])


def _world(kind: str, n: int, d: Path, rec: np.ndarray) -> Path:
    head = ("city: {kind: none, extent_m: [40000, 40000]}\n"
            "run: {duration_s: 600, dt_s: 0.1, record_every_s: 1.0}\n"
            "aircraft_types: {fast: {v_max_mps: 80}}\n")  # fmt: skip
    if kind == "replay":
        body = "fleets: [{name: bg, aircraft: fast, routes: {kind: replay, path: rec.csv}}]\n"
    else:
        fl = []
        for i, (x, y, v, h) in enumerate(rec):
            end = (x + v * np.cos(h) * 600, y + v * np.sin(h) * 600)
            fl.append(f"{{start_m: [{x:.3f}, {y:.3f}, {200 + 3 * (i % 50)}], "
                      f"start_speed_mps: {v:.3f}, start_heading_deg: {np.degrees(h):.4f}, "
                      f"waypoints: [[{end[0]:.3f}, {end[1]:.3f}, {200 + 3 * (i % 50)}, "
                      f"{v:.3f}]]}}")  # fmt: skip
        body = ("fleets: [{name: bg, aircraft: fast, routes: {kind: flights, flights: ["
                + ", ".join(fl) + "]}}]\n")  # fmt: skip
    p = d / f"{kind}-{n}.yaml"
    p.write_text(head + body)
    return p


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ns", default="200,1000")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    from airspace.config import schema
    from airspace.runner import build_world

    print(f"{'N':>6} {'flights ms/step':>16} {'replay ms/step':>15} {'timed_traffic':>14} "
          f"{'replay/flights':>15}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for n in (int(x) for x in args.ns.split(",")):
            rec = _recording(d / "rec.csv", n)
            worlds = {k: schema.load(_world(k, n, d, rec)) for k in ("flights", "replay")}
            wall: dict[str, list[float]] = {k: [] for k in worlds}
            share: list[float] = []
            for _ in range(args.reps):
                for k, res in worlds.items():
                    w = build_world(res)
                    for _ in range(5):  # spawn and compile outside the timing
                        w.step()
                    t0 = time.perf_counter()
                    for _ in range(args.steps):
                        w.step()
                    wall[k].append((time.perf_counter() - t0) / args.steps * 1e3)
                    if k == "replay":
                        share.append(w.timings["timed_traffic"] / sum(w.timings.values()))
            f, r = statistics.median(wall["flights"]), statistics.median(wall["replay"])
            print(f"{n:>6} {f:>16.2f} {r:>15.2f} {100 * statistics.median(share):>13.1f}% "
                  f"{r / f:>15.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
