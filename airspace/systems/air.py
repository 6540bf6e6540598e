"""The air the aircraft fly in: a resource, and the one step of flight through it.

Aircraft fly relative to the air mass. ``kinematics.vel`` is the velocity over the ground (what
sensors, monitors, plugins and the tables see); ``kinematics.wind`` is the air's velocity at
the aircraft as last sampled, so ``vel - wind`` is the velocity through the air, on which the
envelope (airspeed limits, turn rate) and the exact integrator work, and ``heading`` is the
direction of that air velocity (an aircraft in a crosswind crabs). Course keeping tracks the
route over the ground with a wind correction angle (``kernels.dynamics.course_keeping``).

:class:`AirMass` is still air, inserted by every run; a feature that moves the air (the wind,
``airspace.wind``) inserts its own field under the same key. Still air costs nothing: the
step is then exactly the integrator's.
"""

from __future__ import annotations

import numpy as np

from airspace.kernels import dynamics


class AirMass:
    """Still air (a World resource). A wind field overrides :meth:`sample` and ``moving``."""

    #: False: the air is still everywhere at all times (the wind column stays zero)
    moving: bool = False

    def sample(self, pos: np.ndarray, t_s: float) -> np.ndarray:
        """(n, 3) velocity of the air [m/s] at positions ``pos`` (n, 3) at ``t_s`` (a time, or
        one per row)."""
        return np.zeros((len(pos), 3))


def fly(air: AirMass, t_s, pos, vel, heading, wind, acc, dt, v_max, climb_max,
        descent_max, flown) -> None:  # fmt: skip
    """Advance every row by ``dt`` under its held body-axis ``acc``, in the air ``air``; in place.

    The air's velocity is sampled at each aircraft's position at ``t_s`` and held over the step
    (as the inputs are): the velocity through the air is kept when the air under an aircraft
    changes (gusts and shear move it), it is integrated exactly, and the air's displacement
    ``wind dt`` is added. An aircraft whose ``wind`` is zero (not yet moved by the air: spawned
    this step, or on the ground) meets the air trimmed: its velocity over the ground is kept,
    its velocity through the air is set from it (spawn states are given over the ground). ``vel``
    leaves as velocity over the ground, ``wind`` as the velocity sampled, ``flown`` gains the
    step's chord over the ground. In still air this is ``kernels.dynamics.integrate`` itself.
    """
    if not air.moving:
        dynamics.integrate(pos, vel, heading, acc, dt, v_max, climb_max, descent_max, flown)
        return
    if len(pos) == 0:
        return
    w = air.sample(pos, t_s)
    # through the air, as last flown; an aircraft the air has not moved yet (just spawned, or
    # on the ground under a sheared profile: its wind is zero) meets it trimmed: its velocity
    # over the ground is kept
    joins = ~wind.any(axis=1)
    v_air = np.ascontiguousarray(vel - np.where(joins[:, None], w, wind))
    p0 = pos.copy()
    dynamics.integrate(pos, v_air, heading, acc, dt, v_max, climb_max, descent_max,
                       np.zeros(len(pos)))  # fmt: skip
    pos += w * dt
    d = pos - p0
    flown += np.sqrt(np.einsum("ij,ij->i", d, d))
    vel[:] = v_air + w
    wind[:] = w
