"""The Python API: load a scenario, run it, or step it and look at it between steps.

>>> import airspace
>>> res = airspace.run("worlds/city.yaml", overrides=["run.duration_s=20"])  # doctest: +SKIP
>>> res.agents.num_rows, res.summary.status                                  # doctest: +SKIP

Every table is a ``pyarrow.Table`` with units in its column names (``x_m``, ``t_s``); it holds
exactly what ``airspace run`` writes to Parquet for the same scenario and seed (the CLI is built
on :func:`run`). A :class:`Simulation` advances in pieces (``sim.step(100)``) and gives the
current agent states (:meth:`Simulation.states`) and the tables so far
(:meth:`Simulation.result`) at any point; stepping to the end gives the tables of one
:func:`run`.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pyarrow as pa

    from airspace.config.schema import Resolved
    from airspace.runner import Summary

__all__ = ["Result", "Simulation", "load", "run"]

TABLES = ("trajectories", "events", "agents", "encounters")


def load(path: str | Path, overrides: Iterable[str] = ()) -> Resolved:
    """The validated scenario of ``path`` with ``--set``-style ``overrides`` (``"run.seed=7"``).

    Bad input raises :class:`airspace.errors.ConfigError` whose message is one
    ``file:line:col: field: message`` line per problem.
    """
    from airspace.config import schema

    return schema.load(Path(path), list(overrides))


def _resolve(path_or_scenario, overrides: Iterable[str]) -> Resolved:
    from airspace.config.schema import Resolved

    overrides = list(overrides)
    if isinstance(path_or_scenario, Resolved):
        if not overrides:
            return path_or_scenario
        # the same file with the scenario's values, then the new overrides on top
        from airspace.config import schema

        return schema.load(path_or_scenario.path, [*_as_overrides(path_or_scenario), *overrides])
    return load(path_or_scenario, overrides)


def _as_overrides(resolved: Resolved) -> list[str]:
    """The scenario's document (its overrides applied) as top-level overrides of its file."""
    import json

    if resolved.doc is None:
        raise ValueError("this scenario has no document to apply overrides to; use load()")
    return [f"{k}={json.dumps(v, default=str)}" for k, v in resolved.doc.data.items()]


@dataclass
class Result:
    """The tables, summary and manifest of one run.

    Tables are in memory; a result of a run written with ``in_memory=False`` reads them from its
    folder when first asked for.
    """

    summary: Summary
    manifest: dict[str, Any]
    tables: dict[str, pa.Table] = field(default_factory=dict)
    out: Path | None = None

    def table(self, name: str) -> pa.Table:
        """A table by name: ``trajectories``, ``events``, ``agents``, ``encounters`` (and
        ``missions`` for a written run with missions)."""
        if name not in self.tables:
            path = self.out / f"{name}.parquet" if self.out is not None else None
            if path is None or not path.exists():
                raise KeyError(f"no table {name!r} in this result")
            import pyarrow.parquet as pq

            self.tables[name] = pq.read_table(path)
        return self.tables[name]

    @property
    def trajectories(self) -> pa.Table:
        """One row per agent and record time: state, fleet, guidance, mode, phase."""
        return self.table("trajectories")

    @property
    def events(self) -> pa.Table:
        """Departures, arrivals, losses of separation, NMACs, collisions, mode changes."""
        return self.table("events")

    @property
    def agents(self) -> pa.Table:
        """One row per flight: times, distances, minimum separation and clearance, outcome."""
        return self.table("agents")

    @property
    def encounters(self) -> pa.Table:
        """One row per pair that came within the encounter range, with minimum separations."""
        return self.table("encounters")


def run(
    path_or_scenario: str | Path | Resolved,
    *,
    overrides: Iterable[str] = (),
    out: str | Path | None = None,
    progress: bool | Callable[[float, float, int], None] = False,
    backend: str = "embree",
    in_memory: bool = True,
    argv: list[str] | None = None,
) -> Result:
    """Run a scenario to its end; tables in memory, and written to ``out`` when given.

    ``progress``: ``True`` draws a progress bar on stderr; a callable gets
    ``(t_s, duration_s, airborne)`` every 50 steps. ``in_memory=False`` (needs ``out``) keeps
    nothing in memory: tables are read back from ``out`` when asked for.
    """
    from airspace import runner

    resolved = _resolve(path_or_scenario, overrides)
    out_dir = Path(out) if out is not None else None
    if not in_memory and out_dir is None:
        raise ValueError("in_memory=False needs out=")
    kept = runner.Kept() if in_memory else None

    def go(cb):
        return runner.run(resolved, out_dir, progress=cb, backend=backend, argv=argv, keep=kept)

    summary = _with_bar(resolved, go) if progress is True else go(progress or None)
    if kept is not None:
        return Result(summary, kept.manifest, dict(kept.tables), out_dir)
    import json

    manifest = json.loads((out_dir / "manifest.json").read_text())
    return Result(summary, manifest, {}, out_dir)


def _with_bar(resolved: Resolved, go):
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    cols = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.fields[info]}"),
        TimeRemainingColumn(),
    )
    with Progress(*cols, transient=True, console=Console(stderr=True)) as bar:
        task = bar.add_task(resolved.path.name, total=resolved.scenario.run.duration_s, info="")

        def progress(t: float, total: float, n: int) -> None:
            bar.update(task, completed=t, info=f"t={t:,.0f} s  airborne={n}")

        return go(progress)


class Simulation:
    """A run that advances when asked: ``step``, look (``states``, ``result``), step again.

    >>> sim = airspace.Simulation("worlds/city.yaml")  # doctest: +SKIP
    >>> sim.step(100); sim.t_s                           # doctest: +SKIP
    10.0

    Nothing is written to disk. Stepping to the end (``sim.step(sim.n_steps)``) gives the same
    tables as :func:`run` with the same scenario and seed.
    """

    def __init__(
        self,
        path_or_scenario: str | Path | Resolved,
        overrides: Iterable[str] = (),
        *,
        backend: str = "embree",
    ) -> None:
        from airspace import runner
        from airspace.systems.record import Recorder

        self.resolved = _resolve(path_or_scenario, overrides)
        self._t_wall0 = time.perf_counter()
        runner._set_threads(self.resolved.scenario.run.threads)
        self.world = runner.build_world(self.resolved, backend=backend)
        self._manifest = runner._manifest(self.resolved, self.world, ["airspace.Simulation"])
        self._kept = runner.Kept()
        rec = self.world.resources[Recorder]
        rec.writer = self._kept.tee(None, self.resolved, rec.schema)
        scn = self.resolved.scenario
        self.n_steps = round(scn.run.duration_s / scn.run.dt_s)
        self.steps_done = 0
        self._peak = 0
        self._t_run = 0.0

    @property
    def t_s(self) -> float:
        """Simulated time [s]."""
        return float(self.world.clock.t_s)

    @property
    def done(self) -> bool:
        """Whether the run's ``duration_s`` is reached (further steps do nothing)."""
        return self.steps_done >= self.n_steps

    def step(self, n: int = 1) -> float:
        """Advance ``n`` steps of ``run.dt_s`` (never past ``duration_s``); return ``t_s``."""
        t0 = time.perf_counter()
        for _ in range(max(0, min(int(n), self.n_steps - self.steps_done))):
            self.world.step()
            if self.steps_done > 0:  # as in a run: the peak counts from the second step on
                self._peak = max(self._peak, self.world.fleet.n)
            self.steps_done += 1
        self._t_run += time.perf_counter() - t0
        return self.t_s

    def states(self) -> pa.Table:
        """The agents airborne now: one row each, the columns of the trajectories table."""
        from airspace import runner
        from airspace.systems import record

        res = self.world.resources
        keep, own = runner.Kept(), res[record.Recorder]
        rec = record.Recorder(None, own.fleet_names, own.guidance_names, own.mode_names,
                              own.phase_names, own.extra)  # fmt: skip
        rec.writer = keep.tee(None, self.resolved, rec.schema)
        res[record.Recorder] = rec
        try:
            record.record_trajectories(self.world)
            rec.flush()
        finally:
            res[record.Recorder] = own
        return keep.trajectories()

    def result(self) -> Result:
        """Tables and summary as of now (status ``running`` before the end, then ``complete``).

        Agents still airborne get their ``agents`` row as of now and open encounters are
        closed now, on copies: the simulation can step on afterwards.
        """
        import numpy as np

        from airspace import runner
        from airspace.systems import record
        from airspace.systems.resources import AgentRows, EncounterStore

        world = self.world
        res = world.resources
        status = "complete" if self.done else "running"
        enc, done = res[EncounterStore], res[AgentRows]
        res[EncounterStore] = copy.deepcopy(enc)
        res[AgentRows] = AgentRows({k: list(v) for k, v in done.items()})
        try:
            record.agent_rows(world, np.arange(world.fleet.n), world.clock.t_s)
            summary = runner.make_summary(world, None, status, self._peak, self._t_wall0,
                                          self._t_run)  # fmt: skip
            res[record.Recorder].flush()
            built = runner.build_tables(world)
        finally:
            res[EncounterStore], res[AgentRows] = enc, done
        manifest = {**self._manifest, "status": status, "summary": summary.to_dict()}
        return Result(summary, manifest, {"trajectories": self._kept.trajectories(), **built})
