"""The World: one owner of all state, and the step loop.

SENSE through INTEGRATE read the state at ``t``; the clock advances after INTEGRATE, so RECORD
sees ``t + dt``. Spawns requested in SPAWN are applied right after it (new agents are sensed the
same step); despawns requested anywhere are applied after RECORD (each agent's last state is
recorded). Time is derived, ``t = step * dt``, never accumulated.

Resources are run-level singletons keyed by their type (``world.resources[EventLog]``). Every
resource a scheduled system declares must exist when the World is built. With access checks on
(``check_access=True``, or the environment variable ``AIRSPACE_CHECK_ACCESS=1``; the test suite
sets it), a system that touches a column or a resource it did not declare raises
:class:`UndeclaredAccess`: declared access is then checked against real access.
"""

from __future__ import annotations

import os
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from airspace.ecs.schedule import Phase, SystemSpec, build_schedule
from airspace.ecs.table import Table
from airspace.errors import ScheduleError

#: Environment variable that turns the access checks on (``1``), as the test suite does.
CHECK_ENV = "AIRSPACE_CHECK_ACCESS"


class UndeclaredAccess(ScheduleError):
    """A system touched a column or a resource it does not declare."""


class Resources(dict):
    """The run-level resources of one World, keyed by type (``resources[EventLog]``)."""

    def insert(self, value: Any, key: type | None = None) -> Any:
        """Store ``value`` under ``key`` (its own type by default); return it."""
        self[type(value) if key is None else key] = value
        return value


class _CheckedResources(Resources):
    """Resources whose reads are checked against the running system's declaration."""

    running: SystemSpec | None = None

    def _check(self, key: Any) -> None:
        s = self.running
        if s is not None and key not in s.resources:
            name = getattr(key, "__qualname__", repr(key))
            raise UndeclaredAccess(
                f"{s.name}: uses resource {name} without declaring it (reads= or writes=)"
            )

    def __getitem__(self, key: Any) -> Any:
        self._check(key)
        return super().__getitem__(key)

    def get(self, key: Any, default: Any = None) -> Any:
        self._check(key)
        return super().get(key, default)


class _CheckedView:
    """A component view whose column reads are checked against the running system."""

    __slots__ = ("_cols", "_key", "_table")

    def __init__(self, key: str, cols: dict[str, np.ndarray], table: _CheckedTable) -> None:
        object.__setattr__(self, "_key", key)
        object.__setattr__(self, "_cols", dict(cols))
        object.__setattr__(self, "_table", table)

    def __getattr__(self, name: str) -> np.ndarray:
        cols = object.__getattribute__(self, "_cols")
        if name not in cols:
            raise AttributeError(name)
        object.__getattribute__(self, "_table")._check(f"{self._key}.{name}")
        return cols[name]

    def __setattr__(self, name: str, value: Any) -> None:  # rebinding a name stays local
        object.__getattribute__(self, "_cols")[name] = value


class _CheckedTable(Table):
    """The fleet table with column access checked against the running system's declaration."""

    running: SystemSpec | None = None
    _ok: dict[tuple[str, str], bool]

    def _check(self, key: str) -> None:
        s = self.running
        if s is None:
            return
        hit = self._ok.get((s.name, key))
        if hit is None:
            hit = self._ok[(s.name, key)] = s.touches(key)
        if not hit:
            raise UndeclaredAccess(
                f"{s.name}: touches column {key!r} without declaring it (reads= or writes=)"
            )

    def column(self, key: str) -> np.ndarray:
        self._check(key)
        return super().column(key)

    def view(self, comp: type) -> Any:
        if self.running is None:
            return super().view(comp)
        cols = {f: super(_CheckedTable, self).column(f"{comp.__key__}.{f}")
                for f in comp.__columns__}  # fmt: skip
        return _CheckedView(comp.__key__, cols, self)


@dataclass
class Clock:
    """Fixed-step simulation clock."""

    dt_s: float
    step: int = 0

    @property
    def t_s(self) -> float:
        return self.step * self.dt_s


@dataclass
class Commands:
    """Deferred structural changes, applied at the sync points."""

    spawns: list[tuple[int, dict[str, np.ndarray]]] = field(default_factory=list)
    despawn: list[np.ndarray] = field(default_factory=list)  # rows, valid until the next sync

    def spawn(self, n: int, init: Mapping[str, np.ndarray]) -> None:
        if n:
            self.spawns.append((n, dict(init)))

    def despawn_rows(self, rows: np.ndarray) -> None:
        if len(rows):
            self.despawn.append(np.asarray(rows, np.int64))

    def apply_spawns(self, table: Table) -> list[np.ndarray]:
        out = [table.spawn(n, init) for n, init in self.spawns]
        self.spawns.clear()
        return out

    def apply_despawns(self, table: Table) -> None:
        if self.despawn:
            table.despawn_rows(np.unique(np.concatenate(self.despawn)))
            self.despawn.clear()


class World:
    """All state of one simulation: the fleet table, resources, clock, schedule, timings."""

    def __init__(
        self,
        components: Iterable[type],
        systems: Iterable[Callable],
        dt_s: float,
        resources: Mapping[Any, Any] | None = None,
        on_despawn: Callable[[World, np.ndarray], None] | None = None,
        *,
        check_resources: bool = False,
        check_access: bool | None = None,
    ) -> None:
        if check_access is None:
            check_access = os.environ.get(CHECK_ENV, "") not in ("", "0")
        self.check_access = check_access
        self.fleet = Table(components)
        self.clock = Clock(dt_s)
        self.commands = Commands()
        self.resources: Resources = (_CheckedResources if check_access else Resources)(
            resources or {}
        )
        if check_access:
            self.fleet.__class__ = _CheckedTable
            self.fleet._ok = {}
        self.plan = build_schedule(list(systems), dt_s)
        self.timings: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._on_despawn = on_despawn
        if check_resources:
            self.check_resources()

    def check_resources(self) -> None:
        """Every resource a scheduled system declares exists (else :class:`ScheduleError`)."""
        for specs in self.plan.values():
            for spec, _ in specs:
                missing = [t.__qualname__ for t in spec.resources if t not in self.resources]
                if missing:
                    raise ScheduleError(
                        f"{spec.name}: declares resource(s) {', '.join(sorted(missing))} that "
                        "no feature provides"
                    )

    def _phases(self) -> list:
        """The plan as ``[(phase, [(spec, stride, fn, name)])]`` (rebuilt if ``plan`` is
        replaced; the plan is built once, with the World)."""
        if self.__dict__.get("_flat_of") is not self.plan:
            self._flat = [(p, [(s, k, s.fn, s.name) for s, k in self.plan[p]]) for p in Phase]
            self._flat_of = self.plan
        return self._flat

    def _run_checked(self, spec: SystemSpec) -> None:
        self.fleet.running = self.resources.running = spec
        try:
            spec.fn(self)
        finally:
            self.fleet.running = self.resources.running = None

    def step(self) -> None:
        """Advance by one ``dt``: every phase in order, with the two sync points."""
        clock, timings, calls = self.clock, self.timings, self.calls
        perf, checked = time.perf_counter, self.check_access
        for phase, specs in self._phases():
            for spec, stride, fn, name in specs:
                if clock.step % stride == 0:
                    t0 = perf()
                    if checked:
                        self._run_checked(spec)
                    else:
                        fn(self)
                    timings[name] += perf() - t0
                    calls[name] += 1
            if phase is Phase.SPAWN:
                self.commands.apply_spawns(self.fleet)
            elif phase is Phase.INTEGRATE:
                clock.step += 1
        if self.commands.despawn and self._on_despawn is not None:
            self._on_despawn(self, np.unique(np.concatenate(self.commands.despawn)))
        self.commands.apply_despawns(self.fleet)
