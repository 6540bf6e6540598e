"""SENSE and DETECT on what agents know: sensors -> tracks -> predicted conflicts.

Each sensing step finds every pair within the longest sensor range (cell list), then decides per
direction (owner sees other) what each sensor delivers:

* **visual**: within the owner's visual range (limited by the weather visibility), inside its
  field of view, and with a clear line of sight through the city (Embree, one batched call per
  step for all candidate pairs; a pair's line of sight is symmetric, so it is cast once);
* **cooperative** (transponder / ADS-B-like): the other has a working transponder, the owner a
  receiver, within range, and the observation survives a random dropout. Not blocked by
  buildings; carries the other's broadcast intent.

Observations refresh tracks; tracks are dead-reckoned between observations and dropped after the
owner type's ``track_timeout_s``. At most ``MAX_TRACKS`` nearest tracks are kept per owner.
Guidance plugins see tracks only; the safety monitors (``systems.safety``) use the truth.
"""

from __future__ import annotations

import numpy as np

from airspace.components import Agent, Envelope, Kinematics
from airspace.ecs.entity import INDEX
from airspace.ecs.schedule import Phase, system
from airspace.guidance.protocol import SOURCE_COOPERATIVE, SOURCE_VISUAL
from airspace.kernels.api import conflicts_for_pairs, pairs_within
from airspace.systems.resources import TrackStore, pair_key

MAX_TRACKS = 64  # nearest tracks kept per owner (TCAS II tracks about 30-60 intruders)


@system(Phase.SENSE, after=("announce_departures", "update_floor", "building_clearance"),
        reads={"kinematics.*", "agent.*", "City"}, writes={"Tracks", "Events"})  # fmt: skip
def sense_tracks(world) -> None:
    """Observe, then merge the observations into the track store."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    t = world.clock.t_s
    ts = sim.tracks
    if f.n < 2:
        ts.take(np.zeros(0, np.int64))
        return
    k, a = f.view(Kinematics), f.view(Agent)
    ty = sim.types
    act = a.actype.astype(np.int64)
    r_vis = np.where(ty.visual_on, ty.visual_range, 0.0)[act]
    r_coop = np.where(ty.coop_rx, ty.coop_range, 0.0)[act]
    r_max = float(max(r_vis.max(), r_coop.max(), 0.0))
    obs_owner = obs_other = np.zeros(0, np.int64)
    if r_max > 0:
        i, j = pairs_within(k.pos, r_max, horizontal=False)
        rel_ij = k.pos[j] - k.pos[i]
        d_ij = np.sqrt(np.einsum("ij,ij->i", rel_ij, rel_ij))
        dh_ij = np.hypot(rel_ij[:, 0], rel_ij[:, 1])
        owner = np.concatenate([i, j])
        other = np.concatenate([j, i])
        dist = np.concatenate([d_ij, d_ij])
        dh = np.maximum(np.concatenate([dh_ij, dh_ij]), 1e-9)
        sign = np.concatenate([np.ones(i.size), -np.ones(i.size)])
        # visual: range and field of view per direction, then one LOS cast per unordered pair
        head = k.heading[owner]
        relx = sign * np.concatenate([rel_ij[:, 0], rel_ij[:, 0]])
        rely = sign * np.concatenate([rel_ij[:, 1], rel_ij[:, 1]])
        cosang = (relx * np.cos(head) + rely * np.sin(head)) / dh
        vis = (dist < r_vis[owner]) & (cosang >= ty.visual_cos_half_fov[act[owner]])
        if sim.city.building_count:
            npair = i.size
            q = np.flatnonzero(vis[:npair] | vis[npair:])
            if q.size:
                blocked = np.zeros(npair, bool)
                blocked[q] = sim.city.occluded(k.pos[i[q]], k.pos[j[q]])
                vis &= ~np.concatenate([blocked, blocked])
        drop = sim.stream("sense.dropout").random(owner.size) < ty.coop_dropout[act[owner]]
        coop = (dist < r_coop[owner]) & a.cooperative[other] & ~drop
        seen = np.flatnonzero(vis | coop)
        owner, other, dist = owner[seen], other[seen], dist[seen]
        source = (np.where(vis[seen], SOURCE_VISUAL, 0)
                  | np.where(coop[seen], SOURCE_COOPERATIVE, 0)).astype(np.int8)  # fmt: skip
        counts = np.bincount(owner, minlength=f.n)
        if counts.size and counts.max() > MAX_TRACKS:  # keep the MAX_TRACKS nearest per owner
            order = np.argsort(owner * (4.0 * r_max + 1.0) + dist, kind="stable")
            owner, other, source = owner[order], other[order], source[order]
            start = np.concatenate([[0], np.cumsum(counts)[:-1]])
            keep = np.arange(owner.size) - start[owner] < MAX_TRACKS
            owner, other, source = owner[keep], other[keep], source[keep]
        obs_owner, obs_other = owner, other
    _merge(world, sim, ts, obs_owner, obs_other, source, t)


def _merge(world, sim, ts: TrackStore, owner_row, other_row, source, t: float) -> None:
    f = world.fleet
    k, a = f.view(Kinematics), f.view(Agent)
    o_eid, x_eid = f.eid[owner_row], f.eid[other_row]
    key = pair_key(o_eid, x_eid)
    coop = (source & SOURCE_COOPERATIVE) != 0
    new = TrackStore(
        key=key, owner=o_eid, other=x_eid, pos=k.pos[other_row].copy(),
        vel=k.vel[other_row].copy(), t_obs=np.full(key.size, t), source=source,
        cooperative=a.cooperative[other_row].copy(), priority=a.priority[other_row].copy(),
        intent=np.where(coop, a.intent[other_row], 0).astype(np.int16),
        conflict=np.zeros(key.size, bool), t_in=np.full(key.size, np.inf),
        t_cpa=np.zeros(key.size), d_cpa_h=np.full(key.size, np.inf),
    )  # fmt: skip
    # drop old tracks of agents that no longer exist, and expired ones
    if len(ts):
        alive = f.entities.alive(ts.owner) & f.entities.alive(ts.other)
        timeout = np.full(ts.owner.size, np.inf)
        rows = f.entities.row[ts.owner[alive] & INDEX]
        timeout[alive] = sim.types.track_timeout[a.actype[rows].astype(np.int64)]
        ts.take(np.flatnonzero(alive & (t - ts.t_obs <= timeout)))
    if len(ts):  # ts.key is sorted (np.unique below keeps it so)
        at = np.minimum(np.searchsorted(ts.key, key), ts.key.size - 1)
        fresh = ts.key[at] != key
    else:
        fresh = np.ones(key.size, bool)
    if fresh.any():
        rel = new.pos[fresh] - k.pos[owner_row[fresh]]
        sim.events.add(t, "detection", o_eid[fresh], x_eid[fresh], d_h=np.hypot(rel[:, 0], rel[:, 1]),
                       d_v=np.abs(rel[:, 2]), pos=k.pos[owner_row[fresh]])  # fmt: skip
    # new observations replace old ones of the same key (np.unique keeps the first occurrence)
    allkey = np.concatenate([new.key, ts.key])
    _, first = np.unique(allkey, return_index=True)
    for name in TrackStore.FIELDS:
        setattr(ts, name, np.concatenate([getattr(new, name), getattr(ts, name)])[first])


@system(Phase.DETECT, reads={"Tracks", "kinematics.*"}, writes={"Tracks"})
def detect_track_conflicts(world) -> None:
    """Predict conflicts on every track (dead-reckoned) against the owner's own state."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    ts = sim.tracks
    if len(ts) == 0:
        return
    f = world.fleet
    k = f.view(Kinematics)
    sep = sim.scenario.separation
    rows = f.entities.row[ts.owner & INDEX]
    age = world.clock.t_s - ts.t_obs
    res = conflicts_for_pairs(k.pos[rows], k.vel[rows], ts.pos + ts.vel * age[:, None], ts.vel,
                              sep.horizontal_m, sep.vertical_m, sep.lookahead_s)  # fmt: skip
    ts.conflict, ts.t_in, ts.t_cpa, ts.d_cpa_h = res.conflict, res.t_in_s, res.t_cpa_s, res.d_cpa_h_m


@system(Phase.SENSE, reads={"kinematics.pos", "City"}, writes={"agent.floor"})
def update_floor(world) -> None:
    """The highest rooftop within 50 m of each agent (guidance plugins read it as ``floor_m``)."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    if f.n and sim.city.building_count:
        xy = f.column("kinematics.pos")[:, :2]
        f.column("agent.floor")[:] = sim.city.height_grid.max_along(xy, xy, 50.0)  # upper bound


@system(Phase.SENSE, reads={"kinematics.pos", "envelope.radius", "City"},
        writes={"agent.min_clearance"})  # fmt: skip
def building_clearance(world) -> None:
    """Distance from each rotor disc to the nearest building (python-fcl BVH), at a low rate."""
    from airspace.systems.sim import Sim

    sim: Sim = world.resources[Sim]
    f = world.fleet
    if f.n == 0 or not sim.city.building_count:
        return
    k, a, e = f.view(Kinematics), f.view(Agent), f.view(Envelope)
    d = sim.city.clearance(k.pos, 0.0) - e.radius
    np.minimum(a.min_clearance, d, out=a.min_clearance)
