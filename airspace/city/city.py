"""``City``: the buildings of one world and every geometry query against them.

One mesh of all buildings feeds the ray backend (Embree or numpy); per-building arrays
(footprints, base and roof heights) feed a shapely STRtree for footprint queries; a 2.5-D height
grid answers rooftop corridor maxima; exact prism distances (extruded worlds) or python-fcl
(meshes, low rates) answer clearance. All queries take whole batches. Built by
:func:`airspace.city.build.build_city`; must not import the engine.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import shapely
from numpy.typing import NDArray

from airspace.city.geodesy import LocalProjection
from airspace.city.grid import HeightGrid, WallDistance, build_height_grid, grid_shape
from airspace.city.rays import EmbreeRays, NoRays, NumpyRays, embree_available
from airspace.city.segments import pair_rays, top_z
from airspace.errors import ConfigError

if TYPE_CHECKING:
    import trimesh

    from airspace.city.clearance import FclClearance

__all__ = ["END_TOL_M", "City", "CityData"]

F64 = NDArray[np.float64]
BOOL = NDArray[np.bool_]

Backend = Literal["embree", "numpy"]

#: Directions are perturbed off the vertical for parity counts, so no ray runs inside a wall.
_PARITY_DIR = np.array([1.3e-3, 0.7e-3, 1.0]) / np.linalg.norm([1.3e-3, 0.7e-3, 1.0])
#: Contacts this close to a segment's ends do not occlude it [m] (well above float32 rounding of
#: city coordinates, ~0.1 mm at 2 km).
END_TOL_M = 0.01
#: tfar given to Embree for "infinite" rays [m]; float32-safe.
_FAR_M = 1.0e9


@dataclass(frozen=True)
class CityData:
    """Everything a world source produces; the input of :class:`City`."""

    kind: str  # world kind ("procedural", "geojson", ...)
    source: str  # path of the input file, or "procedural"/"boxes"/"none"
    vertices: F64  # (V, 3) mesh vertices [m]
    faces: NDArray[np.int64]  # (F, 3) triangles, contiguous per building
    face_building: NDArray[np.int64]  # (F,) building of each face, non-decreasing
    base_m: F64  # (b,) lowest z of each building [m]
    heights_m: F64  # (b,) roof z of each building [m]
    footprints: list[shapely.Polygon]  # b footprints (exact for extruded kinds)
    extruded: bool  # footprints x [base, top] describe the buildings exactly
    bounds: F64  # (2, 3) world extent [m]
    origin: tuple[float, float, float]  # lat_deg, lon_deg, h_m of the frame origin
    helipads: F64 = field(default_factory=lambda: np.zeros((0, 3)))  # (h, 3) [m]
    helipad_names: tuple[str, ...] = ()
    names: tuple[str, ...] = ()  # b building names, "" when unnamed
    defaults_applied: int = 0  # buildings that got the default height
    ground_z_m: float = 0.0
    height_grid_cell_m: float = 5.0


#: Cell side [m] of the wall-distance field (the building guard's shortcut).
WALL_CELL_M = 1.0


class City:
    """Read-only geometry of one world; implements :class:`airspace.city.protocol.Geometry`.

    Parameters
    ----------
    data : CityData
        Arrays from a world source.
    backend : {"embree", "numpy"}
        Ray backend. ``"embree"`` falls back to ``"numpy"`` with a warning when embreex is
        missing.
    """

    def __init__(self, data: CityData, backend: Backend = "embree") -> None:
        if backend not in ("embree", "numpy"):
            raise ConfigError(f"city backend: unknown {backend!r}; use 'embree' or 'numpy'")
        self._data = data
        self.bounds: F64 = np.asarray(data.bounds, dtype=np.float64)
        self.helipads: F64 = np.asarray(data.helipads, dtype=np.float64).reshape(-1, 3)
        self.helipad_names: tuple[str, ...] = data.helipad_names
        self.heights_m: F64 = np.asarray(data.heights_m, dtype=np.float64)
        self.base_m: F64 = np.asarray(data.base_m, dtype=np.float64)
        self.footprints: list[shapely.Polygon] = list(data.footprints)
        self.names: tuple[str, ...] = data.names or ("",) * len(self.heights_m)
        self.kind = data.kind
        self.source = data.source
        self.defaults_applied = int(data.defaults_applied)
        self.ground_z_m = float(data.ground_z_m)
        self.origin = data.origin
        self._proj = LocalProjection(data.origin[0], data.origin[1])
        if len(data.faces) == 0:
            self._rays: EmbreeRays | NumpyRays | NoRays = NoRays()
        elif backend == "embree" and embree_available():
            self._rays = EmbreeRays(data.vertices, data.faces)
        else:
            if backend == "embree":
                warnings.warn(
                    "embreex is not installed: using the slow numpy ray backend "
                    "(pip install embreex)",
                    RuntimeWarning,
                    stacklevel=2,
                )
            self._rays = NumpyRays(data.vertices, data.faces, data.face_building)
        self.backend: str = self._rays.name
        self._tree = shapely.STRtree(np.asarray(self.footprints, dtype=object))
        # Shared with guidance plugins: read-only so nobody edits the city by accident.
        for arr in (
            self.bounds,
            self.helipads,
            self.heights_m,
            self.base_m,
            data.vertices,
            data.faces,
            data.face_building,
        ):
            arr.flags.writeable = False
        self._fcl: FclClearance | None = None

    # ------------------------------------------------------------------ properties
    @property
    def building_count(self) -> int:
        """Number of buildings."""
        return len(self.heights_m)

    @cached_property
    def lowest_z_m(self) -> float:
        """Altitude of the lowest mesh vertex [m] (``inf`` without buildings): a segment wholly
        below it meets no building."""
        v = self._data.vertices
        return float(v[:, 2].min()) if len(v) else float("inf")

    @cached_property
    def above_ground(self) -> bool:
        """Whether every building part lies in a cell of the wall-distance field's ground-level
        slice (a cell some triangle rising above ``ground_z_m`` touches): the triangles that
        do not rise above it (floors at the ground) touch only such cells. Then the bound just
        above the ground holds for every part of every building."""
        v, f = self._data.vertices, self._data.faces
        tri = v[f]
        flat = tri[:, :, 2].max(axis=1) <= self.ground_z_m
        if not flat.any():
            return True
        lo, hi = self._wall_extent()
        g = self.wall_distance.grid
        touched = build_height_grid(tri[flat], lo, hi, WALL_CELL_M, -np.inf,
                                    max_cells=2**24).heights > -np.inf  # fmt: skip
        return bool((g.heights[touched] > self.ground_z_m).all())

    @property
    def vertices(self) -> F64:
        """(V, 3) float64 mesh vertices [m]."""
        return self._data.vertices

    @property
    def faces(self) -> NDArray[np.int64]:
        """(F, 3) int64 mesh triangles."""
        return self._data.faces

    @property
    def face_building(self) -> NDArray[np.int64]:
        """(F,) int64 building index of each triangle."""
        return self._data.face_building

    @property
    def triangle_count(self) -> int:
        """Number of triangles of the city mesh."""
        return len(self._data.faces)

    @property
    def extruded(self) -> bool:
        """Whether footprints and heights describe the buildings exactly (not a free mesh)."""
        return self._data.extruded

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """The city as one ``trimesh.Trimesh`` (not processed: vertices as built)."""
        import trimesh

        return trimesh.Trimesh(self._data.vertices, self._data.faces, process=False)

    @cached_property
    def content_hash(self) -> str:
        """sha256 hex digest of the vertex (float64) and face (int64) bytes."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self._data.vertices, dtype="<f8").tobytes())
        h.update(np.ascontiguousarray(self._data.faces, dtype="<i8").tobytes())
        return h.hexdigest()

    @cached_property
    def height_grid(self) -> HeightGrid:
        """Conservative 2.5-D rooftop grid over the world extent and every building."""
        lo = self.bounds[0, :2].copy()
        hi = self.bounds[1, :2].copy()
        if len(self._data.vertices):
            lo = np.minimum(lo, self._data.vertices[:, :2].min(axis=0))
            hi = np.maximum(hi, self._data.vertices[:, :2].max(axis=0))
        return build_height_grid(
            self._data.vertices[self._data.faces],
            lo,
            hi,
            self._data.height_grid_cell_m,
            self.ground_z_m,
        )

    def _wall_extent(self) -> tuple[F64, F64]:
        """South-west and north-east corners [m] of the wall-distance field's grid."""
        hg = self.height_grid
        lo = np.array([hg.x0, hg.y0])
        return lo, lo + np.array(hg.heights.shape[::-1], dtype=np.float64) * hg.cell_m

    @cached_property
    def wall_distance(self) -> WallDistance:
        """Lower bounds of the horizontal distance to the buildings, by altitude.

        On its own conservative height grid of ``WALL_CELL_M`` cells (coarser where the world
        would need more than ``2**24`` cells), computed in tiles as traffic reaches them; see
        :class:`~airspace.city.grid.WallDistance`. The building guard reads it to skip the rays
        of path segments far from every wall.
        """
        lo, hi = self._wall_extent()
        cell, nx, ny = grid_shape(lo, hi, WALL_CELL_M, 2**24)

        def fine() -> HeightGrid:
            # -inf where no triangle touches a cell: the field's lowest slice tells touched
            # cells (every height) from empty ones
            return build_height_grid(self._data.vertices[self._data.faces], lo, hi, WALL_CELL_M,
                                     -np.inf, max_cells=2**24)  # fmt: skip

        return WallDistance(fine, lo[0], lo[1], cell, (ny, nx), self.ground_z_m)

    # ------------------------------------------------------------------ frame
    def to_latlon(self, x: F64, y: F64) -> F64:
        """City frame (k,), (k,) [m] -> (k, 2) latitude, longitude [deg] (WGS84)."""
        return self._proj.to_latlon(x, y)

    def from_latlon(self, lat_deg: F64, lon_deg: F64) -> F64:
        """Latitude, longitude (k,), (k,) [deg] -> (k, 2) city frame x, y [m]."""
        return self._proj.from_latlon(lat_deg, lon_deg)

    # ------------------------------------------------------------------ rays
    def occluded(self, a: F64, b: F64) -> BOOL:
        """Whether each segment ``a[i]`` -> ``b[i]`` touches a building.

        Parameters
        ----------
        a, b : (k, 3) float64
            Segment ends [m]. A segment that crosses a building's surface is occluded, also
            when it starts inside the building. Contacts within ``END_TOL_M`` (1 cm) of either
            end are ignored, so an aircraft resting on a roof sees past it and segments of
            2 cm or less (including zero length) are never occluded.

        Returns
        -------
        (k,) bool
        """
        a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
        d = b - a
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        # Contacts within END_TOL_M of either end do not occlude: an aircraft resting on a roof
        # (or a sensor on a wall) must see past the surface it touches.
        valid = length > 2.0 * END_TOL_M
        # A segment wholly above every building touches none: no ray.
        valid &= np.minimum(a[:, 2], b[:, 2]) <= self._top_z
        if valid.all():
            d /= length[:, None]
            return self._rays.any_hit(a + END_TOL_M * d, d, length - 2.0 * END_TOL_M)
        out = np.zeros(len(a), dtype=bool)
        if not valid.any():
            return out
        dv = d[valid] / length[valid, None]
        out[valid] = self._rays.any_hit(
            a[valid] + END_TOL_M * dv, dv, length[valid] - 2.0 * END_TOL_M
        )
        return out

    @cached_property
    def _top_z(self) -> float:
        """A height no building reaches [m] (1 m above the highest vertex)."""
        return top_z(self._data.vertices)

    def occluded_pairs(
        self, pos: F64, i: NDArray[np.int64], j: NDArray[np.int64], ok: BOOL
    ) -> BOOL:
        """``ok`` with the pairs whose segment ``pos[i[p]]`` -> ``pos[j[p]]`` is occluded cleared.

        The same test as :meth:`occluded` on ``pos[i[ok]]``, ``pos[j[ok]]`` (one ray batch),
        without gathering the end points; in place on ``ok`` (a (p,) bool array), which is
        returned. ``pos`` (n, 3) float64, ``i``, ``j`` (p,) rows of it.
        """
        if not len(self._data.faces):
            return ok
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        i = np.ascontiguousarray(i, dtype=np.int64)
        j = np.ascontiguousarray(j, dtype=np.int64)
        k = len(i)
        o, d, t = np.empty((k, 3)), np.empty((k, 3)), np.empty(k)
        at = np.empty(k, np.int64)
        c = pair_rays(pos, i, j, ok, END_TOL_M, self._top_z, o, d, t, at)
        if c:
            ok[at[:c][self.occluded_prepared(o[:c], d[:c], t[:c])]] = False
        return ok

    def occluded_prepared(self, origins: F64, dirs: F64, length: F64) -> BOOL:
        """:meth:`occluded` of rays its callers prepared as it does.

        ``origins`` (k, 3) the segment's start moved ``END_TOL_M`` along it, ``dirs`` (k, 3)
        unit directions and ``length`` (k,) the segment's length less ``2 END_TOL_M``, for
        segments longer than ``2 END_TOL_M`` that are not wholly above :attr:`top_z_m`, all
        float64 (compiled callers build them in one pass). Returns (k,) bool.
        """
        return np.asarray(self._rays.any_hit(origins, dirs, length), dtype=bool)

    @property
    def top_z_m(self) -> float:
        """A height no building reaches [m]: segments wholly above it meet nothing."""
        return self._top_z

    def ray_distance(self, origins: F64, dirs: F64, tmax: float | F64) -> F64:
        """Distance to the first building along each ray, up to ``tmax``.

        Parameters
        ----------
        origins : (k, 3) float64
            Ray origins [m].
        dirs : (k, 3) float64
            Directions (normalised here; zero vectors hit nothing).
        tmax : float or (k,) float64
            Maximum distance [m]; may be ``inf``.

        Returns
        -------
        (k,) float64
            Distance [m], ``inf`` where nothing is hit within ``tmax``.
        """
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
        norm = np.linalg.norm(d, axis=1)
        tm = np.broadcast_to(np.asarray(tmax, dtype=np.float64), (len(o),))
        tm = np.minimum(tm, _FAR_M)
        valid = (norm > 0.0) & (tm > 0.0)
        out = np.full(len(o), np.inf)
        if not valid.any():
            return out
        dn = d[valid] / norm[valid, None]
        t, _ = self._rays.first_hit(o[valid], dn, tm[valid])
        out[valid] = t
        return out

    @cached_property
    def _parity(self) -> NumpyRays:
        """Exact float64 crossing counter for ``inside`` on mesh worlds."""
        if isinstance(self._rays, NumpyRays):
            return self._rays
        return NumpyRays(self._data.vertices, self._data.faces, self._data.face_building)

    # ------------------------------------------------------------------ footprints
    def inside(self, points: F64) -> BOOL:
        """Whether each point is inside a building.

        Walls and floors belong to the building, roofs do not: a point is inside when its xy is
        in the closed footprint and ``base_m <= z < top``, so an aircraft resting on a rooftop
        helipad is not inside. Extruded worlds: footprint index plus height test, exact. Mesh
        worlds: parity of the crossings of a near-vertical ray upwards (a surface exactly at
        the point does not count, which gives the same rule for roofs and floors; a point
        exactly on a wall may go either way).

        Parameters
        ----------
        points : (k, 3) float64
            Points [m].

        Returns
        -------
        (k,) bool
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(p), dtype=bool)
        if self.building_count == 0:
            return out
        if self.extruded:
            pi, bi = self._tree.query(shapely.points(p[:, :2]), predicate="intersects")
            ok = (p[pi, 2] >= self.base_m[bi]) & (p[pi, 2] < self.heights_m[bi])
            out[pi[ok]] = True
            return out
        top = float(self.heights_m.max())
        cand = p[:, 2] <= top
        idx = np.flatnonzero(cand)
        dirs = np.broadcast_to(_PARITY_DIR, (len(idx), 3))
        n = self._parity.count_hits(p[idx], dirs, 2.0 * (top - p[idx, 2]) + 10.0)
        out[idx] = (n % 2) == 1
        return out

    def roof_height(self, xy: F64, radius_m: float = 0.0) -> F64:
        """Highest rooftop within ``radius_m`` of each point.

        Exact for extruded worlds (STRtree ``dwithin``); the conservative height grid for mesh
        worlds.

        Parameters
        ----------
        xy : (k, 2) float64
            Ground positions [m].
        radius_m : float
            Search radius [m].

        Returns
        -------
        (k,) float64
            Roof z [m]; ``ground_z_m`` where there is no building.
        """
        q = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if not self.extruded:
            return self.height_grid.max_along(q, q, radius_m)
        out = np.full(len(q), self.ground_z_m)
        if self.building_count == 0:
            return out
        pts = shapely.points(q)
        if radius_m > 0:
            pi, bi = self._tree.query(pts, predicate="dwithin", distance=float(radius_m))
        else:
            pi, bi = self._tree.query(pts, predicate="intersects")
        np.maximum.at(out, pi, self.heights_m[bi])
        return out

    def max_height_along(
        self, a_xy: F64, b_xy: F64, radius_m: float = 0.0, *, exact: bool = False
    ) -> F64:
        """Highest rooftop within ``radius_m`` of each ground segment.

        By default an upper bound from the 2.5-D height grid (numba, ~µs per segment), never
        below the exact value and above it only by buildings within about one grid cell plus
        half a sample spacing (``max(cell/2, radius)``) of the corridor. ``exact=True`` uses
        the STRtree (extruded worlds; much slower).

        Parameters
        ----------
        a_xy, b_xy : (k, 2) float64
            Segment ends [m].
        radius_m : float
            Corridor half-width [m].
        exact : bool
            Exact footprint distances instead of the grid.

        Returns
        -------
        (k,) float64
            Roof z [m]; ``ground_z_m`` where the corridor holds no building.
        """
        a = np.asarray(a_xy, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(b_xy, dtype=np.float64).reshape(-1, 2)
        if not exact or not self.extruded:
            return self.height_grid.max_along(a, b, radius_m)
        out = np.full(len(a), self.ground_z_m)
        if self.building_count == 0:
            return out
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        same = np.all(a == b, axis=1)
        lines[same] = shapely.points(a[same])
        pred = "dwithin" if radius_m > 0 else "intersects"
        kw = {"distance": float(radius_m)} if radius_m > 0 else {}
        li, bi = self._tree.query(lines, predicate=pred, **kw)
        np.maximum.at(out, li, self.heights_m[bi])
        return out

    def sample_free_points(self, rng: np.random.Generator, n: int, margin_m: float = 0.0) -> F64:
        """Draw ground points uniformly in the extent, at least ``margin_m`` from any footprint.

        Parameters
        ----------
        rng : numpy Generator
            Source of randomness (the caller's stream).
        n : int
            Number of points.
        margin_m : float
            Minimum distance to any footprint [m].

        Returns
        -------
        (n, 2) float64
            Points [m].
        """
        lo, hi = self.bounds[0, :2], self.bounds[1, :2]
        out = np.empty((0, 2))
        for _ in range(1000):  # batches of candidates, not points
            if len(out) >= n:
                break
            cand = rng.uniform(lo, hi, (max(2 * (n - len(out)), 64), 2))
            if self.building_count:
                pts = shapely.points(cand)
                if margin_m > 0:
                    ci, _ = self._tree.query(pts, predicate="dwithin", distance=float(margin_m))
                else:
                    ci, _ = self._tree.query(pts, predicate="intersects")
                keep = np.ones(len(cand), dtype=bool)
                keep[ci] = False
                cand = cand[keep]
            out = np.concatenate([out, cand])
        if len(out) < n:
            raise ConfigError(
                f"city: cannot find {n} free points {margin_m} m from buildings; "
                "lower the margin or enlarge the extent"
            )
        return out[:n]

    def nearest_helipad(self, xy: F64) -> NDArray[np.int64]:
        """Index of the nearest helipad to each ground point (k, 2) -> (k,); -1 if none."""
        q = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(self.helipads) == 0:
            return np.full(len(q), -1, dtype=np.int64)
        d2 = ((q[:, None, :] - self.helipads[None, :, :2]) ** 2).sum(-1)
        return np.argmin(d2, axis=1).astype(np.int64)

    def building_at(self, xy: F64) -> NDArray[np.int64]:
        """Index of a building whose footprint contains each point (k, 2) -> (k,); -1 if none."""
        q = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.full(len(q), -1, dtype=np.int64)
        if self.building_count:
            pi, bi = self._tree.query(shapely.points(q), predicate="intersects")
            out[pi] = bi
        return out

    # ------------------------------------------------------------------ fcl
    def _fcl_model(self) -> FclClearance:
        if self._fcl is None:
            from airspace.city.clearance import FclClearance

            self._fcl = FclClearance(self._data.vertices, self._data.faces)
        return self._fcl

    def _prism_distance(self, p: F64, disc_r: F64 | float = 0.0) -> F64:
        """Exact distance from points (k, 3) to the nearest extruded building -> (k,) [m].

        The distance to a prism ``P x [base, top]`` is ``hypot(d_2d(xy, P), d_1d(z, [base,
        top]))``. The 2-D nearest footprint gives an upper bound; every building closer in 3-D
        is closer in 2-D too, so a ``dwithin`` query at that bound finds the exact minimum.
        With ``disc_r`` (per point), from horizontal discs of that radius around the points:
        the problem separates, ``hypot(max(d_2d - r, 0), d_1d)``.
        """
        pts = shapely.points(p[:, :2])
        fps = np.asarray(self.footprints, dtype=object)
        rad = np.broadcast_to(np.asarray(disc_r, dtype=np.float64), (len(p),))

        def d3(rows: NDArray[np.int64], bld: NDArray[np.int64]) -> F64:
            d2 = np.maximum(shapely.distance(pts[rows], fps[bld]) - rad[rows], 0.0)
            z = p[rows, 2]
            dz = np.maximum(np.maximum(self.base_m[bld] - z, 0.0), z - self.heights_m[bld])
            return np.hypot(d2, dz)

        rows = np.arange(len(p))
        bound = d3(rows, self._tree.nearest(pts))
        qi, bi = self._tree.query(pts, predicate="dwithin", distance=bound + rad + 1e-9)
        np.minimum.at(bound, qi, d3(qi, bi))
        return bound

    def clearance(
        self, points: F64, radius_m: float = 0.0, *, method: Literal["auto", "fcl"] = "auto"
    ) -> F64:
        """Distance from spheres of ``radius_m`` around points to the nearest building.

        Extruded worlds use the exact, vectorised prism distance (STRtree; ~2-5 µs per point);
        mesh worlds, or ``method="fcl"``, use python-fcl, which answers distance one object at a
        time (~60 µs per point): low rates only.

        Parameters
        ----------
        points : (k, 3) float64
            Sphere centres [m].
        radius_m : float
            Sphere radius [m] (rotor disc).
        method : {"auto", "fcl"}
            ``"fcl"`` forces the python-fcl BVH.

        Returns
        -------
        (k,) float64
            Clearance [m], 0 where the sphere touches or is inside a building; ``inf`` without
            buildings.
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self.building_count == 0:
            return np.full(len(p), np.inf)
        if self.extruded and method == "auto":
            return np.maximum(self._prism_distance(p) - float(radius_m), 0.0)
        out = self._fcl_model().clearance(p, radius_m)
        out[self.inside(p)] = 0.0
        return out

    def collides(
        self, points: F64, radius_m: float = 0.0, *, method: Literal["auto", "fcl"] = "auto"
    ) -> BOOL:
        """Whether spheres of ``radius_m`` around points touch a building.

        Extruded worlds: exact prism distance. Mesh worlds or ``method="fcl"``: one python-fcl
        manager-versus-manager query for the batch, plus the inside test (a sphere wholly inside
        a building touches no triangle).

        Parameters
        ----------
        points : (k, 3) float64
            Sphere centres [m].
        radius_m : float
            Sphere radius [m].
        method : {"auto", "fcl"}
            ``"fcl"`` forces the python-fcl BVH.

        Returns
        -------
        (k,) bool
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self.building_count == 0:
            return np.zeros(len(p), dtype=bool)
        if self.extruded and method == "auto":
            return self._prism_distance(p) <= float(radius_m)
        return self._fcl_model().collides(p, radius_m) | self.inside(p)

    def disc_clearance(
        self, points: F64, radius_m: float | F64, *, method: Literal["auto", "fcl"] = "auto"
    ) -> F64:
        """Distance from horizontal (rotor) discs to the nearest building, (k, 3) -> (k,) [m].

        A disc of radius ``radius_m`` (one value, or one per point) centred at each point, in
        the horizontal plane: 0 where it touches or cuts a building, ``inf`` without buildings.
        Unlike a sphere of that radius, a disc hovering just above a flat roof does not touch
        it. Extruded worlds: exact (STRtree); mesh worlds or ``method="fcl"``: python-fcl with a
        1 mm thick disc (per point, low rates only).
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self.building_count == 0 or len(p) == 0:
            return np.full(len(p), np.inf)
        if self.extruded and method == "auto":
            return self._prism_distance(p, radius_m)
        out = self._fcl_model().clearance(p, radius_m, disc=True)
        out[self.inside(p)] = 0.0
        return out

    def disc_collides(
        self, points: F64, radius_m: float | F64, *, method: Literal["auto", "fcl"] = "auto"
    ) -> BOOL:
        """Whether horizontal (rotor) discs around points touch a building, (k, 3) -> (k,).

        The disc touches when its distance (:meth:`disc_clearance`) is 0: a rotor tip at a
        wall, or a disc cutting a roof edge. As in :meth:`inside`, roofs do not belong to the
        building: a disc exactly at roof height, over the roof, rests on it (the test is made
        1 mm higher, which a 1 mm thick disc needs on mesh worlds anyway).
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self.building_count == 0 or len(p) == 0:
            return np.zeros(len(p), dtype=bool)
        up = p + np.array([0.0, 0.0, 1e-3])
        if self.extruded and method == "auto":
            return self._prism_distance(up, radius_m) <= 0.0
        return self._fcl_model().collides(up, radius_m, disc=True) | self.inside(p)

    # ------------------------------------------------------------------ reporting
    def info(self) -> dict[str, Any]:
        """Summary for ``airspace world info``: counts, extent, heights, helipads, hash."""
        h = self.heights_m - self.ground_z_m
        stats = (
            {
                "min": float(h.min()),
                "median": float(np.median(h)),
                "p90": float(np.percentile(h, 90)),
                "max": float(h.max()),
            }
            if len(h)
            else {"min": None, "median": None, "p90": None, "max": None}
        )
        return {
            "kind": self.kind,
            "source": self.source,
            "backend": self.backend,
            "origin": {
                "lat_deg": self.origin[0],
                "lon_deg": self.origin[1],
                "h_m": self.origin[2],
            },
            "building_count": self.building_count,
            "bounds_m": self.bounds.tolist(),
            "extent_m": (self.bounds[1] - self.bounds[0]).tolist(),
            "height_m": stats,
            "defaults_applied": self.defaults_applied,
            "helipads": [
                {"name": nm, "xyz_m": [round(float(v), 3) for v in p]}
                for nm, p in zip(self.helipad_names, self.helipads, strict=True)
            ],
            "triangle_count": self.triangle_count,
            "content_hash": self.content_hash,
        }

    def __repr__(self) -> str:
        return (
            f"City(kind={self.kind!r}, buildings={self.building_count}, "
            f"triangles={self.triangle_count}, backend={self.backend!r})"
        )
