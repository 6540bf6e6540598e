"""Run ``worlds/paper_wall.yaml`` through the airspace engine and compare with the reference.

Usage::

    python experiments/higuchi2011/engine_check.py          # 15 engine runs, ~6 min (shared 2 cores)

For every y0 and guidance (``iafb``, ``avoidance``, and ``iafb`` with ``info_model: rays``
against the engine's Embree mesh of the wall) it runs the engine on the paper world (the
y0 and the plugin set with ``--set``-style overrides), reads ``trajectories.parquet`` and writes
``engine_check.csv``: minimum distance, its time, the group, and the first time the evader
entered avoidance, next to the same numbers from the reference simulator, and the time of a
collision with the wall if the engine reported one (the reference, like the paper, has none).
"""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from airspace_guidance_paper.reference import simulate

from airspace import runner
from airspace.config.schema import load

HERE = Path(__file__).resolve().parent
WORLD = HERE.parents[1] / "worlds" / "paper_wall.yaml"
Y0 = (0.0, -10.0, -20.0, -30.0, -40.0)


def engine_run(y0: float, guidance: str, tmp: Path) -> dict:
    """One engine run; metrics from its trajectory table."""
    sets = [f"fleets.0.routes.start_m=[-150, {y0}, 50]",
            f"fleets.0.routes.waypoints=[[100000, {y0}, 50, 10]]",
            f"fleets.0.guidance={guidance}"]  # fmt: skip
    if guidance == "iafb-rays":  # I_L from the ray fan against the engine's Embree wall mesh
        sets[2] = "fleets.0.guidance=iafb"
        sets.append("fleets.0.guidance_params={defaults: paper, info_model: rays, "
                    "max_track_age_s: 0.03}")
    elif guidance != "iafb":  # the avoidance plugin has no information-model parameters
        sets.append("fleets.0.guidance_params={defaults: paper, max_track_age_s: 0.03}")
    out = tmp / f"{guidance}_{int(-y0)}"
    runner.run(load(WORLD, sets), out)
    t = pq.read_table(out / "trajectories.parquet").to_pydict()
    fleet = np.array(t["fleet"])
    ev, it = fleet == "evader", fleet == "intruder"
    ts = np.array(t["t_s"])[ev]
    both = np.isin(np.array(t["t_s"]), ts)  # the evader may end early (a collision)
    pe = np.column_stack([np.array(t["x_m"])[ev], np.array(t["y_m"])[ev]])
    pi = np.column_stack([np.array(t["x_m"])[it & both], np.array(t["y_m"])[it & both]])
    d = np.linalg.norm(pe - pi, axis=1)
    k = int(d.argmin())
    vi = pi[-1] - pi[0]
    mode = np.array(t["mode"])[ev]
    avoid = np.flatnonzero(mode == "avoid")
    events = pq.read_table(out / "events.parquet").to_pydict()
    hit = [ti for ti, kind in zip(events["t_s"], events["kind"], strict=True)
           if kind in ("collision", "ground_collision")]  # fmt: skip
    return {
        "collision_s": float(hit[0]) if hit else float("nan"),
        "min_distance_m": float(d[k]),
        "t_min_s": float(ts[k]),
        "group": "B" if float((pe[k] - pi[k]) @ vi) > 0 else "A",
        "t_avoid_s": float(ts[avoid[0]]) if avoid.size else float("nan"),
    }


def main() -> int:
    """Run the 15 engine cases and write ``engine_check.csv``."""
    ref = {}
    for g in ("iafb", "avoidance", "iafb-rays"):
        run = simulate("iafb", {"info_model": "rays"}) if g == "iafb-rays" else simulate(g)
        avoid = run.modes.index("avoid")
        for r, row in enumerate(run.summary):
            k = np.flatnonzero(run.mode[:, r] == avoid)
            ref[g, row["y0_m"]] = {**row, "t_avoid_s": float(run.t[k[0]]) if k.size else np.nan}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for g in ("iafb", "avoidance", "iafb-rays"):
            for y0 in Y0:
                e = engine_run(y0, g, Path(tmp))
                r = ref[g, y0]
                rows.append({
                    "y0_m": f"{y0:g}", "guidance": g,
                    "engine_min_distance_m": f"{e['min_distance_m']:.3f}",
                    "reference_min_distance_m": f"{r['min_distance_m']:.3f}",
                    "engine_t_min_s": f"{e['t_min_s']:.2f}",
                    "reference_t_min_s": f"{r['t_min_s']:.2f}",
                    "engine_group": e["group"], "reference_group": r["group"],
                    "engine_t_avoid_s": f"{e['t_avoid_s']:.2f}",
                    "reference_t_avoid_s": f"{r['t_avoid_s']:.2f}",
                    "engine_collision_s": f"{e['collision_s']:.2f}",
                })  # fmt: skip
                print(rows[-1], flush=True)
    with (HERE / "engine_check.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
