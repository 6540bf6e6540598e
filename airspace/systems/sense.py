"""SENSE and DETECT on what agents know: sensors -> observations -> tracks -> predicted conflicts.

Each sensing step finds the candidate pairs (every agent's ``TRACK_K`` nearest aircraft within
the longest reach of its sensors), then one system per sensor (``airspace.sensors``: visual,
transponder, primary radar, Remote ID) writes what it observes of them into the observation
buffer, and :func:`merge_observations` folds the buffer into the tracks.

Observations refresh tracks; a track keeps, per source, when that source last observed the
aircraft and what it said (position, velocity, priority, intent), and loses the source after
that source's ``track_timeout_s`` (the owner type's, by default its ``sensors.track_timeout_s``).
So a transponder heard at 1 Hz and a visual sighting at every 0.5 s sensing step make one track
that stays cooperative, with its intent, between messages. The track's source bits are the
sources still alive; its state is the freshest of them, dead-reckoned between observations; its
priority that of the freshest source that identifies the aircraft (not a primary radar); it is
dropped when no source is left. Each agent keeps up to ``TRACK_K`` tracks in fixed slots
(``components.Trk``), so tracks are compacted with the rest of the fleet table: the candidates
are the K nearest in reach, and of those the ones some sensor observes are tracked (a nearer
aircraft that no sensor observes still takes a candidate place: a capacity limit, documented).
Guidance plugins see tracks only; the safety monitors (``systems.safety``) use the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from airspace.components import N_SOURCES, Agent, Envelope, Kinematics, Trk
from airspace.ecs.schedule import Phase, system
from airspace.kernels import cpa, sensing
from airspace.sensors import Observations, resource, used_sensors


@dataclass(frozen=True)
class SourceTable:
    """Per aircraft type and source: the track timeout [s]; the identifying sources' bits.

    Only the sources up to the highest one the scenario equips are merged (``timeout`` has that
    many columns): a scenario without radar or Remote ID merges two sources, as before they
    existed.
    """

    timeout: np.ndarray  # (types, sources merged <= N_SOURCES)
    ident: int


def source_table(scn) -> SourceTable:
    used = used_sensors(scn)
    # a source no sensor feeds times out at once (a never-observed source is never alive)
    timeout = np.zeros((len(scn.aircraft_types), 1 + max(s.index for s in used)))
    ident = 0
    for s in used:
        timeout[:, s.index] = s.timeout(scn)
        ident |= (1 << s.index) if s.identifies else 0
    assert timeout.shape[1] <= N_SOURCES
    return SourceTable(timeout, ident)


@system(
    Phase.SENSE,
    reads={"Observations.*", "kinematics.*", "agent.*"},
    writes={"trk.*", "Events"},
)
def merge_observations(world) -> None:
    """Fold every sensor's observations of this step into the track slots (one kernel call)."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    n = f.n
    obs = resource(world, Observations, lambda s: Observations()).take()
    if n == 0:
        return
    t = world.clock.t_s
    k, a = f.view(Kinematics), f.view(Agent)
    st = resource(world, SourceTable, lambda s: source_table(s.scenario))
    owner, other = obs["owner"], obs["other"]
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(owner, minlength=n), out=ptr[1:])
    tk = f.view(Trk)
    alive = f.entities.alive(tk.other.ravel()).reshape(tk.other.shape)
    fresh = np.zeros(other.size, bool)
    sensing.merge_tracks(
        t,
        ptr,
        f.eid[other],
        obs["t_s"],
        obs["pos"],
        obs["vel"],
        obs["src"],
        a.cooperative[other],
        obs["prio"],
        obs["intent"],
        st.ident,
        k.pos,
        np.ascontiguousarray(st.timeout[a.actype.astype(np.int64)]),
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
        own = owner[fresh]
        oth = other[fresh]
        rel = k.pos[oth] - k.pos[own]
        sim.events.add(
            t,
            "detection",
            f.eid[own],
            f.eid[oth],
            d_h=np.hypot(rel[:, 0], rel[:, 1]),
            d_v=np.abs(rel[:, 2]),
            pos=k.pos[own],
        )


@system(
    Phase.DETECT,
    reads={"trk.*", "kinematics.*"},
    writes={"trk.conflict", "trk.t_in", "trk.t_cpa", "trk.d_cpa_h"},
)
def detect_track_conflicts(world) -> None:
    """Predict conflicts on every track (dead-reckoned) against the owner's own state."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    if f.n == 0:
        return
    k, tk = f.view(Kinematics), f.view(Trk)
    sep = sim.scenario.separation
    # the same straight-line cylinder test as airspace.conflicts_for_pairs, on the slots
    cpa.track_conflicts(k.pos, k.vel, tk.other, tk.pos, tk.vel, tk.t_obs, world.clock.t_s,
                        sep.horizontal_m, sep.vertical_m, sep.lookahead_s, tk.conflict, tk.t_in,
                        tk.t_cpa, tk.d_cpa_h)  # fmt: skip


@system(Phase.SENSE, reads={"kinematics.pos", "City"}, writes={"agent.floor"})
def update_floor(world) -> None:
    """The highest rooftop within 50 m of each agent (guidance plugins read it as ``floor_m``)."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    if f.n and sim.city.building_count:
        xy = f.column("kinematics.pos")[:, :2]
        f.column("agent.floor")[:] = sim.city.height_grid.max_along(xy, xy, 50.0)  # upper bound


CLEARANCE_BAND_M = 100.0


@system(
    Phase.SENSE,
    after=("update_floor",),
    reads={"kinematics.pos", "envelope.radius", "agent.floor", "City"},
    writes={"agent.min_clearance"},
)
def building_clearance(world) -> None:
    """Distance from each rotor disc to the nearest building (python-fcl BVH), at a low rate."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    if f.n == 0 or not sim.city.building_count:
        return
    k, a, e = f.view(Kinematics), f.view(Agent), f.view(Envelope)
    # Only agents near rooftop level are measured: below CLEARANCE_BAND_M above the highest
    # roof within 50 m (agent.floor, an upper bound). Others are farther than that from any
    # building top close by, which is not a clearance worth recording.
    rows = np.flatnonzero(k.pos[:, 2] - a.floor < CLEARANCE_BAND_M)
    if rows.size:
        d = sim.city.disc_clearance(k.pos[rows], e.radius[rows])  # 0: the disc touches
        a.min_clearance[rows] = np.minimum(a.min_clearance[rows], d)
