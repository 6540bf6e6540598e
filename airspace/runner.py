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

from airspace import __version__
from airspace.components import COMPONENTS
from airspace.config.schema import Resolved
from airspace.ecs.schedule import with_rate
from airspace.ecs.world import World
from airspace.results import tables
from airspace.systems import control, record, safety, sense, traffic
from airspace.systems.sim import Sim, build_plugins, build_types

log = logging.getLogger(__name__)


class Interrupted(Exception):  # noqa: N818 - a signal, not an error
    """SIGTERM/SIGINT arrived; the run stops at the end of the current step."""


def build_world(resolved: Resolved, *, backend: str = "embree") -> World:
    """The World of one run: city, fleet table, plugins, schedule, initial demand."""
    from airspace.city.build import build_city

    scn = resolved.scenario
    city = build_city(scn.city, resolved.base_dir, backend=backend)
    rates = scn.rates
    systems = [
        traffic.spawn_flights,
        traffic.announce_departures,
        with_rate(sense.sense_tracks, rates.sense_every_s),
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
    world = World(COMPONENTS, systems, scn.run.dt_s, on_despawn=_on_despawn)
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
    missions: dict[str, Any] | None = None  # mission metrics, when the scenario has missions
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
    """
    t_wall0 = time.perf_counter()
    _set_threads(resolved.scenario.run.threads)
    world = build_world(resolved, backend=backend)
    sim: Sim = world.resources[Sim]
    scn = resolved.scenario
    manifest = _manifest(resolved, sim, argv)
    writer = None
    if out_dir is not None:
        out_dir = Path(out_dir)
        if out_dir.exists() and not out_dir.is_dir():
            from airspace.errors import ConfigError

            raise ConfigError(f"--out {out_dir}: is a file, not a folder; give a folder path")
        out_dir.mkdir(parents=True, exist_ok=True)
        for stale in ("trajectories", "events", "agents", "encounters"):
            (out_dir / f"{stale}.parquet").unlink(missing_ok=True)
        manifest["status"] = "running"
        tables.write_json_atomic(out_dir / "manifest.json", manifest)
        meta = {
            "config": resolved.to_json(),
            "config_sha256": resolved.sha256,
            "seed": str(scn.run.seed),
            "version": __version__,
        }
        writer = tables.AtomicParquet(
            out_dir / "trajectories.parquet", tables.with_meta(tables.TRAJECTORIES, meta)
        )
        sim.recorder.writer = writer
    if keep is not None:
        sim.recorder.writer = keep.tee(writer, resolved)
    n_steps = round(scn.run.duration_s / scn.run.dt_s)
    status = "complete"
    signal_num = None
    peak = 0
    old = _install_signal_handlers()
    t_run0 = time.perf_counter()
    try:
        world.step()  # t = 0 spawns the initial traffic; its state at t = dt is recorded
        for step in range(1, n_steps):
            world.step()
            peak = max(peak, world.fleet.n)
            if progress is not None and step % 50 == 0:
                progress(world.clock.t_s, scn.run.duration_s, world.fleet.n)
    except Interrupted:
        status = "interrupted"
        signal_num = signal.SIGTERM
    except KeyboardInterrupt:
        status = "interrupted"
        signal_num = signal.SIGINT
    except BaseException:
        status = "failed"
        if writer is not None:
            writer.abort()
            manifest.update(status=status, wall_s=time.perf_counter() - t_wall0)
            tables.write_json_atomic(out_dir / "manifest.json", manifest)
        raise
    finally:
        _restore_signal_handlers(old)
    t_run = time.perf_counter() - t_run0
    sim_s = world.clock.t_s
    if status == "complete":
        live = np.arange(world.fleet.n)
        record.agent_rows(world, sim, live, sim_s)
    ev = sim.events
    summary = make_summary(world, out_dir, status, peak, t_wall0, t_run, signal_num)
    built = None
    if out_dir is not None:
        if status == "complete":
            sim.recorder.flush()
            writer.close()
            built = build_tables(sim, resolved)
            _write_tables(out_dir, built)
            if resolved.missions is not None:
                from airspace import missions

                missions.write_results(out_dir, sim, world)
        else:
            # everything computed so far is kept, but only under .partial names
            sim.recorder.flush()
            writer.abort()
            if status == "interrupted":
                record.agent_rows(world, sim, np.arange(world.fleet.n), sim_s)
                built = build_tables(sim, resolved)
                _write_tables(out_dir, built, final=False)
        manifest.update(
            status=status,
            wall_s=summary.wall_seconds,
            summary=summary.to_dict(),
            rows={
                "trajectories": sim.recorder.total_rows,
                "events": _rows(ev),
                "agents": sum(len(x) for x in sim.agents_done.get("agent_id", [])),
            },
        )
        tables.write_json_atomic(out_dir / "manifest.json", manifest)
    else:
        sim.recorder.flush()
    if keep is not None:
        if built is None:
            if status == "interrupted":
                record.agent_rows(world, sim, np.arange(world.fleet.n), sim_s)
            built = build_tables(sim, resolved)
        keep.tables = {"trajectories": keep.trajectories(), **built}
        keep.manifest = manifest
    return summary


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
    resolved = sim.resolved
    sim_s = world.clock.t_s
    ev = sim.events
    summary = Summary(
        out_dir=str(out_dir) if out_dir is not None else "",
        status=status,
        agents=int(sim.stats.get("departures", 0)),
        flight_hours=_flight_hours(sim),
        los_events=ev.count("los_start"),
        nmac_events=ev.count("nmac"),
        collisions=ev.count("collision") + ev.count("ground_collision"),
        arrivals=ev.count("arrival"),
        departures=ev.count("departure"),
        sim_seconds=sim_s,
        wall_seconds=time.perf_counter() - t_wall0,
        realtime_factor=sim_s / max(t_run, 1e-9),
        peak_airborne=peak,
        timings_s={k: round(v, 6) for k, v in sorted(world.timings.items())},
        signal=int(signal_num) if signal_num is not None else None,
    )
    if resolved.missions is not None and status == "complete":
        from airspace import missions

        summary.missions = missions.summary(sim, world)
    return summary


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
    meta = {
        "config": resolved.to_json(),
        "config_sha256": resolved.sha256,
        "seed": str(resolved.scenario.run.seed),
        "version": __version__,
    }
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
        for k in ("extra_distance_m", "delay_s"):  # defined for completed flights only
            ag[k] = _nan_to_null(np.where(ag["arrived"], ag[k], np.nan))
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


def _install_signal_handlers():
    def handler(signum, frame):
        raise Interrupted(signal.Signals(signum).name)

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (e.g. a worker thread): leave signals alone
        return None


def _restore_signal_handlers(old) -> None:
    if old is not None:
        signal.signal(signal.SIGTERM, old)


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
