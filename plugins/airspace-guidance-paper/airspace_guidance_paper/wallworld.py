"""An exact, tiny geometry service: thin vertical walls (2-D segments with a height).

Implements the two queries of :class:`airspace.city.protocol.Geometry` that the paper's laws
and its visual sensor need (``ray_distance`` and ``occluded``) in closed form, vectorised over
rays x walls. Used by the reference simulator and the tests; the engine's Embree-backed City
answers the same calls for real meshes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


class WallGeometry:
    """Zero-thickness vertical walls from ``a[i]`` to ``b[i]`` (2-D), from the ground to ``h[i]``.

    Parameters
    ----------
    a, b : (w, 2) float64
        Wall end points [m].
    height_m : (w,) float64
        Wall heights [m].
    """

    def __init__(self, a: F64, b: F64, height_m: F64) -> None:
        self.a = np.atleast_2d(np.asarray(a, dtype=float))
        self.b = np.atleast_2d(np.asarray(b, dtype=float))
        self.height = np.broadcast_to(np.asarray(height_m, dtype=float), self.a.shape[:1]).copy()
        lo = np.minimum(self.a.min(0), self.b.min(0))
        hi = np.maximum(self.a.max(0), self.b.max(0))
        self.bounds = np.array([[lo[0], lo[1], 0.0], [hi[0], hi[1], self.height.max()]])
        self.helipads = np.zeros((0, 3))

    @classmethod
    def paper_wall(cls, length_m: float = 1000.0, height_m: float = 200.0) -> WallGeometry:
        """The paper's obstacle: x = 0, 0 <= y <= ``length_m`` (its corner at the origin)."""
        return cls(np.array([[0.0, 0.0]]), np.array([[0.0, length_m]]), np.array([height_m]))

    def _hits(self, o: F64, d: F64) -> tuple[F64, F64]:
        """Ray parameter t (k, w) of each ray/wall crossing (inf if none) and wall fraction."""
        e = self.b - self.a  # (w, 2)
        w0 = self.a[None, :, :] - o[:, None, :2]  # (k, w, 2)
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (k, w)
        safe = np.where(np.abs(den) < 1e-15, 1.0, den)
        t = (w0[..., 0] * e[None, :, 1] - w0[..., 1] * e[None, :, 0]) / safe
        u = (w0[..., 0] * d[:, None, 1] - w0[..., 1] * d[:, None, 0]) / safe
        ok = (np.abs(den) >= 1e-15) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
        return np.where(ok, t, np.inf), u

    def ray_distance(self, origins: F64, dirs: F64, tmax: float | F64) -> F64:
        """Distance along unit ``dirs`` (k, 3) from ``origins`` (k, 3) to the first wall, <= tmax.

        Returns (k,) [m], ``inf`` where nothing is hit within ``tmax``.
        """
        o, d = np.asarray(origins, float), np.asarray(dirs, float)
        hn = np.linalg.norm(d[:, :2], axis=1)  # horizontal share of the unit direction
        t2, _ = self._hits(o, d[:, :2] / np.maximum(hn, 1e-15)[:, None])
        t = t2 / np.maximum(hn, 1e-15)[:, None]  # back to 3-D distance
        z = o[:, 2, None] + d[:, 2, None] * np.where(np.isfinite(t), t, 0.0)
        t = np.where((z >= 0.0) & (z <= self.height[None, :]) & (hn[:, None] > 1e-12), t, np.inf)
        best = t.min(1) if t.shape[1] else np.full(o.shape[0], np.inf)
        return np.where(best <= np.broadcast_to(tmax, best.shape), best, np.inf)

    def occluded(self, a: F64, b: F64) -> NDArray[np.bool_]:
        """Whether the segment ``a[i] -> b[i]`` (k, 3) crosses a wall; -> (k,) bool."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        seg = b - a
        length = np.linalg.norm(seg, axis=1)
        dirs = seg / np.maximum(length, 1e-15)[:, None]
        return np.isfinite(self.ray_distance(a, dirs, length))

    def inside(self, points: F64) -> NDArray[np.bool_]:
        """Zero-thickness walls contain no point; (k, 3) -> (k,) all False."""
        return np.zeros(np.asarray(points).shape[0], dtype=bool)
