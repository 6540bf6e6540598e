"""A 2.5-D rooftop height grid: conservative rasterisation and corridor maxima (numba kernels).

Cell ``(j, i)`` holds the highest z of every triangle whose ground projection touches the closed
cell (exact 2-D separating-axis test), so the grid never under-estimates a rooftop. A query
visits exactly the cells within ``radius`` of the segment (row by row: per row those cells are
contiguous, and both ends are trimmed with an exact rectangle-segment distance), so
``max_along`` is an upper bound of the exact corridor maximum that exceeds it only by buildings
within ``radius + cell * sqrt(2)`` of the segment.
Kernels are pure: arrays in, preallocated arrays out, no exceptions on data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

__all__ = ["HeightGrid", "build_height_grid"]

F64 = NDArray[np.float64]


@nb.njit(cache=True)
def _raster_max(tri, zmax, x0, y0, cell, out):  # pragma: no cover - compiled
    ny, nx = out.shape
    tol = 1e-9 * cell
    for f in range(tri.shape[0]):
        ax, ay = tri[f, 0, 0], tri[f, 0, 1]
        bx, by = tri[f, 1, 0], tri[f, 1, 1]
        cx, cy = tri[f, 2, 0], tri[f, 2, 1]
        z = zmax[f]
        mnx, mxx = min(ax, bx, cx), max(ax, bx, cx)
        mny, mxy = min(ay, by, cy), max(ay, by, cy)
        i0 = max(int(np.floor((mnx - tol - x0) / cell)), 0)
        i1 = min(int(np.floor((mxx + tol - x0) / cell)), nx - 1)
        j0 = max(int(np.floor((mny - tol - y0) / cell)), 0)
        j1 = min(int(np.floor((mxy + tol - y0) / cell)), ny - 1)
        for j in range(j0, j1 + 1):
            ry0 = y0 + j * cell
            ry1 = ry0 + cell
            for i in range(i0, i1 + 1):
                if out[j, i] >= z:
                    continue
                rx0 = x0 + i * cell
                rx1 = rx0 + cell
                sep = False
                for e in range(3):
                    if e == 0:
                        px, py, qx, qy, ox, oy = ax, ay, bx, by, cx, cy
                    elif e == 1:
                        px, py, qx, qy, ox, oy = bx, by, cx, cy, ax, ay
                    else:
                        px, py, qx, qy, ox, oy = cx, cy, ax, ay, bx, by
                    nxv = -(qy - py)
                    nyv = qx - px
                    # Triangle projection on the edge normal: [min, max] of p (= q) and o.
                    tp = nxv * px + nyv * py
                    to = nxv * ox + nyv * oy
                    tmin, tmax = min(tp, to), max(tp, to)
                    c0 = nxv * rx0 + nyv * ry0
                    c1 = nxv * rx1 + nyv * ry0
                    c2 = nxv * rx1 + nyv * ry1
                    c3 = nxv * rx0 + nyv * ry1
                    rmin, rmax = min(c0, c1, c2, c3), max(c0, c1, c2, c3)
                    scale = abs(nxv) + abs(nyv)
                    if rmin > tmax + tol * scale or rmax < tmin - tol * scale:
                        sep = True
                        break
                if not sep:
                    out[j, i] = z


@nb.njit(cache=True, inline="always")
def _point_seg_d2(px, py, ax, ay, dx, dy, len2):  # pragma: no cover - compiled
    t = 0.0
    if len2 > 0.0:
        t = min(max(((px - ax) * dx + (py - ay) * dy) / len2, 0.0), 1.0)
    ex = ax + t * dx - px
    ey = ay + t * dy - py
    return ex * ex + ey * ey


@nb.njit(cache=True)
def _rect_seg_d2(rx0, ry0, rx1, ry1, ax, ay, dx, dy, len2):  # pragma: no cover - compiled
    """Squared distance between an axis-aligned rectangle and a segment (0 if they meet)."""
    # Liang-Barsky: does the segment enter the rectangle?
    t0, t1 = 0.0, 1.0
    inside = True
    for p, q in ((-dx, ax - rx0), (dx, rx1 - ax), (-dy, ay - ry0), (dy, ry1 - ay)):
        if p == 0.0:
            if q < 0.0:
                inside = False
                break
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                inside = False
                break
    if inside:
        return 0.0
    best = np.inf
    for cx, cy in ((rx0, ry0), (rx1, ry0), (rx1, ry1), (rx0, ry1)):
        best = min(best, _point_seg_d2(cx, cy, ax, ay, dx, dy, len2))
    for px, py in ((ax, ay), (ax + dx, ay + dy)):
        ex = max(rx0 - px, 0.0, px - rx1)
        ey = max(ry0 - py, 0.0, py - ry1)
        best = min(best, ex * ex + ey * ey)
    return best


@nb.njit(cache=True)
def _max_along(grid, x0, y0, cell, a, b, radius, floor_z, out):  # pragma: no cover - compiled
    ny, nx = grid.shape
    r = radius
    lim = (r + 1e-9 * cell) ** 2
    for k in range(a.shape[0]):
        ax, ay = a[k, 0], a[k, 1]
        dx = b[k, 0] - ax
        dy = b[k, 1] - ay
        len2 = dx * dx + dy * dy
        best = floor_z
        j0 = max(int(np.floor((min(ay, ay + dy) - r - y0) / cell)), 0)
        j1 = min(int(np.floor((max(ay, ay + dy) + r - y0) / cell)), ny - 1)
        for j in range(j0, j1 + 1):
            sy0 = y0 + j * cell
            sy1 = sy0 + cell
            # Part of the segment within r of this row of cells (in y).
            if dy == 0.0:
                if ay < sy0 - r or ay > sy1 + r:
                    continue
                t0, t1 = 0.0, 1.0
            else:
                ta = (sy0 - r - ay) / dy
                tb = (sy1 + r - ay) / dy
                t0 = max(0.0, min(ta, tb))
                t1 = min(1.0, max(ta, tb))
                if t0 > t1:
                    continue
            xa = ax + t0 * dx
            xb = ax + t1 * dx
            i0 = max(int(np.floor((min(xa, xb) - r - x0) / cell)), 0)
            i1 = min(int(np.floor((max(xa, xb) + r - x0) / cell)), nx - 1)
            # The row's cells within r of the segment are contiguous (capsule and strip are
            # convex): trim both ends with the exact test, take the interior as is.
            while i0 <= i1 and _rect_seg_d2(
                x0 + i0 * cell, sy0, x0 + (i0 + 1) * cell, sy1, ax, ay, dx, dy, len2
            ) > lim:
                i0 += 1
            while i1 >= i0 and _rect_seg_d2(
                x0 + i1 * cell, sy0, x0 + (i1 + 1) * cell, sy1, ax, ay, dx, dy, len2
            ) > lim:
                i1 -= 1
            for i in range(i0, i1 + 1):
                if grid[j, i] > best:
                    best = grid[j, i]
        out[k] = best


@dataclass(frozen=True)
class HeightGrid:
    """Rooftop heights on a regular grid; cell ``(j, i)`` spans ``x0 + i*cell``, ``y0 + j*cell``."""

    heights: F64  # (ny, nx) highest roof touching each cell [m]; floor_z where none
    x0: float  # west edge [m]
    y0: float  # south edge [m]
    cell_m: float  # cell side [m]
    floor_z: float  # value of empty cells [m]

    def max_along(self, a_xy: F64, b_xy: F64, radius_m: float) -> F64:
        """Upper bound of the highest roof within ``radius_m`` of segments.

        Parameters
        ----------
        a_xy, b_xy : (k, 2) float64
            Segment ends [m].
        radius_m : float
            Corridor half-width [m].

        Returns
        -------
        (k,) float64
            Roof z [m], ``floor_z`` where no building is near.
        """
        a = np.ascontiguousarray(a_xy, dtype=np.float64).reshape(-1, 2)
        b = np.ascontiguousarray(b_xy, dtype=np.float64).reshape(-1, 2)
        out = np.empty(len(a))
        _max_along(
            self.heights, self.x0, self.y0, self.cell_m, a, b, float(radius_m), self.floor_z, out
        )
        return out


def build_height_grid(
    triangles: F64, lo_xy: F64, hi_xy: F64, cell_m: float, floor_z: float, max_cells: int = 2**22
) -> HeightGrid:
    """Rasterise the top of every triangle into a grid covering ``lo_xy``..``hi_xy``.

    Parameters
    ----------
    triangles : (F, 3, 3) float64
        Triangle corners [m].
    lo_xy, hi_xy : (2,) float64
        Area to cover [m]; triangles outside are clipped away.
    cell_m : float
        Requested cell side [m]; enlarged if the grid would exceed ``max_cells`` cells.
    floor_z : float
        Value of cells without buildings [m].
    """
    span = np.maximum(np.asarray(hi_xy, float) - np.asarray(lo_xy, float), cell_m)
    cell = float(cell_m)
    if np.prod(np.ceil(span / cell)) > max_cells:
        cell = float(np.sqrt(np.prod(span) / max_cells)) * 1.01
    nx, ny = (int(v) + 1 for v in np.ceil(span / cell))
    heights = np.full((ny, nx), float(floor_z))
    tri = np.ascontiguousarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    if len(tri):
        _raster_max(tri, tri[:, :, 2].max(axis=1), float(lo_xy[0]), float(lo_xy[1]), cell, heights)
    return HeightGrid(heights, float(lo_xy[0]), float(lo_xy[1]), cell, float(floor_z))
