"""Ray and segment backends behind one small interface.

``first_hit(origins, dirs, tmax) -> (t, hit)`` and ``any_hit(origins, dirs, tmax) -> hit`` take
unit directions and finite, positive ``tmax``. ``NumpyRays.count_hits`` counts every crossing
along a ray, for parity tests (``inside`` on mesh worlds): exact float64 and cheap for the
near-vertical parity rays, whose tiny bounding boxes select only the buildings under them; a
stepping Embree loop re-hits walls at grazing angles in float32. ``EmbreeRays`` calls embreex
directly (float32, GIL released, 2 threads for large batches); ``NumpyRays`` is exact float64
Möller-Trumbore against the candidate triangles of an STRtree broad phase: slow, always
available, the reference the fast backend is tested against. Neither raises on data.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import shapely
from numpy.typing import NDArray

__all__ = ["THREADED_MIN_BATCH", "EmbreeRays", "NoRays", "NumpyRays", "embree_available"]

F64 = NDArray[np.float64]
BOOL = NDArray[np.bool_]

#: Batches at least this large are split over 2 Python threads (embreex releases the GIL);
#: below it, handing half to a thread costs more than it saves.
THREADED_MIN_BATCH = 12_288

_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    """The worker thread of large batches, started at the first such batch and kept."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(1, thread_name_prefix="airspace-rays")
    return _POOL

try:
    from embreex import rtcore_scene as _rtcore_scene
    from embreex.mesh_construction import TriangleMesh as _TriangleMesh

    _EMBREE_ERROR: ImportError | None = None
except ImportError as exc:  # soft dependency: the numpy backend takes over
    _EMBREE_ERROR = exc


def embree_available() -> bool:
    """Whether embreex imported."""
    return _EMBREE_ERROR is None


class NoRays:
    """Backend of a world without buildings."""

    name = "none"

    def any_hit(self, origins: F64, dirs: F64, tmax: F64) -> BOOL:
        return np.zeros(len(origins), dtype=bool)

    def first_hit(self, origins: F64, dirs: F64, tmax: F64) -> tuple[F64, BOOL]:
        return np.full(len(origins), np.inf), np.zeros(len(origins), dtype=bool)

    def count_hits(self, origins: F64, dirs: F64, tmax: F64) -> NDArray[np.int64]:
        return np.zeros(len(origins), dtype=np.int64)


class EmbreeRays:
    """Embree through ``embreex.rtcore_scene.EmbreeScene.run``.

    Parameters
    ----------
    vertices : (V, 3) float64
        Mesh vertices [m]; stored as float32.
    faces : (F, 3) int64
        Triangles.
    """

    name = "embree"

    def __init__(self, vertices: F64, faces: NDArray[np.int64]) -> None:
        if _EMBREE_ERROR is not None:
            raise _EMBREE_ERROR
        self._scene = _rtcore_scene.EmbreeScene()
        self._mesh = _TriangleMesh(
            self._scene,
            np.ascontiguousarray(vertices, dtype=np.float32),
            np.ascontiguousarray(faces, dtype=np.int32),
        )

    def _run(self, o: NDArray[np.float32], d: NDArray[np.float32], t: NDArray[np.float32], query):
        """``EmbreeScene.run`` over one or two slices; ``query="DISTANCE"`` overwrites ``t``."""
        if len(o) < THREADED_MIN_BATCH:
            return np.asarray(self._scene.run(o, d, dists=t, query=query))
        h = len(o) // 2
        # the second half on the worker, the first on this thread meanwhile
        later = _pool().submit(lambda: np.asarray(self._scene.run(o[h:], d[h:], dists=t[h:],
                                                                 query=query)))  # fmt: skip
        first = np.asarray(self._scene.run(o[:h], d[:h], dists=t[:h], query=query))
        return np.concatenate([first, later.result()])

    @staticmethod
    def _f32(origins: F64, dirs: F64, tmax: F64):
        return (
            np.ascontiguousarray(origins, dtype=np.float32),
            np.ascontiguousarray(dirs, dtype=np.float32),
            np.ascontiguousarray(tmax, dtype=np.float32),
        )

    def any_hit(self, origins: F64, dirs: F64, tmax: F64) -> BOOL:
        res = self._run(*self._f32(origins, dirs, tmax), "OCCLUDED")
        # embreex returns geomID after rtcOccluded1: 0 when occluded, -1 (invalid) otherwise.
        return res >= 0

    def first_hit(self, origins: F64, dirs: F64, tmax: F64) -> tuple[F64, BOOL]:
        o, d, t = self._f32(origins, dirs, tmax)
        # DISTANCE writes the hit distance into its dists array: give it a copy, and a ray hit
        # something exactly where tfar shrank below tmax.
        tfar = self._run(o, d, t.copy(), "DISTANCE")
        hit = tfar < t
        return np.where(hit, tfar.astype(np.float64), np.inf), hit


class NumpyRays:
    """Exact float64 Möller-Trumbore against STRtree candidates, in chunks.

    Parameters
    ----------
    vertices : (V, 3) float64
        Mesh vertices [m].
    faces : (F, 3) int64
        Triangles, contiguous per building.
    face_building : (F,) int64
        Building of each face, non-decreasing.
    max_pairs : int
        Segment-triangle pairs tested per chunk (memory bound).
    """

    name = "numpy"

    def __init__(
        self,
        vertices: F64,
        faces: NDArray[np.int64],
        face_building: NDArray[np.int64],
        max_pairs: int = 2_000_000,
    ) -> None:
        tri = np.asarray(vertices, dtype=np.float64)[faces]
        self._v0 = tri[:, 0]
        self._e1 = tri[:, 1] - tri[:, 0]
        self._e2 = tri[:, 2] - tri[:, 0]
        n_b = int(face_building.max()) + 1 if len(face_building) else 0
        self._start = np.searchsorted(face_building, np.arange(n_b + 1)).astype(np.int64)
        self._count = np.diff(self._start)
        self._lo = np.minimum.reduceat(tri.min(axis=1), self._start[:-1], axis=0)
        self._hi = np.maximum.reduceat(tri.max(axis=1), self._start[:-1], axis=0)
        pad = 1e-6
        self._tree = shapely.STRtree(
            shapely.box(
                self._lo[:, 0] - pad,
                self._lo[:, 1] - pad,
                self._hi[:, 0] + pad,
                self._hi[:, 1] + pad,
            )
        )
        self._max_pairs = max_pairs

    def _pairs(self, origins: F64, dirs: F64, tmax: F64):
        """Yield chunks of candidate (segment, triangle) index pairs."""
        ends = origins + dirs * tmax[:, None]
        lo = np.minimum(origins, ends)
        hi = np.maximum(origins, ends)
        pad = 1e-6
        seg, bld = self._tree.query(
            shapely.box(lo[:, 0] - pad, lo[:, 1] - pad, hi[:, 0] + pad, hi[:, 1] + pad)
        )
        keep = (lo[seg, 2] <= self._hi[bld, 2] + pad) & (hi[seg, 2] >= self._lo[bld, 2] - pad)
        seg, bld = seg[keep], bld[keep]
        counts = self._count[bld]
        csum = np.cumsum(counts)
        # Split pair lists so that each chunk expands to at most max_pairs triangles.
        cuts = np.searchsorted(
            csum, np.arange(self._max_pairs, csum[-1] if len(csum) else 0, self._max_pairs)
        )
        bounds = np.concatenate([[0], cuts + 1, [len(seg)]]).astype(np.int64)
        bounds = np.unique(np.clip(bounds, 0, len(seg)))
        for s0, s1 in zip(bounds[:-1], bounds[1:], strict=True):
            c = counts[s0:s1]
            total = int(c.sum())
            if total == 0:
                continue
            first = np.repeat(self._start[bld[s0:s1]], c)
            within = np.arange(total) - np.repeat(np.cumsum(c) - c, c)
            yield np.repeat(seg[s0:s1], c), first + within

    def _hits(self, origins: F64, dirs: F64, tmax: F64, seg, tri, strict: bool = False):
        o, d = origins[seg], dirs[seg]
        e1, e2 = self._e1[tri], self._e2[tri]
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = det != 0.0
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
        tv = o - self._v0[tri]
        u = np.einsum("ij,ij->i", tv, p) * inv
        q = np.cross(tv, e1)
        v = np.einsum("ij,ij->i", d, q) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        ahead = t > 0.0 if strict else t >= 0.0
        hit = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & ahead & (t <= tmax[seg])
        return hit, t

    def first_hit(self, origins: F64, dirs: F64, tmax: F64) -> tuple[F64, BOOL]:
        best = np.full(len(origins), np.inf)
        for seg, tri in self._pairs(origins, dirs, tmax):
            hit, t = self._hits(origins, dirs, tmax, seg, tri)
            np.minimum.at(best, seg[hit], t[hit])
        return best, np.isfinite(best)

    def any_hit(self, origins: F64, dirs: F64, tmax: F64) -> BOOL:
        return self.first_hit(origins, dirs, tmax)[1]

    def count_hits(self, origins: F64, dirs: F64, tmax: F64) -> NDArray[np.int64]:
        """Surfaces crossed by each ray beyond its origin (t > 0); a shared edge counts once."""
        segs, ts = [], []
        for seg, tri in self._pairs(origins, dirs, tmax):
            hit, t = self._hits(origins, dirs, tmax, seg, tri, strict=True)
            segs.append(seg[hit])
            ts.append(t[hit])
        count = np.zeros(len(origins), dtype=np.int64)
        if segs:
            # Hits of one ray at the same distance (to 1 µm) are one crossing of an edge.
            key = np.unique(
                np.stack([np.concatenate(segs), np.round(np.concatenate(ts) * 1e6)], axis=1),
                axis=0,
            )
            np.add.at(count, key[:, 0].astype(np.int64), 1)
        return count
