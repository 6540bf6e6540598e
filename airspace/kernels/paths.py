"""Shortest-path read-back on predecessor rows and street waypoint lists (numba).

Kernels are pure: arrays in, arrays out, no World or config.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def walk_back(pred, row, start, dest):
    """Node paths ``start -> dest[i]`` read back from predecessor rows ``pred[row[i]]``.

    The walk goes from ``dest[i]`` to each node's predecessor until it reaches ``start[i]`` or
    a negative predecessor (no path; the nodes walked so far are kept). Returns ``(paths,
    count)``: (n, L) int64 node ids in flight order, padded with -1 (``L`` the longest path,
    at least 1), and the nodes on each path.
    """
    n = dest.size
    count = np.zeros(n, np.int64)
    for i in range(n):  # a numba kernel over flights
        cur = dest[i]
        c = 1
        while cur != start[i]:
            cur = pred[row[i], cur]
            if cur < 0:
                break
            c += 1
        count[i] = c
    width = 1
    for i in range(n):
        width = max(width, count[i])
    paths = np.full((n, width), -1, np.int64)
    for i in range(n):
        cur = dest[i]
        k = count[i] - 1
        paths[i, k] = cur
        while k > 0:
            cur = pred[row[i], cur]
            k -= 1
            paths[i, k] = cur
    return paths, count


@nb.njit(cache=True)
def street_waypoints(paths, count, nodes, z_arc, sharp, z_none, ground, turn_exit, layer_change,
                     v_cruise, v_turn, min_leg):  # fmt: skip
    """The waypoint lists of street flights (``airspace.systems.streets.waypoints``) before
    the speed limits ahead: ``(wp, cnt)``, all flights back to back.

    Per flight ``f`` its ``count[f] - 1`` street segments (``paths[f, j] -> paths[f, j + 1]``)
    are the segments ``s`` of ``z_arc`` (their layer altitude) and ``sharp`` (a sharp turn
    into them) in flight order. ``z_none``: the climb altitude of a flight without segments.
    """
    n = count.size
    nseg = z_arc.size
    cap = 2 * n + 3 * nseg
    w = np.empty((cap, 4))
    f_s = np.empty(cap, np.int64)
    node = np.zeros(cap, np.bool_)
    turn = np.zeros(cap, np.bool_)
    last_node = np.zeros(cap, np.bool_)
    r = 0
    s = 0
    for f in range(n):  # a numba kernel over flights and their segments
        m = max(count[f] - 1, 0)
        org = paths[f, 0]
        dst = paths[f, max(count[f] - 1, 0)]
        w[r, 0], w[r, 1] = nodes[org, 0], nodes[org, 1]
        w[r, 2] = z_arc[s] if m > 0 else z_none  # the first segment's layer
        w[r, 3] = 0.0
        f_s[r] = f
        r += 1
        for j in range(m):
            first, last = j == 0, j == m - 1
            za = z_arc[s]
            z_start = min(za if first else z_arc[s - 1], za)
            z_end = min(za, za if last else z_arc[s + 1])
            a, b = paths[f, j], paths[f, j + 1]
            dx, dy = nodes[b, 0] - nodes[a, 0], nodes[b, 1] - nodes[a, 1]
            seg = math.hypot(dx, dy)
            ux, uy = dx / max(seg, 1e-9), dy / max(seg, 1e-9)
            climb = z_start < za - 1e-9
            descend = z_end < za - 1e-9
            e_in = min(max(turn_exit if sharp[s] else 0.0, layer_change if climb else 0.0),
                       0.5 * seg)  # fmt: skip
            e_out = min(layer_change if descend else 0.0, seg - e_in)
            if (sharp[s] or climb) and e_in >= min_leg:  # entry point
                w[r, 0], w[r, 1] = nodes[a, 0] + e_in * ux, nodes[a, 1] + e_in * uy
                w[r, 2], w[r, 3] = za, v_turn if sharp[s] else v_cruise
                f_s[r] = f
                r += 1
            if descend and e_out >= min_leg and seg - e_out - e_in >= min_leg:  # leave point
                w[r, 0], w[r, 1] = nodes[b, 0] - e_out * ux, nodes[b, 1] - e_out * uy
                w[r, 2], w[r, 3] = za, v_cruise
                f_s[r] = f
                r += 1
            w[r, 0], w[r, 1], w[r, 2], w[r, 3] = nodes[b, 0], nodes[b, 1], z_end, v_cruise
            f_s[r] = f
            node[r] = True
            turn[r] = (not last) and sharp[s + 1]  # the next segment turns sharply
            last_node[r] = last
            r += 1
            s += 1
        w[r, 0], w[r, 1], w[r, 2], w[r, 3] = nodes[dst, 0], nodes[dst, 1], ground, 0.0
        f_s[r] = f
        r += 1
    # node waypoints too close after the previous waypoint are left out (not the last node
    # before the landing); a left-out turn node hands its turn to the waypoint before it
    keep = np.ones(r, np.bool_)
    turn_k = np.zeros(r, np.bool_)
    for i in range(r):
        turn_k[i] = turn[i]
    for i in range(1, r):
        if node[i] and f_s[i] == f_s[i - 1] and not last_node[i]:
            gap = math.hypot(w[i, 0] - w[i - 1, 0], w[i, 1] - w[i - 1, 1])
            if gap < min_leg:
                keep[i] = False
                if turn[i]:
                    turn_k[i - 1] = True
    k = 0
    cnt = np.zeros(n, np.int64)
    out = np.empty((r, 4))
    t_out = np.empty(r, np.bool_)
    f_out = np.empty(r, np.int64)
    for i in range(r):
        if keep[i]:
            for c in range(4):
                out[k, c] = w[i, c]
            t_out[k] = turn_k[i]
            f_out[k] = f_s[i]
            cnt[f_s[i]] += 1
            k += 1
    out = out[:k]
    # every waypoint within turn_exit (along the route) after a sharp turn is flown at the
    # turn speed: the distance along the whole batch (1e7 between flights) since the last turn
    # waypoint, summed in order as numpy's cumsum and maximum.accumulate do
    along = 0.0
    last_turn = -math.inf
    for i in range(k):
        if i == 0 or f_out[i] != f_out[i - 1]:
            step = 1e7  # flights apart
        else:
            step = math.hypot(out[i, 0] - out[i - 1, 0], out[i, 1] - out[i - 1, 1])
        along = step if i == 0 else along + step
        if t_out[i]:
            last_turn = max(last_turn, along)
        if along - last_turn <= turn_exit and out[i, 3] > 0:
            out[i, 3] = min(out[i, 3], v_turn)
    return out, cnt
