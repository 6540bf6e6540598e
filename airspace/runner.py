"""Build a World from a resolved scenario and run it to a results folder.

A results folder holds ``trajectories.parquet``, ``events.parquet``, ``agents.parquet``,
``encounters.parquet`` and ``manifest.json``. Tables appear under their final names only when
complete; the manifest records the resolved config, seed, versions, input hashes, the git commit,
timings and how the run ended (``complete``, ``interrupted`` or ``failed``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from numba.core import event as _nb_event

from airspace import __version__, sensors
from airspace.components import COMPONENTS
from airspace.config.schema import Resolved
from airspace.ecs.schedule import with_rate
from airspace.ecs.world import World
from airspace.guidance.protocol import MODE_KINDS
from airspace.results import tables
from airspace.systems import control, record, safety, sense, traffic
from airspace.systems.sim import Sim, build_plugins, build_types

log = logging.getLogger(__name__)


class Interrupted(BaseException):
    """SIGTERM/SIGINT arrived; the run stops and writes what it has under partial names."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def build_world(resolved: Resolved, *, backend: str = "embree") -> World:
    """The World of one run: city, fleet table, plugins, schedule, initial demand."""
    from airspace.city.build import build_city

    scn = resolved.scenario
    city = build_city(scn.city, resolved.base_dir, backend=backend)
    rates = scn.rates
    systems = [
        traffic.spawn_flights,
        traffic.announce_departures,
        *sensors.systems(scn),  # candidates, one system per sensor, the merge into tracks
        with_rate(sense.update_floor, rates.sense_every_s),
        with_rate(sense.building_clearance, rates.clearance_every_s),
        with_rate(sense.detect_track_conflicts, rates.detect_every_s),
        with_rate(safety.monitor_separation, rates.monitor_every_s),
        with_rate(safety.predict_encounters, rates.encounter_every_s),
        control.course_keeping,
        control.run_guidance,
        control.apply_envelope,
        control.integrate_kinematics,
        traffic.check_collisions,
        traffic.advance_routes,
        with_rate(traffic.update_phase, scn.run.record_every_s),  # only the records need it
        with_rate(record.record_trajectories, scn.run.record_every_s),
    ]
    missions = None
    if resolved.missions is not None:
        from airspace import missions

        systems += missions.systems(resolved)
    from airspace.interop import timed

    if timed.has_timed(scn):  # explicit flights with departure times, replayed recordings
        systems.append(timed.timed_traffic)
    world = World(COMPONENTS, systems, scn.run.dt_s, on_despawn=_on_despawn)
    if timed.has_timed(scn):
        world.fleet.add_columns("plan", timed.PLAN_COLUMNS)
    plugins, mode_names = build_plugins(resolved, city, world.fleet)
    sim = Sim(
        resolved=resolved,
        scenario=scn,
        city=city,
        types=build_types(scn),
        plugins=plugins,
        mode_names=mode_names,
        mode_is_course=np.array([m == "course" for m in mode_names]),
        guidance_names=[p.name for p in plugins],
    )
    sim.events.modes = ["", *mode_names]  # events other than mode_change carry ""
    world.resources[Sim] = sim
    sim.demand = traffic.build_demand(sim, world)
    if timed.has_timed(scn):
        timed.setup(world, sim)
    if missions is not None:
        missions.setup(world, sim)
    sim.recorder = record.Recorder(
        None, [f.name for f in scn.fleets], sim.guidance_names, mode_names, sim.phase_names
    )
    return world


def _on_despawn(world: World, rows: np.ndarray) -> None:
    sim: Sim = world.resources[Sim]
    record.agent_rows(world, sim, rows, world.clock.t_s)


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
    build_seconds: float = 0.0  # world build (city, plugins, demand), numba compiles excluded
    compile_seconds: float = 0.0  # numba compiles and cache loads; not in the real-time factor
    guidance_by_fleet: dict[str, str] = field(default_factory=dict)  # fleet -> plugin(s)
    los_per_flight_hour: float | None = None  # None when nothing flew
    nmac_per_flight_hour: float | None = None
    collisions_per_flight_hour: float | None = None
    missions: dict[str, Any] | None = None  # mission metrics, when the scenario has missions
    signal: int | None = None  # the signal that interrupted the run

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


#: tables a run writes (missions adds missions.parquet); their final names mean complete
TABLES = ("trajectories", "events", "agents", "encounters")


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
    out = _OutFolder(Path(out_dir)) if out_dir is not None else None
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
    sim = None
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
        sim = world.resources[Sim]
        manifest = {**_manifest(resolved, sim, manifest["argv"]), **manifest}
        if out is not None:
            meta = _meta(resolved)
            writer = tables.AtomicParquet(
                out.path / "trajectories.parquet", tables.with_meta(tables.TRAJECTORIES, meta)
            )
            sim.recorder.writer = writer
        if keep is not None:
            sim.recorder.writer = keep.tee(writer, resolved)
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
        finally:
            jit.__exit__(None, None, None)
        t_run = time.perf_counter() - t_run0 - (jit.seconds - jit_build)  # stepping only
        stage = "writing"
        sig.defer = True  # the first signal from here on waits until the tables are written
        if sig.pending is None and status == "interrupted":
            sig.pending = sig.last
        sim_s = world.clock.t_s
        if status == "complete":
            record.agent_rows(world, sim, np.arange(world.fleet.n), sim_s)
        summary = _summary(out, status, sim, world, sim_s, peak, t_run, t_wall0)
        summary.build_seconds = round(t_build, 3)
        summary.compile_seconds = round(jit.seconds, 3)
        if resolved.missions is not None and status == "complete":
            from airspace import missions

            summary.missions = missions.summary(sim, world)
        if out is None:
            sim.recorder.flush()
            if keep is not None:
                if status == "interrupted":
                    record.agent_rows(world, sim, np.arange(world.fleet.n), sim_s)
                keep.tables = {"trajectories": keep.trajectories(), **build_tables(sim, resolved)}
                keep.manifest = {**_manifest(resolved, sim, manifest["argv"]), **manifest,
                                 "status": status, "summary": summary.to_dict()}  # fmt: skip
            return summary
        mark("writing")
        sim.recorder.flush()
        if status == "complete":
            writer.close()
            writer = None
            built = build_tables(sim, resolved)
            _write_tables(out.path, built)
            if resolved.missions is not None:
                from airspace import missions

                missions.write_results(out.path, sim, world)
        else:
            # everything computed so far is kept, but only under .partial names
            writer.abort()
            writer = None
            record.agent_rows(world, sim, np.arange(world.fleet.n), sim_s)
            built = build_tables(sim, resolved)
            _write_tables(out.path, built, final=False)
        summary.wall_seconds = time.perf_counter() - t_wall0
        if sig.pending is not None:
            summary.signal = int(sig.pending)
            if status == "complete":
                log.warning("%s arrived during the final write; the write was finished first",
                            signal.Signals(sig.pending).name)  # fmt: skip
        ev = sim.events
        mark(
            status,
            wall_s=summary.wall_seconds,
            build_s=summary.build_seconds,
            compile_s=summary.compile_seconds,
            summary=summary.to_dict(),
            rows={
                "trajectories": sim.recorder.total_rows,
                "events": _rows(ev),
                "agents": sum(len(x) for x in sim.agents_done.get("agent_id", [])),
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
        return _summary(out, "interrupted", sim, world, world.clock.t_s if world else 0.0, 0,
                        0.0, t_wall0, signum=exc.signum)  # fmt: skip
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


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        where = f" ({exc.filename})" if exc.filename else ""
        return f"{exc.strerror}{where}"
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:300]


def _summary(out, status, sim, world, sim_s, peak, t_run, t_wall0, signum=None) -> Summary:
    ev = sim.events if sim is not None else None
    summary = Summary(
        out_dir=str(out.path) if out is not None else "",
        status=status,
        agents=int(sim.stats.get("departures", 0)) if sim is not None else 0,
        flight_hours=_flight_hours(sim) if sim is not None else 0.0,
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
        guidance_by_fleet=_guidance_by_fleet(sim.scenario) if sim is not None else {},
        signal=int(signum) if signum is not None else None,
    )
    if summary.flight_hours > 0:
        fh = summary.flight_hours
        summary.los_per_flight_hour = summary.los_events / fh
        summary.nmac_per_flight_hour = summary.nmac_events / fh
        summary.collisions_per_flight_hour = summary.collisions / fh
    return summary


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


class _OutFolder:
    """A results folder: checked, created and locked (``flock``) for one run at a time."""

    LOCK = ".airspace.lock"

    def __init__(self, path: Path) -> None:
        import fcntl

        from airspace.errors import ConfigError

        self.path = path
        if path.exists() and not path.is_dir():
            raise ConfigError(f"--out {path}: is a file, not a folder; give a folder path")
        try:
            path.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(path / self.LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigError(f"--out {path}: cannot create or write the folder: "
                              f"{exc.strerror or exc}") from None  # fmt: skip
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            other = os.pread(self._fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(self._fd)
            raise ConfigError(
                f"--out {path}: another run (pid {other}) is writing into this "
                "folder; wait for it or give another --out"
            ) from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, str(os.getpid()).encode(), 0)
        # the folder is ours: results of an earlier run go, so no stale table survives
        # (the manifest first, so no moment shows an old manifest next to missing tables)
        (path / "manifest.json").unlink(missing_ok=True)
        ours = {f"{t}.parquet" for t in (*TABLES, "missions", "traffic")}
        ours |= {"manifest.json", "missions_summary.json"}
        for name in os.listdir(path):
            dead_tmp = name.endswith(".tmp") and any(name.startswith(f".{o}.") for o in ours)
            if name in ours or name.removesuffix(".partial") in ours or dead_tmp:
                (path / name).unlink(missing_ok=True)

    def write_manifest(self, doc: dict[str, Any]) -> None:
        tables.write_json_atomic(self.path / "manifest.json", doc)

    def complete_tables(self) -> list[str]:
        return sorted(p.name for p in self.path.glob("*.parquet"))

    def partial_tables(self) -> list[str]:
        return sorted(p.name for p in self.path.glob("*.parquet.partial"))

    def release(self) -> None:
        os.close(self._fd)  # closing drops the lock


def manifest_status(run_dir: Path) -> str:
    """How the run in ``run_dir`` ended, as far as the folder can tell.

    The manifest's status, except that a run still marked ``building``/``running``/``writing``
    whose lock is free was killed (SIGKILL, power loss): ``abandoned``. ``missing`` without a
    readable manifest.
    """
    import fcntl

    try:
        status = json.loads((Path(run_dir) / "manifest.json").read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        return "missing"
    if status not in ("building", "running", "writing"):
        return str(status)
    try:
        fd = os.open(Path(run_dir) / _OutFolder.LOCK, os.O_RDWR)
    except OSError:
        return "abandoned"
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return "abandoned"
    except OSError:
        return str(status)  # the run is alive
    finally:
        os.close(fd)


def _rows(ev) -> int:
    return int(sum(len(c) for c in ev.chunks["t_s"]))


def _set_threads(n: int) -> None:
    import numba

    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


def _flight_hours(sim: Sim) -> float:
    parts = sim.agents_done.get("flight_time_s", [])
    return float(sum(p.sum() for p in parts)) / 3600.0


def build_tables(sim: Sim, resolved: Resolved) -> dict[str, pa.Table]:
    """The events, agents and encounters tables of ``sim`` (in memory, not written)."""
    out: dict[str, pa.Table] = {}
    meta = _meta(resolved)
    ev = sim.events.columns()
    ev_cols = {
        **ev,
        "kind": tables.dict_array(ev["kind"], sim.events.kinds),
        "mode": tables.dict_array(ev["mode"], sim.events.modes),
    }
    order = np.lexsort((ev_cols["agent_b"], ev_cols["agent_a"], ev["kind"], ev["t_s"]))
    ev_cols = {
        k: (v.take(order) if hasattr(v, "take") and not isinstance(v, np.ndarray) else v[order])
        for k, v in ev_cols.items()
    }
    for k in ("d_h_m", "d_v_m", "x_m", "y_m", "z_m"):
        ev_cols[k] = _nan_to_null(ev_cols[k])  # not applicable: null, not NaN
    out["events"] = tables.to_table(tables.with_meta(tables.EVENTS, meta), ev_cols)
    scn = resolved.scenario
    if not sim.agents_done:
        out["agents"] = tables.to_table(
            tables.with_meta(tables.AGENTS, meta),
            {f.name: pa.array([], type=f.type) for f in tables.AGENTS},
        )
        ag = None
    else:
        ag = {k: np.concatenate(v) for k, v in sim.agents_done.items()}
    if ag is not None:
        order = np.argsort(ag["agent_id"], kind="stable")
        ag = {k: v[order] for k, v in ag.items()}
        for k in ("min_separation_m", "min_clearance_m"):
            ag[k] = _nan_to_null(ag[k])
        # delay and extra distance against the same route flown alone (arrived flights only)
        done = np.flatnonzero(ag["arrived"])
        t_u, d_u = np.full(ag["arrived"].size, np.nan), np.full(ag["arrived"].size, np.nan)
        if done.size:
            horizon = 2.0 * float(ag["flight_time_s"][done].max()) + 60.0
            t_u[done], d_u[done] = traffic.unimpeded_flights(sim, ag["agent_id"][done], horizon)
        ag["unimpeded_time_s"], ag["unimpeded_distance_m"] = t_u, d_u
        ag["delay_s"] = ag["flight_time_s"] - t_u
        ag["extra_distance_m"] = ag["flown_m"] - d_u
        for k in ("extra_distance_m", "delay_s", "unimpeded_time_s", "unimpeded_distance_m"):
            ag[k] = _nan_to_null(ag[k])
        mc = sim.events.kind_id("mode_change") if "mode_change" in sim.events.kinds else -1
        is_mc = ev["kind"] == mc
        per_kind = record.time_per_mode_kind(
            ev["agent_a"][is_mc], ev["t_s"][is_mc], ev["mode"][is_mc].astype(np.int64) - 1,
            ag["agent_id"], ag["guidance"], ag["t_departure_s"], ag["t_end_s"], sim.mode_kind,
        )  # fmt: skip
        for i, kind in enumerate(MODE_KINDS[1:], start=1):
            ag[f"time_{kind}_s"] = per_kind[:, i]
        ag["fleet"] = tables.dict_array(ag["fleet"], [f.name for f in scn.fleets])
        ag["aircraft"] = tables.dict_array(ag["aircraft"], sim.types.names)
        ag["guidance"] = tables.dict_array(ag["guidance"], sim.guidance_names)
        out["agents"] = tables.to_table(tables.with_meta(tables.AGENTS, meta), ag)
    enc = sim.encounters
    enc.close(np.ones(enc.key.size, bool))  # encounters still open at the end close here
    ec = enc.columns()
    order = np.lexsort((ec["b"], ec["a"], ec["t_start"]))
    out["encounters"] = tables.to_table(
        tables.with_meta(tables.ENCOUNTERS, meta),
        {
            "agent_a": ec["a"][order],
            "agent_b": ec["b"][order],
            "t_start_s": ec["t_start"][order],
            "t_end_s": ec["t_last"][order],
            "min_h_sep_m": ec["min_dh"][order],
            "min_v_sep_m": ec["min_dv"][order],
            "min_sep_m": ec["min_d3"][order],
            "los": ec["los"][order],
            "nmac": ec["nmac"][order],
        },
    )
    return out


def _write_tables(out_dir: Path, built: dict[str, pa.Table], final: bool = True) -> None:
    for name, table in built.items():
        tables.write_table(
            out_dir / f"{name}.parquet", table.schema, tables.table_columns(table), final=final
        )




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
    sim: Sim = world.resources[Sim]
    summary = _summary(None, status, sim, world, world.clock.t_s, peak, t_run, t_wall0,
                       signum=signal_num)  # fmt: skip
    summary.out_dir = str(out_dir) if out_dir is not None else ""
    if sim.resolved.missions is not None and status == "complete":
        from airspace import missions

        summary.missions = missions.summary(sim, world)
    return summary


@dataclass
class Kept:
    """What :func:`run` leaves in memory: every table and the manifest."""

    batches: list[pa.RecordBatch] = field(default_factory=list)
    schema: pa.Schema | None = None
    tables: dict[str, pa.Table] = field(default_factory=dict)
    manifest: dict[str, Any] = field(default_factory=dict)

    def tee(self, writer: tables.AtomicParquet | None, resolved: Resolved) -> _Tee:
        """A trajectory writer that keeps every batch (and passes it on to ``writer``)."""
        self.schema = tables.with_meta(tables.TRAJECTORIES, _meta(resolved))
        return _Tee(writer, self)

    def trajectories(self) -> pa.Table:
        return pa.Table.from_batches(self.batches, schema=self.schema)


@dataclass
class _Tee:
    writer: tables.AtomicParquet | None
    kept: Kept

    def write(self, columns: dict[str, Any]) -> None:
        self.kept.batches.append(tables.record_batch(self.kept.schema, columns))
        if self.writer is not None:
            self.writer.write(columns)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()

    def abort(self) -> None:
        if self.writer is not None:
            self.writer.abort()


def _meta(resolved: Resolved) -> dict[str, str]:
    return {
        "config": resolved.to_json(),
        "config_sha256": resolved.sha256,
        "seed": str(resolved.scenario.run.seed),
        "version": __version__,
    }


def _nan_to_null(x: np.ndarray):
    import pyarrow as pa

    return pa.array(np.where(np.isfinite(x), x, np.nan), mask=~np.isfinite(x), type=pa.float64())


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=5,
            check=False,
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).parent,
            timeout=5,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() + ("-dirty" if dirty else "")


def _git_diff_sha() -> str | None:
    """sha256 of ``git diff HEAD`` when the work tree is dirty (so a dirty run is identifiable)."""
    try:
        here = Path(__file__).parent
        out = subprocess.run(["git", "diff", "HEAD"], capture_output=True, cwd=here, timeout=10,
                             check=False)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0 or not out.stdout:
        return None
    return hashlib.sha256(out.stdout).hexdigest()


def _manifest(resolved: Resolved, sim: Sim, argv: list[str] | None) -> dict[str, Any]:
    inputs = {str(Path(resolved.path).resolve()): _sha256(resolved.path)}
    city_path = getattr(resolved.scenario.city, "path", None)
    if city_path:
        p = (resolved.base_dir / city_path).resolve()
        if p.exists():
            inputs[str(p)] = _sha256(p)
    versions = {}
    for dist in (
        "airspace",
        "numpy",
        "numba",
        "pyarrow",
        "pydantic",
        "trimesh",
        "embreex",
        "python-fcl",
        "rtree",
        "shapely",
        "pyyaml",
        "typer",
    ):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    return {
        "airspace_version": __version__,
        "config": json.loads(resolved.to_json()),
        "config_sha256": resolved.sha256,
        "seed": resolved.scenario.run.seed,
        "seed_sequence": {
            "entropy": resolved.scenario.run.seed,
            "streams": "SeedSequence(seed, spawn_key=crc32(names))",
        },
        "scenario_file": str(resolved.path),
        "input_sha256": inputs,
        "city": {
            "backend": getattr(sim.city, "backend", None),
            "content_sha256": getattr(sim.city, "content_hash", None),
            "buildings": getattr(sim.city, "building_count", None),
        },
        "plugins": {p.label: p.dist for p in sim.plugins},
        "versions": versions,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "argv": argv if argv is not None else sys.argv,
        "git_commit": _git_commit(),
        "git_diff_sha256": _git_diff_sha(),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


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


def _guidance_by_fleet(scn) -> dict[str, str]:
    """Fleet name -> its plugin, or a mix as ``"iafb 50 %, none 50 %"``."""
    out = {}
    for f in scn.fleets:
        g = f.guidance
        if isinstance(g, str):
            out[f.name] = g
        else:
            out[f.name] = ", ".join(
                f"{getattr(m, 'plugin', m)} {100 * getattr(m, 'fraction', 1.0):.0f} %" for m in g
            )
    return out
