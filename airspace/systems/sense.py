"""SENSE and DETECT on what agents know: sensors -> observations -> tracks -> predicted conflicts.

Each sensing step finds the candidate pairs (every agent's ``TRACK_K`` nearest aircraft within
the longest reach of its sensors), then one system per sensor (``airspace.sensors``: visual,
transponder, primary radar, Remote ID) writes what it observes of them into the observation
buffer, and ``airspace.sensors.merge_observations`` folds the buffer into the tracks.

Observations refresh tracks; a track keeps, per source, when that source last observed the
aircraft and what it said (position, velocity, priority, intent), and loses the source after
that source's ``track_timeout_s`` (the owner type's, by default its ``sensors.track_timeout_s``).
So a transponder heard at 1 Hz and a visual sighting at every 0.5 s sensing step make one track
that stays cooperative, with its intent, between messages. The track's source bits are the
sources still alive; its state is the freshest of them, dead-reckoned between observations; its
priority that of the freshest source that identifies the aircraft (not a primary radar); it is
dropped when no source is left. Each agent keeps up to ``TRACK_K`` tracks in fixed slots
(``components.TrackSlots``), so tracks are compacted with the rest of the fleet table: the candidates
are the K nearest in reach, and of those the ones some sensor observes are tracked (a nearer
aircraft that no sensor observes still takes a candidate place: a capacity limit, documented).
Guidance plugins see tracks only; the safety monitors (``systems.safety``) use the truth.
"""

from __future__ import annotations

import numpy as np

from airspace.city.city import City
from airspace.components import Agent, Envelope, Kinematics, TrackSlots
from airspace.config.schema import Separation
from airspace.ecs.schedule import Phase, system
from airspace.kernels import cpa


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
    k, tk = f.view(Kinematics), f.view(TrackSlots)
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
    street = k.pos[rows, 2] - city.ground_z_m <= city.wall_distance.top_m
    if street.any() and city.wall_distance.tiles_built and city.above_ground:
        # at street level, the wall-distance bound just above the ground (every building part
        # rises above it: the bound holds for all of them) less the radius is a lower bound of
        # the disc's distance: rows where it is no less than the clearance recorded so far
        # cannot lower it (once the guard's queries have built tiles: the field's grid exists)
        low = rows[street]
        z = np.full(low.size, city.ground_z_m + 1e-3)
        far = city.wall_distance.lower_bound(k.pos[low, None, :2], z)[:, 0]
        street[street] = far - e.radius[low] >= a.min_clearance[low]  # cannot lower it
        rows = rows[~street]
    if rows.size:
        d = city.disc_clearance(k.pos[rows], e.radius[rows])  # 0: the disc touches
        a.min_clearance[rows] = np.minimum(a.min_clearance[rows], d)
