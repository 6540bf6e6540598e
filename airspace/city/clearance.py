"""Helicopter-versus-building clearance and collision through python-fcl (low rates only).

The city is one ``fcl.BVHModel`` (OBBRSS). ``collides`` is one manager-versus-manager query for
the whole batch; ``clearance`` has to call ``fcl.distance`` once per sphere, because python-fcl
returns only the global minimum from manager distance queries: about 20-60 µs per point, so use
it for occasional checks (spawn validation, 1 Hz clearance), not every step for every agent.
The mesh is a surface: a sphere wholly inside a building touches no triangle, so callers combine
these answers with an inside test (:meth:`airspace.city.city.City.clearance` does).
"""

from __future__ import annotations

import fcl
import numpy as np
from numpy.typing import NDArray

__all__ = ["FclClearance"]

F64 = NDArray[np.float64]


class FclClearance:
    """python-fcl model of a city mesh.

    Parameters
    ----------
    vertices : (V, 3) float64
        Mesh vertices [m].
    faces : (F, 3) int64
        Triangles.
    """

    def __init__(self, vertices: F64, faces: NDArray[np.int64]) -> None:
        self._bvh = fcl.BVHModel()
        self._bvh.beginModel(len(vertices), len(faces))
        self._bvh.addSubModel(
            np.ascontiguousarray(vertices, dtype=np.float64),
            np.ascontiguousarray(faces, dtype=np.int32),
        )
        self._bvh.endModel()
        self._city = fcl.CollisionObject(self._bvh, fcl.Transform())
        self._city_manager = fcl.DynamicAABBTreeCollisionManager()
        self._city_manager.registerObjects([self._city])
        self._city_manager.setup()

    def clearance(self, points: F64, radius_m: float | F64, *, disc: bool = False) -> F64:
        """Surface distance from spheres to the mesh, (k, 3) -> (k,) [m]; 0 when touching.

        ``disc=True``: from horizontal discs (rotor discs, a cylinder 1 mm thick) instead of
        spheres. ``radius_m`` may be one value per point. One ``fcl.distance`` call per point
        (python-fcl has no batched distance).
        """
        out = np.empty(len(points))
        req = fcl.DistanceRequest()
        radii = np.broadcast_to(np.asarray(radius_m, dtype=np.float64), (len(points),))
        for i, p in enumerate(np.asarray(points, dtype=np.float64)):  # fcl API is per object
            r = max(float(radii[i]), 1e-9)
            geom = fcl.Cylinder(r, 1e-3) if disc else fcl.Sphere(r)
            obj = fcl.CollisionObject(geom, fcl.Transform(p))
            res = fcl.DistanceResult()
            out[i] = fcl.distance(obj, self._city, req, res)
        # FCL reports touching or penetrating pairs as 0 or a denormal, not a negative depth.
        out[out < 1e-9] = 0.0
        return out

    def collides(
        self, points: F64, radius_m: float | F64, *, disc: bool = False
    ) -> NDArray[np.bool_]:
        """Whether spheres (``disc=True``: horizontal discs) touch the mesh surface, (k, 3) ->
        (k,); one manager query. ``radius_m`` may be one value per point."""
        pts = np.asarray(points, dtype=np.float64)
        radii = np.maximum(np.broadcast_to(np.asarray(radius_m, np.float64), (len(pts),)), 1e-9)
        geoms = [fcl.Cylinder(r, 1e-3) if disc else fcl.Sphere(r) for r in radii.tolist()]
        objs = [fcl.CollisionObject(g, fcl.Transform(p)) for g, p in zip(geoms, pts, strict=True)]
        manager = fcl.DynamicAABBTreeCollisionManager()
        manager.registerObjects(objs)
        manager.setup()
        # FCL stops at a global contact cap: make it unreachable so every sphere reports.
        req = fcl.CollisionRequest(num_max_contacts=2**31 - 1, enable_contact=True)
        data = fcl.CollisionData(request=req)
        manager.collide(self._city_manager, data, fcl.defaultCollisionCallback)
        index = {id(g): i for i, g in enumerate(geoms)}
        out = np.zeros(len(pts), dtype=bool)
        for c in data.result.contacts:  # contacts, not agents
            i = index.get(id(c.o1), index.get(id(c.o2)))
            if i is not None:
                out[i] = True
        return out
