"""Look-ahead kernel of the building guard: paths flown under held body-axis inputs.

One compiled loop over agents, candidate inputs and time steps; it replaces a numpy loop over
the time steps whose per-step overhead dominated the guard (``airspace.systems.guard``
keeps the numpy version, ``predict_paths_reference``, as the oracle of the tests).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from airspace.city.grid import _max_along_blocks, bound_at, slice_of
from airspace.kernels.dynamics import advance_routes, apply_envelope, course_keeping, integrate

#: Shortest segment [m] whose strip of rays the need test also splits into pieces (and the
#: shortest piece).
_PIECE_MIN_M = 1e-3
#: Most pieces per segment.
_PIECES_MAX = 64


@nb.njit(cache=True)
def predict_paths_kernel(pos_xy, vel_xy, heading, acc, horizon_s, v_min, v_max, turn_rate_max,
                         segments, substeps, v_hover, out):  # fmt: skip
    """Fill ``out`` (m, C, segments + 1, 2) with the horizontal positions along each path.

    ``acc`` (m, C, 2) holds (along-track, lateral-left) inputs [m/s^2]. Each path is integrated
    with ``substeps`` explicit midpoint steps per segment over ``horizon_s[i]``: above
    ``v_hover`` as speed and heading (turn rate ``a_y / V`` within ``turn_rate_max``, speed
    within ``[max(v_min, 0), v_max]``), below it as the body-axis input rotated into the
    heading's frame with the speed capped at ``v_max``. Point 0 is the present position.
    """
    m, c = acc.shape[0], acc.shape[1]
    n_steps = segments * substeps
    for i in range(m):
        dt = horizon_s[i] / n_steps
        vmin = max(v_min[i], 0.0)
        vmax = v_max[i]
        wmax = turn_rate_max[i]
        for j in range(c):
            px, py = pos_xy[i, 0], pos_xy[i, 1]
            vx, vy = vel_xy[i, 0], vel_xy[i, 1]
            # the heading as a unit vector: atan2 and four cosines/sines per step become two
            # (the half-angle of the turn) and a few products
            ch, sh_ = math.cos(heading[i]), math.sin(heading[i])
            ax, ay_cmd = acc[i, j, 0], acc[i, j, 1]
            out[i, j, 0, 0] = px
            out[i, j, 0, 1] = py
            for s in range(n_steps):
                spd = math.hypot(vx, vy)
                if spd > v_hover:
                    ch, sh_ = vx / spd, vy / spd
                    lim = wmax * spd
                    ay = min(max(ay_cmd, -lim), lim)
                    w = ay / max(spd, v_hover)
                    spd1 = min(max(spd + ax * dt, vmin), vmax)
                    half = 0.5 * w * dt
                    c2, s2 = math.cos(half), math.sin(half)
                    cm, sm = ch * c2 - sh_ * s2, sh_ * c2 + ch * s2  # heading + half the turn
                    c1, s1 = cm * c2 - sm * s2, sm * c2 + cm * s2  # heading + the turn
                    step = 0.5 * (spd + spd1) * dt
                    px += step * cm
                    py += step * sm
                    vx = spd1 * c1
                    vy = spd1 * s1
                else:
                    co, si = ch, sh_
                    hx = vx + (ax * co - ay_cmd * si) * dt
                    hy = vy + (ax * si + ay_cmd * co) * dt
                    sh = math.hypot(hx, hy)
                    scale = min(sh, vmax) / max(sh, 1e-12)
                    hx *= scale
                    hy *= scale
                    px += 0.5 * (vx + hx) * dt
                    py += 0.5 * (vy + hy) * dt
                    vx, vy = hx, hy
                if (s + 1) % substeps == 0:
                    k = (s + 1) // substeps
                    out[i, j, k, 0] = px
                    out[i, j, k, 1] = py


@nb.njit(cache=True)
def predict_route_paths_kernel(pos, vel, heading, wp, idx, nwp, store, ptr, cnt, base, accel_max,
                               accel_box, v_min, v_max, vz_accel_max, turn_rate_max, climb_max,
                               descent_max, gains, horizon_s, segments, substeps, out):  # fmt: skip
    """Fill ``out`` (m, segments + 1, 2) with the horizontal positions of each agent flying
    its route under course keeping for ``horizon_s[i]``, in still air.

    Each of the ``segments * substeps`` steps runs the engine's own kernels on the agent
    alone: :func:`~airspace.kernels.dynamics.course_keeping` (Eq. 13 toward the current
    waypoint), :func:`~airspace.kernels.dynamics.apply_envelope`,
    :func:`~airspace.kernels.dynamics.integrate` and
    :func:`~airspace.kernels.dynamics.advance_routes` (waypoint switching), so the law is
    re-evaluated along the way instead of holding its present input. The route is the
    window ``wp[i, :nwp[i]]`` flown from ``idx[i]``, or where ``cnt[i] > 0`` (a street route
    whose window pages forward) the whole list ``store[ptr[i]:ptr[i] + cnt[i]]`` flown from
    ``base[i] + idx[i]``. After the last waypoint the path stays where it ended. ``gains``:
    ``(k_v, k_psi, k_z, k_vz, decel_fraction, arrive_radius, switch_radius, dz_switch,
    arrive_dz)`` of the run's course keeping. Point 0 is the present position.
    """
    m = pos.shape[0]
    n_steps = segments * substeps
    p, v, h = np.empty((1, 3)), np.empty((1, 3)), np.empty(1)
    lw = np.empty((1, 3, 4))
    li, ln = idx[:1].copy(), nwp[:1].copy()
    still = np.zeros((1, 3))
    acc_ck, acc = np.empty((1, 3)), np.empty((1, 3))
    psi_ref, v_ref, flown = np.empty(1), np.empty(1), np.zeros(1)
    arrived = np.zeros(1, np.bool_)
    k_v, k_psi, k_z, k_vz, decel = gains[0], gains[1], gains[2], gains[3], gains[4]
    arrive, switch, dz_switch, arrive_dz = gains[5], gains[6], gains[7], gains[8]
    for i in range(m):  # over agents, then time steps
        dt = horizon_s[i] / n_steps
        paged = cnt[i] > 0
        count = cnt[i] if paged else nwp[i]
        j = base[i] + idx[i] if paged else idx[i]
        p[0, 0], p[0, 1], p[0, 2] = pos[i, 0], pos[i, 1], pos[i, 2]
        v[0, 0], v[0, 1], v[0, 2] = vel[i, 0], vel[i, 1], vel[i, 2]
        h[0] = heading[i]
        out[i, 0, 0], out[i, 0, 1] = p[0, 0], p[0, 1]
        done = False
        e = slice(i, i + 1)
        for s in range(n_steps):
            if not done:
                # the waypoints before, at and after the present one: all the law and the
                # switching read
                j0 = j - 1 if j > 0 else 0
                for q in range(3):
                    jj = min(j0 + q, count - 1)
                    for d in range(4):
                        lw[0, q, d] = store[ptr[i] + jj, d] if paged else wp[i, jj, d]
                li[0] = j - j0
                ln[0] = min(count - j0, 3)
                course_keeping(p, v, h, lw, li, ln, accel_max[e], climb_max[e], descent_max[e],
                               k_v, k_psi, k_z, k_vz, decel, arrive, acc_ck, psi_ref, v_ref,
                               still)  # fmt: skip
                apply_envelope(acc_ck, v, accel_max[e], accel_box[e], v_min[e], v_max[e],
                               vz_accel_max[e], turn_rate_max[e], dt, acc)  # fmt: skip
                integrate(p, v, h, acc, dt, v_max[e], climb_max[e], descent_max[e], flown)
                advance_routes(p, lw, li, ln, switch, dz_switch, arrive, arrive_dz, arrived)
                if arrived[0]:
                    done = True
                else:
                    j = j0 + li[0]
            if (s + 1) % substeps == 0:
                k = (s + 1) // substeps
                out[i, k, 0], out[i, k, 1] = p[0, 0], p[0, 1]


def predict_paths(pos_xy, vel_xy, heading, acc, horizon_s, v_min, v_max, turn_rate_max,
                  segments, substeps, v_hover) -> np.ndarray:  # fmt: skip
    """Allocate and fill the (m, C, segments + 1, 2) path array (see the kernel)."""
    f = np.ascontiguousarray
    acc = f(acc, dtype=np.float64)
    out = np.empty((acc.shape[0], acc.shape[1], segments + 1, 2))
    predict_paths_kernel(
        f(pos_xy, dtype=np.float64), f(vel_xy, dtype=np.float64), f(heading, dtype=np.float64),
        acc, f(horizon_s, dtype=np.float64), f(v_min, dtype=np.float64),
        f(v_max, dtype=np.float64), f(turn_rate_max, dtype=np.float64),
        int(segments), int(substeps), float(v_hover), out,
    )  # fmt: skip
    return out


@nb.njit(cache=True)
def guard_rays_kernel(path, z, clearance, need, below_z, top_z, end_tol, part, o, u, t, seg):
    """The rays of the path segments ``need`` of ``airspace.systems.guard.contacts``, ready
    for the ray tracer; returns how many rows of the outputs it filled. ``part`` 0 builds the
    two parallels at the path's altitude (the rays that meet a facade most often), 1 the
    other eight.

    ``path`` (m, C, S + 1, 2), ``z`` (m, C, S + 1) the altitude at each path point,
    ``clearance`` (m,), ``need`` (m, C, S) the segments to build. Per segment, ten rays: the
    centre line and the two parallels ``clearance`` to either side (each extended by
    ``clearance`` ahead, from the segment's start altitude to its end altitude) and the two
    whiskers across the path at the segment's end (at its end altitude), at the path's
    altitude and the same five ``clearance`` lower (a roof edge just below the path is within
    the clearance too). Each ray from ``A`` to ``B`` is written as
    :meth:`airspace.city.city.City.occluded` prepares it, with the same arithmetic: origin
    ``A + end_tol * D / |D|`` to ``o``, unit direction to ``u``, length ``|D| - 2 end_tol``
    to ``t`` (``D = B - A``), and its segment's flat index ``(i * C + j) * S + s`` to ``seg``.
    Rays that cannot meet anything are left out: those wholly below ``below_z`` (under every
    building's lowest point), of ``2 end_tol`` or less, and wholly above ``top_z``.
    """
    m, c, segs = need.shape[0], need.shape[1], need.shape[2]
    nr = 0
    for i in range(m):  # over agents, candidates and segments
        cl = clearance[i]
        for j in range(c):
            for s in range(segs):
                if not need[i, j, s]:
                    continue
                ax, ay = path[i, j, s, 0], path[i, j, s, 1]
                bx, by = path[i, j, s + 1, 0], path[i, j, s + 1, 1]
                dx, dy = bx - ax, by - ay
                ln = max(math.hypot(dx, dy), 1e-9)
                ux, uy = dx / ln, dy / ln
                nx, ny = -uy, ux
                ex, ey = bx + ux * cl, by + uy * cl
                sx = (ax, ax + nx * cl, ax - nx * cl, bx, bx)
                sy = (ay, ay + ny * cl, ay - ny * cl, by, by)
                tx = (ex, ex + nx * cl, ex - nx * cl, bx + nx * cl, bx - nx * cl)
                ty = (ey, ey + ny * cl, ey - ny * cl, by + ny * cl, by - ny * cl)
                flat = (i * c + j) * segs + s
                for lv in range(2):  # at the path's altitude, and ``clearance`` below it
                    za, zb = z[i, j, s] - lv * cl, z[i, j, s + 1] - lv * cl
                    if max(za, zb) < below_z:
                        continue
                    for r in range(5):
                        if (lv == 0 and (r == 1 or r == 2)) != (part == 0):
                            continue
                        zs = za if r < 3 else zb
                        ddx, ddy, ddz = tx[r] - sx[r], ty[r] - sy[r], zb - zs
                        length = math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz)
                        if not (length > 2.0 * end_tol and min(zs, zb) <= top_z):
                            continue
                        vx, vy, vz = ddx / length, ddy / length, ddz / length
                        o[nr, 0] = sx[r] + end_tol * vx
                        o[nr, 1] = sy[r] + end_tol * vy
                        o[nr, 2] = zs + end_tol * vz
                        u[nr, 0], u[nr, 1], u[nr, 2] = vx, vy, vz
                        t[nr] = length - 2.0 * end_tol
                        seg[nr] = flat
                        nr += 1
    return nr


@nb.njit(cache=True)
def reduce_contacts(hit, seg, hs, n_paths, segs, first, touching):
    """Per path (``n_paths`` of ``segs`` segments): the first segment with a ray in ``hit``
    (``segs`` when none) to ``first`` and the number of such segments to ``touching``; ray
    ``r`` belongs to the segment of flat index ``seg[r]``. The segments hit are or-ed into
    ``hs`` (``n_paths * segs``,) bool, which may hold those of an earlier batch already."""
    for r in range(hit.size):
        if hit[r]:
            hs[seg[r]] = True
    for p in range(n_paths):
        f, k = segs, 0
        for s in range(segs):
            if hs[p * segs + s]:
                k += 1
                if f == segs:
                    f = s
        first[p], touching[p] = f, k


@nb.njit(cache=True)
def guard_need_kernel(path, z, clearance, tol, levels, top, floor, tmap, asked, pool, ny, nx, x0,
                      y0, cell, tsz, after, need, missing):  # fmt: skip
    """Which path segments of ``airspace.systems.guard.contacts`` need their rays traced.

    A segment needs them unless it is still (no horizontal motion at a constant altitude) or
    the wall-distance bound at its midpoint, read at its rays' lowest altitude (the lower end
    less ``clearance``), exceeds ``sqrt((L / 2 + clearance)^2 + clearance^2) + tol`` (every
    point of its rays lies within that of the midpoint, ``L`` its length), or the strip its
    rays cover (``t`` in ``[0, L + clearance]`` along it, ``clearance`` to either side), cut
    into ``K = ceil((L + clearance) / clearance)`` pieces (at most ``_PIECES_MAX``) of length
    ``l``, has a bound above ``sqrt((l / 2)^2 + clearance^2) + tol`` at every piece's centre.
    ``path`` (m, C, S + 1, 2), ``z`` (m, C, S + 1), ``clearance`` (m,); the field's arguments
    as ``airspace.city.grid.bound_at`` (tiles asked for go to ``missing``); fills ``need``
    (m, C, S) and returns the count of ``missing`` rows.
    """
    m, c, k1 = path.shape[0], path.shape[1], path.shape[2]
    nm = 0
    for i in range(m):  # over agents, candidates and segments
        cl = clearance[i]
        for j in range(c):
            for s in range(k1 - 1):
                ax, ay = path[i, j, s, 0], path[i, j, s, 1]
                bx, by = path[i, j, s + 1, 0], path[i, j, s + 1, 1]
                length = math.hypot(bx - ax, by - ay)
                reach = math.sqrt((0.5 * length + cl) ** 2 + cl * cl)
                za, zb = z[i, j, s], z[i, j, s + 1]
                if length < 1e-6 and za == zb:  # still: no motion meets nothing new
                    need[i, j, s] = False
                    continue
                sr = slice_of(min(za, zb) - cl - floor, levels, top)
                bound, nm = bound_at(tmap, asked, pool, ny, nx, x0, y0, cell, tsz, after,
                                     0.5 * (ax + bx), 0.5 * (ay + by), sr, missing, nm)  # fmt: skip
                needed = bound <= reach + tol
                if needed and length >= _PIECE_MIN_M and bound > 0.0:
                    # the rays' strip, t in [0, L + cl] along the path and cl to either side,
                    # in K pieces: each within sqrt((l / 2)^2 + cl^2) of its centre
                    span = length + cl
                    k_pieces = min(int(math.ceil(span / max(cl, _PIECE_MIN_M))), _PIECES_MAX)
                    piece = span / k_pieces
                    pr = math.sqrt((0.5 * piece) ** 2 + cl * cl) + tol
                    ux, uy = (bx - ax) / length, (by - ay) / length
                    needed = False
                    for q in range(k_pieces):
                        t = (q + 0.5) * piece
                        bq, nm = bound_at(tmap, asked, pool, ny, nx, x0, y0, cell, tsz, after,
                                          ax + ux * t, ay + uy * t, sr, missing, nm)  # fmt: skip
                        if bq <= pr:
                            needed = True
                            break
                need[i, j, s] = needed
    return nm


@nb.njit(cache=True, inline="always")
def _off_leg(wp, idx, pos, i, tol):
    """Whether agent ``i`` is more than ``tol`` [m] from its present leg (horizontally); on
    the first leg it counts as on its route (:func:`off_route_kernel`, one agent)."""
    k = idx[i]
    if k < 1:
        return False
    bx, by = wp[i, k, 0], wp[i, k, 1]
    ax, ay = wp[i, k - 1, 0], wp[i, k - 1, 1]
    px, py = pos[i, 0] - ax, pos[i, 1] - ay
    abx, aby = bx - ax, by - ay
    t = (px * abx + py * aby) / max(abx * abx + aby * aby, 1e-12)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(px - t * abx, py - t * aby) > tol


@nb.njit(cache=True)
def off_route_kernel(wp, idx, pos, rows, tol, out):
    """``out[q]``: whether agent ``rows[q]`` is more than ``tol[q]`` [m] from its present leg
    (from waypoint ``idx - 1`` to ``idx`` of ``wp`` (n, W, >= 2), horizontally); on the first
    leg (``idx < 1``) an agent counts as on its route. As ``airspace.systems.guard._off_route``.
    """
    for q in range(rows.size):  # over the agents asked about
        out[q] = _off_leg(wp, idx, pos, rows[q], tol[q])


@nb.njit(cache=True)
def vertical_rows_kernel(guarded, acc_cmd, acc_ck, managed, phase, descent, wp, idx, pos, radius,
                         margin, off_m, looked):  # fmt: skip
    """``looked[i]``: whether the guard's vertical step looks at agent ``i``; returns how many.

    A guarded agent is looked at where its plugin set its own vertical input (``acc_cmd`` is
    not course keeping's ``acc_ck``), or, with course keeping's, away from the terminal descent
    (``phase != descent``) of a free route (not ``managed``) where it is more than ``radius +
    margin + off_m`` [m] from its present leg (:func:`_off_leg`). One pass for what
    ``airspace.systems.guard._vertical`` selected with masks and :func:`off_route_kernel`.
    """
    n = 0
    for i in range(guarded.shape[0]):
        hit = False
        if guarded[i]:
            if acc_cmd[i, 2] != acc_ck[i, 2]:
                hit = True
            elif not managed[i] and phase[i] != descent:
                hit = _off_leg(wp, idx, pos, i, radius[i] + margin + off_m)
        looked[i] = hit
        n += hit
    return n


@nb.njit(cache=True)
def _look(vx, vy, accel_max, radius, h_min, h_max, margin):
    """Speed, horizon and clearance of one row (``systems.guard._look_ahead``)."""
    v = math.hypot(vx, vy)
    h = min(max(v / max(accel_max, 1e-6) + 1.0, h_min), h_max)
    return v, h, radius + margin


@nb.njit(cache=True)
def _look_rows(rows, vel, accel_max, radius, h_min, h_max, margin):
    """Speed, horizon and clearance of every row of ``rows``, and the farthest any of them
    reaches in its horizon plus a metre (``systems.guard._look_ahead``)."""
    m = rows.shape[0]
    v, horizon, clearance = np.empty(m), np.empty(m), np.empty(m)
    reach = -np.inf
    for q in range(m):
        i = rows[q]
        v[q], horizon[q], clearance[q] = _look(vel[i, 0], vel[i, 1], accel_max[i], radius[i],
                                               h_min, h_max, margin)  # fmt: skip
        reach = max(reach, v[q] * horizon[q] + clearance[q])
    return v, horizon, clearance, reach + 1.0


@nb.njit(cache=True)
def _heights(z, vz, az, horizon, climb_max, descent_max, segments, out):
    """``systems.guard.predict_heights`` of one row and input into ``out`` (segments + 1,)."""
    lo, hi = -descent_max, climb_max
    v0 = min(max(vz, lo), hi)
    if az > 0:
        t_lim = (hi - v0) / az
    elif az < 0:
        t_lim = (lo - v0) / az
    else:
        t_lim = np.inf
    t_lim = max(t_lim, 0.0) if t_lim == t_lim else t_lim
    v_lim = hi if az > 0 else lo
    for j in range(segments + 1):
        t = horizon * j / segments
        t1 = min(t, t_lim) if t_lim == t_lim else t_lim
        dz = v0 * t1 + 0.5 * az * (t1 * t1) + (v_lim * (t - t_lim) if t > t_lim else 0.0)
        out[j] = z + dz


@nb.njit(cache=True)
def _extent(v, v_min, v_max, horizon, acc):
    """``systems.guard._path_extent`` of one row."""
    v0 = max(v, v_min)
    return min(v0 * horizon + 0.5 * acc * (horizon * horizon), max(v, v_max) * horizon)


@nb.njit(cache=True)
def _meet_roofs(xy, lowest, own_reach, z_rule, reach, grid, bmax, block, x0, y0, cell, floor_z,
                out):  # fmt: skip
    """``systems.guard._may_meet_roofs`` into ``out`` (the same two corridor queries)."""
    maybe = np.ones(xy.shape[0], np.bool_)
    short = np.flatnonzero(own_reach < reach)
    if short.size:
        q, top = xy[short], np.empty(short.size)
        _max_along_blocks(grid, bmax, block, x0, y0, cell, q, q, own_reach[short], floor_z, top)
        maybe[short] = lowest[short] < top
    sel = np.flatnonzero(maybe)
    out[:] = False
    if sel.size:
        q, top = xy[sel], np.empty(sel.size)
        _max_along_blocks(grid, bmax, block, x0, y0, cell, q, q, np.full(sel.size, reach),
                          floor_z, top)  # fmt: skip
        out[sel] = z_rule[sel] < top


@nb.njit(cache=True)
def horizontal_rows_kernel(guarded, sloped, pos, vel, acc_cmd, accel_max, accel_box, v_min, v_max,
                           radius, vz_accel_max, climb_max, descent_max, roof_max, ground_z,
                           street_top, grid, bmax, block, x0, y0, cell, floor_z, h_min, h_max,
                           margin, segments):  # fmt: skip
    """Steps 2 of ``systems.guard``: the rows whose horizontal command is flown ahead, with
    their horizon [s], clearance [m] and altitude along the path (m, 1, segments + 1) [m]: the
    numpy pre-filter of ``_horizontal`` in one pass (the same arithmetic, so the same rows)."""
    n = pos.shape[0]
    rows = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if guarded[i] and pos[i, 2] < roof_max:
            rows[m] = i
            m += 1
    rows = rows[:m]
    v, horizon, clearance, reach = _look_rows(rows, vel, accel_max, radius, h_min, h_max, margin)
    zk = np.empty((m, 1, segments + 1))
    for q in range(m):
        i = rows[q]
        if sloped[i]:
            az = min(max(acc_cmd[i, 2], -vz_accel_max[i]), vz_accel_max[i])
            _heights(pos[i, 2], vel[i, 2], az, horizon[q], climb_max[i], descent_max[i],
                     segments, zk[q, 0])  # fmt: skip
        else:
            zk[q, 0, :] = pos[i, 2]
    near = np.empty(m, np.bool_)
    high = np.empty(m, np.int64)
    nh = 0
    for q in range(m):
        near[q] = pos[rows[q], 2] - ground_z <= street_top
        if not near[q]:
            high[nh] = q
            nh += 1
    if nh:
        xy, lowest = np.empty((nh, 2)), np.empty(nh)
        ray_reach, z_rule = np.empty(nh), np.empty(nh)
        for h in range(nh):
            q = high[h]
            i = rows[q]
            a = accel_max[i] * (np.sqrt(2.0) if accel_box[i] else 1.0)  # the clipped inputs' norm
            ray_reach[h] = (_extent(v[q], v_min[i], v_max[i], horizon[q], a)
                            + np.sqrt(2.0) * clearance[q] + 1.0)  # fmt: skip
            lowest[h] = zk[q, 0].min() - clearance[q]
            xy[h, 0], xy[h, 1] = pos[i, 0], pos[i, 1]
            z_rule[h] = pos[i, 2]
        hit = np.empty(nh, np.bool_)
        _meet_roofs(xy, lowest, ray_reach, z_rule, reach, grid, bmax, block, x0, y0, cell,
                    floor_z, hit)  # fmt: skip
        for h in range(nh):
            near[high[h]] = hit[h]
    keep = np.flatnonzero(near)
    return rows[keep], horizon[keep], clearance[keep], zk[keep]


@nb.njit(cache=True)
def descent_rows_kernel(looked, pos, vel, acc_cmd, accel_max, v_min, v_max, radius, vz_accel_max,
                        climb_max, descent_max, descent_min, grid, bmax, block, x0, y0, cell,
                        floor_z, h_min, h_max, margin, segments):  # fmt: skip
    """Step 1 of ``systems.guard``: of the rows ``looked`` at, those whose descent over the
    horizon could meet a roof, with their horizon [s] and clearance [m]: the numpy pre-filter
    of ``_vertical`` in one pass (the same arithmetic, so the same rows)."""
    rows = np.flatnonzero(looked)
    m = rows.size
    v, horizon, clearance, reach = _look_rows(rows, vel, accel_max, radius, h_min, h_max, margin)
    zk = np.empty(segments + 1)
    sel = np.zeros(m, np.bool_)
    low = np.empty(m)
    for q in range(m):
        i = rows[q]
        az = min(max(acc_cmd[i, 2], -vz_accel_max[i]), vz_accel_max[i])
        _heights(pos[i, 2], vel[i, 2], az, horizon[q], climb_max[i], descent_max[i], segments, zk)
        low[q] = zk.min()
        sel[q] = low[q] < pos[i, 2] - descent_min
    s_ = np.flatnonzero(sel)
    if s_.size:
        xy, bottom, seg_reach = np.empty((s_.size, 2)), np.empty(s_.size), np.empty(s_.size)
        for h in range(s_.size):
            q = s_[h]
            i = rows[q]
            acc = math.hypot(acc_cmd[i, 0], acc_cmd[i, 1])  # as flown: unclipped
            seg_reach[h] = _extent(v[q], v_min[i], v_max[i], horizon[q], acc) + clearance[q] + 1.0
            bottom[h] = low[q] - clearance[q]
            xy[h, 0], xy[h, 1] = pos[i, 0], pos[i, 1]
        hit = np.empty(s_.size, np.bool_)
        _meet_roofs(xy, bottom, seg_reach, bottom, reach, grid, bmax, block, x0, y0, cell,
                    floor_z, hit)  # fmt: skip
        for h in range(s_.size):
            sel[s_[h]] = hit[h]
    keep = np.flatnonzero(sel)
    return rows[keep], horizon[keep], clearance[keep]
