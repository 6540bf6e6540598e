"""Struct-of-arrays storage for one kind of entity (the fleet).

One array per column, live rows ``[0, n)``, amortised 1.5x growth, despawn by stable compaction
in place (survivors keep their relative order, so results never depend on deletion patterns).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import SimpleNamespace

import numpy as np

from airspace.ecs.column import Col
from airspace.ecs.entity import INDEX, Entities
from airspace.kernels.compact import byte_rows, compact_rows


class Table:
    """Struct of arrays: one array per column ``owner.field``, row r = one agent in every array."""

    def __init__(self, components: Iterable[type], capacity: int = 64) -> None:
        self.entities, self.n = Entities(capacity), 0
        self._eid = np.zeros(capacity, np.int64)
        self.spec: dict[str, Col] = {}
        self._data: dict[str, np.ndarray] = {}
        # Live views are cached until the next structural change (spawn, despawn, growth):
        # systems take many views per step, and building them is most of their Python cost.
        self._version = 0
        self._views: dict[str, tuple[int, object]] = {}
        self._rows: list | None = None  # byte views of the arrays for despawn (None: to make)
        for comp in components:
            self.add_columns(comp.__key__, comp.__columns__)

    def add_columns(self, owner: str, specs: Mapping[str, Col]) -> None:
        """Add columns ``owner.field``: components, and the per-agent state plugins declare."""
        for field, spec in specs.items():
            key = f"{owner}.{field}"
            if key in self.spec:
                raise KeyError(f"column {key!r} declared twice")
            self.spec[key] = spec
            self._data[key] = np.full((self._eid.size, *spec.shape), spec.default, spec.dtype)
        self._version += 1
        self._rows = None

    @property
    def eid(self) -> np.ndarray:
        """(n,) int64 entity ids of the live rows."""
        return self._eid[: self.n]

    def column(self, key: str) -> np.ndarray:
        """Live view ``[:n]`` of one column: writes go straight to storage."""
        hit = self._views.get(key)
        if hit is not None and hit[0] == self._version:
            return hit[1]
        v = self._data[key][: self.n]
        self._views[key] = (self._version, v)
        return v

    def view(self, comp: type) -> SimpleNamespace:
        """Live views of every column of a component (valid until the next sync point)."""
        key = "@" + comp.__key__
        hit = self._views.get(key)
        if hit is None or hit[0] != self._version:
            cols = {f: self.column(f"{comp.__key__}.{f}") for f in comp.__columns__}
            hit = self._views[key] = (self._version, cols)
        return SimpleNamespace(**hit[1])  # a fresh namespace: rebinding a name stays local

    def spawn(self, n: int, init: Mapping[str, np.ndarray]) -> np.ndarray:
        """Append ``n`` rows initialised from ``init`` (others get defaults); return their ids."""
        unknown = set(init) - set(self.spec)
        if unknown:
            raise KeyError(f"unknown columns {sorted(unknown)}")
        self.reserve(self.n + n)
        lo, hi = self.n, self.n + n
        eids = self.entities.allocate(n)
        self._eid[lo:hi] = eids
        for key, spec in self.spec.items():
            self._data[key][lo:hi] = init[key] if key in init else spec.default
        self.entities.row[eids & INDEX] = np.arange(lo, hi)
        self.n = hi
        self._version += 1
        return eids

    def despawn_rows(self, rows: np.ndarray) -> None:
        """Remove ``rows`` by stable compaction (once per step, at a sync point)."""
        if rows.size == 0:
            return
        keep = np.ones(self.n, bool)
        keep[rows] = False
        at = np.flatnonzero(~keep)  # sorted, distinct
        gone = self._eid[at]
        m = self.n - at.size
        # in place: only the rows after the first removed one move (no copy of the table)
        if self._rows is None:  # the row views of the arrays, until they are replaced
            self._rows = [byte_rows(a) for a in (self._eid, *self._data.values())]
        for arr, rv in zip((self._eid, *self._data.values()), self._rows, strict=True):
            compact_rows(arr, at, self.n, rv)
        self.entities.free(gone)
        self.n = m
        self._version += 1
        self.entities.row[self._eid[:m] & INDEX] = np.arange(m)

    def reserve(self, size: int) -> None:
        """Room for ``size`` rows without growing (the rows' pages are taken when written)."""
        if size <= (cap := self._eid.size):
            return
        new = max(size, cap * 3 // 2)  # amortised growth, not a reallocation per spawn
        self._version += 1
        self._rows = None
        self._eid = np.concatenate([self._eid, np.zeros(new - cap, np.int64)])
        for key, arr in self._data.items():
            # rows from n on are never read: spawn writes every column of the rows it adds, so
            # the new rows are left unwritten here (their pages are touched once, by spawn)
            grown = np.empty((new, *arr.shape[1:]), arr.dtype)
            grown[:cap] = arr
            self._data[key] = grown
