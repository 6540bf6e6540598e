"""Run a World: the step loop, signals, stages and the summary.

The World is assembled from features (:mod:`airspace.features`); the tables, the results folder
and its lock live in :mod:`airspace.results.writer`, the manifest's provenance in
:mod:`airspace.results.provenance`. A results folder holds ``trajectories.parquet``,
``events.parquet``, ``agents.parquet``, ``encounters.parquet`` and ``manifest.json``; the
manifest records how the run ended (``complete``, ``interrupted`` or ``failed``).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba.core import event as _nb_event

from airspace import __version__
from airspace.config.schema import Resolved
from airspace.ecs.world import World
from airspace.errors import Interrupted, interruption
from airspace.features import Hooks
from airspace.results import tables
from airspace.results.provenance import git_commit as _git_commit
from airspace.results.provenance import git_diff_sha as _git_diff_sha
from airspace.results.provenance import manifest as _manifest
from airspace.results.writer import TABLES, Kept, OutFolder, _meta, build_tables, manifest_status
from airspace.results.writer import event_rows as _rows
from airspace.results.writer import flight_hours as _flight_hours
from airspace.results.writer import write_tables as _write_tables
from airspace.systems import record
from airspace.systems.resources import AgentRows, Demand, EventLog, Fleets, RunStats

log = logging.getLogger(__name__)

_OutFolder = OutFolder  # the names this module has always offered
__all__ = [
    "TABLES",
    "Interrupted",
    "Kept",
    "Summary",
    "_git_commit",
    "_git_diff_sha",
    "_manifest",
    "_write_tables",
    "build_tables",
    "build_world",
    "make_summary",
    "manifest_status",
    "run",
]  # fmt: skip


def build_world(resolved: Resolved, *, backend: str = "embree") -> World:
    """The World of one run: the city, then every feature of the scenario."""
    from airspace import features
    from airspace.city.build import build_city

    city = build_city(resolved.scenario.city, resolved.base_dir, backend=backend)
    return features.build_world(resolved, city)


@dataclass
class Summary:
    """What a finished run reports (also the CLI's ``--json`` object)."""

    out_dir: str
    status: str
    agents: int
    flight_hours: float
    los_events: int
    nmac_events: int
    collisions: int
    arrivals: int
    departures: int
    sim_seconds: float
    wall_seconds: float
    realtime_factor: float
    peak_airborne: int
    timings_s: dict[str, float] = field(default_factory=dict)
    # departures still waiting at the end for a start clear of the others' separation cylinder
    # (a count above the airspace's room for conflict-free starts leaves them waiting)
    waiting_departures: int = 0
    build_seconds: float = 0.0  # world build (city, plugins, demand), numba compiles excluded
    compile_seconds: float = 0.0  # numba compiles and cache loads; not in the real-time factor
    guidance_by_fleet: dict[str, str] = field(default_factory=dict)  # fleet -> plugin(s)
    los_per_flight_hour: float | None = None  # None when nothing flew
    nmac_per_flight_hour: float | None = None
    collisions_per_flight_hour: float | None = None
    signal: int | None = None  # the signal that interrupted the run

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def run(
    resolved: Resolved,
    out_dir: Path | None,
    *,
    progress: Callable[[float, float, int], None] | None = None,
    backend: str = "embree",
    argv: list[str] | None = None,
    keep: Kept | None = None,
) -> Summary:
    """Run ``resolved`` and write its results to ``out_dir`` (no files when ``None``).

    With ``keep``, the tables (and the manifest) are also left in memory in ``keep``.

    The folder is checked and locked before the world is built (a second run into a busy
    folder raises :class:`~airspace.errors.ConfigError`). ``manifest.json`` is rewritten at each
    stage (``building``, ``running``, ``writing``) and always ends ``complete``, ``interrupted``
    (SIGINT/SIGTERM, with the complete tables listed) or ``failed`` (with the reason). A signal
    during the final write is held until the tables are written. After SIGKILL the manifest
    keeps its last stage; :func:`manifest_status` reports such a folder as ``abandoned``.
    """
    out = OutFolder(Path(out_dir)) if out_dir is not None else None
    sig = _Signals()
    old = sig.install()
    try:
        return _run(resolved, out, sig, progress, backend, argv, keep)
    finally:
        sig.restore(old)
        if out is not None:
            out.release()


def _run(resolved, out, sig, progress, backend, argv, keep=None) -> Summary:
    from airspace.errors import AirspaceError, RunFailed

    t_wall0 = time.perf_counter()
    scn = resolved.scenario
    manifest: dict[str, Any] = {
        "airspace_version": __version__,
        "config_sha256": resolved.sha256,
        "config": json.loads(resolved.to_json()),
        "scenario_file": str(resolved.path),
        "seed": scn.run.seed,
        "argv": argv if argv is not None else sys.argv,
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "pid": os.getpid(),
    }
    stage = "building"
    writer = None
    world = None
    jit = _CompileTimer()  # numba compiles and cache loads, kept out of the real-time factor
    t_build = 0.0

    def mark(status: str, **extra: Any) -> None:
        if out is not None:
            manifest.update(status=status, **extra)
            out.write_manifest(manifest)

    def final_listing() -> dict[str, Any]:
        return {"tables": out.complete_tables(), "partial_tables": out.partial_tables()}

    try:
        mark("building")
        _set_threads(scn.run.threads)
        with jit:
            world = build_world(resolved, backend=backend)
        t_build = time.perf_counter() - t_wall0 - jit.seconds
        recorder = world.resources[record.Recorder]
        manifest = {**_manifest(resolved, world, manifest["argv"]), **manifest}
        if out is not None:
            meta = _meta(resolved)
            writer = tables.AtomicParquet(
                out.path / "trajectories.parquet", tables.with_meta(recorder.schema, meta)
            )
            recorder.writer = writer
        if keep is not None:
            recorder.writer = keep.tee(writer, resolved, recorder.schema)
        stage = "running"
        mark("running")
        n_steps = round(scn.run.duration_s / scn.run.dt_s)
        peak = 0
        t_run0 = time.perf_counter()
        jit_build = jit.seconds
        status = "complete"
        try:
            jit.__enter__()
            world.step()  # t = 0 spawns the initial traffic; its state at t = dt is recorded
            for step in range(1, n_steps):
                world.step()
                peak = max(peak, world.fleet.n)
                if progress is not None and step % 50 == 0:
                    progress(world.clock.t_s, scn.run.duration_s, world.fleet.n)
        except Interrupted:
            status = "interrupted"
        except Exception as exc:  # a signal inside a compiled call: see interruption()
            if interruption(exc) is None:
                raise
            status = "interrupted"
        finally:
            jit.__exit__(None, None, None)
        t_run = time.perf_counter() - t_run0 - (jit.seconds - jit_build)  # stepping only
        stage = "writing"
        sig.defer = True  # the first signal from here on waits until the tables are written
        if sig.pending is None and status == "interrupted":
            sig.pending = sig.last
        sim_s = world.clock.t_s
        if status == "complete":
            record.agent_rows(world, np.arange(world.fleet.n), sim_s)
        summary = _summary(out, status, world, sim_s, peak, t_run, t_wall0)
        summary.build_seconds = round(t_build, 3)
        summary.compile_seconds = round(jit.seconds, 3)
        if status == "complete":
            _feature_summaries(world, summary)
        if out is None:
            recorder.flush()
            if keep is not None:
                if status == "interrupted":
                    record.agent_rows(world, np.arange(world.fleet.n), sim_s)
                keep.tables = {"trajectories": keep.trajectories(), **build_tables(world)}
                keep.manifest = {**_manifest(resolved, world, manifest["argv"]), **manifest,
                                 "status": status, "summary": summary.to_dict()}  # fmt: skip
            return summary
        mark("writing")
        recorder.flush()
        if status == "complete":
            writer.close()
            writer = None
            built = build_tables(world)
            _write_tables(out.path, built)
            for write in world.resources[Hooks].outputs:  # the features' own files
                write(out.path, world)
        else:
            # everything computed so far is kept, but only under .partial names
            writer.abort()
            writer = None
            record.agent_rows(world, np.arange(world.fleet.n), sim_s)
            built = build_tables(world)
            _write_tables(out.path, built, final=False)
        summary.wall_seconds = time.perf_counter() - t_wall0
        if sig.pending is not None:
            summary.signal = int(sig.pending)
            if status == "complete":
                log.warning("%s arrived during the final write; the write was finished first",
                            signal.Signals(sig.pending).name)  # fmt: skip
        ev = world.resources[EventLog]
        mark(
            status,
            wall_s=summary.wall_seconds,
            build_s=summary.build_seconds,
            compile_s=summary.compile_seconds,
            summary=summary.to_dict(),
            rows={
                "trajectories": recorder.total_rows,
                "events": _rows(ev),
                "agents": sum(len(x) for x in world.resources[AgentRows].get("agent_id", [])),
            },
            **({"signal": signal.Signals(sig.pending).name} if sig.pending else {}),
            **final_listing(),
        )
        if keep is not None:
            keep.tables = {"trajectories": keep.trajectories(), **built}
            keep.manifest = manifest
        return summary
    except Interrupted as exc:  # during the world build, or a second signal while writing
        if writer is not None:
            writer.abort()
        if out is not None:
            mark("interrupted", stage=stage, signal=signal.Signals(exc.signum).name,
                 wall_s=time.perf_counter() - t_wall0, **final_listing())  # fmt: skip
        return _summary(out, "interrupted", world, world.clock.t_s if world else 0.0, 0, 0.0,
                        t_wall0, signum=exc.signum)  # fmt: skip
    except BaseException as exc:
        if writer is not None:
            writer.discard()
        reason = _reason(exc)
        recorded = "manifest.json says failed"
        if out is not None:
            try:
                mark("failed", stage=stage, error=reason, wall_s=time.perf_counter() - t_wall0,
                     **final_listing())  # fmt: skip
            except OSError:  # the disk is full even for the manifest: try a minimal one
                try:
                    out.write_manifest(
                        {
                            "status": "failed",
                            "stage": stage,
                            "error": reason,
                            "config_sha256": resolved.sha256,
                            **final_listing(),
                        }
                    )
                except OSError:
                    recorded = ("manifest.json could not be updated either; the folder reads as "
                                "abandoned")  # fmt: skip
        if isinstance(exc, OSError) and out is not None:
            raise RunFailed(
                f"cannot write the results in {out.path} (while {stage}): {reason}; {recorded}"
            ) from None
        if isinstance(exc, AirspaceError | KeyboardInterrupt):
            raise
        raise


def _waiting(world) -> int:
    """Departures still pending in the world's demand (0 without a world or demand)."""
    d = world.resources.get(Demand) if world is not None else None
    return int(d.fleet.size) if d is not None else 0


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        where = f" ({exc.filename})" if exc.filename else ""
        return f"{exc.strerror}{where}"
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:300]


def _summary(out, status, world, sim_s, peak, t_run, t_wall0, signum=None) -> Summary:
    ev = world.resources[EventLog] if world is not None else None
    summary = Summary(
        out_dir=str(out.path) if out is not None else "",
        status=status,
        agents=int(world.resources[RunStats].get("departures", 0)) if world is not None else 0,
        flight_hours=_flight_hours(world) if world is not None else 0.0,
        los_events=ev.count("los_start") if ev else 0,
        nmac_events=ev.count("nmac") if ev else 0,
        collisions=ev.count("collision") + ev.count("ground_collision") if ev else 0,
        arrivals=ev.count("arrival") if ev else 0,
        departures=ev.count("departure") if ev else 0,
        sim_seconds=sim_s,
        wall_seconds=time.perf_counter() - t_wall0,
        realtime_factor=sim_s / max(t_run, 1e-9),
        peak_airborne=peak,
        timings_s={k: round(v, 6) for k, v in sorted(world.timings.items())} if world else {},
        guidance_by_fleet=_guidance_by_fleet(world.resources[Fleets].specs) if world else {},
        signal=int(signum) if signum is not None else None,
        waiting_departures=_waiting(world),
    )
    if summary.flight_hours > 0:
        fh = summary.flight_hours
        summary.los_per_flight_hour = summary.los_events / fh
        summary.nmac_per_flight_hour = summary.nmac_events / fh
        summary.collisions_per_flight_hour = summary.collisions / fh
    return summary


def _feature_summaries(world: World, summary: Summary) -> None:
    """The features' entries of a complete run's summary, as attributes under their names
    (the missions feature's ``missions``); the core summary declares none of them."""
    for name, fn in world.resources[Hooks].summaries.items():
        setattr(summary, name, fn(world))


class _Signals:
    """SIGTERM and SIGINT become :class:`Interrupted`; while ``defer`` is set (the final
    write), the first one is only noted in ``pending`` and a second one interrupts."""

    def __init__(self) -> None:
        self.defer = False
        self.pending: int | None = None
        self.last: int | None = None

    def handler(self, signum, frame) -> None:
        self.last = signum
        if self.defer and self.pending is None:
            self.pending = signum  # noted; the run logs it after the write
            return
        raise Interrupted(signum)

    def install(self):
        try:
            return {s: signal.signal(s, self.handler) for s in (signal.SIGTERM, signal.SIGINT)}
        except ValueError:  # not the main thread (e.g. a worker thread): leave signals alone
            return None

    def restore(self, old) -> None:
        if old is not None:
            for s, h in old.items():
                signal.signal(s, h)


def _set_threads(n: int) -> None:
    import numba

    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


def make_summary(
    world: World,
    out_dir: Path | None,
    status: str,
    peak: int,
    t_wall0: float,
    t_run: float,
    signal_num: int | None = None,
) -> Summary:
    """The :class:`Summary` of ``world`` as it stands (``t_wall0``, ``t_run``: wall clocks)."""
    summary = _summary(None, status, world, world.clock.t_s, peak, t_run, t_wall0,
                       signum=signal_num)  # fmt: skip
    summary.out_dir = str(out_dir) if out_dir is not None else ""
    if status == "complete":
        _feature_summaries(world, summary)
    return summary


class _CompileTimer(_nb_event.Listener):
    """Seconds numba holds its compiler lock while entered: compiles and loads from its cache.

    Outermost holds only (the lock is re-entrant); enter and exit may repeat.
    """

    def __init__(self) -> None:
        self.seconds = 0.0
        self._depth = 0
        self._t0 = 0.0
        self._on = False

    def on_start(self, event) -> None:
        if self._depth == 0:
            self._t0 = time.perf_counter()
        self._depth += 1

    def on_end(self, event) -> None:
        self._depth -= 1
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._t0

    def __enter__(self):
        if not self._on:
            _nb_event.register("numba:compiler_lock", self)
            self._on = True
        return self

    def __exit__(self, *exc) -> None:
        if self._on:
            _nb_event.unregister("numba:compiler_lock", self)
            self._on = False


def _guidance_by_fleet(fleets) -> dict[str, str]:
    """Fleet name -> its plugin, or a mix as ``"iafb 50 %, none 50 %"``."""
    out = {}
    for f in fleets:
        g = f.guidance
        if isinstance(g, str):
            out[f.name] = g
        else:
            out[f.name] = ", ".join(
                f"{getattr(m, 'plugin', m)} {100 * getattr(m, 'fraction', 1.0):.0f} %" for m in g
            )
    return out
