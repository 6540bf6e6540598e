"""Helicopter point-mass dynamics, flight envelope and course keeping (numba).

The model: a 3-D point mass whose horizontal motion is described by its speed ``V`` along the
heading ``psi`` and driven by body-axis accelerations ``a_x`` (along-track, ``dV/dt = a_x``) and
``a_y`` (lateral, ``dpsi/dt = a_y / V``), plus a vertical acceleration ``a_z``. Inputs are held
constant over a step (zero-order hold) and the step is integrated **exactly** for that hold: the
path over a step is the curve of linearly changing speed and heading, in closed form. So straight
flight at constant velocity is exact, and a steady turn has radius ``V^2 / a_y``. Below the hover
speed ``V_HOVER`` the heading is ill-defined and the horizontal velocity is integrated as a vector
(``a_x`` along the held heading, ``a_y`` to its left), so hover and sideways flight are allowed.

Kernels are pure: arrays in, preallocated arrays out, no World or config.
"""

from __future__ import annotations

import math

import numba as nb

V_HOVER = 0.5  # m/s: below this the heading is held, not derived from the track


@nb.njit(cache=True)
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@nb.njit(cache=True)
def course_keeping(
    pos,
    vel,
    heading,
    wp,
    idx,
    nwp,
    accel_max,
    climb_max,
    descent_max,
    k_v,
    k_psi,
    k_z,
    k_vz,
    decel_frac,
    hold_radius,
    acc_ck,
    psi_ref,
    v_ref,
    wind,
):
    """Eq. 13 of the paper plus an altitude loop: fill ``acc_ck`` (n, 3), ``psi_ref``, ``v_ref``.

    ``a_x = k_v (V_R - V)``, ``a_y = V k_psi (psi_R - psi)``, ``a_z = k_vz (clip(k_z dz) - vz)``.
    ``V_R`` is the waypoint's speed, lowered so the aircraft can slow to the next waypoint's speed
    with ``decel_frac * accel_max`` (final approach, hover-climb and landing points). A vertical
    leg (climb or landing over one point) holds the previous altitude until the aircraft is
    within ``hold_radius`` of the point. Slow and within ``3 hold_radius`` of a stopping point,
    the horizontal command steers the velocity vector straight at the point instead.

    In wind (``wind`` (n, 3): the air's velocity at each aircraft; ``vel`` is over the ground)
    the waypoint speed is an airspeed (``V`` above is the speed through the air, ``vel - wind``)
    and ``psi_R`` is the heading whose air velocity plus the wind points the ground track at the
    waypoint: the course minus the wind correction angle ``asin(w_cross / V)``. The slowing
    profile to a stopping point limits the ground speed along the course (the airspeed that
    gives it), and the final approach, like any waypoint of speed below 1 m/s (hover climbs),
    steers the ground velocity. Rows in still air take exactly the still-air arithmetic.
    """
    for r in range(pos.shape[0]):
        k = idx[r]
        dx = wp[r, k, 0] - pos[r, 0]
        dy = wp[r, k, 1] - pos[r, 1]
        dz = wp[r, k, 2] - pos[r, 2]
        dh = math.hypot(dx, dy)
        wx = wind[r, 0]
        wy = wind[r, 1]
        windy = wx != 0.0 or wy != 0.0
        speed = math.hypot(vel[r, 0] - wx, vel[r, 1] - wy)  # through the air
        ground = math.hypot(vel[r, 0], vel[r, 1]) if windy else speed
        psi = heading[r]
        pr = math.atan2(dy, dx) if dh > 1.0 else psi
        w_along = 0.0
        w_cross = 0.0  # the wind's components along and to the left of the course
        if windy and dh > 1.0:
            cr, sr = dx / dh, dy / dh
            w_along = wx * cr + wy * sr
            w_cross = -wx * sr + wy * cr
        v_next = wp[r, k + 1, 3] if k + 1 < nwp[r] else 0.0
        vr = wp[r, k, 3]
        if v_next < vr:
            g = math.sqrt(v_next * v_next + 2.0 * decel_frac * accel_max[r] * dh)
            if windy:  # g is a ground speed along the course: the airspeed that flies it
                g = math.sqrt((g - w_along) * (g - w_along) + w_cross * w_cross)
            vr = min(vr, g)
        if windy and dh > 1.0:  # crab: the heading whose air velocity + wind tracks the course
            pr = _wrap(pr - math.asin(min(max(w_cross / max(speed, V_HOVER), -1.0), 1.0)))
        # Far from a stopping point that is the current waypoint (a guidance manoeuvre pushed
        # the aircraft off its hover or landing point): its own speed of 0 would leave the
        # aircraft hovering there; fly back along the velocity-vector law instead.
        # (the first waypoint too: a departure pushed off its climb-out point)
        off_stop = vr < 1.0 and dh > 3.0 * hold_radius
        # In wind a hover point is held over the ground: the velocity-vector law at any distance
        # (the heading law at an airspeed of 0 would drift with the air)
        hover_in_wind = windy and vr < 1.0
        psi_ref[r] = pr
        v_ref[r] = vr
        if off_stop or hover_in_wind or (
            v_next < 1.0 and dh < 3.0 * hold_radius and ground < 1.5 * hold_radius * k_v + V_HOVER
        ):
            # Final approach to a stopping point, slow and close: steer the velocity vector at
            # the point (the heading law alone circles a point it overshot at low speed).
            vd = min(k_v * dh, math.sqrt(2.0 * decel_frac * accel_max[r] * dh))
            if off_stop and k > 0 and wp[r, k - 1, 3] >= 1.0:
                vd = min(vd, wp[r, k - 1, 3])  # no faster than the leg that led there
            ax_w = k_v * (vd * dx / max(dh, 1e-9) - vel[r, 0])
            ay_w = k_v * (vd * dy / max(dh, 1e-9) - vel[r, 1])
            c, s = math.cos(psi), math.sin(psi)
            acc_ck[r, 0] = ax_w * c + ay_w * s
            acc_ck[r, 1] = -ax_w * s + ay_w * c
        else:
            acc_ck[r, 0] = k_v * (vr - speed)
            acc_ck[r, 1] = speed * k_psi * _wrap(pr - psi)
        if k > 0 and dh > hold_radius:
            # A vertical leg (hover climb or landing) starts only over its point: until then
            # hold the previous waypoint's altitude.
            if math.hypot(wp[r, k, 0] - wp[r, k - 1, 0], wp[r, k, 1] - wp[r, k - 1, 1]) < 1.0:
                dz = wp[r, k - 1, 2] - pos[r, 2]
        vz_ref = min(max(k_z * dz, -descent_max[r]), climb_max[r])
        acc_ck[r, 2] = k_vz * (vz_ref - vel[r, 2])


@nb.njit(cache=True)
def apply_envelope(
    acc_cmd, vel, accel_max, accel_box, v_min, v_max, vz_accel_max, turn_rate_max, dt, acc
):
    """Clip body-axis commands (n, 3) into the envelope; write the flown accelerations ``acc``.

    Order: horizontal acceleration limit (norm, or per component when ``accel_box``), then the
    turn-rate limit ``|a_y| <= turn_rate_max V`` (above hover speed), then the speed limits so
    that ``v_min <= V <= v_max`` holds after the step, then the vertical acceleration limit.
    """
    for r in range(acc_cmd.shape[0]):
        ax = acc_cmd[r, 0]
        ay = acc_cmd[r, 1]
        az = acc_cmd[r, 2]
        amax = accel_max[r]
        if accel_box[r]:
            ax = min(max(ax, -amax), amax)
            ay = min(max(ay, -amax), amax)
        else:
            norm = math.hypot(ax, ay)
            if norm > amax:
                ax *= amax / norm
                ay *= amax / norm
        speed = math.hypot(vel[r, 0], vel[r, 1])
        if speed > V_HOVER:
            lim = turn_rate_max[r] * speed
            ay = min(max(ay, -lim), lim)
            ax = min(max(ax, (max(v_min[r], 0.0) - speed) / dt), (v_max[r] - speed) / dt)
        acc[r, 0] = ax
        acc[r, 1] = ay
        acc[r, 2] = min(max(az, -vz_accel_max[r]), vz_accel_max[r])


@nb.njit(cache=True)
def integrate(pos, vel, heading, acc, dt, v_max, climb_max, descent_max, flown):
    """Advance (pos, vel, heading) by ``dt`` under body-axis ``acc`` held constant; in place."""
    for r in range(pos.shape[0]):
        ax = acc[r, 0]
        ay = acc[r, 1]
        vx = vel[r, 0]
        vy = vel[r, 1]
        v0 = math.hypot(vx, vy)
        psi0 = heading[r]
        if v0 > V_HOVER:
            psi0 = math.atan2(vy, vx)
            v1 = max(v0 + ax * dt, 0.0)
            a = (v1 - v0) / dt
            w = ay / v0
            psi1 = psi0 + w * dt
            if abs(w * dt) < 1e-6:
                vm = 0.5 * (v0 + v1) * dt
                pm = psi0 + 0.5 * w * dt
                dxy = complex(vm * math.cos(pm), vm * math.sin(pm))
            else:
                e0 = complex(math.cos(psi0), math.sin(psi0))
                e1 = complex(math.cos(psi1), math.sin(psi1))
                dxy = (v1 * e1 - v0 * e0) / complex(0.0, w) + a * (e1 - e0) / (w * w)
            nvx = v1 * math.cos(psi1)
            nvy = v1 * math.sin(psi1)
            heading[r] = _wrap(psi1)
        else:
            c = math.cos(psi0)
            s = math.sin(psi0)
            nvx = vx + (ax * c - ay * s) * dt
            nvy = vy + (ax * s + ay * c) * dt
            v1 = math.hypot(nvx, nvy)
            if v1 > v_max[r]:
                nvx *= v_max[r] / v1
                nvy *= v_max[r] / v1
            dxy = complex(0.5 * (vx + nvx) * dt, 0.5 * (vy + nvy) * dt)
            if v1 > V_HOVER:
                heading[r] = math.atan2(nvy, nvx)
        vz0 = vel[r, 2]
        vz1 = min(max(vz0 + acc[r, 2] * dt, -descent_max[r]), climb_max[r])
        dz = 0.5 * (vz0 + vz1) * dt
        pos[r, 0] += dxy.real
        pos[r, 1] += dxy.imag
        pos[r, 2] += dz
        flown[r] += math.sqrt(dxy.real * dxy.real + dxy.imag * dxy.imag + dz * dz)
        vel[r, 0] = nvx
        vel[r, 1] = nvy
        vel[r, 2] = vz1


@nb.njit(cache=True)
def advance_routes(pos, wp, idx, nwp, switch_m, dz_switch_m, arrive_m, arrive_dz_m, arrived):
    """Move to the next waypoint when the current one is reached; flag arrivals at the last.

    A fly-by waypoint is reached within ``switch_m`` horizontally, or when it is passed (behind
    the aircraft relative to the leg from the previous waypoint). The first waypoint, hover
    points (the next leg is vertical) and the last waypoint also need the altitude within
    ``dz_switch_m``; hover points and the last one are reached within ``arrive_m``, and the last
    one within ``arrive_dz_m`` vertically (a landing ends on the pad, not above it).
    """
    for r in range(pos.shape[0]):
        arrived[r] = False
        k = idx[r]
        dx = wp[r, k, 0] - pos[r, 0]
        dy = wp[r, k, 1] - pos[r, 1]
        dz = abs(wp[r, k, 2] - pos[r, 2])
        dh = math.hypot(dx, dy)
        last = k + 1 >= nwp[r]
        radius = arrive_m if last else switch_m
        if not last:  # a hover point (the next leg is vertical): stop over it before moving on
            if math.hypot(wp[r, k + 1, 0] - wp[r, k, 0], wp[r, k + 1, 1] - wp[r, k, 1]) < 1.0:
                radius = arrive_m
        # The first waypoint (often a climb over the departure point), hover points and the
        # last waypoint need their altitude; a fly-by waypoint is reached horizontally.
        need_dz = k == 0 or radius == arrive_m
        reached = dh < radius and (dz < (arrive_dz_m if last else dz_switch_m) or not need_dz)
        if not last and not reached and not need_dz:
            lx = wp[r, k, 0] - wp[r, k - 1, 0]
            ly = wp[r, k, 1] - wp[r, k - 1, 1]
            if lx * lx + ly * ly > 1.0 and lx * dx + ly * dy < 0.0:
                reached = True  # passed it
        if reached:
            if last:
                arrived[r] = True
            else:
                idx[r] = k + 1
