"""SENSE and DETECT on what agents know: sensors -> tracks -> predicted conflicts.

Each sensing step finds, for every agent, the ``TRACK_K`` nearest aircraft within its longest
sensor range (a k-nearest grid search: memory O(n K) whatever the density), then decides per
direction (owner sees other) what each sensor delivers:

* **visual**: within the owner's visual range (limited by the weather visibility), inside its
  field of view, and with a clear line of sight through the city (Embree, one batched call per
  step for all candidates);
* **cooperative** (transponder / ADS-B-like): the other has a working transponder that
  broadcast since the last sensing step (``update_every_s``, each aircraft at its own phase),
  the owner a receiver, within range, and the observation survives a random dropout. Not
  blocked by buildings; carries the other's broadcast intent.

Observations refresh tracks; a track keeps, per source, when that source last observed the
aircraft and what it said (position, velocity, priority, intent), and loses the source after
that source's ``track_timeout_s`` (the owner type's visual or cooperative one, by default its
``sensors.track_timeout_s``). So a transponder heard at 1 Hz and a visual sighting at every
0.5 s sensing step make one track that stays cooperative, with its intent, between messages.
The track's source bits are the sources still alive; its state is the freshest of them,
dead-reckoned between observations; it is dropped when no source is left. Each agent keeps up
to ``TRACK_K`` tracks in fixed slots (``components.Trk``), so tracks are compacted with the
rest of the fleet table: the candidates are the K nearest in range, and of those the ones some
sensor observes are tracked (a nearer aircraft that no sensor observes still takes a candidate
place: a capacity limit, documented).
Guidance plugins see tracks only; the safety monitors (``systems.safety``) use the truth.
"""

from __future__ import annotations

import numpy as np

from airspace.city.city import City
from airspace.components import TRACK_K, Agent, Envelope, Kinematics, Trk
from airspace.config.schema import Rates, Separation
from airspace.ecs.schedule import Phase, system
from airspace.guidance.protocol import SOURCE_COOPERATIVE, SOURCE_VISUAL
from airspace.kernels import cpa, sensing
from airspace.systems.resources import EventLog, Streams, TypeTable


@system(
    Phase.SENSE,
    after=("announce_departures", "update_floor", "building_clearance"),
    reads={"kinematics.*", "agent.*", City, TypeTable, Rates},
    writes={"trk.*", EventLog, Streams},
)
def sense_tracks(world) -> None:
    """Observe every pair in sensor range, then merge the observations into the track slots."""
    city = world.resources[City]
    f = world.fleet
    n = f.n
    if n == 0:
        return
    t = world.clock.t_s
    k, a = f.view(Kinematics), f.view(Agent)
    ty = world.resources[TypeTable]
    act = a.actype.astype(np.int64)
    r_vis = np.where(ty.visual_on, ty.visual_range, 0.0)[act]
    r_coop = np.where(ty.coop_rx, ty.coop_range, 0.0)[act]
    r_max = float(max(r_vis.max(), r_coop.max(), 0.0))
    nb_idx = np.empty((n, TRACK_K), np.int64)
    nb_d = np.empty((n, TRACK_K))
    if n >= 2 and r_max > 0:
        span = np.ptp(k.pos[:, :2], axis=0).max() + 1.0
        cell = float(np.clip(span / np.sqrt(n) * np.sqrt(TRACK_K) / 2, span / 2048, r_max))
        sensing.knn_within(k.pos, r_max, TRACK_K, cell, nb_idx, nb_d)
    else:
        nb_idx[:] = -1
    owner, slot = np.nonzero(nb_idx >= 0)
    other, dist = nb_idx[owner, slot], nb_d[owner, slot]
    vis, coop = np.empty(owner.size, bool), np.empty(owner.size, bool)
    u = world.resources[Streams].stream("sense.dropout").random(owner.size)
    # A transponder broadcasts once per period; each aircraft at its own phase (from its id),
    # so a sensing step hears those whose broadcast fell within the last sensing interval.
    period = ty.coop_period[act]
    dt_sense = world.resources[Rates].sense_every_s
    phase = (
        (f.eid.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15) >> np.uint64(11)).astype(
            np.float64
        )
        / float(1 << 53)
        * period
    )
    since = np.mod(t - phase, period)
    tx = a.cooperative & ((since < dt_sense) | (period <= dt_sense))
    sensing.observe_directed(
        k.pos,
        np.cos(k.heading),
        np.sin(k.heading),
        owner,
        other,
        r_vis,
        ty.visual_cos_half_fov[act],
        r_coop,
        np.ascontiguousarray(tx),
        u,
        ty.coop_dropout[act],
        dist,
        vis,
        coop,
    )
    if city.building_count:
        q = np.flatnonzero(vis)
        if q.size:
            vis[q] &= ~city.occluded(k.pos[owner[q]], k.pos[other[q]])
    src = (vis * SOURCE_VISUAL | coop * SOURCE_COOPERATIVE).astype(np.int8)
    seen = src > 0
    owner, other, src = owner[seen], other[seen], src[seen]
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(owner, minlength=n), out=ptr[1:])
    coop_obs = (src & SOURCE_COOPERATIVE) != 0
    tk = f.view(Trk)
    alive = f.entities.alive(tk.other.ravel()).reshape(tk.other.shape)
    fresh = np.zeros(other.size, bool)
    sensing.merge_tracks(
        t,
        ptr,
        f.eid[other],
        k.pos[other],
        k.vel[other],
        src,
        a.cooperative[other],
        a.priority[other],
        np.where(coop_obs, a.intent[other], 0).astype(np.int16),
        k.pos,
        np.ascontiguousarray(ty.track_timeout[act]),
        alive,
        tk.other,
        tk.pos,
        tk.vel,
        tk.t_obs,
        tk.source,
        tk.coop,
        tk.prio,
        tk.intent,
        tk.t_src,
        tk.pos_src,
        tk.vel_src,
        tk.prio_src,
        tk.intent_src,
        fresh,
    )
    if fresh.any():
        owner = np.repeat(np.arange(n), np.diff(ptr))[fresh]
        oth = other[fresh]
        rel = k.pos[oth] - k.pos[owner]
        world.resources[EventLog].add(
            t,
            "detection",
            f.eid[owner],
            f.eid[oth],
            d_h=np.hypot(rel[:, 0], rel[:, 1]),
            d_v=np.abs(rel[:, 2]),
            pos=k.pos[owner],
        )


@system(
    Phase.DETECT,
    reads={"trk.*", "kinematics.*", Separation},
    writes={"trk.conflict", "trk.t_in", "trk.t_cpa", "trk.d_cpa_h"},
)
def detect_track_conflicts(world) -> None:
    """Predict conflicts on every track (dead-reckoned) against the owner's own state."""
    f = world.fleet
    if f.n == 0:
        return
    k, tk = f.view(Kinematics), f.view(Trk)
    sep = world.resources[Separation]
    # the same straight-line cylinder test as airspace.conflicts_for_pairs, on the slots
    cpa.track_conflicts(k.pos, k.vel, tk.other, tk.pos, tk.vel, tk.t_obs, world.clock.t_s,
                        sep.horizontal_m, sep.vertical_m, sep.lookahead_s, tk.conflict, tk.t_in,
                        tk.t_cpa, tk.d_cpa_h)  # fmt: skip


@system(Phase.SENSE, reads={"kinematics.pos", City}, writes={"agent.floor"})
def update_floor(world) -> None:
    """The highest rooftop within 50 m of each agent (guidance plugins read it as ``floor_m``)."""
    city = world.resources[City]
    f = world.fleet
    if f.n and city.building_count:
        xy = f.column("kinematics.pos")[:, :2]
        f.column("agent.floor")[:] = city.height_grid.max_along(xy, xy, 50.0)  # upper bound


CLEARANCE_BAND_M = 100.0


@system(
    Phase.SENSE,
    after=("update_floor",),
    reads={"kinematics.pos", "envelope.radius", "agent.floor", City},
    writes={"agent.min_clearance"},
)
def building_clearance(world) -> None:
    """Distance from each rotor disc to the nearest building (python-fcl BVH), at a low rate."""
    city = world.resources[City]
    f = world.fleet
    if f.n == 0 or not city.building_count:
        return
    k, a, e = f.view(Kinematics), f.view(Agent), f.view(Envelope)
    # Only agents near rooftop level are measured: below CLEARANCE_BAND_M above the highest
    # roof within 50 m (agent.floor, an upper bound). Others are farther than that from any
    # building top close by, which is not a clearance worth recording.
    rows = np.flatnonzero(k.pos[:, 2] - a.floor < CLEARANCE_BAND_M)
    if rows.size:
        d = city.disc_clearance(k.pos[rows], e.radius[rows])  # 0: the disc touches
        a.min_clearance[rows] = np.minimum(a.min_clearance[rows], d)
