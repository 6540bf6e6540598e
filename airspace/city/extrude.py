"""Array-built meshes of extruded buildings: boxes (fully vectorised) and polygon prisms.

Every builder returns ``(vertices (V, 3) float64, faces (F, 3) int64, face_building (F,) int64)``
with outward-facing, closed (watertight) prisms and the faces of each building contiguous and in
building order. No trimesh object is built per building.
"""

from __future__ import annotations

import mapbox_earcut
import numpy as np
import shapely
from numpy.typing import NDArray

__all__ = ["box_corners", "boxes_mesh", "prisms_mesh"]

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

# Bottom ring 0-3 and top ring 4-7, both counter-clockwise seen from above.
_BOX_FACES = np.array(
    [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]]
    + [[i, (i + 1) % 4, (i + 1) % 4 + 4] for i in range(4)]
    + [[i, (i + 1) % 4 + 4, i + 4] for i in range(4)],
    dtype=np.int64,
)
_UNIT_RING = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


def box_corners(center: F64, size: F64, yaw_rad: F64) -> F64:
    """Footprint corners of boxes, counter-clockwise.

    Parameters
    ----------
    center : (b, 2) float64
        Footprint centres [m].
    size : (b, 2) float64
        Side lengths along the box's own x and y axes [m].
    yaw_rad : (b,) float64
        Rotation of the box's x axis from east towards north [rad].

    Returns
    -------
    (b, 4, 2) float64
        Corners [m].
    """
    local = _UNIT_RING[None, :, :] * size[:, None, :]
    c, s = np.cos(yaw_rad)[:, None], np.sin(yaw_rad)[:, None]
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    return np.stack([x, y], axis=-1) + center[:, None, :]


def boxes_mesh(corners: F64, base: F64, top: F64) -> tuple[F64, I64, I64]:
    """Mesh of b boxes at once: 8 vertices and 12 triangles per box.

    Parameters
    ----------
    corners : (b, 4, 2) float64
        Counter-clockwise footprint corners [m].
    base, top : (b,) float64
        Bottom and roof heights [m].
    """
    b = corners.shape[0]
    verts = np.empty((b, 8, 3))
    verts[:, :4, :2] = corners
    verts[:, 4:, :2] = corners
    verts[:, :4, 2] = base[:, None]
    verts[:, 4:, 2] = top[:, None]
    faces = _BOX_FACES[None, :, :] + 8 * np.arange(b, dtype=np.int64)[:, None, None]
    face_building = np.repeat(np.arange(b, dtype=np.int64), len(_BOX_FACES))
    return verts.reshape(-1, 3), faces.reshape(-1, 3), face_building


def _ring(coords: F64) -> F64:
    """Drop the closing vertex and consecutive duplicates of a ring."""
    pts = np.asarray(coords, dtype=np.float64)[:-1, :2]
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    pts = pts[keep]
    if len(pts) > 1 and np.all(pts[0] == pts[-1]):
        pts = pts[:-1]
    return pts


def prisms_mesh(polygons: list[shapely.Polygon], base: F64, top: F64) -> tuple[F64, I64, I64]:
    """Mesh of extruded polygons (with holes): earcut roof and floor, one wall quad per edge.

    Loops over polygons (earcut triangulates one polygon at a time); the walls and the
    assembly are array operations.

    Parameters
    ----------
    polygons : list of b shapely Polygons
        Valid footprints in the city frame [m].
    base, top : (b,) float64
        Bottom and roof heights [m].
    """
    all_v: list[F64] = []
    all_f: list[I64] = []
    all_b: list[I64] = []
    offset = 0
    for i, poly in enumerate(shapely.orient_polygons(np.asarray(polygons, dtype=object))):
        rings = [_ring(poly.exterior.coords)] + [_ring(r.coords) for r in poly.interiors]
        rings = [r for r in rings if len(r) >= 3]
        xy = np.concatenate(rings)
        ends = np.cumsum([len(r) for r in rings]).astype(np.uint32)
        tri = mapbox_earcut.triangulate_float64(xy, ends).astype(np.int64).reshape(-1, 3)
        # earcut's winding is not guaranteed: make roof triangles counter-clockwise.
        p = xy[tri]
        area2 = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (
            p[:, 2, 0] - p[:, 0, 0]
        ) * (p[:, 1, 1] - p[:, 0, 1])
        tri[area2 < 0] = tri[area2 < 0][:, ::-1]
        tri = tri[area2 != 0]
        m = len(xy)
        v = np.empty((2 * m, 3))
        v[:m, :2] = xy
        v[m:, :2] = xy
        v[:m, 2] = base[i]
        v[m:, 2] = top[i]
        # Walls: edge k -> next(k) within each ring (exterior CCW, holes CW, so outward).
        starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
        k = np.arange(m)
        ring_id = np.searchsorted(ends, k, side="right")
        nxt = np.where(k + 1 == ends[ring_id], starts[ring_id], k + 1)
        walls = np.concatenate([np.stack([k, nxt, nxt + m], 1), np.stack([k, nxt + m, k + m], 1)])
        f = np.concatenate([tri[:, ::-1], tri + m, walls]) + offset
        all_v.append(v)
        all_f.append(f)
        all_b.append(np.full(len(f), i, dtype=np.int64))
        offset += 2 * m
    if not all_v:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    return np.concatenate(all_v), np.concatenate(all_f), np.concatenate(all_b)
