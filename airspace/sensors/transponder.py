"""The cooperative link (transponder / ADS-B-like): both ends equipped, range, dropouts.

An agent with a receiver (``sensors.cooperative.receiver``) hears a candidate within its
``range_m`` whose transponder is on (``agent.cooperative``: the type's ``transponder``, or the
fleet's) and broadcast since the last sensing step (every ``update_every_s``, each aircraft at
its own phase), unless the message drops out (``dropout_p`` per observation). Buildings do not
block it unless the receiving type sets ``line_of_sight: true``. Observations carry position,
velocity, priority and the broadcast intent.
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

INDEX = 1  # SOURCE_COOPERATIVE
SALT = 0x9E3779B97F4A7C15


@dataclass(frozen=True)
class LinkTable:
    """Per aircraft type: receiver range [m] (0: none), dropout, broadcast period [s], LOS; the
    dropout draws."""

    range_m: np.ndarray
    dropout_p: np.ndarray
    period_s: np.ndarray
    line_of_sight: np.ndarray
    rng: np.random.Generator


class LinkObservations(Channel):
    """What the cooperative link delivered this step."""


def table(resolved) -> LinkTable:
    scn = resolved.scenario
    cs = [t.sensors.cooperative for t in scn.aircraft_types.values()]
    return LinkTable(
        rng=rng_stream(scn.run.seed, "system", "sense.dropout"),
        range_m=np.array([c.range_m if c.receiver else 0.0 for c in cs], float),
        dropout_p=np.array([c.dropout_p for c in cs], float),
        period_s=np.array([c.update_every_s for c in cs], float),
        line_of_sight=np.array([c.line_of_sight for c in cs], bool),
    )


def reach(scn, w) -> np.ndarray:
    return np.array([t.sensors.cooperative.range_m if t.sensors.cooperative.receiver else 0.0
                     for t in scn.aircraft_types.values()], float)  # fmt: skip


def timeout(scn) -> np.ndarray:
    return np.array([t.sensors.cooperative.track_timeout_s or t.sensors.track_timeout_s
                     for t in scn.aircraft_types.values()], float)  # fmt: skip


@system(
    Phase.SENSE,
    after=("sense_candidates",),
    reads={Candidates, City, Rates, "kinematics.*", "agent.*"},
    writes={LinkTable, LinkObservations},
)
def sense_transponder(world) -> None:
    """Candidates heard on the cooperative link this step."""
    f = world.fleet
    if f.n == 0:
        return
    cand = world.resources[Candidates]
    tb = world.resources[LinkTable]
    k, a = f.view(Kinematics), f.view(Agent)
    act = a.actype.astype(np.int64)
    owner, other = cand.owner, cand.other
    u = tb.rng.random(owner.size)
    period = tb.period_s[act]
    phase = broadcast_phase(f.eid, period, SALT)
    dt_sense = world.resources[Rates].sense_every_s
    tx = a.cooperative & emits_now(world.clock.t_s, dt_sense, phase, period)
    heard = (cand.dist < tb.range_m[act][owner]) & tx[other] & (u >= tb.dropout_p[act][owner])
    if tb.line_of_sight.any():
        los = tb.line_of_sight[act][owner] & heard
        blocked = los & ~clear_line(world.resources[City], k.pos, owner, other, los.copy())
        heard &= ~blocked
    heard = np.flatnonzero(heard)
    o, b = owner[heard], other[heard]
    world.resources[LinkObservations].put(o, b, cand.dist[heard], world.clock.t_s,
                                          np.take(k.pos, b, axis=0), np.take(k.vel, b, axis=0),
                                          a.priority[b], a.intent[b], cand=heard)  # fmt: skip


SENSOR = Sensor(
    "transponder",
    INDEX,
    sense_transponder,
    LinkObservations,
    table,
    reach,
    timeout,
    identifies=True,
)
