"""The sensor seam: one SENSE system per sensor, one merge into the tracks.

A sensing step runs, at ``rates.sense_every_s``:

1. ``sense_candidates``: for every agent, the ``TRACK_K`` nearest aircraft within the longest
   air-to-air reach of any sensor of its type (a k-nearest grid search), as directed pairs in the
   :class:`Candidates` resource;
2. one system per sensor (the modules of :data:`SENSORS`): each decides which candidate pairs it
   observes this step and writes what it observed (observer, target, source, position,
   velocity, priority, intent, time) into its own channel of the :class:`Observations` buffer;
3. :func:`merge_observations`: the observations of all sensors, in one
   order, folded into each agent's track slots with the per-source last-seen and timeout state
   of ``airspace.kernels.sensing.merge_tracks``.

A sensor is a module with a :class:`Sensor` named ``SENSOR``: its source index (bit ``1 << index``
of ``tracks.source``; one per-source column of the track table each), its system, its own
observation channel (a :class:`Channel` resource type), its parameter table (a resource built
from the scenario), its reach (the candidate search range, per aircraft type), its track timeout
per type and whether its observations identify the aircraft (carry its priority). Adding one is
a new module here and its name in :data:`SENSORS`; the runner, the merge and the other sensors
stay as they are. :func:`build` adds the sensing resources and systems to the World (the
``Sensing`` feature calls it).

:class:`Weather` is a resource read by the sensors at every step (the visual sensor's range is
limited by ``visibility_m``), so a system or a user may change it during a run.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from airspace.components import N_SOURCES, TRACK_K, Agent, Kinematics, TrackSlots
from airspace.ecs.schedule import Phase, system
from airspace.kernels import sensing
from airspace.kernels.api import nearest_within
from airspace.systems.resources import EventLog

#: Sensor modules of this package, in source-index order.
SENSORS = ("visual", "transponder", "radar", "remote_id")


@dataclass
class Weather:
    """Meteorological conditions the sensors read at every step."""

    visibility_m: float


@dataclass
class Candidates:
    """This sensing step's candidate pairs: each agent's K nearest aircraft within reach.

    Directed pairs, ordered by owner row, then distance, then the other's row; rows are those of
    the fleet table at ``t_s``.
    """

    t_s: float = -np.inf
    owner: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    other: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    dist: np.ndarray = field(default_factory=lambda: np.zeros(0))  # 3-D [m]


class Channel:
    """One sensor's observations of this sensing step (a resource; each sensor has its own
    subclass, so sensors never share what they write).

    Parallel arrays: ``owner``/``other`` fleet rows, ``dist`` [m] (the candidate distance, the
    merge's order), ``t_s`` the time of the observation, ``pos`` (c, 3) [m], ``vel`` (c, 3)
    [m/s], ``prio`` int8, ``intent`` int16; the source is the sensor's. ``cand``: the index of
    each observation's pair in this step's :class:`Candidates` (None: not given), which lets the
    merge order the observations by one stable integer sort instead of a four-key sort.
    """

    def __init__(self) -> None:
        self.data: dict[str, np.ndarray] | None = None
        self.cand: np.ndarray | None = None

    def put(
        self,
        owner: np.ndarray,
        other: np.ndarray,
        dist: np.ndarray,
        t_s: float | np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        prio: np.ndarray | None = None,
        intent: np.ndarray | None = None,
        cand: np.ndarray | None = None,
    ) -> None:
        """Record this step's observations (replaces the previous ones)."""
        c = owner.size
        self.cand = None if cand is None else np.asarray(cand, np.int64)
        self.data = {
            "owner": np.asarray(owner, np.int64),
            "other": np.asarray(other, np.int64),
            "dist": np.asarray(dist, np.float64),
            "t_s": np.broadcast_to(np.asarray(t_s, np.float64), (c,)),
            "pos": np.asarray(pos, np.float64).reshape(c, 3),
            "vel": np.asarray(vel, np.float64).reshape(c, 3),
            "prio": np.zeros(c, np.int8) if prio is None else np.asarray(prio, np.int8),
            "intent": np.zeros(c, np.int16) if intent is None else np.asarray(intent, np.int16),
        }


@dataclass
class Observations:
    """The observation buffer: the channel type of each source index of the run."""

    channels: dict[int, type] = field(default_factory=dict)

    def take(self, resources) -> dict[str, np.ndarray]:
        """All channels as one set of arrays (with ``src``, the source bits), then clear them.

        Ordered by owner row, distance, other row, source index: so the observations of one
        pair by several sensors are adjacent, and the order does not depend on which sensor
        ran first.
        """
        out, order = self.take_unordered(resources)
        return {k: v[order] for k, v in out.items()}

    def take_unordered(self, resources) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """:meth:`take` as the channels' arrays concatenated and the order that sorts them."""
        chans, cands = [], []
        for b, typ in sorted(self.channels.items()):
            ch = resources[typ]
            if ch.data is not None and ch.data["owner"].size:
                chans.append((b, ch.data))
                cands.append(ch.cand)
            ch.data = ch.cand = None
        if not chans:
            z = np.zeros(0, np.int64)
            return {"owner": z, "other": z, "dist": np.zeros(0), "t_s": np.zeros(0),
                    "pos": np.zeros((0, 3)), "vel": np.zeros((0, 3)), "prio": z.astype(np.int8),
                    "intent": z.astype(np.int16), "src": z.astype(np.int8)}, z  # fmt: skip
        out = {k: np.concatenate([ch[k] for _, ch in chans]) for k in chans[0][1]}
        b = np.concatenate([np.full(ch["owner"].size, b, np.int8) for b, ch in chans])
        if all(c is not None for c in cands):
            # The candidates are ordered by (owner, distance, other) with no two alike, so their
            # index is that order; a stable sort keeps the source order within a pair (the
            # channels are concatenated by source); the indices are small integers, so the
            # stable sort is a counting sort.
            keys = np.concatenate(cands)
            order = np.empty(keys.size, np.int64)
            if not sensing.stable_counting_order(keys, order):
                order = np.argsort(keys, kind="stable")
        else:
            order = np.lexsort((b, out["other"], out["dist"], out["owner"]))
        out["src"] = (np.int8(1) << b).astype(np.int8)
        return out, order


@dataclass(frozen=True)
class Sensor:
    """One sensor: its source, its SENSE system and its per-type parameters.

    ``reach(scenario, weather)`` gives (types,) the air-to-air range the candidate search must
    cover for aircraft of each type (0: the type has no such sensor); ``timeout(scenario)``
    (types,) how long a track keeps this source after its last observation [s].
    ``identifies``: observations carry the aircraft's priority (a primary radar does not).
    """

    name: str
    index: int  # source index b: bit 1 << b of tracks.source, column b of the per-source state
    system: Callable
    channel: type  # its Channel subclass
    table: Callable  # table(resolved) -> its parameter resource(s), keyed by their types
    reach: Callable
    timeout: Callable
    identifies: bool = True


@functools.cache
def sensors() -> tuple[Sensor, ...]:
    """The sensors of :data:`SENSORS`, checked for distinct source indices."""
    out = tuple(importlib.import_module(f"{__name__}.{m}").SENSOR for m in SENSORS)
    idx = [s.index for s in out]
    if sorted(idx) != list(range(len(out))) or len(out) > N_SOURCES:
        raise RuntimeError(f"sensor source indices {idx} must be 0..{N_SOURCES - 1}, distinct")
    return out


def build(b) -> None:
    """Add the sensing resources and systems of a run to a ``features.WorldBuilder``: the
    candidate search, one system per sensor the scenario equips, the merge (at the sensing
    rate)."""
    scn = b.scenario
    every = scn.rates.sense_every_s
    used = used_sensors(scn)
    b.insert(Weather(scn.weather.visibility_m))
    b.insert(Candidates())
    b.insert(_Reach(scn))
    b.insert(Observations({s.index: s.channel for s in used}))
    b.insert(source_table(scn))
    b.add_system(sense_candidates, every)
    for s in used:
        b.insert(s.channel())
        res = s.table(b.resolved)
        for r in res if isinstance(res, tuple) else (res,):
            b.insert(r)
        b.add_system(s.system, every)
    names = tuple(s.system.__system__.name for s in used)
    chans = frozenset(s.channel for s in used)
    spec = merge_observations.__system__

    def merge(world) -> None:
        merge_observations(world)

    merge.__system__ = replace(spec, after=spec.after + names, res_writes=spec.res_writes | chans)
    b.add_system(merge, every)


def used_sensors(scenario) -> list[Sensor]:
    """The sensors a scenario equips: visual and transponder always, the others where an
    aircraft type carries them."""
    w = Weather(scenario.weather.visibility_m)
    return [s for s in sensors() if s.index < 2 or np.any(s.reach(scenario, w) > 0)]


def reach(scenario, w: Weather) -> np.ndarray:
    """(types,) the longest air-to-air reach of any sensor of each aircraft type [m]."""
    r = np.zeros(len(scenario.aircraft_types))
    for s in sensors():
        r = np.maximum(r, s.reach(scenario, w))
    return r


@dataclass
class _Reach:
    """:func:`reach` for the weather it was computed in."""

    scenario: object
    visibility_m: float = np.nan
    by_type: np.ndarray | None = None


@system(
    Phase.SENSE,
    after=("announce_departures", "update_floor", "building_clearance"),
    reads={"kinematics.pos", "agent.actype", Weather},
    writes={Candidates, _Reach},
)
def sense_candidates(world) -> None:
    """The ``TRACK_K`` nearest aircraft of every agent within its type's longest reach."""
    f = world.fleet
    n = f.n
    cand = world.resources[Candidates]
    cand.t_s = world.clock.t_s
    if n == 0:
        cand.owner = cand.other = np.zeros(0, np.int64)
        cand.dist = np.zeros(0)
        return
    w = world.resources[Weather]
    memo = world.resources[_Reach]
    if memo.visibility_m != w.visibility_m:  # the weather changed: the visual reach with it
        memo.visibility_m, memo.by_type = w.visibility_m, reach(memo.scenario, w)
    by_type = memo.by_type
    k, a = f.view(Kinematics), f.view(Agent)
    r_max = float(by_type[a.actype.astype(np.int64)].max())
    nb_idx, nb_d = nearest_within(k.pos, r_max, TRACK_K)  # the grid's one cell-size rule
    found = nb_idx >= 0  # (row-major: by owner, then distance)
    if found.all():  # every agent has its K: the tables read as they lie
        cand.owner = np.repeat(np.arange(n), TRACK_K)
        cand.other, cand.dist = nb_idx.ravel(), nb_d.ravel()
    else:
        cand.owner, cand.other, cand.dist = np.nonzero(found)[0], nb_idx[found], nb_d[found]


def broadcast_phase(eid: np.ndarray, period: np.ndarray, salt: int) -> np.ndarray:
    """Each aircraft's own phase in ``[0, period)`` of a periodic emission, from its entity id.

    ``salt`` makes the phases of different emitters of one aircraft independent.
    """
    h = eid.astype(np.uint64) * np.uint64(salt) >> np.uint64(11)
    return h.astype(np.float64) / float(1 << 53) * period


def emits_now(t: float, dt_sense: float, phase: np.ndarray, period: np.ndarray) -> np.ndarray:
    """Whether an emission (period ``period``, phase ``phase``) fell within ``(t - dt_sense, t]``:
    a sensing step hears those (every step, when the period is not longer than the step)."""
    since = np.mod(t - phase, period)
    return (since < dt_sense) | (period <= dt_sense)


def clear_line(city, pos: np.ndarray, owner: np.ndarray, other: np.ndarray, ok: np.ndarray):
    """``ok`` with the pairs whose line of sight a building blocks removed (one Embree call)."""
    if city.building_count:
        if hasattr(city, "occluded_pairs"):  # the same test, without gathering the ends
            return city.occluded_pairs(pos, owner, other, ok)
        q = np.flatnonzero(ok)
        if q.size:
            ok[q] &= ~city.occluded(pos[owner[q]], pos[other[q]])
    return ok


@dataclass(frozen=True)
class SourceTable:
    """Per aircraft type and source: the track timeout [s]; the identifying sources' bits.

    Only the sources up to the highest one the scenario equips are merged (``timeout`` has that
    many columns): a scenario without radar or Remote ID merges two sources, as before they
    existed.
    """

    timeout: np.ndarray  # (types, sources merged <= N_SOURCES)
    ident: int


def source_table(scn) -> SourceTable:
    used = used_sensors(scn)
    # a source no sensor feeds times out at once (a never-observed source is never alive)
    timeout = np.zeros((len(scn.aircraft_types), 1 + max(s.index for s in used)))
    ident = 0
    for s in used:
        timeout[:, s.index] = s.timeout(scn)
        ident |= (1 << s.index) if s.identifies else 0
    assert timeout.shape[1] <= N_SOURCES
    return SourceTable(timeout, ident)


@system(
    Phase.SENSE,
    reads={"kinematics.*", "agent.*", SourceTable},
    writes={"trk.*", EventLog, Observations},
)
def merge_observations(world) -> None:
    """Fold every sensor's observations of this step into the track slots (one kernel call).

    It reads the observation channel of every sensor of the run (the seam adds them to its
    declared reads when it schedules it)."""
    f = world.fleet
    n = f.n
    obs, order = world.resources[Observations].take_unordered(world.resources)
    if n == 0:
        return
    t = world.clock.t_s
    k, a = f.view(Kinematics), f.view(Agent)
    sources = world.resources[SourceTable]
    owner, other = obs["owner"], obs["other"]  # in the channels' order; merged in ``order``
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(owner, minlength=n), out=ptr[1:])
    tk = f.view(TrackSlots)
    alive = f.entities.alive(tk.other.ravel()).reshape(tk.other.shape)
    fresh = np.zeros(other.size, bool)
    sensing.merge_tracks(
        t,
        ptr,
        order,
        f.eid[other],
        obs["t_s"],
        obs["pos"],
        obs["vel"],
        obs["src"],
        a.cooperative[other],
        obs["prio"],
        obs["intent"],
        sources.ident,
        k.pos,
        np.ascontiguousarray(sources.timeout[a.actype.astype(np.int64)]),
        alive,
        tk.other,
        tk.pos,
        tk.vel,
        tk.t_obs,
        tk.source,
        tk.coop,
        tk.prio,
        tk.intent,
        tk.t_src,
        tk.pos_src,
        tk.vel_src,
        tk.prio_src,
        tk.intent_src,
        fresh,
    )
    if fresh.any():
        first = order[fresh]
        own = owner[first]
        oth = other[first]
        rel = k.pos[oth] - k.pos[own]
        world.resources[EventLog].add(
            t,
            "detection",
            f.eid[own],
            f.eid[oth],
            d_h=np.hypot(rel[:, 0], rel[:, 1]),
            d_v=np.abs(rel[:, 2]),
            pos=k.pos[own],
        )
