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

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numba as nb
import numpy as np
from numpy.typing import NDArray

import airspace.kernels  # noqa: F401  (the numba cache locator, before the kernels below)

__all__ = ["HeightGrid", "WallDistance", "build_height_grid"]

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
    """:func:`_max_along` on the same cells, reading whole ``b x b`` blocks from ``bmax``
    (``radius`` one per segment).

    First, per complete block row, the block columns covered in every one of its ``b`` rows are
    read as block maxima. Then the other blocks the row spans touch, each only where its
    maximum is above the highest value found so far (else none of its cells can raise it):
    those are read cell by cell, over the row spans. The cells that count are exactly those of
    the row spans, so the result is bit for bit that of the cell-by-cell scan (a maximum does
    not depend on the order it is taken in).
    """
    ny, nx = grid.shape
    tol = 1e-9 * cell
    cap = ny + 1
    lo = np.empty(cap, np.int64)
    hi = np.empty(cap, np.int64)
    nbr = cap // b + 2
    full_l = np.empty(nbr, np.int64)  # per block row: the full block columns (none: l > r)
    full_r = np.empty(nbr, np.int64)
    for k in range(a.shape[0]):
        r = radius[k]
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
        bj0 = j0 // b
        for bj in range(bj0, j1 // b + 1):  # the full blocks first
            jb, je = max(bj * b, j0), min(bj * b + b - 1, j1)
            bl, br = 1, 0
            if jb == bj * b and je - jb == b - 1:
                left, right = 0, nx - 1
                for j in range(jb, je + 1):
                    left = max(left, lo[j - j0])
                    right = min(right, hi[j - j0])
                bl = (left + b - 1) // b
                br = (right + 1) // b - 1
                for ib in range(bl, br + 1):
                    if bmax[bj, ib] > best:
                        best = bmax[bj, ib]
            full_l[bj - bj0], full_r[bj - bj0] = bl, br
        for bj in range(bj0, j1 // b + 1):  # then the partial ones that could raise it
            jb, je = max(bj * b, j0), min(bj * b + b - 1, j1)
            c0, c1 = nx, -1  # the block columns the rows' spans touch
            for j in range(jb, je + 1):
                if lo[j - j0] <= hi[j - j0]:
                    c0 = min(c0, lo[j - j0] // b)
                    c1 = max(c1, hi[j - j0] // b)
            bl, br = full_l[bj - bj0], full_r[bj - bj0]
            for ib in range(c0, c1 + 1):
                if bl <= ib <= br or not bmax[bj, ib] > best:
                    continue
                for j in range(jb, je + 1):
                    for i in range(max(lo[j - j0], ib * b), min(hi[j - j0], ib * b + b - 1) + 1):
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

    def max_along(self, a_xy: F64, b_xy: F64, radius_m: float | F64) -> F64:
        """Upper bound of the highest roof within ``radius_m`` of segments.

        Parameters
        ----------
        a_xy, b_xy : (k, 2) float64
            Segment ends [m].
        radius_m : float or (k,) float64
            Corridor half-width [m], one for all or one per segment.

        Returns
        -------
        (k,) float64
            Roof z [m], ``floor_z`` where no building is near.
        """
        a = np.ascontiguousarray(a_xy, dtype=np.float64).reshape(-1, 2)
        b = np.ascontiguousarray(b_xy, dtype=np.float64).reshape(-1, 2)
        out = np.empty(len(a))
        r = np.ascontiguousarray(np.broadcast_to(np.asarray(radius_m, np.float64), (len(a),)))
        _max_along_blocks(self.heights, self.block_max, BLOCK, self.x0, self.y0, self.cell_m, a, b,
                          r, self.floor_z, out)  # fmt: skip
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


def grid_shape(lo_xy: F64, hi_xy: F64, cell_m: float, max_cells: int = 2**22) -> tuple[float, int, int]:
    """Cell side [m] and ``(nx, ny)`` of the grid :func:`build_height_grid` makes for an area."""
    span = np.maximum(np.asarray(hi_xy, float) - np.asarray(lo_xy, float), cell_m)
    cell = float(cell_m)
    if np.prod(np.ceil(span / cell)) > max_cells:
        cell = float(np.sqrt(np.prod(span) / max_cells)) * 1.01
    nx, ny = (int(v) + 1 for v in np.ceil(span / cell))
    return cell, nx, ny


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
    cell, nx, ny = grid_shape(lo_xy, hi_xy, cell_m, max_cells)
    heights = np.full((ny, nx), float(floor_z))
    tri = np.ascontiguousarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    if len(tri):
        _raster_max(tri, tri[:, :, 2].max(axis=1), float(lo_xy[0]), float(lo_xy[1]), cell, heights)
    return HeightGrid(heights, float(lo_xy[0]), float(lo_xy[1]), cell, float(floor_z))


#: Altitude levels [m above the ground] of the wall-distance slices (a slice serves every
#: altitude above it, up to one step above the last): the street level, where traffic flies
#: between walls. Higher up the bound is 0 (no shortcut): traffic there is above most roofs and
#: meets few walls. Few levels: every level and tile that traffic keeps visiting costs a
#: distance transform. The first, ``-inf``, serves altitudes at and below the ground (rays that
#: dip under it, a clearance below a low path): its obstacles are all cells any triangle
#: touches, whatever its height.
WALL_LEVELS_M = np.array([-np.inf, 0.0, 10.0, 20.0])
#: Side [cells] of a wall-distance tile, and the distance [m] up to which tiles are exact.
WALL_TILE = 128
WALL_CAP_M = 24.0
#: Queries a tile must receive before it is computed (a tile costs about as much as tracing
#: the rays of a thousand path segments; tiles few queries visit are never worth building).
WALL_TILE_AFTER = 2000


class WallDistance:
    """Lower bounds of the horizontal distance to any building part at a given altitude.

    Built on a fine conservative height grid (``grid``, see :class:`HeightGrid`; ``make_grid``
    makes it when the first tile is needed, with the geometry given here). For the
    slice ``z_s`` (one of ``WALL_LEVELS_M`` above ``floor_z``) the obstacle cells are those
    whose highest roof is above ``z_s``; the bound at a cell is the Euclidean distance between
    its centre and the centre of the nearest obstacle cell, less ``cell * sqrt(2)``, clipped to
    ``[0, WALL_CAP_M]``. A point ``p`` at altitude ``z`` is at least :meth:`lower_bound`
    ``(p, z)`` from every triangle point at altitude ``z``: such a point lies in a cell whose
    highest roof is at least ``z`` (the rasterisation never under-estimates), ``z`` is above
    the slice read (the highest level strictly below ``z``), and both points are within
    ``cell / sqrt(2)`` of their cells' centres. The fine grid holds ``-inf`` in cells no
    triangle touches, so the slice of level ``-inf`` has every touched cell as an obstacle
    and serves any altitude. Outside the grid, more than one level step above the last level
    and for NaN input the bound is 0.

    The field is computed in tiles of ``WALL_TILE`` cells (a distance transform of the tile
    and a margin of ``WALL_CAP_M``, which holds every obstacle that can lower a value below
    the cap) once a tile has received ``WALL_TILE_AFTER`` queries, and kept; until then its
    bound is 0. A run pays only for the tiles and slices its traffic keeps visiting.
    """

    def __init__(self, make_grid: Callable[[], HeightGrid], x0: float, y0: float, cell_m: float,
                 shape: tuple[int, int], floor_z: float) -> None:  # fmt: skip
        self._make_grid = make_grid  # the fine grid, rasterised when the first tile is built
        self.x0, self.y0, self.cell_m, self.shape = float(x0), float(y0), float(cell_m), shape
        self.floor_z = float(floor_z)  # ground level [m] the slice levels are measured from
        ny, nx = shape
        self._nty, self._ntx = -(-ny // WALL_TILE), -(-nx // WALL_TILE)
        self._map = np.full((len(WALL_LEVELS_M), self._nty, self._ntx), -1, np.int64)
        self._asked = np.zeros_like(self._map)
        self._pool = np.zeros((16, WALL_TILE, WALL_TILE), np.float32)
        self.tiles_built = 0  # also the next free slot of the pool

    @property
    def top_m(self) -> float:
        """Height above the ground [m] up to which the bound can be positive."""
        return float(WALL_LEVELS_M[-1] + (WALL_LEVELS_M[-1] - WALL_LEVELS_M[-2]))

    @cached_property
    def grid(self) -> HeightGrid:
        """The fine conservative height grid the tiles are computed from."""
        g = self._make_grid()
        assert g.heights.shape == self.shape and g.cell_m == self.cell_m
        return g

    def _build(self, s: int, ty: int, tx: int) -> None:
        from scipy import ndimage  # lazy: only runs whose guard meets traffic near walls

        g = self.grid
        ny, nx = g.heights.shape
        halo = int(np.ceil((WALL_CAP_M + np.sqrt(2.0) * g.cell_m) / g.cell_m)) + 1
        j0, i0 = ty * WALL_TILE, tx * WALL_TILE
        j1, i1 = min(j0 + WALL_TILE, ny), min(i0 + WALL_TILE, nx)
        wj0, wi0 = max(j0 - halo, 0), max(i0 - halo, 0)
        wj1, wi1 = min(j1 + halo, ny), min(i1 + halo, nx)
        free = ~(g.heights[wj0:wj1, wi0:wi1] > self.floor_z + WALL_LEVELS_M[s])
        tile = np.full((WALL_TILE, WALL_TILE), WALL_CAP_M, np.float32)
        if not free.all():
            d = ndimage.distance_transform_edt(free) * g.cell_m - np.sqrt(2.0) * g.cell_m
            part = np.clip(d[j0 - wj0 : j1 - wj0, i0 - wi0 : i1 - wi0], 0.0, WALL_CAP_M)
            tile[: j1 - j0, : i1 - i0] = part
        if self.tiles_built == len(self._pool):
            self._pool = np.concatenate([self._pool, np.zeros_like(self._pool)])
        self._pool[self.tiles_built] = tile
        self._map[s, ty, tx] = self.tiles_built
        self.tiles_built += 1

    def kernel_args(self, build: bool = False) -> tuple:
        """The arguments ``(tmap, asked, pool, ny, nx, x0, y0, cell, tsz, after)`` of
        :func:`bound_at` for compiled callers (with the levels and the top for
        :func:`slice_of`, see :meth:`levels`); afterwards :meth:`build_missing` builds the
        tiles they reported."""
        after = 1 if build else WALL_TILE_AFTER
        return (self._map, self._asked, self._pool, *self.shape, self.x0, self.y0, self.cell_m,
                WALL_TILE, after)  # fmt: skip

    def levels(self) -> tuple[F64, float, float]:
        """Slice levels [m above the floor], the top and the floor [m] for :func:`slice_of`."""
        return WALL_LEVELS_M, self.top_m, self.floor_z

    def build_missing(self, missing: NDArray[np.int64], n: int) -> None:
        """Build the tiles of the first ``n`` rows of ``missing`` (slice, tile row, column)."""
        if n:
            for key in np.unique(missing[:n], axis=0):
                self._build(int(key[0]), int(key[1]), int(key[2]))

    def lower_bound(self, xy: F64, z: F64, build: bool = False) -> F64:
        """Lower bound [m] of the distance from points at altitudes ``z``, at most ``WALL_CAP_M``.

        Parameters
        ----------
        xy : (m, ..., 2) float64
            Points [m]; everything between the first and the last axis shares ``z[i]``.
        z : (m,) float64 or float
            Altitude of each leading row [m].
        build : bool
            Compute every tile these points need now (instead of after ``WALL_TILE_AFTER``
            queries), so that no point reads 0 for want of its tile.

        Returns
        -------
        (m, ...) float64
        """
        q = np.ascontiguousarray(xy, dtype=np.float64)
        shape = q.shape[:-1]
        q = q.reshape(shape[0] if shape else 1, -1, 2)
        zz = np.broadcast_to(np.asarray(z, dtype=np.float64), (q.shape[0],))
        # the highest level strictly below z (-1: none, and above the levels' reach)
        h = np.nan_to_num(zz - self.floor_z, nan=-np.inf, neginf=-np.inf)
        s = np.searchsorted(WALL_LEVELS_M, h, "left") - 1  # NaN and -inf: -1
        s[h > self.top_m] = -1
        s = np.ascontiguousarray(s, dtype=np.int64)
        out = np.empty(q.shape[:2])
        missing = np.empty((q.shape[0] * q.shape[1], 3), np.int64)
        after = 1 if build else WALL_TILE_AFTER
        n = _gather_bound(self._map, self._asked, self._pool, *self.shape, self.x0, self.y0,
                          self.cell_m, WALL_TILE, after, q, s, out, missing)  # fmt: skip
        if n:
            self.build_missing(missing, n)  # tiles that now pay (from the next call)
            if build:
                _gather_bound(self._map, self._asked, self._pool, *self.shape, self.x0, self.y0,
                              self.cell_m, WALL_TILE, after, q, s, out, missing)  # fmt: skip
        return out.reshape(shape)


@nb.njit(cache=True, inline="always")
def bound_at(tmap, asked, pool, ny, nx, x0, y0, cell, tsz, after, x, y, sr, missing, nm):  # pragma: no cover
    """The tile value at ``(x, y)`` on slice ``sr`` (0 outside the grid, below the first slice,
    and in tiles not built yet, which count the query in ``asked`` and go to ``missing`` once
    they reach ``after``); returns the value and the new count of ``missing`` rows."""
    fx = np.floor((x - x0) / cell)
    fy = np.floor((y - y0) / cell)
    if sr < 0 or not (fx >= 0.0 and fy >= 0.0):  # also NaN
        return 0.0, nm
    i, j = int(fx), int(fy)
    if i >= nx or j >= ny:
        return 0.0, nm
    tx, ty = i // tsz, j // tsz  # tsz is WALL_TILE (a power of two) in every caller
    k = tmap[sr, ty, tx]
    if k < 0:
        asked[sr, ty, tx] += 1
        if asked[sr, ty, tx] >= after:
            missing[nm, 0], missing[nm, 1], missing[nm, 2] = sr, ty, tx
            nm += 1
        return 0.0, nm
    return float(pool[k, j - ty * tsz, i - tx * tsz]), nm


@nb.njit(cache=True, inline="always")
def slice_of(h, levels, top):  # pragma: no cover
    """The slice index of height ``h`` above the floor: the highest level strictly below it;
    -1 below every level, above ``top`` and for NaN."""
    if not (h <= top):  # also NaN
        return -1
    s = -1
    for lv in levels:  # a handful, ascending
        if lv < h:
            s += 1
    return s


@nb.njit(cache=True)
def _gather_bound(tmap, asked, pool, ny, nx, x0, y0, cell, tsz, after, q, s, out, missing):  # pragma: no cover
    """``out[r, n]``: the tile value at ``q[r, n]`` on slice ``s[r]``; 0 outside the grid,
    below the first slice and in tiles not built yet. Tiles not built count their queries in
    ``asked``; those that reach ``after`` go to ``missing`` (slice, tile row, tile column, the
    same tile possibly more than once); returns how many rows of ``missing`` are filled."""
    nm = 0
    for r in range(q.shape[0]):
        sr = s[r]
        for n in range(q.shape[1]):
            out[r, n], nm = bound_at(tmap, asked, pool, ny, nx, x0, y0, cell, tsz, after,
                                     q[r, n, 0], q[r, n, 1], sr, missing, nm)  # fmt: skip
    return nm
