"""Resources shared by the systems of one run (singletons in ``World.resources``, keyed by type).

Each is small and owned by one feature (see ``airspace.features``); systems declare the ones
they read and write (``@system(reads={EventLog}, ...)``). Besides the ones here: the city
(:class:`airspace.city.city.City`), the scenario sections :class:`~airspace.config.schema.Run`,
:class:`~airspace.config.schema.Rates`, :class:`~airspace.config.schema.Separation` and
:class:`~airspace.config.schema.CourseKeeping` (the validated models themselves), the demand
(``systems.traffic.Demand``), the guidance slots (``systems.slots.GuidanceSlots``), the
recorder (``systems.record.Recorder``) and what optional features add (timed traffic, missions).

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
class Demand:
    """Pending departures: which (fleet, slot, flight) spawns at the next SPAWN phase."""

    fleet: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    slot: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    flight: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    warm: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    share_of_slot: list[np.ndarray] = field(default_factory=list)  # per fleet: slot -> plugin
    pools: list[np.ndarray] = field(default_factory=list)  # per fleet: (P, 2) endpoints
    # first state of every flight not managed by a mission controller (for
    # traffic.unimpeded_flights):
    # column -> list of per-step chunks (eid, pos, vel, heading, wp, idx, n, and the envelope)
    first_states: dict[str, list[np.ndarray]] = field(default_factory=dict)
    # per fleet: (sorted flight keys, rooftop maxima along their legs) of the flights that wait
    # to depart (a pure function of the flight, so a wait does not query the city again)
    corridor: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    # per fleet: (flight keys of the random-route flights that wait, in order; which of them
    # wait at their origin; the plan arrays of those) (a cold plan is a pure function of the
    # flight: drawn once, not every step)
    plans: dict[int, tuple[np.ndarray, np.ndarray, tuple]] = field(default_factory=dict)
    # (keys of the waiting departures, in order; for each, the place among them of an earlier
    # one it was in loss of separation with at the previous step, or -1)
    # (``traffic._known_blocked``)
    blocked: tuple[np.ndarray, np.ndarray] = field(
        default_factory=lambda: (np.zeros(0, np.int64), np.zeros(0, np.int64))
    )

    def corridor_top(self, fi, slot, flight, compute) -> np.ndarray:
        """``compute(rows)`` for the flights not cached, cached values for the others."""
        key = (np.asarray(slot, np.int64) << np.int64(32)) | np.asarray(flight, np.int64)
        keys, vals = self.corridor.get(fi, (np.zeros(0, np.int64), np.zeros(0)))
        at = np.minimum(np.searchsorted(keys, key), max(keys.size - 1, 0))
        hit = (keys[at] == key) if keys.size else np.zeros(key.size, bool)
        out = np.empty(key.size)
        out[hit] = vals[at[hit]]
        miss = np.flatnonzero(~hit)
        if miss.size:
            out[miss] = compute(miss)
            k2, first = np.unique(np.concatenate([keys, key[miss]]), return_index=True)
            self.corridor[fi] = (k2, np.concatenate([vals, out[miss]])[first])
        return out

    def keep_corridor(self, fi, slot, flight) -> None:
        """Forget the cached corridors of every flight of fleet ``fi`` but these (still waiting)."""
        if fi not in self.corridor:
            return
        keys, vals = self.corridor[fi]
        if not keys.size:
            return
        if not np.size(slot):
            self.corridor[fi] = (keys[:0], vals[:0])
            return
        key = (np.asarray(slot, np.int64) << np.int64(32)) | np.asarray(flight, np.int64)
        keep = np.isin(keys, key)
        self.corridor[fi] = (keys[keep], vals[keep])

    def push(self, fleet, slot, flight, warm) -> None:
        self.fleet = np.concatenate([self.fleet, np.asarray(fleet, np.int64)])
        self.slot = np.concatenate([self.slot, np.asarray(slot, np.int64)])
        self.flight = np.concatenate([self.flight, np.asarray(flight, np.int64)])
        self.warm = np.concatenate([self.warm, np.asarray(warm, bool)])

    def pop(self):
        out = self.fleet, self.slot, self.flight, self.warm
        self.fleet, self.slot, self.flight, self.warm = (x[:0] for x in out)
        return out


@dataclass(frozen=True)
class Fleets:
    """The scenario's fleets, in order (``agent.fleet`` indexes them)."""

    specs: tuple  # tuple[schema.Fleet, ...]

    @property
    def names(self) -> list[str]:
        return [f.name for f in self.specs]


class Streams:
    """The RNG streams of the systems, each created on first use from the run seed."""

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self.streams: dict[str, np.random.Generator] = {}

    def stream(self, name: str) -> np.random.Generator:
        if name not in self.streams:
            self.streams[name] = rng_stream(self.seed, "system", name)
        return self.streams[name]


class RunStats(dict):
    """Run counters (``departures``, ``spawn_waits``), name -> number."""


class AgentRows(dict):
    """The ``agents.parquet`` rows of ended flights: column -> list of per-call chunks."""


class PhaseNames(list):
    """Flight phase id -> name (``agent.phase``); features append their own phases."""


@dataclass
class Monitor:
    """Pairs currently in loss of separation / NMAC (sorted keys), for start/end events."""

    los_keys: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    los_a: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    los_b: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    nmac_keys: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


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
    capacity_hint: int = 0  # conflict buffer for the next prediction (the last count, grown)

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


def build_types(scn) -> TypeTable:
    """Arrays of per-type parameters, in the order of ``scenario.aircraft_types``."""
    names = list(scn.aircraft_types)
    ts = [scn.aircraft_types[n] for n in names]
    vis = scn.weather.visibility_m
    arr = np.array
    return TypeTable(
        names=names,
        visual_on=arr([t.sensors.visual.enabled for t in ts], bool),
        visual_range=arr([min(t.sensors.visual.range_m, vis) for t in ts], float),
        visual_cos_half_fov=arr([np.cos(np.deg2rad(t.sensors.visual.fov_deg / 2)) for t in ts]),
        coop_tx=arr([t.sensors.cooperative.transponder for t in ts], bool),
        coop_rx=arr([t.sensors.cooperative.receiver for t in ts], bool),
        coop_range=arr([t.sensors.cooperative.range_m for t in ts], float),
        coop_dropout=arr([t.sensors.cooperative.dropout_p for t in ts], float),
        coop_period=arr([t.sensors.cooperative.update_every_s for t in ts], float),
        track_timeout=arr(
            [
                [
                    t.sensors.visual.track_timeout_s or t.sensors.track_timeout_s,
                    t.sensors.cooperative.track_timeout_s or t.sensors.track_timeout_s,
                ]
                for t in ts
            ],
            float,
        ).reshape(len(ts), 2),
        envelope={
            "accel_max": arr([t.accel_max_mps2 for t in ts], float),
            "accel_box": arr([t.accel_limit == "box" for t in ts], bool),
            "v_min": arr([t.v_min_mps for t in ts], float),
            "v_max": arr([t.v_max_mps for t in ts], float),
            "climb_max": arr([t.climb_max_mps for t in ts], float),
            "descent_max": arr([t.descent_max_mps for t in ts], float),
            "vz_accel_max": arr([t.vz_accel_max_mps2 for t in ts], float),
            "turn_rate_max": arr([np.deg2rad(t.turn_rate_max_dps) for t in ts], float),
            "radius": arr([t.radius_m for t in ts], float),
        },
    )
