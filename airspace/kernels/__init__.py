"""numba kernels (pure functions on arrays); importing the package sets up their cache."""

from airspace import _jit_cache

_jit_cache.install()  # before any kernel module asks numba for a cache
