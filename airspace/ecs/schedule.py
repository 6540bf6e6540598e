"""Systems, phases and the per-step order. Ordering is data, checked when the World is built.

A system is a plain function ``fn(world) -> None`` marked with :func:`system`, which records its
phase, the keys it reads and writes, its ``after`` edges and its rate. :func:`build_schedule`
rejects cycles, unknown or backward edges, rates that are not a multiple of ``dt``, and races:
two systems of one phase, with no ``after`` path between them, that touch the same key while one
of them writes it. Ties are broken by name, so the order never depends on registration order.
"""

from __future__ import annotations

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
    reads: frozenset[str]
    writes: frozenset[str]
    after: tuple[str, ...]
    every_s: float | None  # None: every step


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
        fn.__system__ = SystemSpec(
            name or fn.__name__,
            fn,
            phase,
            frozenset(reads),
            frozenset(writes),
            tuple(after),
            every_s,
        )
        return fn

    return mark


def with_rate(fn: Callable, every_s: float | None) -> Callable:
    """A copy of system ``fn`` running every ``every_s`` seconds (rates come from config)."""
    s: SystemSpec = fn.__system__

    def wrapped(world) -> None:
        fn(world)

    wrapped.__system__ = SystemSpec(s.name, fn, s.phase, s.reads, s.writes, s.after, every_s)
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
        if clash := _overlap(a.writes, b.writes | b.reads) | _overlap(b.writes, a.reads):
            raise ScheduleError(
                f"{a.name} and {b.name} both touch {sorted(clash)} in {a.phase.name} and one "
                "of them writes it; order them with after="
            )


def _overlap(xs: frozenset[str], ys: frozenset[str]) -> set[str]:
    """Keys in both sets; ``owner.*`` matches every ``owner.<field>``."""

    def match(x: str, y: str) -> bool:
        return x == y or any(p.endswith(".*") and q.startswith(p[:-1]) for p, q in ((x, y), (y, x)))

    return {x for x in xs for y in ys if match(x, y)}
