"""The geometry service every part of airspace talks to: one interface, several backends.

The engine, the sensors and guidance plugins (through ``PluginContext.city``) only ever call
these methods, always with whole batches (k segments or rays at once, never one at a time).
Backends: Embree through ``embreex`` (default), pure numpy (fallback, slow, correct), python-fcl
(clearance and collision, at low rates). Units SI, city frame (x east, y north, z up).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


class Geometry(Protocol):
    """Read-only queries against the buildings of one city."""

    #: (2, 3) lower and upper corner of the world's extent [m].
    bounds: F64
    #: (h, 3) helipad positions (rooftop or ground) [m]; may be empty.
    helipads: F64

    def occluded(self, a: F64, b: F64) -> NDArray[np.bool_]:
        """Whether the segment from ``a[i]`` to ``b[i]`` hits a building; (k, 3), (k, 3) -> (k,)."""
        ...

    def ray_distance(self, origins: F64, dirs: F64, tmax: float | F64) -> F64:
        """Distance to the first building along unit ``dirs`` from ``origins``, up to ``tmax``.

        (k, 3), (k, 3), scalar or (k,) -> (k,); ``inf`` where nothing is hit within ``tmax``.
        """
        ...

    def inside(self, points: F64) -> NDArray[np.bool_]:
        """Whether each point (k, 3) is inside a building -> (k,)."""
        ...

    def roof_height(self, xy: F64, radius_m: float = 0.0) -> F64:
        """Highest rooftop within ``radius_m`` of each point (k, 2) -> (k,) [m]; 0 where none."""
        ...

    def max_height_along(self, a_xy: F64, b_xy: F64, radius_m: float = 0.0) -> F64:
        """Highest rooftop within ``radius_m`` of each 2-D segment (k, 2), (k, 2) -> (k,) [m]."""
        ...

    def sample_free_points(self, rng: np.random.Generator, n: int, margin_m: float = 0.0) -> F64:
        """``n`` ground points (n, 2) inside the extent and at least ``margin_m`` from buildings."""
        ...
