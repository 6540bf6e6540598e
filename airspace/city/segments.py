"""Line-of-sight segments between rows of a position table, prepared for the ray backends.

:func:`pair_rays` turns the pairs ``(pos[i[p]], pos[j[p]])`` that a caller asks about into the
rays ``City.occluded`` would cast for them (the same float64 arithmetic, element by element:
direction ``(b - a) / |b - a|``, origin ``a + END_TOL_M * d``, length ``|b - a| - 2 END_TOL_M``),
without gathering the end points into (k, 3) arrays first, and leaves out the segments that
cannot touch a building: 2 * END_TOL_M or shorter (never occluded), or lying wholly above the
highest vertex of the city by more than ``margin`` (no triangle reaches them).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def pair_rays(pos, i, j, want, end_tol, top_z, origins, dirs, tmax, ray_pair):
    """Rays of the pairs ``p`` with ``want[p]`` whose segment may touch a building.

    ``top_z``: no building reaches above it [m] (``inf``: test every segment). Writes the
    ``c`` rays into ``origins[:c]``, ``dirs[:c]``, ``tmax[:c]`` and their pair into
    ``ray_pair[:c]`` (ascending); returns ``c``.
    """
    c = 0
    for p in range(i.shape[0]):
        if not want[p]:
            continue
        a, b = i[p], j[p]
        if min(pos[a, 2], pos[b, 2]) > top_z:
            continue
        dx = pos[b, 0] - pos[a, 0]
        dy = pos[b, 1] - pos[a, 1]
        dz = pos[b, 2] - pos[a, 2]
        # summed in the order numpy's einsum("ij,ij->i") sums three columns (x, z, then y),
        # so the length is the one City.occluded computes, to the last bit
        length = math.sqrt((dx * dx + dz * dz) + dy * dy)
        if not length > 2.0 * end_tol:
            continue
        dx, dy, dz = dx / length, dy / length, dz / length
        origins[c, 0] = pos[a, 0] + end_tol * dx
        origins[c, 1] = pos[a, 1] + end_tol * dy
        origins[c, 2] = pos[a, 2] + end_tol * dz
        dirs[c, 0], dirs[c, 1], dirs[c, 2] = dx, dy, dz
        tmax[c] = length - 2.0 * end_tol
        ray_pair[c] = p
        c += 1
    return c


def top_z(vertices: np.ndarray, margin: float = 1.0) -> float:
    """A height no building reaches [m]: the highest vertex plus ``margin`` (-inf: none)."""
    return float(np.max(vertices[:, 2])) + margin if len(vertices) else -math.inf
