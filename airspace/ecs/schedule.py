"""Systems, phases and the per-step order. Ordering is data, checked when the World is built.

A system is a plain function ``fn(world) -> None`` marked with :func:`system`, which records its
phase, the columns (``owner.field`` keys) and the resources (their types) it reads and writes,
its ``after`` edges and its rate. :func:`build_schedule`
rejects cycles, unknown or backward edges, rates that are not a multiple of ``dt``, and races:
two systems of one phase, with no ``after`` path between them, that touch the same key while one
of them writes it. Ties are broken by name, so the order never depends on registration order.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import IntEnum
from graphlib import CycleError, TopologicalSorter

from airspace.errors import ScheduleError


class Phase(IntEnum):
    """The step pipeline, in run order."""

    SPAWN = 0  # departures -> Commands; applied right after this phase
    SENSE = 1  # sensors -> tracks
    DETECT = 2  # CPA conflicts on tracks (guidance) and on truth (safety monitors)
    DECIDE = 3  # guidance plugins: one batched call per plugin instance
    ACT = 4  # flight envelope turns commands into accelerations
    INTEGRATE = 5  # state t -> t + dt; then the clock advances
    RECORD = 6  # results; despawns requested this step are applied after it


@dataclass(frozen=True, slots=True)
class SystemSpec:
    """What :func:`system` records about a function."""

    name: str
    fn: Callable
    phase: Phase
    reads: frozenset[str]  # column keys (``owner.field``, ``owner.*``, ``prefix*``)
    writes: frozenset[str]
    after: tuple[str, ...]
    every_s: float | None  # None: every step
    res_reads: frozenset[type] = frozenset()  # resources, keyed by type (World.resources)
    res_writes: frozenset[type] = frozenset()

    @property
    def resources(self) -> frozenset[type]:
        """Every resource the system touches."""
        return self.res_reads | self.res_writes

    def touches(self, key: str) -> bool:
        """Whether column ``key`` is declared (read or written)."""
        return any(_match(key, p) for p in self.reads | self.writes)

    def keys(self, writes: bool) -> frozenset[str]:
        """Column keys and resource names, as the race check compares them."""
        cols, res = (self.writes, self.res_writes) if writes else (self.reads, self.res_reads)
        return cols | {f"@{t.__module__}.{t.__qualname__}" for t in res}


def _split(keys: Iterable, fn_name: str) -> tuple[frozenset[str], frozenset[type]]:
    """Declared keys -> (column keys, resource types). A string is a column key
    (``owner.field``; ``Commands`` names the World's deferred commands); a type is a resource."""
    cols, res = set(), set()
    for k in keys:
        if isinstance(k, type):
            res.add(k)
        elif isinstance(k, str):
            cols.add(k)
        else:
            raise ScheduleError(f"{fn_name}: {k!r} is neither a column key nor a resource type")
    return frozenset(cols), frozenset(res)


def system(
    phase: Phase,
    *,
    reads: Iterable[str] = (),
    writes: Iterable[str] = (),
    after: Iterable[str] = (),
    every_s: float | None = None,
    name: str | None = None,
) -> Callable:
    """Mark ``fn(world) -> None`` as a system; the marks are data the schedule checks."""

    def mark(fn: Callable) -> Callable:
        r_cols, r_res = _split(reads, fn.__name__)
        w_cols, w_res = _split(writes, fn.__name__)
        fn.__system__ = SystemSpec(
            name or fn.__name__, fn, phase, r_cols, w_cols, tuple(after), every_s, r_res, w_res
        )
        return fn

    return mark


def with_rate(fn: Callable, every_s: float | None) -> Callable:
    """A copy of system ``fn`` running every ``every_s`` seconds (rates come from config)."""
    s: SystemSpec = fn.__system__

    def wrapped(world) -> None:
        fn(world)

    wrapped.__system__ = dataclasses.replace(s, every_s=every_s)
    return wrapped


Plan = dict[Phase, list[tuple[SystemSpec, int]]]


def build_schedule(fns: Iterable[Callable], dt_s: float) -> Plan:
    """Order by phase, then by ``after``, ties by name; return ``{phase: [(spec, stride)]}``."""
    specs: dict[str, SystemSpec] = {}
    for spec in sorted((fn.__system__ for fn in fns), key=lambda s: s.name):
        if spec.name in specs:
            raise ScheduleError(f"two systems are named {spec.name!r}")
        specs[spec.name] = spec
    for s in specs.values():
        for dep in s.after:
            if dep not in specs:
                raise ScheduleError(f"{s.name}: after={dep!r} names no scheduled system")
            if specs[dep].phase > s.phase:
                raise ScheduleError(f"{s.name}: after={dep!r} is in a later phase")
    try:
        topo = TopologicalSorter({n: s.after for n, s in specs.items()}).static_order()
        rank = {n: i for i, n in enumerate(topo)}
    except CycleError as exc:
        raise ScheduleError(f"ordering cycle: {' -> '.join(exc.args[1])}") from None
    _reject_races(specs)
    plan: Plan = {p: [] for p in Phase}
    for s in sorted(specs.values(), key=lambda s: (s.phase, rank[s.name], s.name)):
        period = s.every_s or dt_s
        stride = round(period / dt_s)
        if stride < 1 or abs(stride * dt_s - period) > 1e-9 * max(1.0, period):
            raise ScheduleError(f"{s.name}: every_s={s.every_s} is not a multiple of dt={dt_s}")
        plan[s.phase].append((s, stride))
    return plan


def _reject_races(specs: dict[str, SystemSpec]) -> None:
    """Two unordered systems of one phase must not touch a key that one of them writes."""

    def precedes(a: str, b: str) -> bool:  # does b run after a, directly or transitively?
        todo, seen = list(specs[b].after), set()
        while todo:
            if (n := todo.pop()) == a:
                return True
            if n not in seen:
                seen.add(n)
                todo.extend(specs[n].after)
        return False

    for a, b in itertools.combinations(specs.values(), 2):
        if a.phase != b.phase or precedes(a.name, b.name) or precedes(b.name, a.name):
            continue
        aw, ar, bw, br = a.keys(True), a.keys(False), b.keys(True), b.keys(False)
        if clash := _overlap(aw, bw | br) | _overlap(bw, ar):
            raise ScheduleError(
                f"{a.name} and {b.name} both touch {sorted(clash)} in {a.phase.name} and one "
                "of them writes it; order them with after="
            )


def _match(key: str, pattern: str) -> bool:
    """``owner.*`` matches every ``owner.<field>``; ``prefix*`` every key starting so."""
    return key == pattern or (pattern.endswith("*") and key.startswith(pattern[:-1]))


def _overlap(xs: frozenset[str], ys: frozenset[str]) -> set[str]:
    """Keys in both sets (either side may be a pattern)."""
    return {x for x in xs for y in ys if _match(x, y) or _match(y, x)}
