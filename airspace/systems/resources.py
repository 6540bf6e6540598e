"""Resources shared by the systems of one run (singletons stored in ``World.resources``).

Everything per agent lives in the fleet table (tracks too: fixed slots per agent); these hold
what is per *pair* (encounters) or per *run* (lookup tables, events, RNG streams). Pairs are
keyed by one ``int64``:
``owner_index << 32 | other_index`` (entity indices, not rows), so merging the pairs of two
steps is a sort, never a Python loop.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from airspace.ecs.entity import INDEX


def pair_key(a_eid: np.ndarray, b_eid: np.ndarray) -> np.ndarray:
    """(k,) int64 keys of ordered pairs of entity ids (their indices)."""
    return ((np.asarray(a_eid, np.int64) & INDEX) << np.int64(32)) | (np.asarray(b_eid) & INDEX)


def rng_stream(seed: int, *names: str | int) -> np.random.Generator:
    """A generator keyed by ``(seed, names)``: adding a stream never perturbs another."""
    key = tuple(zlib.crc32(n.encode()) if isinstance(n, str) else int(n) for n in names)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


@dataclass
class TypeTable:
    """Per aircraft type parameters as arrays indexed by ``agent.actype``."""

    names: list[str]
    visual_on: np.ndarray
    visual_range: np.ndarray  # already limited by the weather visibility [m]
    visual_cos_half_fov: np.ndarray
    coop_tx: np.ndarray
    coop_rx: np.ndarray
    coop_range: np.ndarray
    coop_dropout: np.ndarray
    coop_period: np.ndarray  # transponder broadcast period [s]
    track_timeout: np.ndarray  # (types, 2) per source: visual, cooperative [s]
    envelope: dict[str, np.ndarray]  # envelope column -> (types,) values


@dataclass
class EventLog:
    """Events of the run as growing column chunks (one array per step, never a Python row)."""

    chunks: dict[str, list[np.ndarray]] = field(
        default_factory=lambda: {
            k: []
            for k in (
                "t_s",
                "kind",
                "agent_a",
                "agent_b",
                "d_h_m",
                "d_v_m",
                "x_m",
                "y_m",
                "z_m",
                "mode",
            )
        }
    )
    kinds: list[str] = field(default_factory=list)
    modes: list[str] = field(default_factory=lambda: [""])

    def kind_id(self, kind: str) -> int:
        if kind not in self.kinds:
            self.kinds.append(kind)
        return self.kinds.index(kind)

    def add(
        self,
        t_s: float,
        kind: str,
        a: np.ndarray,
        b: np.ndarray | None = None,
        d_h: np.ndarray | None = None,
        d_v: np.ndarray | None = None,
        pos: np.ndarray | None = None,
        mode: np.ndarray | None = None,
    ) -> None:
        """Append k events of one kind; missing columns are filled with -1 / NaN."""
        k = len(a)
        if k == 0:
            return
        nan = np.full(k, np.nan)
        c = self.chunks
        c["t_s"].append(np.full(k, t_s))
        c["kind"].append(np.full(k, self.kind_id(kind), np.int16))
        c["agent_a"].append(np.asarray(a, np.int64))
        c["agent_b"].append(np.full(k, -1, np.int64) if b is None else np.asarray(b, np.int64))
        c["d_h_m"].append(nan if d_h is None else np.asarray(d_h, float))
        c["d_v_m"].append(nan if d_v is None else np.asarray(d_v, float))
        p = np.full((k, 3), np.nan) if pos is None else np.asarray(pos, float)
        c["x_m"].append(p[:, 0])
        c["y_m"].append(p[:, 1])
        c["z_m"].append(p[:, 2])
        c["mode"].append(np.zeros(k, np.int16) if mode is None else np.asarray(mode, np.int16))

    def count(self, kind: str) -> int:
        if kind not in self.kinds:
            return 0
        kid = self.kinds.index(kind)
        return int(sum(int((c == kid).sum()) for c in self.chunks["kind"]))

    def columns(self) -> dict[str, np.ndarray]:
        out = {}
        for k, parts in self.chunks.items():
            if parts:
                out[k] = np.concatenate(parts)
            else:
                out[k] = np.zeros((0,), np.float64 if k.endswith("_m") or k == "t_s" else np.int64)
        return out


@dataclass
class EncounterStore:
    """Open encounters keyed by unordered pair, and the closed ones as column chunks."""

    key: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    a: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    b: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    t_start: np.ndarray = field(default_factory=lambda: np.zeros(0))
    t_last: np.ndarray = field(default_factory=lambda: np.zeros(0))
    min_dh: np.ndarray = field(default_factory=lambda: np.zeros(0))
    min_dv: np.ndarray = field(default_factory=lambda: np.zeros(0))
    min_d3: np.ndarray = field(default_factory=lambda: np.zeros(0))
    los: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    nmac: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    closed: dict[str, list[np.ndarray]] = field(default_factory=dict)

    FIELDS = ("key", "a", "b", "t_start", "t_last", "min_dh", "min_dv", "min_d3", "los", "nmac")

    def touch(
        self,
        t: float,
        a: np.ndarray,
        b: np.ndarray,
        dh: np.ndarray,
        dv: np.ndarray,
        los: np.ndarray,
        nmac: np.ndarray,
    ) -> None:
        """Open or update encounters of unordered pairs (a < b by eid)."""
        if a.size == 0:
            return
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = pair_key(lo, hi)
        key, first = np.unique(key, return_index=True)
        lo, hi, dh, dv, los, nmac = (x[first] for x in (lo, hi, dh, dv, los, nmac))
        d3 = np.hypot(dh, dv)
        if self.key.size:
            pos_c = np.minimum(np.searchsorted(self.key, key), self.key.size - 1)
            found = self.key[pos_c] == key
        else:
            pos_c, found = np.zeros(key.size, np.int64), np.zeros(key.size, bool)
        i = pos_c[found]
        self.t_last[i] = t
        self.min_dh[i] = np.minimum(self.min_dh[i], dh[found])
        self.min_dv[i] = np.minimum(self.min_dv[i], dv[found])
        self.min_d3[i] = np.minimum(self.min_d3[i], d3[found])
        self.los[i] |= los[found]
        self.nmac[i] |= nmac[found]
        new = ~found
        if new.any():
            merged = {
                "key": key[new],
                "a": lo[new],
                "b": hi[new],
                "t_start": np.full(new.sum(), t),
                "t_last": np.full(new.sum(), t),
                "min_dh": dh[new],
                "min_dv": dv[new],
                "min_d3": d3[new],
                "los": los[new],
                "nmac": nmac[new],
            }
            allkey = np.concatenate([self.key, merged["key"]])
            order = np.argsort(allkey, kind="stable")
            for f in self.FIELDS:
                setattr(self, f, np.concatenate([getattr(self, f), merged[f]])[order])

    def close(self, stale: np.ndarray) -> None:
        """Move encounters flagged ``stale`` (bool, aligned) to the closed list."""
        if not stale.any():
            return
        for f in self.FIELDS:
            arr = getattr(self, f)
            self.closed.setdefault(f, []).append(arr[stale])
            setattr(self, f, arr[~stale])

    def columns(self) -> dict[str, np.ndarray]:
        out: dict[str, Any] = {}
        for f in self.FIELDS:
            parts = self.closed.get(f, [])
            out[f] = np.concatenate(parts) if parts else getattr(self, f)[:0]
        return out
