"""Part A of the urban-occlusion study: the street-corner encounter swept over the own drone's
offset from the building corner and the intruder's speed.

The case is ``tests/validation/scenarios/street_corner.yaml`` through the shared case builder
``tests/validation/urban_cases.py`` (:func:`corner`): the own drone flies east along the main
street at 20 m (below the 40 m roofs) from (-150 m, y0) at 10 m/s; a non-cooperative drone
(no transponder, no Remote ID, no avoidance: only line of sight can see it) comes south down the
side street x = 40 m, hidden behind the block north-west of the corner. The intruder is timed
onto a collision course: it starts at y = y0 + v * T_MEET_S, so that without avoidance both
reach (40 m, y0) together at T_MEET_S = 19 s (the own drone's unimpeded arrival there).
Under course keeping the line of sight clears the corner when the own drone passes
x = -10 m/s * |y0| / v (the bearing is constant on a collision course), i.e. 4 s + |y0| / v
before the meeting.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

#: the own drone reaches the intruder's street (x = 40 m) at 10 m/s after this time [s]
T_MEET_S = 19.0
#: the own drone's start x and speed (the scenario's) [m], [m/s]
OWN_X0_M, OWN_V_MPS = -150.0, 10.0
#: the NMAC cylinder of the scenario, horizontal [m]
NMAC_M = 15.0
OFFSETS_M = (-3.0, -5.0, -10.0, -15.0, -20.0, -30.0, -40.0)
SPEEDS_MPS = (2.5, 5.0, 7.5, 10.0)
#: label -> (plugin, guidance_params or None)
VARIANTS = {
    "none": ("none", None),
    "avoidance": ("avoidance", None),
    "iafb": ("iafb", None),  # information against the airspace of the triangle (default)
    "iafb_focus": ("iafb", "{info_basis: focus}"),  # the paper's rule: the whole triangle
    # the same laws against an intruder timed onto a collision course with the own drone as
    # IAFB flies it (its arrival at x = 40 m flown alone), not as it would fly unimpeded: the
    # worst timing for IAFB's slower approach
    "iafb_matched": ("iafb", None),
    "iafb_focus_matched": ("iafb", "{info_basis: focus}"),
}
DURATION_S = 40.0
#: the scenario's record period [s]
RECORD_S = 0.2


def cases_module():
    """The shared case builder (``tests/validation/urban_cases.py``), imported by path."""
    name = "urban_cases"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(
        name, ROOT / "tests" / "validation" / "urban_cases.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def intruder_start_y_m(y0_m: float, v_mps: float) -> float:
    """Start of the intruder on a collision course with the unimpeded own drone [m]."""
    return y0_m + v_mps * T_MEET_S


def sight_x_m(y0_m: float, v_mps: float) -> float:
    """Own x where the line of sight clears the corner under course keeping [m]."""
    return -OWN_V_MPS * abs(y0_m) / v_mps


@dataclass(frozen=True)
class Row:
    variant: str
    y0_m: float
    intruder_v_mps: float
    meet_s: float  # when the intruder reaches the own lane: the own drone's arrival there
    miss_m: float  # closest 3-D distance between the two drones
    t_min_s: float  # when
    first_seen_s: float  # own drone's first track of the intruder
    first_seen_m: float  # horizontal distance then
    warning_s: float  # t_min - first_seen: how long before the closest approach it saw it
    own_v_at_seen_mps: float  # own horizontal speed at first sight
    own_v_min_mps: float
    nmac: bool  # miss < NMAC_M (the scenario's 15 m cylinder; all at one altitude)
    collisions: int  # building collisions
    modes: str
    cpu_s: float


_SOLO: dict[tuple[str, float], float] = {}


def solo_meet_s(variant: str, y0_m: float) -> float:
    """When the own drone, flying ``variant`` alone, reaches the intruder's street (x = 40 m)."""
    key = (variant, y0_m)
    if key not in _SOLO:
        plugin, params = VARIANTS[variant]
        o = cases_module().corner(plugin, y0_m, params=params, solo=True, duration_s=60.0)
        i = int(np.argmax(o.own_x_m >= 40.0))
        if o.own_x_m[i] < 40.0:
            raise RuntimeError(f"{variant} at y0 = {y0_m} m never reached x = 40 m alone")
        # linear between the two records around the crossing (records every 0.2 s from 0)
        x0, x1 = o.own_x_m[i - 1], o.own_x_m[i]
        _SOLO[key] = RECORD_S * (i - 1 + (40.0 - x0) / (x1 - x0))
    return _SOLO[key]


def fly(variant: str, y0_m: float, v_mps: float, duration_s: float = DURATION_S) -> Row:
    u = cases_module()
    plugin, params = VARIANTS[variant]
    t0 = time.process_time()
    meet = solo_meet_s(variant, y0_m) if variant.endswith("_matched") else T_MEET_S
    o = u.corner(
        plugin, y0_m, params=params, intruder_speed_mps=v_mps,
        intruder_start_y_m=y0_m + v_mps * meet, duration_s=max(duration_s, meet + 20.0),
    )  # fmt: skip
    cpu = time.process_time() - t0
    seen = o.first_seen_s
    v_seen = float("nan")
    if math.isfinite(seen):
        # trajectories are recorded every 0.2 s from t = 0
        i = min(int(round(seen / 0.2)), len(o.own_speed_mps) - 1)
        v_seen = float(o.own_speed_mps[i])
    return Row(
        variant, y0_m, v_mps, meet, o.min_distance_m, o.t_min_s, seen, o.first_seen_m,
        o.t_min_s - seen if math.isfinite(seen) else float("nan"), v_seen,
        float(o.own_speed_mps.min()), bool(o.min_distance_m < NMAC_M), o.collisions,
        ",".join(o.modes), cpu,
    )  # fmt: skip


def sweep(variants=tuple(VARIANTS), offsets=OFFSETS_M, speeds=SPEEDS_MPS, progress=None):
    rows = []
    for var in variants:
        for v in speeds:
            for y0 in offsets:
                rows.append(fly(var, y0, v))
                if progress:
                    progress(rows[-1])
    return rows
