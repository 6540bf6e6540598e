"""Cell-list neighbour search: all pairs of points closer than a range, without N x N arrays.

Used for sensor ranges (which agents can see which), where the pair count is large (millions at
n = 10,000 and a 10 km range) and must come out sorted and deterministic. The swept-box broad
phase of conflict detection is fused with its narrow phase in :mod:`airspace.kernels.cpa`.

Pure numba on float64 arrays, serial (the output is written at a running offset, which threads
could not share deterministically). Imports nothing from World, config or plugins.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def cell_pairs(pos, r, horizontal, m, cell, out_i, out_j, dz_max=math.inf):
    """Write all pairs ``i < j`` closer than ``r`` to the outputs; return their count.

    Parameters
    ----------
    pos : (n, 3) float64
        Positions [m].
    r : float
        Range [m]; pairs with distance strictly below it are kept.
    horizontal : bool
        Horizontal (x, y) distance if true, else 3D distance.
    m : int
        Stencil half-width in cells; requires ``m * cell >= r`` (with margin for rounding).
    cell : float
        Cell edge [m] of the horizontal grid.
    out_i, out_j : (cap,) int64
        Output rows, sorted by ``(i, j)`` on return. When there are more than ``cap`` pairs,
        the outputs hold garbage and the return value is the exact count, so the caller can
        regrow once to the right size.
    dz_max : float
        Keep only pairs whose vertical distance is also strictly below this [m] (a cylinder
        when ``horizontal``); ``inf`` keeps all.

    """
    n = pos.shape[0]
    x0, y0 = math.inf, math.inf
    for a in range(n):
        x0 = min(x0, pos[a, 0])
        y0 = min(y0, pos[a, 1])
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    for a in range(n):
        cx[a] = np.int64(math.floor((pos[a, 0] - x0) / cell))
        cy[a] = np.int64(math.floor((pos[a, 1] - y0) / cell))
    # Key = cx * ny + cy with m cells of padding in y, so a stencil row never wraps into the
    # next column; the cells (cx + dx, cy - m .. cy + m) are then one contiguous key range.
    ny = cy.max() + 1 + 2 * m
    key = cx * ny + cy + m
    # sorted as float64, exact for these keys (far below 2**53): the same sort (and search)
    # specialisation as the band sweep's, one compile less at a cold start
    fkey = key.astype(np.float64)
    order = np.argsort(fkey, kind="mergesort")  # stable: ascending row within a cell
    skey = fkey[order]
    sx, sy, sz = pos[order, 0], pos[order, 1], pos[order, 2]
    r2 = r * r
    cap = out_i.shape[0]
    # Where the grid is not much larger than the point count, the first sorted position of
    # every key (a counting table) replaces the two binary searches per stencil row.
    ncol = cx.max() + 1
    dense = ncol * ny <= 4 * n + 65536
    kstart = np.zeros(ncol * ny + 1 if dense else 1, np.int64)
    if dense:
        for a in range(n):
            kstart[key[a] + 1] += 1
        for q in range(ncol * ny):
            kstart[q + 1] += kstart[q]
    # Pass 1 takes j in ascending order and writes its partners i < j into out_i, in any order,
    # counting pairs per i. Pass 2 is a stable counting sort by i: within each i the j then
    # arrive in ascending order, so the (i, j) order costs no comparisons at all.
    start = np.zeros(n + 1, np.int64)  # start[i + 1] = pairs of i, later the offsets by i
    j_end = np.empty(n, np.int64)  # out_i[j_end[j - 1]:j_end[j]] are the partners of j
    c = 0
    for j in range(n):
        xj, yj, zj = pos[j, 0], pos[j, 1], pos[j, 2]
        for dx in range(-m, m + 1):
            k0 = (cx[j] + dx) * ny + cy[j]
            if dense:  # the keys k0 .. k0 + 2m: sorted positions kstart[k0] .. kstart[k0+2m+1]
                if cx[j] + dx < 0 or cx[j] + dx >= ncol:
                    continue
                lo, hi = kstart[k0], kstart[k0 + 2 * m + 1]
            else:
                lo = np.searchsorted(skey, np.float64(k0), side="left")
                hi = np.searchsorted(skey, np.float64(k0 + 2 * m), side="right")
            for s in range(lo, hi):
                i = order[s]
                if i >= j:
                    continue
                ex, ey = sx[s] - xj, sy[s] - yj
                d2 = ex * ex + ey * ey
                if not horizontal:
                    ez = sz[s] - zj
                    d2 += ez * ez
                if d2 < r2 and abs(sz[s] - zj) < dz_max:
                    if c < cap:
                        out_i[c] = i
                    start[i + 1] += 1
                    c += 1
        j_end[j] = c
    if c > cap:
        return c
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:n].copy()
    q = 0
    for j in range(n):
        while q < j_end[j]:
            i = out_i[q]
            out_j[fill[i]] = j
            fill[i] += 1
            q += 1
    for i in range(n):
        out_i[start[i] : start[i + 1]] = i
    return c


@nb.njit(cache=True)
def roof_within_cells(heights, bmax, b, x0, y0, cell, reach, floor_z, pos, out):
    """Highest cell of ``heights`` within ``reach`` cells (in x and in y) of each point's cell.

    ``heights`` (ny, nx), cell ``(j, i)`` spanning ``x0 + i * cell``, ``y0 + j * cell``; a point
    outside the grid reads the cells of the grid within ``reach`` of its (virtual) cell, and
    ``floor_z`` when there are none; a point with a non-finite coordinate gets NaN. With
    ``reach = ceil(r / cell) + 1`` this bounds from above every cell within ``r`` of the point.

    ``bmax`` holds the maximum of every ``b x b`` block of cells. The blocks that cover a
    point's square of cells are read first: where the point's altitude ``pos[k, 2]`` is above
    their maximum (which is no less than the cells'), that maximum is the result (an upper bound
    the point is above either way), and the cells are not read.
    """
    ny, nx = heights.shape
    for k in range(pos.shape[0]):
        fx = math.floor((pos[k, 0] - x0) / cell)
        fy = math.floor((pos[k, 1] - y0) / cell)
        if not (math.isfinite(fx) and math.isfinite(fy)):
            out[k] = math.nan
            continue
        if fx < -reach or fx > nx - 1 + reach or fy < -reach or fy > ny - 1 + reach:
            out[k] = floor_z
            continue
        i, j = int(fx), int(fy)
        j0, j1 = max(j - reach, 0), min(j + reach, ny - 1)
        i0, i1 = max(i - reach, 0), min(i + reach, nx - 1)
        coarse = floor_z
        for bj in range(j0 // b, j1 // b + 1):
            for bi in range(i0 // b, i1 // b + 1):
                if bmax[bj, bi] > coarse:
                    coarse = bmax[bj, bi]
        if pos[k, 2] > coarse:
            out[k] = coarse
            continue
        best = floor_z
        for jj in range(j0, j1 + 1):
            for ii in range(i0, i1 + 1):
                if heights[jj, ii] > best:
                    best = heights[jj, ii]
        out[k] = best
