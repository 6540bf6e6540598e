"""The visual sensor (see-and-avoid): range limited by the weather, field of view, line of sight.

An agent sees a candidate within ``min(sensors.visual.range_m, Weather.visibility_m)`` (read at
every step), inside its field of view ``fov_deg`` centred on its heading, when no building
blocks the line between them (Embree, one batched call per step). Observations carry the
observed aircraft's position, velocity and priority (its markings), no intent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from airspace.city.city import City
from airspace.components import Agent, Kinematics
from airspace.ecs.schedule import Phase, system
from airspace.kernels import sensing
from airspace.sensors import Candidates, Channel, Sensor, Weather, clear_line

INDEX = 0  # SOURCE_VISUAL


@dataclass(frozen=True)
class VisualTable:
    """Per aircraft type: sensor on, range before the weather [m], cosine of the half FOV."""

    on: np.ndarray
    range_m: np.ndarray
    cos_half_fov: np.ndarray


def table(scn) -> VisualTable:
    ts = [t.sensors.visual for t in scn.aircraft_types.values()]
    return VisualTable(
        on=np.array([v.enabled for v in ts], bool),
        range_m=np.array([v.range_m for v in ts], float),
        cos_half_fov=np.array([np.cos(np.deg2rad(v.fov_deg / 2)) for v in ts]),
    )


class VisualObservations(Channel):
    """What the visual sensor saw this step."""


def _table(resolved) -> VisualTable:
    return table(resolved.scenario)


def reach(scn, w) -> np.ndarray:
    tb = table(scn)
    return np.where(tb.on, np.minimum(tb.range_m, w.visibility_m), 0.0)


def timeout(scn) -> np.ndarray:
    return np.array([t.sensors.visual.track_timeout_s or t.sensors.track_timeout_s
                     for t in scn.aircraft_types.values()], float)  # fmt: skip


@system(
    Phase.SENSE,
    after=("sense_candidates",),
    reads={Candidates, Weather, VisualTable, City, "kinematics.*", "agent.*"},
    writes={VisualObservations},
)
def sense_visual(world) -> None:
    """Candidates in visual range and field of view with a clear line of sight."""
    f = world.fleet
    if f.n == 0:
        return
    cand = world.resources[Candidates]
    tb = world.resources[VisualTable]
    k, a = f.view(Kinematics), f.view(Agent)
    act = a.actype.astype(np.int64)
    r = np.where(tb.on, np.minimum(tb.range_m, world.resources[Weather].visibility_m), 0.0)[act]
    owner, other = cand.owner, cand.other
    vis = np.empty(owner.size, bool)
    sensing.in_view(k.pos, np.cos(k.heading), np.sin(k.heading), owner, other, r,
                    tb.cos_half_fov[act], cand.dist, vis)  # fmt: skip
    clear_line(world.resources[City], k.pos, owner, other, vis)
    seen = np.flatnonzero(vis)
    o, b = owner[seen], other[seen]
    world.resources[VisualObservations].put(
        o, b, cand.dist[seen], world.clock.t_s, np.take(k.pos, b, axis=0),
        np.take(k.vel, b, axis=0), a.priority[b], cand=seen,
    )  # fmt: skip


SENSOR = Sensor(
    "visual", INDEX, sense_visual, VisualObservations, _table, reach, timeout, identifies=True
)
