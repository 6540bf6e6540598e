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


@nb.njit(cache=True)
def observe_pairs(
    pos,
    cos_h,
    sin_h,
    i,
    j,
    r_vis,
    cos_fov,
    r_coop,
    tx,
    u,
    drop_p,
    vis_ij,
    vis_ji,
    coop_ij,
    coop_ji,
    dist,
):
    """Per unordered pair ``(i[p], j[p])``: can ``i`` see ``j`` (and ``j`` see ``i``)?

    Visual: within the observer's range ``r_vis`` and field of view (``cos_fov`` = cosine of the
    half angle about the heading, given as its cosine and sine; line of sight is tested
    afterwards). Cooperative: within the
    observer's receiver range ``r_coop`` (0: no receiver), the observed aircraft transmits
    (``tx``), and the uniform ``u[2p]`` / ``u[2p + 1]`` exceeds the observer's dropout
    probability. ``dist`` gets the 3-D distance.
    """
    for p in range(i.shape[0]):
        a = i[p]
        b = j[p]
        dx = pos[b, 0] - pos[a, 0]
        dy = pos[b, 1] - pos[a, 1]
        dz = pos[b, 2] - pos[a, 2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        dh = max(math.hypot(dx, dy), 1e-9)
        dist[p] = d
        ca = (dx * cos_h[a] + dy * sin_h[a]) / dh
        cb = -(dx * cos_h[b] + dy * sin_h[b]) / dh
        vis_ij[p] = d < r_vis[a] and ca >= cos_fov[a]
        vis_ji[p] = d < r_vis[b] and cb >= cos_fov[b]
        coop_ij[p] = d < r_coop[a] and tx[b] and u[2 * p] >= drop_p[a]
        coop_ji[p] = d < r_coop[b] and tx[a] and u[2 * p + 1] >= drop_p[b]


@nb.njit(cache=True)
def directed_observations(n, i, j, dist, src_ij, src_ji, k_max):
    """CSR by observer row of what each agent observed, the ``k_max`` nearest per observer.

    Returns ``(ptr (n + 1,), other (c,), source (c,))``; an observer with more than ``k_max``
    observations keeps those nearer than its ``k_max``-th nearest, then ties in row order.
    """
    counts = np.zeros(n, np.int64)
    for p in range(i.shape[0]):
        if src_ij[p]:
            counts[i[p]] += 1
        if src_ji[p]:
            counts[j[p]] += 1
    ptr = np.zeros(n + 1, np.int64)
    for r in range(n):
        ptr[r + 1] = ptr[r] + counts[r]
    fill = ptr[:-1].copy()
    other = np.empty(ptr[n], np.int64)
    source = np.empty(ptr[n], np.int8)
    dd = np.empty(ptr[n], np.float64)
    for p in range(i.shape[0]):
        if src_ij[p]:
            q = fill[i[p]]
            other[q], source[q], dd[q] = j[p], src_ij[p], dist[p]
            fill[i[p]] += 1
        if src_ji[p]:
            q = fill[j[p]]
            other[q], source[q], dd[q] = i[p], src_ji[p], dist[p]
            fill[j[p]] += 1
    optr = np.zeros(n + 1, np.int64)
    for r in range(n):
        optr[r + 1] = optr[r] + min(counts[r], k_max)
    oo = np.empty(optr[n], np.int64)
    os_ = np.empty(optr[n], np.int8)
    for r in range(n):
        lo, hi = ptr[r], ptr[r + 1]
        q = optr[r]
        if hi - lo <= k_max:
            for e in range(lo, hi):
                oo[q], os_[q] = other[e], source[e]
                q += 1
            continue
        thr = np.partition(dd[lo:hi].copy(), k_max - 1)[k_max - 1]  # the k-th smallest distance
        for e in range(lo, hi):
            if dd[e] < thr:
                oo[q], os_[q] = other[e], source[e]
                q += 1
        for e in range(lo, hi):  # ties at the threshold, in row order, until k_max are taken
            if dd[e] == thr and q < optr[r + 1]:
                oo[q], os_[q] = other[e], source[e]
                q += 1
    return optr, oo, os_


#: Sources of a track, in the order of the per-source columns: bit ``1 << b`` of the source flags.
N_SOURCES = 2


@nb.njit(cache=True)
def merge_tracks(
    t,
    ptr,
    obs_eid,
    obs_pos,
    obs_vel,
    obs_src,
    obs_coop,
    obs_prio,
    obs_intent,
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
):
    """Merge each row's new observations into its K track slots, in place.

    A track keeps, per source ``b`` (bit ``1 << b`` of the source flags: 0 visual,
    1 cooperative), when that source last observed the aircraft (``tk_t_src``, -inf: not
    alive) and what it said (``tk_pos_src``, ``tk_vel_src``, ``tk_prio_src``,
    ``tk_intent_src``). A source is lost once it has not observed the aircraft for the row's
    ``timeout[r, b]``; a track survives while its aircraft is ``alive`` and one source is left.
    An observation refreshes the sources it carries (``obs_src`` bits) on the track of the same
    aircraft, or opens a new track (``fresh[o] = True``).

    The fused columns describe the sources still alive: ``tk_src`` their bits; ``tk_pos``,
    ``tk_vel``, ``tk_t``, ``tk_prio`` those of the freshest (the cooperative one on a tie);
    ``tk_intent`` the cooperative source's intent while it is alive, else 0; ``tk_coop`` the
    latest observation's. When more than K tracks remain, the K nearest (dead-reckoned) are
    kept. Slots end up ordered by the tracked aircraft's entity index; empty slots have
    ``other = -1``.
    """
    n, k_max = tk_other.shape
    ns = N_SOURCES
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
        n_old = m
        for o in range(ptr[r], ptr[r + 1]):
            q = -1
            for c in range(n_old):
                if c_eid[c] == obs_eid[o]:
                    q = c
                    break
            fresh[o] = q < 0
            if q < 0:
                q = m
                m += 1
                for b in range(ns):
                    c_ts[q, b] = -np.inf
                    for x in range(3):
                        c_ps[q, b, x] = 0.0
                        c_vs[q, b, x] = 0.0
                    c_prs[q, b], c_is[q, b] = 0, 0
            c_eid[q], c_coop[q] = obs_eid[o], obs_coop[o]
            for b in range(ns):
                if obs_src[o] & (1 << b):
                    c_ts[q, b] = t
                    for x in range(3):
                        c_ps[q, b, x] = obs_pos[o, x]
                        c_vs[q, b, x] = obs_vel[o, x]
                    c_prs[q, b] = obs_prio[o]
                    c_is[q, b] = obs_intent[o] if b == 1 else 0  # only the link carries intent
        for c in range(m):  # the freshest source alive; the later index (cooperative) on a tie
            best = 0
            for b in range(1, ns):
                if c_ts[c, b] >= c_ts[c, best]:
                    best = b
            c_best[c] = best
        if m > k_max:  # keep the nearest, dead-reckoned to now
            for c in range(m):
                bb = c_best[c]
                age = t - c_ts[c, bb]
                s2 = 0.0
                for x in range(3):
                    e = c_ps[c, bb, x] + c_vs[c, bb, x] * age - own_pos[r, x]
                    s2 += e * e
                c_d[c] = s2
            keep = np.argsort(c_d[:m], kind="mergesort")[:k_max]
        else:
            keep = np.arange(m)
        idx = np.empty(keep.size, np.int64)
        for c in range(keep.size):
            idx[c] = c_eid[keep[c]] & INDEX
        order = keep[np.argsort(idx, kind="mergesort")]
        for s in range(k_max):
            if s < order.size:
                c = order[s]
                bb = c_best[c]
                tk_other[r, s] = c_eid[c]
                src = 0
                for b in range(ns):
                    tk_t_src[r, s, b] = c_ts[c, b]
                    for x in range(3):
                        tk_pos_src[r, s, b, x] = c_ps[c, b, x]
                        tk_vel_src[r, s, b, x] = c_vs[c, b, x]
                    tk_prio_src[r, s, b], tk_intent_src[r, s, b] = c_prs[c, b], c_is[c, b]
                    if c_ts[c, b] > -np.inf:
                        src |= 1 << b
                for x in range(3):
                    tk_pos[r, s, x] = c_ps[c, bb, x]
                    tk_vel[r, s, x] = c_vs[c, bb, x]
                tk_t[r, s], tk_src[r, s], tk_coop[r, s] = c_ts[c, bb], src, c_coop[c]
                tk_prio[r, s] = c_prs[c, bb]
                tk_intent[r, s] = c_is[c, 1] if src & 2 else 0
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
    bd = np.empty(k)
    bi = np.empty(k, np.int64)
    rings = max(nx, ny)
    for a in range(n):
        m = 0
        ring = 0
        while ring <= rings:
            lb = max(ring - 1, 0) * cell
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
                        dx = pos[b, 0] - pos[a, 0]
                        dy = pos[b, 1] - pos[a, 1]
                        dz = pos[b, 2] - pos[a, 2]
                        d = math.sqrt(dx * dx + dy * dy + dz * dz)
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
            ring += 1
        for q in range(m):
            out_idx[a, q] = bi[q]
            out_d[a, q] = bd[q]


@nb.njit(cache=True)
def observe_directed(
    pos, cos_h, sin_h, owner, other, r_vis, cos_fov, r_coop, tx, u, drop_p, dist, vis, coop
):
    """Per directed pair: can ``owner`` see ``other`` (visual, before line of sight) or hear it?

    The same tests as :func:`observe_pairs`, for one direction; ``u`` holds one uniform per
    pair for the cooperative dropout.
    """
    for p in range(owner.shape[0]):
        a = owner[p]
        b = other[p]
        dx = pos[b, 0] - pos[a, 0]
        dy = pos[b, 1] - pos[a, 1]
        dh = max(math.hypot(dx, dy), 1e-9)
        ca = (dx * cos_h[a] + dy * sin_h[a]) / dh
        vis[p] = dist[p] < r_vis[a] and ca >= cos_fov[a]
        coop[p] = dist[p] < r_coop[a] and tx[b] and u[p] >= drop_p[a]


@nb.njit(cache=True)
def pair_separation(pos, i, j, dh, dv):
    """Horizontal and vertical distance of each pair ``(i[p], j[p])`` into ``dh``, ``dv``."""
    for p in range(i.shape[0]):
        a = i[p]
        b = j[p]
        dh[p] = math.hypot(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1])
        dv[p] = abs(pos[b, 2] - pos[a, 2])


def warm_up() -> None:
    """Compile (or load from cache) the kernels of this module on tiny inputs."""
    pos = np.zeros((2, 3))
    pos[1, 0] = 10.0
    z2, one2 = np.zeros(2), np.ones(2)
    i, j = np.array([0], np.int64), np.array([1], np.int64)
    b = np.zeros(1, np.bool_)
    observe_pairs(
        pos,
        one2,
        z2,
        i,
        j,
        one2 * 100,
        -one2,
        one2 * 100,
        np.ones(2, np.bool_),
        np.ones(2),
        z2,
        b,
        b.copy(),
        b.copy(),
        b.copy(),
        np.zeros(1),
    )
    s = np.ones(1, np.int8)
    ptr, oth, src = directed_observations(2, i, j, np.ones(1), s, s, 4)
    k = 4
    idx, dd = np.empty((2, 4), np.int64), np.empty((2, 4))
    knn_within(pos, 100.0, 4, 50.0, idx, dd)
    pair_separation(pos, i, j, np.zeros(1), np.zeros(1))
    vb, cb = np.zeros(2, np.bool_), np.zeros(2, np.bool_)
    observe_directed(
        pos,
        one2,
        z2,
        np.array([0, 1]),
        np.array([1, 0]),
        one2 * 100,
        -one2,
        one2 * 100,
        np.ones(2, np.bool_),
        np.ones(2),
        z2,
        one2 * 10,
        vb,
        cb,
    )
    merge_tracks(
        0.0,
        ptr,
        oth,
        np.zeros((oth.size, 3)),
        np.zeros((oth.size, 3)),
        src,
        np.ones(oth.size, np.bool_),
        np.zeros(oth.size, np.int8),
        np.zeros(oth.size, np.int16),
        pos,
        np.ones((2, N_SOURCES)),
        np.ones((2, k), np.bool_),
        np.full((2, k), -1, np.int64),
        np.zeros((2, k, 3)),
        np.zeros((2, k, 3)),
        np.zeros((2, k)),
        np.zeros((2, k), np.int8),
        np.zeros((2, k), np.bool_),
        np.zeros((2, k), np.int8),
        np.zeros((2, k), np.int16),
        np.full((2, k, N_SOURCES), -np.inf),
        np.zeros((2, k, N_SOURCES, 3)),
        np.zeros((2, k, N_SOURCES, 3)),
        np.zeros((2, k, N_SOURCES), np.int8),
        np.zeros((2, k, N_SOURCES), np.int16),
        np.zeros(oth.size, np.bool_),
    )
