"""airspace: a traffic-scale urban airspace simulator.

Helicopters fly among 3D building meshes; each sees only what its sensors can (line of sight
through the city), and steers with a pluggable guidance law.
"""

from __future__ import annotations

from airspace import _numba_cache

__version__ = "0.1.0"
_numba_cache.ensure()  # before any kernel module asks numba for a cache
__all__ = [
    "Result",
    "Simulation",
    "__version__",
    "conflicts_for_pairs",
    "cpa",
    "detect_conflicts",
    "load",
    "pairs_within",
    "run",
]


def __getattr__(name: str):
    # Lazy: importing airspace must not compile numba kernels.
    if name in ("cpa", "detect_conflicts", "conflicts_for_pairs", "pairs_within"):
        from airspace.kernels import api

        return getattr(api, name)
    if name in ("load", "run", "Simulation", "Result"):
        from airspace import api as _api

        return getattr(_api, name)
    raise AttributeError(f"module 'airspace' has no attribute {name!r}")
