"""A primary radar on board: range, field of view, scan period; no identity, no transponder.

**Why airborne.** The tracks of this engine belong to each aircraft (what *it* knows). A ground
radar in a city is masked by the buildings around it and reaches the aircraft only through an
uplink (a traffic-information service), a second system with its own latency and coverage; an
on-board detect-and-avoid radar (the compact electronically scanned radars small drones and
helicopters carry for this) feeds the aircraft's own tracks directly, like its eyes and its
transponder receiver. So this radar is carried by aircraft types (``sensors.radar``).

**What it delivers.** Once per scan (``update_every_s``, each radar at its own phase; a sensing
step includes the scans that fell within the last sensing interval) it detects every candidate
within ``range_m`` (3-D), inside ``fov_deg`` centred on the heading and, unless
``line_of_sight: false``, with no building in between (radio does not pass through buildings;
one Embree call per step). It needs nothing from the target: no transponder, no visibility. A
detection is a *plot*: a position, no identity (priority 0), no intent. The velocity comes from
the radar's own tracking: the difference of two consecutive plots of the same aircraft, so a
target is reported from its second plot on (track confirmation), with the exact velocity on a
straight path and a lag of half a scan in turns. Plots older than ``2.5`` scans are forgotten.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from airspace.city.city import City
from airspace.components import Agent, Kinematics
from airspace.config.schema import Rates
from airspace.ecs.schedule import Phase, system
from airspace.kernels import sensing
from airspace.sensors import Candidates, Channel, Sensor, broadcast_phase, clear_line, emits_now
from airspace.systems.resources import pair_key

INDEX = 2  # SOURCE_RADAR
SALT = 0xD1B54A32D192ED03
#: a plot is kept for velocity this many scans of the observing radar
PLOT_MEMORY_SCANS = 2.5


@dataclass(frozen=True)
class RadarTable:
    """Per aircraft type: range [m] (0: no radar), cosine of the half FOV, scan period [s], LOS."""

    range_m: np.ndarray
    cos_half_fov: np.ndarray
    period_s: np.ndarray
    line_of_sight: np.ndarray


class RadarObservations(Channel):
    """What the radars reported this step."""


def _resources(resolved) -> tuple[RadarTable, Plots]:
    return table(resolved.scenario), Plots()


def table(scn) -> RadarTable:
    rs = [t.sensors.radar for t in scn.aircraft_types.values()]
    return RadarTable(
        range_m=np.array([r.range_m if r.enabled else 0.0 for r in rs], float),
        cos_half_fov=np.array([np.cos(np.deg2rad(r.fov_deg / 2)) for r in rs]),
        period_s=np.array([r.update_every_s for r in rs], float),
        line_of_sight=np.array([r.line_of_sight for r in rs], bool),
    )


def reach(scn, w) -> np.ndarray:
    return table(scn).range_m


def timeout(scn) -> np.ndarray:
    return np.array([t.sensors.radar.track_timeout_s or t.sensors.track_timeout_s
                     for t in scn.aircraft_types.values()], float)  # fmt: skip


@dataclass
class Plots:
    """The last plot of each (radar, target) pair: sorted pair keys (entity indices), the two
    entity ids (a reused index is another aircraft), position, time."""

    key: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    eids: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    keep_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # forget after this age

    def update(self, t: float, key, eids, pos, keep_s):
        """Velocities of the pairs plotted before (NaN: first plot), then store the new plots."""
        vel = np.full((key.size, 3), np.nan)
        if self.key.size and key.size:
            i = np.minimum(np.searchsorted(self.key, key), self.key.size - 1)
            dt = t - self.t_s[i]
            ok = (self.key[i] == key) & (self.eids[i] == eids).all(axis=1)
            ok &= (dt > 0) & (dt <= self.keep_s[i])
            vel[ok] = (pos[ok] - self.pos[i[ok]]) / dt[ok, None]
        old = (t - self.t_s <= self.keep_s) & ~np.isin(self.key, key)
        k = np.concatenate([self.key[old], key])
        order = np.argsort(k, kind="stable")
        self.key = k[order]
        self.eids = np.concatenate([self.eids[old], eids])[order]
        self.pos = np.concatenate([self.pos[old], pos])[order]
        self.t_s = np.concatenate([self.t_s[old], np.full(key.size, t)])[order]
        self.keep_s = np.concatenate([self.keep_s[old], keep_s])[order]
        return vel


@system(
    Phase.SENSE,
    after=("sense_candidates",),
    reads={Candidates, RadarTable, City, Rates, "kinematics.*", "agent.*"},
    writes={Plots, RadarObservations},
)
def sense_radar(world) -> None:
    """Candidates in the beam of a radar that scanned this step; velocity from its plots."""
    f = world.fleet
    if f.n == 0:
        return
    cand = world.resources[Candidates]
    tb = world.resources[RadarTable]
    plots = world.resources[Plots]
    k, a = f.view(Kinematics), f.view(Agent)
    act = a.actype.astype(np.int64)
    t = world.clock.t_s
    period = tb.period_s[act]
    scan = (tb.range_m[act] > 0) & emits_now(
        t, world.resources[Rates].sense_every_s, broadcast_phase(f.eid, period, SALT), period
    )
    pick = np.flatnonzero(scan[cand.owner])
    owner, other, dist = cand.owner[pick], cand.other[pick], cand.dist[pick]
    hit = np.empty(owner.size, bool)
    sensing.in_view(k.pos, np.cos(k.heading), np.sin(k.heading), owner, other,
                    tb.range_m[act], tb.cos_half_fov[act], dist, hit)  # fmt: skip
    if tb.line_of_sight.any():
        los = tb.line_of_sight[act][owner] & hit
        hit &= ~(los & ~clear_line(world.resources[City], k.pos, owner, other, los.copy()))
    owner, other, dist, pick = owner[hit], other[hit], dist[hit], pick[hit]
    key = pair_key(f.eid[owner], f.eid[other])
    order = np.argsort(key, kind="stable")
    owner, other, dist, key, pick = (x[order] for x in (owner, other, dist, key, pick))
    pos = k.pos[other]
    eids = np.stack([f.eid[owner], f.eid[other]], axis=1)
    vel = plots.update(t, key, eids, pos, PLOT_MEMORY_SCANS * period[owner])
    conf = ~np.isnan(vel[:, 0])  # confirmed: a second plot
    world.resources[RadarObservations].put(
        owner[conf], other[conf], dist[conf], t, pos[conf], vel[conf], cand=pick[conf]
    )


SENSOR = Sensor(
    "radar", INDEX, sense_radar, RadarObservations, _resources, reach, timeout, identifies=False
)
