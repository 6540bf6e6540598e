"""Sensing kernels: which pairs each sensor observes, and the per-agent track tables (numba).

Tracks live in fixed-capacity per-agent slots (``K`` per agent, a component of the fleet table,
so they are compacted with everything else): slot ``s`` of row ``r`` holds one tracked aircraft
(``other < 0``: empty). Each kernel writes only the rows or pairs it owns; there are no float
reductions across threads.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

INDEX = 0xFFFFFFFF


#: The source index whose observations carry the broadcast intent (the transponder link).
INTENT_SOURCE = 1


@nb.njit(cache=True, inline="always")
def _after(a, b):
    """Whether ``a`` sorts after ``b`` in numpy's ascending order (NaN last)."""
    return a > b or (a != a and b == b)


@nb.njit(cache=True)
def merge_tracks(
    t,
    ptr,
    order,
    obs_eid,
    obs_t,
    obs_pos,
    obs_vel,
    obs_src,
    obs_coop,
    obs_prio,
    obs_intent,
    ident,
    own_pos,
    timeout,
    alive,
    tk_other,
    tk_pos,
    tk_vel,
    tk_t,
    tk_src,
    tk_coop,
    tk_prio,
    tk_intent,
    tk_t_src,
    tk_pos_src,
    tk_vel_src,
    tk_prio_src,
    tk_intent_src,
    fresh,
    index_map=True,
):
    """Merge each row's new observations into its K track slots, in place, at time ``t``.

    Observations ``ptr[r]:ptr[r + 1]`` (in merge order; observation ``o`` is element
    ``order[o]`` of the ``obs_*`` arrays, so the caller need not gather them) belong to row
    ``r``; each has the observed aircraft's
    entity id, the time it was made (``obs_t``), what it said, and the sources it comes from
    (``obs_src`` bits; several observations of one aircraft in one call, e.g. one per sensor,
    refresh one track). A track keeps, per source ``b`` (bit ``1 << b``; the sources are the
    first ``timeout.shape[1]`` of the per-source columns, the others are left alone), when that source last observed the aircraft (``tk_t_src``,
    -inf: not alive) and what it said (``tk_pos_src``, ``tk_vel_src``, ``tk_prio_src``,
    ``tk_intent_src``). A source is lost once it has not observed the aircraft for the row's
    ``timeout[r, b]``; a track survives while its aircraft is ``alive`` and one source is left.
    An observation refreshes the sources it carries on the track of the same aircraft, or opens
    a new track (``fresh[o] = True``; later observations of the same aircraft in this call are
    not fresh).

    The fused columns describe the sources still alive: ``tk_src`` their bits; ``tk_pos``,
    ``tk_vel``, ``tk_t`` those of the freshest (the higher source index on a tie); ``tk_prio``
    that of the freshest source whose bit is in ``ident`` (the sources that identify the
    aircraft; 0 when none is alive); ``tk_intent`` the intent of source ``INTENT_SOURCE`` while
    it is alive, else 0; ``tk_coop`` the latest observation's. When more than K tracks remain,
    the K nearest (dead-reckoned) are kept. Slots end up ordered by the tracked aircraft's
    entity index; empty slots have ``other = -1``.

    An observation's track is looked up through a table from entity index to candidate
    (``index_map``; set and cleared row by row), which gives the one track the bisection would
    find without its mispredicted branches, and falls back to the bisection when it does not
    hold that aircraft; ``index_map=False`` always bisects (the reference it is tested against).
    """
    n, k_max = tk_other.shape
    ns = timeout.shape[1]
    ib = INTENT_SOURCE
    cap = k_max + (ptr[1:] - ptr[:-1]).max() if n else k_max
    c_eid = np.empty(cap, np.int64)
    c_ts = np.empty((cap, ns))
    c_ps = np.empty((cap, ns, 3))
    c_vs = np.empty((cap, ns, 3))
    c_prs = np.empty((cap, ns), np.int8)
    c_is = np.empty((cap, ns), np.int16)
    c_coop = np.empty(cap, np.bool_)
    c_best = np.empty(cap, np.int64)
    c_d = np.empty(cap)
    perm = np.empty(cap, np.int64)  # candidate order (sorts in place: no allocation per row)
    c_idx = np.empty(cap, np.int64)
    c_ix0 = np.empty(cap, np.int64)  # entity index of the tracks carried over (the lookup)
    # the table: candidate of each entity index in the current row (-1: none)
    ix_max = -1
    if index_map:
        for i in range(obs_eid.shape[0]):
            ix_max = max(ix_max, obs_eid[i] & INDEX)
        for r in range(n):
            for s in range(k_max):
                if tk_other[r, s] >= 0:
                    ix_max = max(ix_max, tk_other[r, s] & INDEX)
    use_map = index_map and ix_max < (1 << 26)
    slot_of = np.full(ix_max + 1 if use_map else 0, -1, np.int64)
    for r in range(n):
        m = 0
        for s in range(k_max):
            if tk_other[r, s] < 0 or not alive[r, s]:
                continue
            any_alive = False
            for b in range(ns):
                c_ts[m, b] = tk_t_src[r, s, b]
                if t - c_ts[m, b] > timeout[r, b]:
                    c_ts[m, b] = -np.inf  # this source is lost (also: never observed)
                else:
                    any_alive = True
                for x in range(3):
                    c_ps[m, b, x] = tk_pos_src[r, s, b, x]
                    c_vs[m, b, x] = tk_vel_src[r, s, b, x]
                c_prs[m, b], c_is[m, b] = tk_prio_src[r, s, b], tk_intent_src[r, s, b]
            if any_alive:
                c_eid[m], c_coop[m] = tk_other[r, s], tk_coop[r, s]
                m += 1
        # The carried-over tracks are in entity-index order (as this kernel leaves the slots),
        # with one track per aircraft: an observation's track is found by bisection among
        # them, by a scan among the ones opened by this call (else, a scan of all).
        m0 = m
        by_index = True
        for c in range(m0):
            c_ix0[c] = c_eid[c] & INDEX
            if c > 0 and c_ix0[c] <= c_ix0[c - 1]:
                by_index = False
        mapped = use_map and by_index  # candidates' entity ids are then distinct
        if mapped:
            for c in range(m0):
                slot_of[c_ix0[c]] = c
        last = -1
        for o in range(ptr[r], ptr[r + 1]):
            i = order[o]
            e = obs_eid[i]
            q = -1
            if last >= 0 and c_eid[last] == e:  # the same aircraft by another sensor
                q = last
            elif mapped and slot_of[e & INDEX] >= 0 and c_eid[slot_of[e & INDEX]] == e:
                q = slot_of[e & INDEX]  # the one candidate of this aircraft
            elif by_index:
                ix = e & INDEX
                lo, hi = 0, m0
                while lo < hi:
                    mid = (lo + hi) >> 1
                    if c_ix0[mid] < ix:
                        lo = mid + 1
                    else:
                        hi = mid
                if lo < m0 and c_eid[lo] == e:
                    q = lo
                else:
                    for c in range(m0, m):
                        if c_eid[c] == e:
                            q = c
                            break
            else:
                for c in range(m):
                    if c_eid[c] == e:
                        q = c
                        break
            fresh[o] = q < 0
            if q < 0:
                q = m
                m += 1
                if mapped:
                    slot_of[e & INDEX] = q
                for b in range(ns):
                    c_ts[q, b] = -np.inf
                    for x in range(3):
                        c_ps[q, b, x] = 0.0
                        c_vs[q, b, x] = 0.0
                    c_prs[q, b], c_is[q, b] = 0, 0
            last = q
            c_eid[q], c_coop[q] = e, obs_coop[i]
            for b in range(ns):
                if obs_src[i] & (1 << b):
                    c_ts[q, b] = obs_t[i]
                    for x in range(3):
                        c_ps[q, b, x] = obs_pos[i, x]
                        c_vs[q, b, x] = obs_vel[i, x]
                    c_prs[q, b] = obs_prio[i]
                    c_is[q, b] = obs_intent[i] if b == ib else 0  # only the link carries intent
        if mapped:
            for c in range(m):
                slot_of[c_eid[c] & INDEX] = -1
        for c in range(m):  # the freshest source alive; the higher index on a tie
            best = 0
            for b in range(1, ns):
                if c_ts[c, b] >= c_ts[c, best]:
                    best = b
            c_best[c] = best
        for c in range(m):
            perm[c] = c
        if m > k_max:  # keep the nearest, dead-reckoned to now
            for c in range(m):
                bb = c_best[c]
                age = t - c_ts[c, bb]
                s2 = 0.0
                for x in range(3):
                    e = c_ps[c, bb, x] + c_vs[c, bb, x] * age - own_pos[r, x]
                    s2 += e * e
                c_d[c] = s2
            # the K first of a stable sort by distance (NaN last, as numpy's) are kept: the
            # m - K last of that order are dropped, the farthest first (the later on a tie)
            for _ in range(m - k_max):
                w = -1
                for c in range(m):
                    if perm[c] >= 0 and (w < 0 or not _after(c_d[w], c_d[c])):
                        w = c
                perm[w] = -1
            j = 0
            for c in range(m):  # the kept, in candidate order
                if perm[c] >= 0:
                    perm[j] = perm[c]
                    j += 1
            m_keep = k_max
        else:
            m_keep = m
        for c in range(m_keep):
            c_idx[c] = c_eid[perm[c]] & INDEX
        for c in range(1, m_keep):  # then a stable sort of the kept by entity index
            v, key = perm[c], c_idx[c]
            j = c
            while j > 0 and c_idx[j - 1] > key:
                perm[j], c_idx[j] = perm[j - 1], c_idx[j - 1]
                j -= 1
            perm[j], c_idx[j] = v, key
        for s in range(k_max):
            if s < m_keep:
                c = perm[s]
                bb = c_best[c]
                tk_other[r, s] = c_eid[c]
                src = 0
                bi = -1  # the freshest identifying source alive
                for b in range(ns):
                    tk_t_src[r, s, b] = c_ts[c, b]
                    for x in range(3):
                        tk_pos_src[r, s, b, x] = c_ps[c, b, x]
                        tk_vel_src[r, s, b, x] = c_vs[c, b, x]
                    tk_prio_src[r, s, b], tk_intent_src[r, s, b] = c_prs[c, b], c_is[c, b]
                    if c_ts[c, b] > -np.inf:
                        src |= 1 << b
                        if ident & (1 << b) and (bi < 0 or c_ts[c, b] >= c_ts[c, bi]):
                            bi = b
                for x in range(3):
                    tk_pos[r, s, x] = c_ps[c, bb, x]
                    tk_vel[r, s, x] = c_vs[c, bb, x]
                tk_t[r, s], tk_src[r, s], tk_coop[r, s] = c_ts[c, bb], src, c_coop[c]
                tk_prio[r, s] = c_prs[c, bi] if bi >= 0 else 0
                tk_intent[r, s] = c_is[c, ib] if src & (1 << ib) else 0
            else:
                tk_other[r, s] = -1


@nb.njit(cache=True)
def knn_within(pos, r_max, k, cell, out_idx, out_d):
    """The ``k`` nearest other points (3-D distance) closer than ``r_max``, for every point.

    A uniform horizontal grid of ``cell`` metres; each point searches rings of cells outwards
    and stops once the ring's lower distance bound exceeds ``r_max`` or its k-th best distance.
    Memory is O(n k), whatever the density. Writes ``out_idx`` (n, k) rows (-1: none) and
    ``out_d`` (n, k) distances, both sorted by distance, ties by row.
    """
    n = pos.shape[0]
    out_idx[:, :] = -1
    out_d[:, :] = np.inf
    if n == 0:
        return
    x0, y0 = pos[:, 0].min(), pos[:, 1].min()
    nx = int((pos[:, 0].max() - x0) / cell) + 1
    ny = int((pos[:, 1].max() - y0) / cell) + 1
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    counts = np.zeros(nx * ny + 1, np.int64)
    for a in range(n):
        cx[a] = min(int((pos[a, 0] - x0) / cell), nx - 1)
        cy[a] = min(int((pos[a, 1] - y0) / cell), ny - 1)
        counts[cy[a] * nx + cx[a] + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    members = np.empty(n, np.int64)
    for a in range(n):  # counting sort: members of a cell in row order
        c = cy[a] * nx + cx[a]
        members[fill[c]] = a
        fill[c] += 1
    sp = np.empty((n, 3))  # the positions in cell order: a cell's members are read in a row
    for q in range(n):
        b = members[q]
        sp[q, 0], sp[q, 1], sp[q, 2] = pos[b, 0], pos[b, 1], pos[b, 2]
    bd = np.empty(k)
    bi = np.empty(k, np.int64)
    rings = max(nx, ny)
    r2_far = r_max * r_max * (1.0 + 1e-12)
    for a in range(n):
        px, py, pz = pos[a, 0], pos[a, 1], pos[a, 2]
        m = 0
        bd2_far = math.inf
        ring = 0
        # the point's distances to the edges of its own cell: ring ``ring`` lies outside the
        # square of the rings before it, at least this far plus (ring - 1) cells away
        ex = min(pos[a, 0] - (x0 + cx[a] * cell), x0 + (cx[a] + 1) * cell - pos[a, 0])
        ey = min(pos[a, 1] - (y0 + cy[a] * cell), y0 + (cy[a] + 1) * cell - pos[a, 1])
        edge0 = max(min(ex, ey), 0.0)
        while ring <= rings:
            lb = (ring - 1) * cell + edge0 if ring > 0 else 0.0
            if lb >= r_max or (m == k and lb > bd[k - 1]):
                break
            for gy in range(cy[a] - ring, cy[a] + ring + 1):
                if gy < 0 or gy >= ny:
                    continue
                edge = gy == cy[a] - ring or gy == cy[a] + ring
                step = 1 if edge or ring == 0 else 2 * ring
                for gx in range(cx[a] - ring, cx[a] + ring + 1, step):
                    if gx < 0 or gx >= nx:
                        continue
                    c = gy * nx + gx
                    for q in range(start[c], start[c + 1]):
                        b = members[q]
                        if b == a:
                            continue
                        dx = sp[q, 0] - px
                        dy = sp[q, 1] - py
                        dz = sp[q, 2] - pz
                        d2 = dx * dx + dy * dy + dz * dz
                        # a square well beyond the range or the k-th best (by a relative 1e-12,
                        # far above rounding) is a distance the tests below reject: no sqrt
                        if d2 > r2_far or (m == k and d2 > bd2_far):
                            continue
                        d = math.sqrt(d2)
                        if d >= r_max:
                            continue
                        if m == k and (d > bd[k - 1] or (d == bd[k - 1] and b > bi[k - 1])):
                            continue
                        # insertion into the sorted best list
                        pos_ = m if m < k else k - 1
                        while pos_ > 0 and (
                            bd[pos_ - 1] > d or (bd[pos_ - 1] == d and bi[pos_ - 1] > b)
                        ):
                            if pos_ < k:
                                bd[pos_] = bd[pos_ - 1]
                                bi[pos_] = bi[pos_ - 1]
                            pos_ -= 1
                        bd[pos_] = d
                        bi[pos_] = b
                        if m < k:
                            m += 1
                        if m == k:
                            bd2_far = bd[k - 1] * bd[k - 1] * (1.0 + 1e-12)
            ring += 1
        for q in range(m):
            out_idx[a, q] = bi[q]
            out_d[a, q] = bd[q]


@nb.njit(cache=True)
def in_view(pos, cos_h, sin_h, owner, other, r, cos_fov, dist, out):
    """Per directed pair ``(owner[p], other[p])`` at distance ``dist[p]``: is ``other`` within
    the owner's range ``r[owner]`` and inside its field of view (``cos_fov[owner]``: cosine of
    the half angle about the heading, given by its cosine and sine)? Line of sight is tested
    afterwards, by the caller, in one batched ray call."""
    for p in range(owner.shape[0]):
        a = owner[p]
        if not dist[p] < r[a]:  # out of range: the bearing does not matter
            out[p] = False
            continue
        b = other[p]
        dx = pos[b, 0] - pos[a, 0]
        dy = pos[b, 1] - pos[a, 1]
        dot = dx * cos_h[a] + dy * sin_h[a]
        # the cosine ``dot / dh`` (dh > 0) has the sign of ``dot``: against a half angle of 90
        # degrees or more (cos_fov <= 0) every bearing ahead passes, against a narrower one
        # every bearing abeam or behind fails, with no distance to compute
        if dot >= 0.0 and cos_fov[a] <= 0.0:
            out[p] = True
        elif dot <= 0.0 and cos_fov[a] > 0.0:
            out[p] = False
        else:
            out[p] = dot / max(math.hypot(dx, dy), 1e-9) >= cos_fov[a]


@nb.njit(cache=True)
def stable_counting_order(keys, order):
    """``np.argsort(keys, kind="stable")`` of small non-negative integer keys, by counting.

    Keys must lie in ``0 .. 4 * keys.size + 65536`` (memory in proportion); returns False,
    having written nothing meaningful, when one does not.
    """
    n = keys.shape[0]
    lim = 4 * n + 65536
    kmax = -1
    for q in range(n):
        if keys[q] < 0 or keys[q] >= lim:
            return False
        kmax = max(kmax, keys[q])
    start = np.zeros(kmax + 2, np.int64)
    for q in range(n):
        start[keys[q] + 1] += 1
    for v in range(kmax + 1):
        start[v + 1] += start[v]
    for q in range(n):  # in input order: equal keys keep it
        v = keys[q]
        order[start[v]] = q
        start[v] += 1
    return True


@nb.njit(cache=True)
def pair_separation(pos, i, j, dh, dv):
    """Horizontal and vertical distance of each pair ``(i[p], j[p])`` into ``dh``, ``dv``."""
    for p in range(i.shape[0]):
        a = i[p]
        b = j[p]
        dh[p] = math.hypot(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1])
        dv[p] = abs(pos[b, 2] - pos[a, 2])


@nb.njit(cache=True)
def gather_tracks(t, rows, other, pos, vel, t_obs, source, coop, prio, intent, conflict, t_in,
                  t_cpa, d_cpa_h):  # fmt: skip
    """The tracks of fleet rows ``rows`` as flat arrays, in batch-row then slot order.

    Returns ``(ptr, owner, eid, pos, vel, age, source, coop, prio, intent, conflict, t_in,
    t_cpa, d_cpa_h)``: ``ptr`` (m + 1,) the CSR offsets over the batch rows, ``owner`` the batch
    row of each track, ``pos`` the observed position dead-reckoned to ``t`` (``pos + vel *
    age``, ``age = t - t_obs``), the others the slots' columns as they are.
    """
    m, k_max = rows.shape[0], other.shape[1]
    ptr = np.zeros(m + 1, np.int64)
    for q in range(m):
        c = 0
        for s in range(k_max):
            if other[rows[q], s] >= 0:
                c += 1
        ptr[q + 1] = ptr[q] + c
    n = ptr[m]
    o_owner, o_eid = np.empty(n, np.int64), np.empty(n, np.int64)
    o_pos, o_vel, o_age = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)
    o_src, o_coop = np.empty(n, source.dtype), np.empty(n, np.bool_)
    o_prio, o_intent = np.empty(n, prio.dtype), np.empty(n, intent.dtype)
    o_conf, o_tin = np.empty(n, np.bool_), np.empty(n)
    o_tcpa, o_dcpa = np.empty(n), np.empty(n)
    j = 0
    for q in range(m):
        r = rows[q]
        for s in range(k_max):
            if other[r, s] < 0:
                continue
            age = t - t_obs[r, s]
            o_owner[j], o_eid[j], o_age[j] = q, other[r, s], age
            for x in range(3):
                v = vel[r, s, x]
                o_vel[j, x] = v
                o_pos[j, x] = pos[r, s, x] + v * age
            o_src[j], o_coop[j] = source[r, s], coop[r, s]
            o_prio[j], o_intent[j] = prio[r, s], intent[r, s]
            o_conf[j], o_tin[j] = conflict[r, s], t_in[r, s]
            o_tcpa[j], o_dcpa[j] = t_cpa[r, s], d_cpa_h[r, s]
            j += 1
    return (ptr, o_owner, o_eid, o_pos, o_vel, o_age, o_src, o_coop, o_prio, o_intent, o_conf,
            o_tin, o_tcpa, o_dcpa)
