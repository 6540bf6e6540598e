"""Compiled loops of the avoidance law (numba): the multi-intruder command and the riskiest
track of each row.

Each is the numpy formulation in :mod:`airspace_guidance_paper.avoidance` written as loops over
the owners' groups of tracks, with the same arithmetic in the same order (products, sums of two,
quotients and square roots, no transcendental functions), so the results are bit for bit those
of the numpy code, which the tests hold them to. The numpy code builds every candidate and
every candidate-constraint pair as arrays: a few dozen array operations per call, whatever the
number of tracks; here a call costs the tracks it reads.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _before(a, b):
    """``a`` sorts before ``b`` in numpy's ascending order (NaN last)."""
    return a < b or (a == a and b != b)


@nb.njit(cache=True, inline="always")
def _same(a, b):
    return a == b or (a != a and b != b)


@nb.njit(cache=True, inline="always")
def _projection(c0, c1, d):
    """Eq. 22 for one track: the minimum-norm ``a`` with ``c . a = d`` (0 where ``c = 0``)."""
    cc = c0 * c0 + c1 * c1
    s = d / (cc if cc > 0.0 else 1.0)
    on = 1.0 if cc > 0.0 else 0.0
    return s * c0 * on, s * c1 * on


@nb.njit(cache=True)
def min_norm_command(owner, c, d, phi, tcpa, m, a0, use_a0):  # pragma: no cover - compiled
    """:func:`airspace_guidance_paper.avoidance.min_norm_command_reference` (arguments and
    results alike; ``a0`` is read only where ``use_a0``)."""
    k = owner.shape[0]
    acc = np.zeros((m, 2))
    has = np.zeros(m, np.bool_)
    if k == 0:
        return acc, has
    dd = np.empty(k)  # the bounds, shifted to the reference input
    for t in range(k):
        has[owner[t]] = True
        dd[t] = d[t] - (c[t, 0] * a0[owner[t], 0] + c[t, 1] * a0[owner[t], 1]) if use_a0 else d[t]
    s = 0
    while s < k:
        e = s
        while e < k and owner[e] == owner[s]:
            e += 1
        row = owner[s]
        # candidates in the reference's order: the projections, the origin (with a reference
        # input), the intersections of pairs i < j; the first of least norm among the
        # feasible ones wins (NaN norms last, as numpy's sort)
        best_x, best_y, best_n = 0.0, 0.0, 0.0
        have = False
        n1 = e - s
        i, j = s, s + 1  # the next pair
        for q in range(n1 + (1 if use_a0 else 0) + n1 * (n1 - 1) // 2):
            if q < n1:
                ax, ay = _projection(c[s + q, 0], c[s + q, 1], dd[s + q])
            elif use_a0 and q == n1:
                ax, ay = 0.0, 0.0
            else:
                pi, pj = i, j
                j += 1
                if j == e:
                    i, j = i + 1, i + 2
                det = c[pi, 0] * c[pj, 1] - c[pi, 1] * c[pj, 0]
                ni = np.sqrt(c[pi, 0] * c[pi, 0] + c[pi, 1] * c[pi, 1])
                nj = np.sqrt(c[pj, 0] * c[pj, 0] + c[pj, 1] * c[pj, 1])
                if not abs(det) > 1e-12 * ni * nj:
                    continue  # parallel lines: no intersection
                ax = (dd[pi] * c[pj, 1] - dd[pj] * c[pi, 1]) / det
                ay = (c[pi, 0] * dd[pj] - c[pj, 0] * dd[pi]) / det
            feasible = True
            for u in range(s, e):
                slack = (c[u, 0] * ax + c[u, 1] * ay) - dd[u]
                if slack > 1e-9 * (abs(dd[u]) + 1e-12):
                    feasible = False
                    break
            nrm = ax * ax + ay * ay if feasible else np.inf
            if not have or _before(nrm, best_n):
                best_x, best_y, best_n, have = ax, ay, nrm, True
        if np.isfinite(best_n):
            acc[row, 0], acc[row, 1] = best_x, best_y
        else:  # no common input: the highest risk alone (ties: smaller TCPA, then first)
            top = s
            for t in range(s + 1, e):
                kt, kb = -phi[t], -phi[top]
                if _before(kt, kb) or (_same(kt, kb) and _before(tcpa[t], tcpa[top])):
                    top = t
            dt = (0.0 if dd[top] > 0.0 else dd[top]) if use_a0 else dd[top]  # np.minimum
            acc[row, 0], acc[row, 1] = _projection(c[top, 0], c[top, 1], dt)
        s = e
    if use_a0:
        for r in range(m):
            if has[r]:
                acc[r, 0] += a0[r, 0]
                acc[r, 1] += a0[r, 1]
    return acc, has


@nb.njit(cache=True)
def riskiest(owner, phi, tcpa, m):  # pragma: no cover - compiled
    """Per row of ``m``: the largest ``phi`` of its tracks (``owner`` sorted) and the TCPA of
    the first track that has it (0 where that risk is not positive, and for rows without
    tracks): what a stable sort by (owner, -phi) picks first."""
    risk_row, tcpa_row = np.zeros(m), np.zeros(m)
    s = 0
    k = owner.shape[0]
    while s < k:
        top = s
        e = s + 1
        while e < k and owner[e] == owner[s]:
            if _before(-phi[e], -phi[top]):
                top = e
            e += 1
        risk_row[owner[s]] = phi[top]
        tcpa_row[owner[s]] = tcpa[top] if phi[top] > 0.0 else 0.0
        s = e
    return risk_row, tcpa_row


@nb.njit(cache=True)
def cpa(rel_pos_b, rel_vel_b, rcpa_eps_m):  # pragma: no cover - compiled
    """:func:`airspace_guidance_paper.avoidance.cpa_reference`: ``(tcpa, rcpa, unit_c)``."""
    k = rel_pos_b.shape[0]
    tcpa, rcpa, unit = np.empty(k), np.empty(k), np.empty((k, 2))
    for t in range(k):
        px, py = rel_pos_b[t, 0], rel_pos_b[t, 1]
        vx, vy = rel_vel_b[t, 0], rel_vel_b[t, 1]
        w2 = vx * vx + vy * vy
        moving = w2 > 1e-18
        tc = -(px * vx + py * vy) / (w2 if moving else 1.0) if moving else 0.0
        cx, cy = px + vx * tc, py + vy * tc
        r = np.sqrt(cx * cx + cy * cy)
        tcpa[t], rcpa[t] = tc, r
        if r < rcpa_eps_m:  # exact collision course: the normal that passes the intruder left
            if moving:
                w = max(np.sqrt(w2), 1e-18)
                nx, ny = vy / w, -vx / w
                if ny < 0.0:
                    nx, ny = -nx, -ny
            else:
                nx, ny = 0.0, 1.0
            unit[t, 0], unit[t, 1] = nx, ny
        else:
            rr = max(r, rcpa_eps_m)
            unit[t, 0], unit[t, 1] = cx / rr, cy / rr
    return tcpa, rcpa, unit


@nb.njit(cache=True)
def recognised_tracks(t_pos, t_vel, age, owner, pos, vel, psi, max_age_s, window_m, windowed):
    """The tracks the law recognises (observed within ``max_age_s``; within ``window_m`` of
    the owner's height where ``windowed``), in their order: ``(keep, owner, rel_pos, rel_vel,
    psi)`` with the horizontal position and velocity relative to the owner [m, m/s] and the
    owner's heading, each as the numpy gathers and differences give them."""
    k = owner.shape[0]
    keep = np.empty(k, np.int64)
    n = 0
    for t in range(k):
        dz = abs(t_pos[t, 2] - pos[owner[t], 2])
        if age[t] <= max_age_s and (not windowed or dz <= window_m):
            keep[n] = t
            n += 1
    own = np.empty(n, np.int64)
    rel, rel_v, psi_o = np.empty((n, 2)), np.empty((n, 2)), np.empty(n)
    for q in range(n):
        t = keep[q]
        o = owner[t]
        own[q], psi_o[q] = o, psi[o]
        rel[q, 0], rel[q, 1] = t_pos[t, 0] - pos[o, 0], t_pos[t, 1] - pos[o, 1]
        rel_v[q, 0], rel_v[q, 1] = t_vel[t, 0] - vel[o, 0], t_vel[t, 1] - vel[o, 1]
    return keep[:n], own, rel, rel_v, psi_o


@nb.njit(cache=True)
def to_body(vec, c, s):
    """:func:`airspace_guidance_paper.information.world_to_body` given ``cos(psi), sin(psi)``."""
    out = np.empty((vec.shape[0], 2))
    for t in range(vec.shape[0]):
        x, y = vec[t, 0], vec[t, 1]
        out[t, 0], out[t, 1] = c[t] * x + s[t] * y, -s[t] * x + c[t] * y
    return out


@nb.njit(cache=True)
def any_per_row(owner, flag, m):
    """(m,) whether any entry of each row (``owner``) has ``flag``: ``np.logical_or.at``."""
    out = np.zeros(m, np.bool_)
    for t in range(owner.shape[0]):
        if flag[t]:
            out[owner[t]] = True
    return out
