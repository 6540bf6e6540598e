"""Components of a flying agent: the fleet table's column schemas.

Internals are SI in the city frame (x east, y north, z up); headings are CCW from +x [rad].
"""

from __future__ import annotations

import numpy as np

from airspace.ecs.column import col, component

#: Waypoints per route row: (x, y, z, v_ref) each [m, m, m, m/s]. Routes use up to ROUTE_K.
ROUTE_K = 8
#: Track slots per agent: the nearest TRACK_K observed aircraft are tracked (TCAS II tracks
#: about 30 intruders; a see-and-avoid pilot far fewer).
TRACK_K = 32
#: Track sources (the per-source track columns): index ``b`` is bit ``1 << b`` of the source flags
#: (``airspace.guidance.protocol.SOURCE_*``): visual, cooperative, radar, Remote ID.
N_SOURCES = 4


@component
class Kinematics:
    """Motion state. INTEGRATE is its only writer."""

    pos = col(np.float64, (3,), unit="m")
    vel = col(np.float64, (3,), unit="m/s")  # over the ground
    heading = col(np.float64, unit="rad")  # body x axis; along the air velocity above hover
    # the air's velocity at the aircraft, as last flown through (zero in still air): the
    # velocity through the air is vel - wind (systems.air)
    wind = col(np.float64, (3,), unit="m/s")


@component
class Envelope:
    """Flight envelope of the agent's aircraft type. Enforced by ACT, never trusted to plugins."""

    accel_max = col(np.float64, default=1.0, unit="m/s^2")  # horizontal
    accel_box = col(np.bool_, default=False)  # clip (a_x, a_y) per component, not by norm
    v_min = col(np.float64, default=0.0, unit="m/s")
    v_max = col(np.float64, default=72.0, unit="m/s")
    climb_max = col(np.float64, default=7.6, unit="m/s")
    descent_max = col(np.float64, default=7.6, unit="m/s")
    vz_accel_max = col(np.float64, default=2.0, unit="m/s^2")
    turn_rate_max = col(np.float64, default=np.deg2rad(20.0), unit="rad/s")
    radius = col(np.float64, default=6.0, unit="m")  # rotor radius: building-collision margin


@component
class Route:
    """Waypoints ``(x, y, z, v_ref)`` and progress; ``idx`` is the waypoint being flown to."""

    wp = col(np.float64, (ROUTE_K, 4))
    idx = col(np.int16)
    n = col(np.int16)
    length = col(np.float64, unit="m")  # planned route length, 3-D
    v_cruise = col(np.float64, unit="m/s")
    # A managed route belongs to a feature that decides what happens at its end (the missions):
    # reaching its last waypoint sets leg_done instead of ending the flight, and the core
    # neither records an unimpeded baseline for it nor sets its flight phase.
    managed = col(np.bool_)
    leg_done = col(np.bool_)  # managed routes: the last waypoint was reached this step


@component
class Control:
    """Course keeping and the guidance command, body axes (along-track, lateral-left, up)."""

    acc_ck = col(np.float64, (3,), unit="m/s^2")  # course-keeping command (Eq. 13)
    acc_cmd = col(np.float64, (3,), unit="m/s^2")  # guidance output
    acc = col(np.float64, (3,), unit="m/s^2")  # after the envelope (ACT)
    psi_ref = col(np.float64, unit="rad")
    v_ref = col(np.float64, unit="m/s")


@component
class Agent:
    """Labels and bookkeeping copied into the results."""

    fleet = col(np.int16)  # index into scenario.fleets
    actype = col(np.int16)  # index into the resolved aircraft types
    slot = col(np.int16, default=-1)  # guidance plugin instance
    mode = col(np.int16)  # global mode id (index into GuidanceSlots.mode_names)
    priority = col(np.int8)
    cooperative = col(np.bool_, default=True)  # transponder on
    intent = col(np.int16)  # broadcast on the cooperative link
    t_spawn = col(np.float64, unit="s")
    flown = col(np.float64, unit="m")  # 3-D distance flown
    min_sep = col(np.float64, default=np.inf, unit="m")  # 3-D, to any other agent (truth)
    t_avoid = col(np.float64, unit="s")  # time in a non-course mode with an overriding command
    overriding = col(np.bool_)  # the last decision changed the course-keeping command
    collided = col(np.bool_)
    arrived = col(np.bool_)
    announced = col(np.bool_)  # its departure event was written
    phase = col(np.int8)  # flight phase id (the PhaseNames resource): climb, cruise, descent, ...
    demand_slot = col(np.int64)  # demand slot of its fleet (see systems.traffic)
    flight = col(np.int64)  # flight number within the slot
    floor = col(np.float64, unit="m")  # highest rooftop within 50 m (sensed)
    min_clearance = col(np.float64, default=np.inf, unit="m")  # to buildings (python-fcl)


@component
class TrackSlots:
    """Each agent's tracks of others: TRACK_K slots, ``other = -1`` when empty (systems.sense)."""

    __key__ = "trk"  # its columns: trk.other, trk.pos, ...

    other = col(np.int64, (TRACK_K,), default=-1)  # entity id of the tracked aircraft
    pos = col(np.float64, (TRACK_K, 3), unit="m")  # observed position, at t_obs
    vel = col(np.float64, (TRACK_K, 3), unit="m/s")
    t_obs = col(np.float64, (TRACK_K,), unit="s")
    source = col(np.int8, (TRACK_K,))  # SOURCE_* bits of the sources still alive
    coop = col(np.bool_, (TRACK_K,))  # the tracked aircraft transmits
    prio = col(np.int8, (TRACK_K,))
    intent = col(np.int16, (TRACK_K,))  # the cooperative source's, while it is alive (else 0)
    # Per source (index b of N_SOURCES, bit 1 << b): when it last observed the aircraft (-inf:
    # never, or lost after its timeout) and what that observation said. pos, vel, t_obs above
    # are those of the freshest source still alive, prio that of the freshest identifying one.
    t_src = col(np.float64, (TRACK_K, N_SOURCES), default=-np.inf, unit="s")
    pos_src = col(np.float64, (TRACK_K, N_SOURCES, 3), unit="m")
    vel_src = col(np.float64, (TRACK_K, N_SOURCES, 3), unit="m/s")
    prio_src = col(np.int8, (TRACK_K, N_SOURCES))
    intent_src = col(np.int16, (TRACK_K, N_SOURCES))
    conflict = col(np.bool_, (TRACK_K,))  # DETECT on the track
    t_in = col(np.float64, (TRACK_K,), default=np.inf, unit="s")
    t_cpa = col(np.float64, (TRACK_K,), unit="s")
    d_cpa_h = col(np.float64, (TRACK_K,), default=np.inf, unit="m")


COMPONENTS = (Kinematics, Envelope, Route, Control, Agent, TrackSlots)
