"""In-place stable compaction of table rows (numba): the survivors move down, in order.

Kernels are pure: arrays in, arrays changed in place, no World or config.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _compact(buf, gone, n):
    """Rows ``[0, n)`` of ``buf`` (rows, width) without the sorted rows ``gone``, moved down
    in place in their order; rows from ``n - gone.size`` on are left as they were."""
    dst = gone[0]
    j = 0
    w = buf.shape[1]
    for src in range(gone[0], n):
        if j < gone.size and src == gone[j]:
            j += 1
            continue
        for t in range(w):  # dst < src: a forward copy never overwrites a row still to move
            buf[dst, t] = buf[src, t]
        dst += 1


def byte_rows(arr: np.ndarray) -> np.ndarray | None:
    """A (rows, width) view of a C-contiguous ``arr`` (rows first) as 8-byte words, or bytes
    where a row is not a whole number of words; None for other layouts."""
    if not arr.flags.c_contiguous:
        return None
    rows = arr.shape[0]
    nbytes = arr.itemsize * (arr.size // rows if rows else 0)
    flat = arr.reshape(rows, -1).view(np.uint8) if arr.ndim > 1 else arr.view(np.uint8)
    flat = flat.reshape(rows, nbytes)
    return flat.view(np.uint64) if nbytes % 8 == 0 else flat


def compact_rows(arr: np.ndarray, gone: np.ndarray, n: int, rows: np.ndarray | None = None) -> None:
    """``arr[:n - len(gone)] = arr[:n][keep]`` in place, for ``gone`` the sorted distinct rows
    removed (non-empty); only the rows after the first removed one move. ``rows``: the
    :func:`byte_rows` view of ``arr``, when the caller keeps it."""
    rows = byte_rows(arr) if rows is None else rows
    if rows is None:  # no byte view: the plain copy
        keep = np.ones(n, bool)
        keep[gone] = False
        arr[: n - gone.size] = arr[:n][keep]
        return
    _compact(rows, gone, n)
