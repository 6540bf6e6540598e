"""The hand-checkable street cases below the rooftops: a two-sided canyon and a street corner.

Scenario files in ``tests/validation/scenarios/``; :func:`fly` runs one of them with a plugin on
the own drone(s) and returns what the tests and ``tools/urban_cases.py`` check: building
collisions, the closest approach between the two drones, and the own drone's speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.compute as pc

import airspace

HERE = Path(__file__).parent / "scenarios"
CANYON = HERE / "street_canyon.yaml"
CORNER = HERE / "street_corner.yaml"
PLUGINS = ("none", "avoidance", "iafb", "mvp", "tcas")
#: lateral offsets of the two head-on drones in the canyon [m] (east at +d/2, west at -d/2)
CANYON_OFFSETS_M = (0.0, 2.0, 8.0)
#: own drone's offset from the corner in the corner case [m] (the paper's y0, shifted off the
#: building: y0 = 0 would touch the corner with the rotor disc)
CORNER_Y0_M = (-3.0, -10.0, -20.0)


@dataclass(frozen=True)
class Outcome:
    collisions: int  # building collisions (rotor disc touching a building)
    min_distance_m: float  # closest 3-D distance between the two drones (recorded samples)
    own_speed_mps: np.ndarray  # the own drone's horizontal speed at each record
    own_x_m: np.ndarray
    own_y_m: np.ndarray
    own_z_m: np.ndarray
    arrived: int  # flights that reached their last waypoint
    modes: tuple[str, ...]  # guidance modes the own drone flew
    # the own drone's first track of the other one (its first ``detection`` event): time [s]
    # and horizontal distance [m]; NaN when it never saw it
    first_seen_s: float = float("nan")
    first_seen_m: float = float("nan")
    t_min_s: float = float("nan")  # time of the closest approach [s]


def _pairs(plugin: str, params: str | None, guard: bool | None, fleets: tuple[int, ...]):
    out = []
    for i in fleets:
        out.append(f"fleets.{i}.guidance={plugin}")
        if params is not None:
            out.append(f"fleets.{i}.guidance_params={params}")
        if guard is not None:
            out.append(f"fleets.{i}.building_guard={'true' if guard else 'false'}")
    return out


def fly(path: Path, overrides: list[str]) -> Outcome:
    res = airspace.run(path, overrides=overrides)
    tr = res.trajectories
    ev = res.events
    coll = int(pc.sum(pc.equal(ev["kind"], "collision")).as_py() or 0)
    fleet = np.asarray(tr["fleet"].to_pylist())
    t = np.asarray(tr["t_s"])
    pos = np.stack([np.asarray(tr[c]) for c in ("x_m", "y_m", "z_m")], 1)
    own_name = "own" if "own" in fleet else "east"
    own = fleet == own_name
    other = ~own
    d, t_min = np.inf, float("nan")
    if other.any():
        to, tt = t[own], t[other]
        common, io, it = np.intersect1d(to, tt, return_indices=True)
        if common.size:
            dist = np.linalg.norm(pos[own][io] - pos[other][it], axis=1)
            d, t_min = float(dist.min()), float(common[int(dist.argmin())])
    seen_s = seen_m = float("nan")
    ids = np.asarray(tr["agent_id"])
    own_ids = np.unique(ids[own])
    det = np.flatnonzero(
        (np.asarray(ev["kind"].to_pylist()) == "detection")
        & np.isin(np.asarray(ev["agent_a"]), own_ids)
        & ~np.isin(np.asarray(ev["agent_b"]), own_ids)
    )
    if det.size:
        seen_s = float(np.asarray(ev["t_s"])[det[0]])
        seen_m = float(np.asarray(ev["d_h_m"])[det[0]])
    v = np.hypot(np.asarray(tr["vx_mps"])[own], np.asarray(tr["vy_mps"])[own])
    modes = tuple(sorted(set(np.asarray(tr["mode"].to_pylist())[own].tolist())))
    arrived = int(pc.sum(res.agents["arrived"].cast("int64")).as_py() or 0)
    return Outcome(coll, d, v, pos[own, 0], pos[own, 1], pos[own, 2], arrived, modes,
                   seen_s, seen_m, t_min)  # fmt: skip


def canyon(
    plugin: str,
    offset_m: float,
    *,
    params: str | None = None,
    guard=None,
    solo=False,
    duration_s: float | None = None,
) -> Outcome:
    """Two drones head-on in the canyon, both flying ``plugin`` (``solo``: the east one alone)."""
    h = offset_m / 2.0
    ov = [
        f"fleets.0.routes.start_m=[-300,{h},20]",
        f"fleets.0.routes.waypoints=[[450,{h},20,10]]",
        f"fleets.1.routes.start_m=[300,{-h},20]",
        f"fleets.1.routes.waypoints=[[-450,{-h},20,10]]",
        *_pairs(plugin, params, guard, (0, 1)),
    ]
    if solo:
        ov.append("fleets.1.count=0")
    if duration_s is not None:
        ov.append(f"run.duration_s={duration_s}")
    return fly(CANYON, ov)


def corner(
    plugin: str,
    y0_m: float,
    *,
    params: str | None = None,
    guard=None,
    intruder_speed_mps: float | None = None,
    intruder_start_y_m: float | None = None,
    duration_s: float | None = None,
    solo: bool = False,
) -> Outcome:
    """The own drone (``plugin``) past the corner at offset ``y0_m``; the intruder flies none.

    ``intruder_speed_mps`` and ``intruder_start_y_m`` move the intruder along its side street
    (x = 40 m, southbound; default the scenario's 2.5 m/s from y = 50 m); ``solo``: the own
    drone alone.
    """
    ov = [
        f"fleets.0.routes.start_m=[-150,{y0_m},20]",
        f"fleets.0.routes.waypoints=[[600,{y0_m},20,10]]",
        *_pairs(plugin, params, guard, (0,)),
    ]
    if intruder_start_y_m is not None:
        ov.append(f"fleets.1.routes.start_m=[40,{intruder_start_y_m},20]")
    if intruder_speed_mps is not None:
        v = intruder_speed_mps
        ov += [f"fleets.1.routes.start_speed_mps={v}",
               f"fleets.1.routes.waypoints=[[40,-100000,20,{v}]]"]  # fmt: skip
    if duration_s is not None:
        ov.append(f"run.duration_s={duration_s}")
    if solo:
        ov.append("fleets.1.count=0")
    return fly(CORNER, ov)
