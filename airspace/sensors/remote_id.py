"""Drone Remote ID: a short-range broadcast of identity, position and velocity, blocked by
buildings.

A broadcasting aircraft (``sensors.remote_id.broadcast`` of its type, or the fleet's
``remote_id``, so equipage mixes per fleet) sends a message every ``update_every_s`` (1 Hz by
default, as the broadcast Remote ID rules require at least; each aircraft at its own phase). An
aircraft with a receiver (``sensors.remote_id.receiver``) gets it within ``range_m`` (a few
hundred metres: a Bluetooth or Wi-Fi beacon) when the message does not drop out and, unless the
receiving type sets ``line_of_sight: false``, no building stands between them (one Embree call
per step). Observations carry position, velocity and priority (the broadcast identifies the
aircraft), no intent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from airspace.city.city import City
from airspace.components import Agent, Kinematics
from airspace.config.schema import Rates
from airspace.ecs.schedule import Phase, system
from airspace.sensors import Candidates, Channel, Sensor, broadcast_phase, clear_line, emits_now
from airspace.systems.resources import rng_stream

INDEX = 3  # SOURCE_REMOTE_ID
SALT = 0xBF58476D1CE4E5B9


@dataclass(frozen=True)
class RemoteIdTable:
    """Per aircraft type: receiver range [m] (0: none), dropout, broadcast period [s], LOS; per
    fleet: broadcasts."""

    range_m: np.ndarray
    dropout_p: np.ndarray
    period_s: np.ndarray
    line_of_sight: np.ndarray
    fleet_broadcast: np.ndarray
    rng: np.random.Generator  # dropout draws


class RemoteIdObservations(Channel):
    """What the Remote ID receivers got this step."""


def table(resolved) -> RemoteIdTable:
    scn = resolved.scenario
    rs = [t.sensors.remote_id for t in scn.aircraft_types.values()]
    return RemoteIdTable(
        rng=rng_stream(scn.run.seed, "system", "sense.remote_id.dropout"),
        range_m=np.array([r.range_m if r.receiver else 0.0 for r in rs], float),
        dropout_p=np.array([r.dropout_p for r in rs], float),
        period_s=np.array([r.update_every_s for r in rs], float),
        line_of_sight=np.array([r.line_of_sight for r in rs], bool),
        fleet_broadcast=np.array([_broadcasts(scn, f) for f in scn.fleets], bool),
    )


def _broadcasts(scn, fleet) -> bool:
    if fleet.remote_id is not None:
        return fleet.remote_id
    return scn.aircraft_types[fleet.aircraft].sensors.remote_id.broadcast


def reach(scn, w) -> np.ndarray:
    rs = [t.sensors.remote_id for t in scn.aircraft_types.values()]
    return np.array([r.range_m if r.receiver else 0.0 for r in rs], float)


def timeout(scn) -> np.ndarray:
    return np.array([t.sensors.remote_id.track_timeout_s or t.sensors.track_timeout_s
                     for t in scn.aircraft_types.values()], float)  # fmt: skip


@system(
    Phase.SENSE,
    after=("sense_candidates",),
    reads={Candidates, City, Rates, "kinematics.*", "agent.*"},
    writes={RemoteIdTable, RemoteIdObservations},
)
def sense_remote_id(world) -> None:
    """Candidates whose Remote ID broadcast of this step reaches the receiver in the open."""
    f = world.fleet
    if f.n == 0:
        return
    cand = world.resources[Candidates]
    tb = world.resources[RemoteIdTable]
    k, a = f.view(Kinematics), f.view(Agent)
    act = a.actype.astype(np.int64)
    owner, other = cand.owner, cand.other
    t = world.clock.t_s
    period = tb.period_s[act]
    tx = tb.fleet_broadcast[a.fleet.astype(np.int64)] & emits_now(
        t, world.resources[Rates].sense_every_s, broadcast_phase(f.eid, period, SALT), period
    )
    heard = (cand.dist < tb.range_m[act][owner]) & tx[other]
    if tb.dropout_p.any():
        u = tb.rng.random(owner.size)
        heard &= u >= tb.dropout_p[act][owner]
    if tb.line_of_sight.any():
        los = tb.line_of_sight[act][owner] & heard
        heard &= ~(los & ~clear_line(world.resources[City], k.pos, owner, other, los.copy()))
    heard = np.flatnonzero(heard)
    o, b = owner[heard], other[heard]
    world.resources[RemoteIdObservations].put(
        o, b, cand.dist[heard], t, k.pos[b], k.vel[b], a.priority[b], cand=heard
    )


SENSOR = Sensor(
    "remote_id",
    INDEX,
    sense_remote_id,
    RemoteIdObservations,
    table,
    reach,
    timeout,
    identifies=True,
)
