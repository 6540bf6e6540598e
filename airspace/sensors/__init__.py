"""The sensor seam: one SENSE system per sensor, one merge into the tracks.

A sensing step runs, at ``rates.sense_every_s``:

1. ``sense_candidates``: for every agent, the ``TRACK_K`` nearest aircraft within the longest
   air-to-air reach of any sensor of its type (a k-nearest grid search), as directed pairs in the
   :class:`Candidates` resource;
2. one system per sensor (the modules of :data:`SENSORS`): each decides which candidate pairs it
   observes this step and writes what it observed (observer, target, source, position,
   velocity, priority, intent, time) into its own channel of the :class:`Observations` buffer;
3. ``merge_observations`` (``airspace.systems.sense``): the observations of all sensors, in one
   order, folded into each agent's track slots with the per-source last-seen and timeout state
   of ``airspace.kernels.sensing.merge_tracks``.

A sensor is a module with a :class:`Sensor` named ``SENSOR``: its source index (bit ``1 << index``
of ``tracks.source``; one per-source column of the track table each), its system, its reach (the
candidate search range, per aircraft type), its track timeout per type and whether its
observations identify the aircraft (carry its priority). Adding one is a new module here and its
name in :data:`SENSORS`; the runner, the merge and the other sensors stay as they are.

:class:`Weather` is a resource read by the sensors at every step (the visual sensor's range is
limited by ``visibility_m``), so a system or a user may change it during a run.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from airspace.components import N_SOURCES, TRACK_K, Agent, Kinematics
from airspace.ecs.schedule import Phase, system, with_rate
from airspace.kernels import sensing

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


@dataclass
class Observations:
    """What each sensor observed this sensing step, one channel per sensor (cleared by the merge).

    A channel holds parallel arrays: ``owner``/``other`` fleet rows, ``dist`` [m] (the
    candidate distance, the merge's order), ``t_s`` the time of the observation, ``pos`` (c, 3)
    [m], ``vel`` (c, 3) [m/s], ``prio`` int8, ``intent`` int16; the source is the channel's.
    """

    channels: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)

    def put(
        self,
        source: int,
        owner: np.ndarray,
        other: np.ndarray,
        dist: np.ndarray,
        t_s: float | np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        prio: np.ndarray | None = None,
        intent: np.ndarray | None = None,
    ) -> None:
        """Record the observations of source index ``source`` (replaces that channel)."""
        c = owner.size
        self.channels[source] = {
            "owner": np.asarray(owner, np.int64),
            "other": np.asarray(other, np.int64),
            "dist": np.asarray(dist, np.float64),
            "t_s": np.broadcast_to(np.asarray(t_s, np.float64), (c,)),
            "pos": np.asarray(pos, np.float64).reshape(c, 3),
            "vel": np.asarray(vel, np.float64).reshape(c, 3),
            "prio": np.zeros(c, np.int8) if prio is None else np.asarray(prio, np.int8),
            "intent": np.zeros(c, np.int16) if intent is None else np.asarray(intent, np.int16),
        }

    def take(self) -> dict[str, np.ndarray]:
        """All channels as one set of arrays (with ``src``, the source bits), then clear them.

        Ordered by owner row, distance, other row, source index: so the observations of one
        pair by several sensors are adjacent, and the order does not depend on which sensor
        ran first.
        """
        chans = [(b, ch) for b, ch in sorted(self.channels.items()) if ch["owner"].size]
        self.channels.clear()
        if not chans:
            z = np.zeros(0, np.int64)
            return {"owner": z, "other": z, "dist": np.zeros(0), "t_s": np.zeros(0),
                    "pos": np.zeros((0, 3)), "vel": np.zeros((0, 3)), "prio": z.astype(np.int8),
                    "intent": z.astype(np.int16), "src": z.astype(np.int8)}  # fmt: skip
        out = {k: np.concatenate([ch[k] for _, ch in chans]) for k in chans[0][1]}
        b = np.concatenate([np.full(ch["owner"].size, b, np.int8) for b, ch in chans])
        order = np.lexsort((b, out["other"], out["dist"], out["owner"]))
        out = {k: v[order] for k, v in out.items()}
        out["src"] = (np.int8(1) << b[order]).astype(np.int8)
        return out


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


def systems(scenario) -> list[Callable]:
    """The sensing systems of a run: candidates, one per sensor, the merge (at the sensing rate).

    Sensors with an empty reach (no aircraft type carries them) are left out.
    """
    from airspace.systems import sense

    every = scenario.rates.sense_every_s
    used = used_sensors(scenario)
    names = tuple(s.system.__system__.name for s in used)
    merge = _after(sense.merge_observations, names)
    return [with_rate(sense_candidates, every), *(with_rate(s.system, every) for s in used),
            with_rate(merge, every)]  # fmt: skip


def used_sensors(scenario) -> list[Sensor]:
    """The sensors a scenario equips: visual and transponder always, the others where an
    aircraft type carries them."""
    w = Weather(scenario.weather.visibility_m)
    return [s for s in sensors() if s.index < 2 or np.any(s.reach(scenario, w) > 0)]


def _after(fn: Callable, names: tuple[str, ...]) -> Callable:
    """A copy of system ``fn`` that also runs after ``names``."""

    def wrapped(world) -> None:
        fn(world)

    s = fn.__system__
    wrapped.__system__ = replace(s, after=s.after + names)
    return wrapped


def resource(world, cls, make: Callable):
    """The run's resource of type ``cls``, made by ``make(sim)`` on first use."""
    r = world.resources.get(cls)
    if r is None:
        from airspace.systems.sim import Sim

        r = world.resources[cls] = make(world.resources[Sim])
    return r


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


def weather(world) -> Weather:
    """The run's :class:`Weather` (from the scenario's ``weather:`` on first use)."""
    return resource(world, Weather, lambda sim: Weather(sim.scenario.weather.visibility_m))


@system(
    Phase.SENSE,
    after=("announce_departures", "update_floor", "building_clearance"),
    reads={"kinematics.pos", "agent.actype", "Weather"},
    writes={"Candidates"},
)
def sense_candidates(world) -> None:
    """The ``TRACK_K`` nearest aircraft of every agent within its type's longest reach."""
    f = world.fleet
    n = f.n
    cand = resource(world, Candidates, lambda sim: Candidates())
    cand.t_s = world.clock.t_s
    if n == 0:
        cand.owner = cand.other = np.zeros(0, np.int64)
        cand.dist = np.zeros(0)
        return
    w = weather(world)
    memo = resource(world, _Reach, lambda sim: _Reach(sim.scenario))
    if memo.visibility_m != w.visibility_m:  # the weather changed: the visual reach with it
        memo.visibility_m, memo.by_type = w.visibility_m, reach(memo.scenario, w)
    by_type = memo.by_type
    k, a = f.view(Kinematics), f.view(Agent)
    r_max = float(by_type[a.actype.astype(np.int64)].max())
    nb_idx = np.empty((n, TRACK_K), np.int64)
    nb_d = np.empty((n, TRACK_K))
    if n >= 2 and r_max > 0:
        span = np.ptp(k.pos[:, :2], axis=0).max() + 1.0
        cell = float(np.clip(span / np.sqrt(n) * np.sqrt(TRACK_K) / 2, span / 2048, r_max))
        sensing.knn_within(k.pos, r_max, TRACK_K, cell, nb_idx, nb_d)
    else:
        nb_idx[:] = -1
    owner, slot = np.nonzero(nb_idx >= 0)
    cand.owner, cand.other, cand.dist = owner, nb_idx[owner, slot], nb_d[owner, slot]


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
        q = np.flatnonzero(ok)
        if q.size:
            ok[q] &= ~city.occluded(pos[owner[q]], pos[other[q]])
    return ok
