"""Where numba caches the compiled kernels, with a fallback when that place is not writable.

airspace's kernels are cached in a user folder (:mod:`airspace._jit_cache`), or in
``NUMBA_CACHE_DIR`` when that is set, or next to the sources (``__pycache__``) when the user
folder cannot be written. A read-only ``NUMBA_CACHE_DIR``, or no writable place at all (a shared
install run by another user without a home folder), would make every ``cache=True`` kernel fail
with "cannot cache function". Before any kernel is defined, :func:`ensure` checks the place and
otherwise points numba at a writable fallback folder (or a fresh temporary one), with one
warning.
"""

from __future__ import annotations

import logging
import os
import sys
import tempfile
from pathlib import Path

log = logging.getLogger("airspace")

#: the package folders whose modules define cached kernels
_KERNEL_DIRS = ("kernels", "city")


def writable(folder: Path | str) -> bool:
    """Whether ``folder`` exists (or can be made) and takes a new file."""
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def _fallbacks() -> list[Path]:
    from airspace import _jit_cache

    uid = os.getuid() if hasattr(os, "getuid") else "user"
    tmp = Path(tempfile.gettempdir()) / f"airspace-numba-{uid}"
    return [Path(_jit_cache.cache_root()), tmp]


def ensure() -> str | None:
    """Make sure numba has a writable cache; return the fallback folder chosen, if any."""
    configured = os.environ.get("NUMBA_CACHE_DIR")
    if configured:
        if writable(configured):
            return None
        why = f"NUMBA_CACHE_DIR={configured} is not writable"
    else:
        from airspace import _jit_cache

        user = _jit_cache.cache_root()
        if writable(user):
            return None  # airspace's cache locator keeps the kernels there
        pkg = Path(__file__).parent
        if all(writable(pkg / d / "__pycache__") for d in _KERNEL_DIRS):
            return None
        why = f"neither {user} nor the install folder {pkg} is writable"
    for cand in _fallbacks():
        if writable(cand):
            chosen = str(cand)
            break
    else:
        chosen = tempfile.mkdtemp(prefix="airspace-numba-")  # this process only
    os.environ["NUMBA_CACHE_DIR"] = chosen
    if "numba" in sys.modules:  # already imported: numba read the variable at import
        from numba.core import config

        config.CACHE_DIR = chosen
    log.warning("numba cache: %s; compiled kernels are cached in %s instead", why, chosen)
    return chosen
