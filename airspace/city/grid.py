"""A 2.5-D rooftop height grid: conservative rasterisation and corridor maxima (numba kernels).

Cell ``(j, i)`` holds the highest z of every triangle whose ground projection touches the closed
cell (exact 2-D separating-axis test), so the grid never under-estimates a rooftop. A query
visits exactly the cells within ``radius`` of the segment (row by row: the capsule meets each
row's strip in one x-interval, found in closed form), so
``max_along`` is an upper bound of the exact corridor maximum that exceeds it only by buildings
within ``radius + cell * sqrt(2)`` of the segment.
Kernels are pure: arrays in, preallocated arrays out, no exceptions on data.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numba as nb
import numpy as np
from numpy.typing import NDArray

import airspace.kernels  # noqa: F401  (the numba cache locator, before the kernels below)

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


@nb.njit(cache=True)
def _max_along(grid, x0, y0, cell, a, b, radius, floor_z, out):  # pragma: no cover - compiled
    """Highest cell of ``grid`` touched by the capsule of radius ``radius`` around each segment
    ``a[k]``-``b[k]``, cell by cell (the reference of :func:`_max_along_blocks`)."""
    ny, nx = grid.shape
    r = radius
    tol = 1e-9 * cell
    lo = np.empty(ny + 1, np.int64)
    hi = np.empty(ny + 1, np.int64)
    for k in range(a.shape[0]):
        ax, ay = a[k, 0], a[k, 1]
        dx = b[k, 0] - ax
        dy = b[k, 1] - ay
        length = np.sqrt(dx * dx + dy * dy)
        # Where the capsule's edge is steepest in x: |y offset| = r |dx| / length.
        u_star = r * abs(dx) / length if length > 0.0 else 0.0
        best = floor_z
        j0 = max(int(np.floor((min(ay, ay + dy) - r - tol - y0) / cell)), 0)
        j1 = min(int(np.floor((max(ay, ay + dy) + r + tol - y0) / cell)), ny - 1)
        if j1 >= j0:
            _row_spans(ay, dx, dy, ax, r, tol, y0, x0, cell, nx, ny, j0, j1, u_star, lo, hi)
        for j in range(j0, j1 + 1):
            for i in range(lo[j - j0], hi[j - j0] + 1):
                if grid[j, i] > best:
                    best = grid[j, i]
        out[k] = best


#: Side [cells] of the blocks of the block-maximum grid that long corridor queries read.
BLOCK = 8


@nb.njit(cache=True)
def _block_max(grid, b, out):  # pragma: no cover - compiled
    """``out[J, I]`` = max of ``grid`` over the ``b x b`` block of cells at block ``(J, I)``."""
    ny, nx = grid.shape
    for j in range(ny):
        bj = j // b
        for i in range(nx):
            v = grid[j, i]
            if v > out[bj, i // b]:
                out[bj, i // b] = v


@nb.njit(cache=True)
def _row_spans(ay, dx, dy, ax, r, tol, y0, x0, cell, nx, ny, j0, j1, u_star, lo, hi):
    """Column span ``[lo[j - j0], hi[j - j0]]`` of the capsule in each row (``lo > hi``: none)."""
    ys = np.empty(6)
    for j in range(j0, j1 + 1):
        sy0 = y0 + j * cell
        sy1 = sy0 + cell
        # x-range of (capsule of radius r around the segment) within this row's strip:
        # min / max over t of x(t) -+ sqrt(r^2 - dist_y(t)^2), convex / concave in t, so
        # attained at a region boundary (segment ends, y = sy0, sy1, sy0 - r, sy1 + r) or
        # at the stationary points y = sy1 + u*, sy0 - u*.
        ys[0] = sy0
        ys[1] = sy1
        ys[2] = sy0 - r
        ys[3] = sy1 + r
        ys[4] = sy1 + u_star
        ys[5] = sy0 - u_star
        xl = np.inf
        xr = -np.inf
        for c in range(8):
            if c == 6:
                t = 0.0
            elif c == 7:
                t = 1.0
            elif dy != 0.0:
                t = min(max((ys[c] - ay) / dy, 0.0), 1.0)
            else:
                continue
            px = ax + t * dx
            py = ay + t * dy
            dist = max(sy0 - py, 0.0, py - sy1)
            if dist > r + tol:
                continue
            w = np.sqrt(max(r * r - dist * dist, 0.0))
            xl = min(xl, px - w)
            xr = max(xr, px + w)
        if xl > xr:
            lo[j - j0], hi[j - j0] = 1, 0
            continue
        lo[j - j0] = max(int(np.floor((xl - tol - x0) / cell)), 0)
        hi[j - j0] = min(int(np.floor((xr + tol - x0) / cell)), nx - 1)


@nb.njit(cache=True)
def _max_along_blocks(grid, bmax, b, x0, y0, cell, a, bb, radius, floor_z, out):  # pragma: no cover
    """:func:`_max_along` on the same cells, reading whole ``b x b`` blocks from ``bmax``.

    Per block row, the block columns covered in every one of its ``b`` rows are read as block
    maxima; the rest of each row's span cell by cell. The cells visited are exactly those of
    the row spans, so the result is bit for bit that of the cell-by-cell scan (a maximum does
    not depend on the order it is taken in).
    """
    ny, nx = grid.shape
    r = radius
    tol = 1e-9 * cell
    cap = ny + 1
    lo = np.empty(cap, np.int64)
    hi = np.empty(cap, np.int64)
    for k in range(a.shape[0]):
        ax, ay = a[k, 0], a[k, 1]
        dx = bb[k, 0] - ax
        dy = bb[k, 1] - ay
        length = np.sqrt(dx * dx + dy * dy)
        u_star = r * abs(dx) / length if length > 0.0 else 0.0
        best = floor_z
        j0 = max(int(np.floor((min(ay, ay + dy) - r - tol - y0) / cell)), 0)
        j1 = min(int(np.floor((max(ay, ay + dy) + r + tol - y0) / cell)), ny - 1)
        if j1 < j0:
            out[k] = best
            continue
        _row_spans(ay, dx, dy, ax, r, tol, y0, x0, cell, nx, ny, j0, j1, u_star, lo, hi)
        jb = j0
        while jb <= j1:
            je = min((jb // b + 1) * b - 1, j1)  # last row of this block row within j0..j1
            bl, br = 1, 0  # full block columns covered by every row of a complete block row
            if jb % b == 0 and je - jb == b - 1:
                left, right = 0, nx - 1
                for j in range(jb, je + 1):
                    left = max(left, lo[j - j0])
                    right = min(right, hi[j - j0])
                bl = (left + b - 1) // b
                br = (right + 1) // b - 1
                if bl <= br:
                    bj = jb // b
                    for ib in range(bl, br + 1):
                        if bmax[bj, ib] > best:
                            best = bmax[bj, ib]
            for j in range(jb, je + 1):
                i0, i1 = lo[j - j0], hi[j - j0]
                if bl <= br:
                    for i in range(i0, bl * b):
                        if grid[j, i] > best:
                            best = grid[j, i]
                    for i in range((br + 1) * b, i1 + 1):
                        if grid[j, i] > best:
                            best = grid[j, i]
                else:
                    for i in range(i0, i1 + 1):
                        if grid[j, i] > best:
                            best = grid[j, i]
            jb = je + 1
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
        _max_along_blocks(self.heights, self.block_max, BLOCK, self.x0, self.y0, self.cell_m, a, b,
                          float(radius_m), self.floor_z, out)  # fmt: skip
        return out

    @cached_property
    def block_max(self) -> F64:
        """Maximum of each ``BLOCK x BLOCK`` block of cells (the corridor queries' shortcut)."""
        ny, nx = self.heights.shape
        out = np.full((-(-ny // BLOCK), -(-nx // BLOCK)), -np.inf)
        _block_max(self.heights, BLOCK, out)
        return out

    def at(self, xy: F64) -> F64:
        """Highest roof touching the cell of each point (k, 2) [m]: an upper bound at the point."""
        q = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ny, nx = self.heights.shape
        i = np.floor((q[:, 0] - self.x0) / self.cell_m).astype(np.int64)
        j = np.floor((q[:, 1] - self.y0) / self.cell_m).astype(np.int64)
        ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        out = np.full(len(q), self.floor_z)
        out[ok] = self.heights[j[ok], i[ok]]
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
