"""Generational entity ids.

An id is one ``int64``: ``generation << 32 | index``. Indices are reused from a free list with the
generation bumped, so a stale id is detected (:class:`StaleEntityError`) instead of silently naming
a newer agent. Ids are allocated in increasing index order from the free list (lowest first), so
the sequence of ids depends only on the sequence of spawns and despawns.
"""

from __future__ import annotations

import numpy as np

from airspace.errors import StaleEntityError

INDEX = np.int64(0xFFFFFFFF)
_GEN_SHIFT = np.int64(32)


class Entities:
    """Allocator of generational ids and the id -> row map of one table."""

    def __init__(self, capacity: int = 64) -> None:
        self.generation = np.zeros(capacity, np.int64)
        self.row = np.full(capacity, -1, np.int64)  # -1: index not alive
        self._free = np.zeros(0, np.int64)  # sorted free indices
        self._next = 0  # indices [next, capacity) never used

    def allocate(self, n: int) -> np.ndarray:
        """Return ``n`` fresh ids (reused indices first, lowest index first)."""
        reuse, self._free = self._free[:n], self._free[n:]
        k = n - reuse.size
        if self._next + k > self.generation.size:
            new = max(self._next + k, self.generation.size * 3 // 2)
            self.generation = np.concatenate(
                [self.generation, np.zeros(new - self.generation.size, np.int64)]
            )
            self.row = np.concatenate([self.row, np.full(new - self.row.size, -1, np.int64)])
        idx = np.concatenate([reuse, np.arange(self._next, self._next + k, dtype=np.int64)])
        self._next += k
        return (self.generation[idx] << _GEN_SHIFT) | idx

    def free(self, eids: np.ndarray) -> None:
        """Release ``eids``; their indices get a new generation when reused."""
        idx = np.asarray(eids, np.int64) & INDEX
        self.generation[idx] += 1
        self.row[idx] = -1
        self._free = np.union1d(self._free, idx)

    def alive(self, eids: np.ndarray) -> np.ndarray:
        """(k,) bool: which ids still name a live entity."""
        eids = np.asarray(eids, np.int64)
        idx = eids & INDEX
        if not self.generation.size:
            return np.zeros(idx.shape, bool)
        # clipped reads (no masked gathers): out-of-range indices are cut by the first term
        gen = self.generation.take(idx, mode="clip")
        live = self.row.take(idx, mode="clip") >= 0
        return (idx < self.generation.size) & (gen == (eids >> _GEN_SHIFT)) & live

    def rows(self, eids: np.ndarray) -> np.ndarray:
        """Rows of live ids; raises :class:`StaleEntityError` naming the first stale one."""
        eids = np.asarray(eids, np.int64)
        ok = self.alive(eids)
        if not ok.all():
            raise StaleEntityError(f"entity {int(eids[~ok][0])} is not alive")
        return self.row[eids & INDEX]
