"""Shortest-path read-back on predecessor rows (numba).

Kernels are pure: arrays in, arrays out, no World or config.
"""

from __future__ import annotations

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
