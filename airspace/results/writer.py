"""Results folders and tables: the folder lock, the events/agents/encounters tables, writing.

A results folder holds ``trajectories.parquet``, ``events.parquet``, ``agents.parquet``,
``encounters.parquet``, ``manifest.json`` and what features add (``missions.parquet``).
Tables appear under their final names only when complete (see :mod:`airspace.results.tables`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from airspace import __version__
from airspace.config.schema import Resolved
from airspace.ecs.world import World
from airspace.guidance.protocol import MODE_KINDS
from airspace.results import tables
from airspace.systems import record, traffic
from airspace.systems.resources import AgentRows, EncounterStore, EventLog, TypeTable
from airspace.systems.slots import GuidanceSlots

#: tables a run writes (features add theirs, e.g. missions.parquet); final names mean complete
TABLES = ("trajectories", "events", "agents", "encounters")


class OutFolder:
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
        fd = os.open(Path(run_dir) / OutFolder.LOCK, os.O_RDWR)
    except OSError:
        return "abandoned"
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return "abandoned"
    except OSError:
        return str(status)  # the run is alive
    finally:
        os.close(fd)


def event_rows(ev) -> int:
    return int(sum(len(c) for c in ev.chunks["t_s"]))



def flight_hours(world: World) -> float:
    """Flight hours of the flights that ended (their agents' rows)."""
    parts = world.resources[AgentRows].get("flight_time_s", [])
    return float(sum(p.sum() for p in parts)) / 3600.0


def build_tables(world: World) -> dict[str, pa.Table]:
    """The events, agents and encounters tables of ``world`` (in memory, not written)."""
    res = world.resources
    resolved, events, done = res[Resolved], res[EventLog], res[AgentRows]
    slots, types = res[GuidanceSlots], res[TypeTable]
    out: dict[str, pa.Table] = {}
    meta = _meta(resolved)
    ev = events.columns()
    ev_cols = {
        **ev,
        "kind": tables.dict_array(ev["kind"], events.kinds),
        "mode": tables.dict_array(ev["mode"], events.modes),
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
    if not done:
        out["agents"] = tables.to_table(
            tables.with_meta(tables.AGENTS, meta),
            {f.name: pa.array([], type=f.type) for f in tables.AGENTS},
        )
        ag = None
    else:
        ag = {k: np.concatenate(v) for k, v in done.items()}
    if ag is not None:
        order = np.argsort(ag["agent_id"], kind="stable")
        ag = {k: v[order] for k, v in ag.items()}
        for k in ("min_separation_m", "min_clearance_m"):
            ag[k] = _nan_to_null(ag[k])
        # delay and extra distance against the same route flown alone (arrived flights only)
        arr = np.flatnonzero(ag["arrived"])
        t_u, d_u = np.full(ag["arrived"].size, np.nan), np.full(ag["arrived"].size, np.nan)
        if arr.size:
            horizon = 2.0 * float(ag["flight_time_s"][arr].max()) + 60.0
            t_u[arr], d_u[arr] = traffic.unimpeded_flights(world, ag["agent_id"][arr], horizon)
        ag["unimpeded_time_s"], ag["unimpeded_distance_m"] = t_u, d_u
        ag["delay_s"] = ag["flight_time_s"] - t_u
        ag["extra_distance_m"] = ag["flown_m"] - d_u
        for k in ("extra_distance_m", "delay_s", "unimpeded_time_s", "unimpeded_distance_m"):
            ag[k] = _nan_to_null(ag[k])
        mc = events.kind_id("mode_change") if "mode_change" in events.kinds else -1
        is_mc = ev["kind"] == mc
        per_kind = record.time_per_mode_kind(
            ev["agent_a"][is_mc], ev["t_s"][is_mc], ev["mode"][is_mc].astype(np.int64) - 1,
            ag["agent_id"], ag["guidance"], ag["t_departure_s"], ag["t_end_s"], slots.mode_kind,
        )  # fmt: skip
        for i, kind in enumerate(MODE_KINDS[1:], start=1):
            ag[f"time_{kind}_s"] = per_kind[:, i]
        ag["fleet"] = tables.dict_array(ag["fleet"], [f.name for f in scn.fleets])
        ag["aircraft"] = tables.dict_array(ag["aircraft"], types.names)
        ag["guidance"] = tables.dict_array(ag["guidance"], slots.guidance_names)
        out["agents"] = tables.to_table(tables.with_meta(tables.AGENTS, meta), ag)
    enc = res[EncounterStore]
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


def write_tables(out_dir: Path, built: dict[str, pa.Table], final: bool = True) -> None:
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

    def tee(self, writer: tables.AtomicParquet | None, resolved: Resolved,
            schema: pa.Schema | None = None) -> _Tee:  # fmt: skip
        """A trajectory writer that keeps every batch (and passes it on to ``writer``);
        ``schema``: the recorder's (features may add columns; default the core columns)."""
        self.schema = tables.with_meta(schema or tables.TRAJECTORIES, _meta(resolved))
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
