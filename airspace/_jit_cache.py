"""A numba cache for airspace's kernels that survives a reinstall.

numba keeps a ``cache=True`` kernel's machine code next to its source (``__pycache__``), or under
``NUMBA_CACHE_DIR`` in a folder named after the source's absolute path. A reinstall, a new
virtual environment or a second checkout moves or wipes that folder, and the next run compiles
everything again (about half a minute of CPU). When ``NUMBA_CACHE_DIR`` is not set, airspace's
kernels are cached instead in a user folder, ``$XDG_CACHE_HOME/airspace/numba`` (default
``~/.cache/airspace/numba``), in one subfolder per module *and source content*
(``airspace.kernels.cpa-<sha256 prefix>``): the same code finds its cache wherever it is
installed, and two checkouts with different kernels do not overwrite each other's entries.
numba itself checks the source's content hash, the numba version and the CPU before it reuses
an entry, so a stale entry is never loaded.

``NUMBA_CACHE_DIR``, when set, wins (numba's own behaviour); when the user folder is not
writable, numba's default places are used. Importing this module imports numba.
"""

from __future__ import annotations

import hashlib
import os
from functools import cache

#: modules whose ``cache=True`` functions go to the user folder (their package prefixes)
PACKAGES = ("airspace",)


def cache_root() -> str:
    """The user folder for airspace's compiled kernels."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "airspace", "numba")


@cache
def _digest(path: str, mtime_ns: int, size: int) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]


def install() -> bool:
    """Put the airspace locator first in numba's list; return whether it is in place."""
    try:
        from numba.core import caching, config
    except ImportError:  # pragma: no cover - numba is a dependency
        return False
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    base = getattr(caching, "_CacheLocator", None)
    mixin = getattr(caching, "_SourceFileBackedLocatorMixin", None)
    if impl is None or base is None or mixin is None:  # pragma: no cover - other numba
        return False
    if any(getattr(c, "_airspace", False) for c in impl._locator_classes):
        return True

    class AirspaceCacheLocator(mixin, base):
        """Cache airspace's functions in the user folder, keyed by module and content."""

        _airspace = True

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            info = os.stat(py_file)
            sub = f"{py_func.__module__}-{_digest(py_file, info.st_mtime_ns, info.st_size)}"
            self._cache_path = os.path.join(cache_root(), sub)

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if config.CACHE_DIR:  # NUMBA_CACHE_DIR set: numba's own locator
                return None
            module = getattr(py_func, "__module__", None) or ""
            if module.split(".")[0] not in PACKAGES:
                return None
            return super().from_function(py_func, py_file)  # None when not writable

    impl._locator_classes.insert(0, AirspaceCacheLocator)
    return True
