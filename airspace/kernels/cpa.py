"""Closest point of approach (CPA) and cylinder conflict kernels for straight-line tracks.

Every kernel here is a pure numba function on float64 arrays in SI units (city frame, z up). They
write one output slot per pair, so the ``prange`` loops are deterministic, and they never raise on
data. The public, validated entry points are in :mod:`airspace.kernels.api`.

Geometry of one pair, ownship ``o`` and intruder ``i``: relative position ``r = p_i - p_o`` and
relative velocity ``v = v_i - v_o``. Separation is lost while the horizontal distance
``|r_xy + v_xy t| < r_h`` **and** the vertical distance ``|r_z + v_z t| < h`` (BlueSky's protected
zone: radius ``r_h``, half-height ``h``). Swapping own and intruder negates ``r`` and ``v``
exactly in IEEE arithmetic, and every formula below is even in ``(r, v)``, so all results are
bitwise symmetric in the pair order. This is why ``fastmath`` stays off: it would allow
contractions and reassociations that break that symmetry.

The fused detection kernel :func:`sweep_conflicts` lives here, not in ``broadphase.py``, on
purpose: numba's on-disk cache only watches the file that defines a kernel, so a kernel calling
helpers from another file would keep running stale code after that file is edited.

Imports nothing from World, config or plugins.
"""

from __future__ import annotations

import functools
import math
import types

import numba as nb
import numpy as np

# Relative speeds below 1e-9 m/s count as zero: the time of closest approach is then undefined
# (t = x / 0), and the pair keeps its present geometry for ever.
_VV_EPS = 1e-18  # (m/s)^2
_VZ_EPS = 1e-9  # m/s


def _threaded(py_func):
    """Compile a ``prange`` kernel serially, and with ``parallel=True`` only once it is needed.

    The parallel build costs several times the serial compile, and ``run.threads`` is 1 by
    default, so the first run should not pay for it. The returned function calls the parallel
    build when numba runs more than one thread, else the serial one; every iteration writes only
    its own slots, so both give bitwise the same results. Each build caches under its own name
    (numba's cache keys on the function's name, not on its options).
    """

    def build(suffix: str, **options):
        f = types.FunctionType(
            py_func.__code__, py_func.__globals__, py_func.__name__ + suffix,
            py_func.__defaults__, py_func.__closure__,
        )  # fmt: skip
        f.__qualname__ = py_func.__qualname__ + suffix
        f.__module__, f.__doc__ = py_func.__module__, py_func.__doc__
        return nb.njit(cache=True, **options)(f)

    serial, parallel = build("_serial"), build("_parallel", parallel=True)

    @functools.wraps(py_func)
    def call(*args):
        return (parallel if nb.get_num_threads() > 1 else serial)(*args)

    call.serial, call.parallel = serial, parallel
    return call


@nb.njit(cache=True)
def pair_cpa(rx, ry, rz, vx, vy, vz):
    """Return ``(t_h, d_h, t_3d, d_3d, dz_h)`` for one pair; times clamped to >= 0 [s, m]."""
    vv = vx * vx + vy * vy
    rv = rx * vx + ry * vy
    t_h = -rv / vv if (vv > _VV_EPS and rv < 0.0) else 0.0
    # Evaluate the separation vector at t instead of using rr - rv^2/vv, which cancels
    # catastrophically for far-apart aircraft with a small miss distance.
    ex, ey = rx + vx * t_h, ry + vy * t_h
    d_h = math.sqrt(ex * ex + ey * ey)
    dz_h = abs(rz + vz * t_h)

    vv3 = vv + vz * vz
    rv3 = rv + rz * vz
    t_3 = -rv3 / vv3 if (vv3 > _VV_EPS and rv3 < 0.0) else 0.0
    ex, ey, ez = rx + vx * t_3, ry + vy * t_3, rz + vz * t_3
    d_3 = math.sqrt(ex * ex + ey * ey + ez * ez)
    return t_h, d_h, t_3, d_3, dz_h


@nb.njit(cache=True)
def pair_loss_interval(rx, ry, rz, vx, vy, vz, r_h, h):
    """Return ``(t_in, t_out)`` of the open loss-of-separation interval, unclipped [s].

    ``t_in >= t_out`` means separation is never lost (``(inf, -inf)`` when either axis never
    overlaps). ``-inf``/``inf`` ends mean the overlap has no start/end (zero relative speed).
    """
    inf = math.inf
    vv = vx * vx + vy * vy
    if vv > _VV_EPS:
        ts = -(rx * vx + ry * vy) / vv  # unclamped horizontal CPA time
        ex, ey = rx + vx * ts, ry + vy * ts
        d2 = ex * ex + ey * ey
        r2 = r_h * r_h
        if d2 < r2:
            half = math.sqrt((r2 - d2) / vv)
            h_in, h_out = ts - half, ts + half
        else:
            h_in, h_out = inf, -inf
    elif rx * rx + ry * ry < r_h * r_h:
        h_in, h_out = -inf, inf
    else:
        h_in, h_out = inf, -inf

    if abs(vz) > _VZ_EPS:
        a = (-h - rz) / vz
        b = (h - rz) / vz
        v_in, v_out = min(a, b), max(a, b)
    elif abs(rz) < h:
        v_in, v_out = -inf, inf
    else:
        v_in, v_out = inf, -inf
    return max(h_in, v_in), min(h_out, v_out)


@nb.njit(cache=True)
def _pair_conflict(rx, ry, rz, vx, vy, vz, r_h, h, lookahead):
    """Return ``(conflict, t_in, t_out, t_cpa_h, d_cpa_h)`` for one pair."""
    t_in, t_out = pair_loss_interval(rx, ry, rz, vx, vy, vz, r_h, h)
    t_in = max(t_in, 0.0)  # already in loss of separation: the conflict starts now
    conflict = t_in < t_out and t_in <= lookahead
    vv = vx * vx + vy * vy
    rv = rx * vx + ry * vy
    t_c = -rv / vv if (vv > _VV_EPS and rv < 0.0) else 0.0
    ex, ey = rx + vx * t_c, ry + vy * t_c
    if not conflict:
        t_in, t_out = math.inf, -math.inf
    return conflict, t_in, t_out, t_c, math.sqrt(ex * ex + ey * ey)


@_threaded
def track_conflicts(pos, vel, other, tk_pos, tk_vel, tk_t, t, r_h, h, lookahead,
                    conflict, t_in, t_cpa, d_cpa_h):  # fmt: skip
    """Conflict test of every track slot ``(r, s)`` against its owner's own state, in place.

    The track is dead-reckoned from its observation time ``tk_t`` to ``t``; empty slots
    (``other < 0``) get no conflict. Each ``r`` writes only row ``r``.
    """
    n, k_max = other.shape
    for r in nb.prange(n):
        for s in range(k_max):
            if other[r, s] < 0:
                conflict[r, s] = False
                t_in[r, s] = math.inf
                t_cpa[r, s] = 0.0
                d_cpa_h[r, s] = math.inf
                continue
            age = t - tk_t[r, s]
            c, ti, _to, tc, dc = _pair_conflict(
                tk_pos[r, s, 0] + tk_vel[r, s, 0] * age - pos[r, 0],
                tk_pos[r, s, 1] + tk_vel[r, s, 1] * age - pos[r, 1],
                tk_pos[r, s, 2] + tk_vel[r, s, 2] * age - pos[r, 2],
                tk_vel[r, s, 0] - vel[r, 0],
                tk_vel[r, s, 1] - vel[r, 1],
                tk_vel[r, s, 2] - vel[r, 2],
                r_h,
                h,
                lookahead,
            )
            conflict[r, s], t_in[r, s], t_cpa[r, s], d_cpa_h[r, s] = c, ti, tc, dc


@_threaded
def cpa_states(p_own, v_own, p_intr, v_intr, t_h, d_h, t_3, d_3, dz_h):
    """Fill the (k,) outputs with the CPA of k explicit (own, intruder) state pairs."""
    for k in nb.prange(p_own.shape[0]):  # each k writes only slot k
        t_h[k], d_h[k], t_3[k], d_3[k], dz_h[k] = pair_cpa(
            p_intr[k, 0] - p_own[k, 0],
            p_intr[k, 1] - p_own[k, 1],
            p_intr[k, 2] - p_own[k, 2],
            v_intr[k, 0] - v_own[k, 0],
            v_intr[k, 1] - v_own[k, 1],
            v_intr[k, 2] - v_own[k, 2],
        )


@_threaded
def conflicts_indexed(
    pos, vel, own, intr, r_h, h, lookahead, conflict, t_in, t_out, t_cpa, d_cpa_h
):
    """Fill the (p,) outputs for the row pairs ``(own[k], intr[k])`` of ``pos``/``vel``."""
    for k in nb.prange(own.shape[0]):  # each k writes only slot k
        a, b = own[k], intr[k]
        conflict[k], t_in[k], t_out[k], t_cpa[k], d_cpa_h[k] = _pair_conflict(
            pos[b, 0] - pos[a, 0],
            pos[b, 1] - pos[a, 1],
            pos[b, 2] - pos[a, 2],
            vel[b, 0] - vel[a, 0],
            vel[b, 1] - vel[a, 1],
            vel[b, 2] - vel[a, 2],
            r_h,
            h,
            lookahead,
        )


@nb.njit(cache=True)
def sweep_conflicts(
    pos, vel, r_h, h, lookahead, pad_h, pad_v, out_i, out_j, t_in, t_out, t_cpa, d_cpa_h
):
    """Find all conflicting pairs with a sort-and-sweep over swept boxes; return their count.

    Each agent's axis-aligned box covers its straight path over ``[0, lookahead]``, inflated by
    ``pad_h`` horizontally and ``pad_v`` vertically (at least ``r_h / 2`` and ``h / 2``: two
    agents closer than ``r_h`` have boxes that overlap). Boxes are swept along x; pairs whose
    boxes overlap on all three axes go through the narrow phase, and conflicts are written to
    the fixed-capacity outputs (``i < j``, in sweep order, not sorted). When more conflicts exist
    than the outputs hold, the excess is counted but not written; the caller compares the
    returned count with the capacity.
    """
    n = pos.shape[0]
    xlo, xhi = np.empty(n), np.empty(n)
    for a in range(n):
        x1 = pos[a, 0] + vel[a, 0] * lookahead
        xlo[a] = min(pos[a, 0], x1) - pad_h
        xhi[a] = max(pos[a, 0], x1) + pad_h
    order = np.argsort(xlo, kind="mergesort")
    # Sorted, contiguous copies so the inner loop streams through memory.
    sxlo, sxhi = xlo[order], xhi[order]
    sylo, syhi, szlo, szhi = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    sp, sv = np.empty((n, 3)), np.empty((n, 3))
    for s in range(n):
        a = order[s]
        for d in range(3):
            sp[s, d] = pos[a, d]
            sv[s, d] = vel[a, d]
        y1 = pos[a, 1] + vel[a, 1] * lookahead
        z1 = pos[a, 2] + vel[a, 2] * lookahead
        sylo[s] = min(pos[a, 1], y1) - pad_h
        syhi[s] = max(pos[a, 1], y1) + pad_h
        szlo[s] = min(pos[a, 2], z1) - pad_v
        szhi[s] = max(pos[a, 2], z1) + pad_v

    cap = out_i.shape[0]
    c = 0
    cand = np.empty(n, np.int64)
    for s in range(n):
        x_end, y0, y1, z0, z1 = sxhi[s], sylo[s], syhi[s], szlo[s], szhi[s]
        # Broad phase in two steps: find the end of the x overlap by bisection, then collect
        # the y and z overlaps with a branch-free compaction (always store, advance on a hit).
        # Without a data-dependent break or branch per axis, the loop compiles to vector code;
        # it is ~5x faster than the textbook sweep at n = 5,000.
        end = np.searchsorted(sxlo, x_end, side="right")
        k = 0
        for u in range(s + 1, end):
            cand[k] = u
            k += (sylo[u] <= y1) & (syhi[u] >= y0) & (szlo[u] <= z1) & (szhi[u] >= z0)
        for q in range(k):
            u = cand[q]
            # Narrow phase oriented from the lower row, so values do not depend on sweep order.
            a, b = order[s], order[u]
            lo, hi = (s, u) if a < b else (u, s)
            hit, ti, to, tc, dc = _pair_conflict(
                sp[hi, 0] - sp[lo, 0],
                sp[hi, 1] - sp[lo, 1],
                sp[hi, 2] - sp[lo, 2],
                sv[hi, 0] - sv[lo, 0],
                sv[hi, 1] - sv[lo, 1],
                sv[hi, 2] - sv[lo, 2],
                r_h,
                h,
                lookahead,
            )
            if hit:
                if c < cap:
                    out_i[c], out_j[c] = min(a, b), max(a, b)
                    t_in[c], t_out[c], t_cpa[c], d_cpa_h[c] = ti, to, tc, dc
                c += 1
    return c


@nb.njit(cache=True)
def band_sweep_conflicts(
    pos, vel, r_h, h, lookahead, pad_h, pad_v, band_m, out_i, out_j, t_in, t_out, t_cpa, d_cpa_h
):
    """:func:`sweep_conflicts` with the sweep run in horizontal bands of ``band_m`` in y.

    Each swept box is listed in every band its y-range touches; each band is swept along x on
    its own, and a pair is tested only in the band that holds the larger of its two lower y
    bounds (the first band both boxes are in), so it is found once. A sweep along x alone
    tests every box whose x-range overlaps, over the whole height of the world: at a fixed
    traffic density that grows with the world's side, so the cost per agent grew with N. In
    bands it does not. The pairs and their values are those of :func:`sweep_conflicts` (the
    narrow phase is oriented from the lower row); only their order differs.
    """
    n = pos.shape[0]
    xlo, xhi = np.empty(n), np.empty(n)
    ylo, yhi = np.empty(n), np.empty(n)
    zlo, zhi = np.empty(n), np.empty(n)
    y_min = math.inf
    for a in range(n):
        x1 = pos[a, 0] + vel[a, 0] * lookahead
        y1 = pos[a, 1] + vel[a, 1] * lookahead
        z1 = pos[a, 2] + vel[a, 2] * lookahead
        xlo[a] = min(pos[a, 0], x1) - pad_h
        xhi[a] = max(pos[a, 0], x1) + pad_h
        ylo[a] = min(pos[a, 1], y1) - pad_h
        yhi[a] = max(pos[a, 1], y1) + pad_h
        zlo[a] = min(pos[a, 2], z1) - pad_v
        zhi[a] = max(pos[a, 2], z1) + pad_v
        y_min = min(y_min, ylo[a])
    b_lo = np.empty(n, np.int64)
    b_hi = np.empty(n, np.int64)
    n_bands = 1
    for a in range(n):
        b_lo[a] = np.int64(math.floor((ylo[a] - y_min) / band_m))
        b_hi[a] = np.int64(math.floor((yhi[a] - y_min) / band_m))
        n_bands = max(n_bands, b_hi[a] + 1)
    # CSR of band -> boxes, boxes in ascending row order within each band
    start = np.zeros(n_bands + 1, np.int64)
    for a in range(n):
        for b in range(b_lo[a], b_hi[a] + 1):
            start[b + 1] += 1
    for b in range(n_bands):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    members = np.empty(start[n_bands], np.int64)
    for a in range(n):
        for b in range(b_lo[a], b_hi[a] + 1):
            members[fill[b]] = a
            fill[b] += 1
    cap = out_i.shape[0]
    c = 0
    width = 0
    for b in range(n_bands):
        width = max(width, start[b + 1] - start[b])
    cand = np.empty(width, np.int64)
    sxlo, sxhi = np.empty(width), np.empty(width)
    sylo, syhi, szlo, szhi = np.empty(width), np.empty(width), np.empty(width), np.empty(width)
    sblo = np.empty(width, np.int64)
    for b in range(n_bands):
        m = start[b + 1] - start[b]
        if m < 2:
            continue
        rows = members[start[b] : start[b + 1]]
        order = rows[np.argsort(xlo[rows], kind="mergesort")]
        for s in range(m):
            a = order[s]
            sxlo[s], sxhi[s] = xlo[a], xhi[a]
            sylo[s], syhi[s] = ylo[a], yhi[a]
            szlo[s], szhi[s] = zlo[a], zhi[a]
            sblo[s] = b_lo[a]
        for s in range(m):
            x_end, y0, y1, z0, z1 = sxhi[s], sylo[s], syhi[s], szlo[s], szhi[s]
            bs = sblo[s]
            end = np.searchsorted(sxlo[:m], x_end, side="right")
            k = 0
            for u in range(s + 1, end):
                cand[k] = u
                # overlap on y and z, and this band is the first band of the pair
                k += ((sylo[u] <= y1) & (syhi[u] >= y0) & (szlo[u] <= z1) & (szhi[u] >= z0)
                      & (max(sblo[u], bs) == b))  # fmt: skip
            for q in range(k):
                u = cand[q]
                a, bb = order[s], order[u]
                lo, hi = (a, bb) if a < bb else (bb, a)
                hit, ti, to, tc, dc = _pair_conflict(
                    pos[hi, 0] - pos[lo, 0],
                    pos[hi, 1] - pos[lo, 1],
                    pos[hi, 2] - pos[lo, 2],
                    vel[hi, 0] - vel[lo, 0],
                    vel[hi, 1] - vel[lo, 1],
                    vel[hi, 2] - vel[lo, 2],
                    r_h,
                    h,
                    lookahead,
                )
                if hit:
                    if c < cap:
                        out_i[c], out_j[c] = lo, hi
                        t_in[c], t_out[c], t_cpa[c], d_cpa_h[c] = ti, to, tc, dc
                    c += 1
    return c


@nb.njit(cache=True)
def new_conflict_flags(pos, vel, m, r_h, h, lookahead, pad_h, pad_v, out, blocker):
    """Flag the new rows ``0..m-1`` that conflict with an old row (``>= m``) or an earlier new one.

    ``out[q]`` becomes True when row ``q < m`` and some row ``e >= m``, or some row ``e < q``,
    lose separation within the look-ahead (the test of :func:`detect_conflicts`, on the same
    swept boxes), and ``blocker[q]`` that row ``e``. Only pairs with a new row are tested:
    each row's box is looked up in a grid of the new boxes, so the cost is O(n) plus the
    candidate pairs, not the all-pairs sweep of the old rows among themselves. Rows already
    flagged on entry are left as they are (and not tested again); they still flag others.
    """
    n = pos.shape[0]
    xlo, xhi = np.empty(n), np.empty(n)
    ylo, yhi = np.empty(n), np.empty(n)
    zlo, zhi = np.empty(n), np.empty(n)
    for a in range(n):
        x1 = pos[a, 0] + vel[a, 0] * lookahead
        y1 = pos[a, 1] + vel[a, 1] * lookahead
        z1 = pos[a, 2] + vel[a, 2] * lookahead
        xlo[a] = min(pos[a, 0], x1) - pad_h
        xhi[a] = max(pos[a, 0], x1) + pad_h
        ylo[a] = min(pos[a, 1], y1) - pad_h
        yhi[a] = max(pos[a, 1], y1) + pad_h
        zlo[a] = min(pos[a, 2], z1) - pad_v
        zhi[a] = max(pos[a, 2], z1) + pad_v
    if m == 0:
        return
    # The new boxes in a grid of cells at least as large as any new box, each box in the cell of
    # its lower corner: a box overlapping row e's box has its corner in the cells from
    # (lower bound of e - cell) to (upper bound of e).
    wx, wy = 0.0, 0.0
    x0, y0 = math.inf, math.inf
    for q in range(m):
        wx = max(wx, xhi[q] - xlo[q])
        wy = max(wy, yhi[q] - ylo[q])
        x0 = min(x0, xlo[q])
        y0 = min(y0, ylo[q])
    x1, y1 = -math.inf, -math.inf
    for q in range(m):
        x1 = max(x1, xlo[q])
        y1 = max(y1, ylo[q])
    cell = max(wx, wy, 1e-6)
    nx = min(int((x1 - x0) / cell) + 1, 4096)
    ny = min(int((y1 - y0) / cell) + 1, 4096)
    cell = max(cell, (x1 - x0) / nx * (1.0 + 1e-12), (y1 - y0) / ny * (1.0 + 1e-12))
    start = np.zeros(nx * ny + 1, np.int64)
    cq = np.empty(m, np.int64)
    for q in range(m):
        if out[q]:
            continue  # flagged already: not looked up
        cx = min(int((xlo[q] - x0) / cell), nx - 1)
        cy = min(int((ylo[q] - y0) / cell), ny - 1)
        cq[q] = cy * nx + cx
        start[cq[q] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    members = np.empty(m, np.int64)
    for q in range(m):  # ascending q within a cell
        if out[q]:
            continue
        members[fill[cq[q]]] = q
        fill[cq[q]] += 1
    for e in range(n):
        gx0 = max(int(math.floor((xlo[e] - cell - x0) / cell)) - 1, 0)  # - 1: rounding
        gx1 = min(int(math.floor((xhi[e] - x0) / cell)), nx - 1)
        gy0 = max(int(math.floor((ylo[e] - cell - y0) / cell)) - 1, 0)
        gy1 = min(int(math.floor((yhi[e] - y0) / cell)), ny - 1)
        if gx0 > gx1 or gy0 > gy1:
            continue  # no new box can overlap (and the cell range would leave the grid)
        for gy in range(gy0, gy1 + 1):
            for t in range(start[gy * nx + gx0], start[gy * nx + gx1 + 1]):
                q = members[t]
                if out[q] or (e < m and q <= e):
                    continue
                if (xhi[q] < xlo[e] or xlo[q] > xhi[e] or ylo[q] > yhi[e] or yhi[q] < ylo[e]
                        or zlo[q] > zhi[e] or zhi[q] < zlo[e]):  # fmt: skip
                    continue
                a, b = (e, q) if e < q else (q, e)
                hit, _ti, _to, _tc, _dc = _pair_conflict(
                    pos[b, 0] - pos[a, 0],
                    pos[b, 1] - pos[a, 1],
                    pos[b, 2] - pos[a, 2],
                    vel[b, 0] - vel[a, 0],
                    vel[b, 1] - vel[a, 1],
                    vel[b, 2] - vel[a, 2],
                    r_h,
                    h,
                    lookahead,
                )
                if hit:
                    out[q] = True
                    blocker[q] = e


_F64_EPS = float(np.finfo(np.float64).eps)


@nb.njit(cache=True)
def _box_pads(pos, vel, r_h, h, look):  # pragma: no cover - compiled
    """``kernels.api.conflict_pads`` (the broad phase's margins; only their size matters)."""
    pmax, vmax = 0.0, 0.0
    for a in range(pos.shape[0]):
        for x in range(3):
            pmax = max(pmax, abs(pos[a, x]))
            vmax = max(vmax, abs(vel[a, x]))
    scale = pmax + look * vmax
    return (0.5 * r_h * (1.0 + 1e-9) + 64.0 * _F64_EPS * scale,
            0.5 * h * (1.0 + 1e-9) + 64.0 * _F64_EPS * scale)  # fmt: skip


@nb.njit(cache=True)
def departure_flags(new, new_vel, old, old_vel, h_los, v_los, h_nmac, v_nmac, look, out,
                    blocker):  # pragma: no cover - compiled  # fmt: skip
    """:func:`new_conflict_flags` twice, on the new rows and the old rows within reach of them:
    loss of separation now (positions only), then the NMAC cylinder within ``look`` seconds
    on the rows the first leaves free. ``out`` (m,) enters with the rows already known (left
    as they are) and leaves with the union; ``blocker`` gets the first test's finds."""
    m = new.shape[0]
    if m == 0:
        return
    vmax = 0.0
    for a in range(m):
        for x in range(3):
            vmax = max(vmax, abs(new_vel[a, x]))
    for a in range(old.shape[0]):
        for x in range(3):
            vmax = max(vmax, abs(old_vel[a, x]))
    # the larger of the two tests' reaches: an aircraft beyond it conflicts in neither
    reach = max(h_los, h_nmac + 2.0 * math.sqrt(2.0) * vmax * look)
    xlo, xhi, ylo, yhi = math.inf, -math.inf, math.inf, -math.inf
    for a in range(m):
        xlo, xhi = min(xlo, new[a, 0]), max(xhi, new[a, 0])
        ylo, yhi = min(ylo, new[a, 1]), max(yhi, new[a, 1])
    xlo, xhi, ylo, yhi = xlo - reach, xhi + reach, ylo - reach, yhi + reach
    k = 0
    for e in range(old.shape[0]):
        if xlo <= old[e, 0] <= xhi and ylo <= old[e, 1] <= yhi:
            k += 1
    pos = np.empty((m + k, 3))
    vel = np.empty((m + k, 3))
    # element by element: an array assigned to a slice compiles numba's shape-mismatch
    # message (string formatting), seconds of a cold start
    for a in range(m):
        for x in range(3):
            pos[a, x] = new[a, x]
            vel[a, x] = new_vel[a, x]
    k = m
    for e in range(old.shape[0]):
        if xlo <= old[e, 0] <= xhi and ylo <= old[e, 1] <= yhi:
            for x in range(3):
                pos[k, x] = old[e, x]
                vel[k, x] = old_vel[e, x]
            k += 1
    if k < 2:
        return
    still = np.zeros_like(pos)
    pad_h, pad_v = _box_pads(pos, still, h_los, v_los, 0.0)
    new_conflict_flags(pos, still, m, h_los, v_los, 0.0, pad_h, pad_v, out, blocker)
    free = False
    for q in range(m):
        free |= not out[q]
    if not free:
        return
    pad_h, pad_v = _box_pads(pos, vel, h_nmac, v_nmac, look)
    scratch = np.full(m, -1, np.int64)  # look-ahead finds are not the loss of separation now
    new_conflict_flags(pos, vel, m, h_nmac, v_nmac, look, pad_h, pad_v, out, scratch)
