"""The World: one owner of all state, and the step loop.

SENSE through INTEGRATE read the state at ``t``; the clock advances after INTEGRATE, so RECORD
sees ``t + dt``. Spawns requested in SPAWN are applied right after it (new agents are sensed the
same step); despawns requested anywhere are applied after RECORD (each agent's last state is
recorded). Time is derived, ``t = step * dt``, never accumulated.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from airspace.ecs.schedule import Phase, build_schedule
from airspace.ecs.table import Table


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
    ) -> None:
        self.fleet = Table(components)
        self.clock = Clock(dt_s)
        self.commands = Commands()
        self.resources: dict[Any, Any] = dict(resources or {})
        self.plan = build_schedule(list(systems), dt_s)
        self.timings: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._on_despawn = on_despawn

    def step(self) -> None:
        """Advance by one ``dt``: every phase in order, with the two sync points."""
        for phase in Phase:
            for spec, stride in self.plan[phase]:
                if self.clock.step % stride == 0:
                    t0 = time.perf_counter()
                    spec.fn(self)
                    self.timings[spec.name] += time.perf_counter() - t0
                    self.calls[spec.name] += 1
            if phase is Phase.SPAWN:
                self.commands.apply_spawns(self.fleet)
            elif phase is Phase.INTEGRATE:
                self.clock.step += 1
        if self.commands.despawn and self._on_despawn is not None:
            self._on_despawn(self, np.unique(np.concatenate(self.commands.despawn)))
        self.commands.apply_despawns(self.fleet)
