"""Result tables: Arrow schemas with units, atomic Parquet writers, the run manifest.

Every table carries units in its column names (``x_m``) and in field metadata (``unit``), and the
resolved config in its schema metadata. Files are written under a temporary name
unique to the writer (``.name.parquet.<pid>-<token>.tmp``), fsynced and renamed only when
complete, so an interrupted run never leaves a table that looks complete; the data of an
interrupted run is kept as ``name.parquet.partial``; the manifest says how the run ended.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq


def field(name: str, typ: pa.DataType, unit: str = "", doc: str = "") -> pa.Field:
    """A non-nullable field with ``unit`` (and ``doc``) metadata."""
    meta = {}
    if unit:
        meta["unit"] = unit
    if doc:
        meta["doc"] = doc
    return pa.field(name, typ, nullable=False, metadata=meta or None)


STR = pa.dictionary(pa.int16(), pa.string())

TRAJECTORIES = pa.schema(
    [
        field("t_s", pa.float64(), "s"),
        field("agent_id", pa.int64(), doc="generational entity id"),
        field("fleet", STR),
        *(field(f"{c}_m", pa.float32(), "m", f"{c} in the city frame") for c in "xyz"),
        *(field(f"v{c}_mps", pa.float32(), "m/s") for c in "xyz"),
        field("heading_deg", pa.float32(), "deg", "CCW from east"),
        field("guidance", STR),
        field("mode", STR, doc="guidance mode (course: course keeping)"),
        field("phase", STR, doc="flight phase: climb, cruise, descent, or a mission phase"),
    ]
)

EVENTS = pa.schema(
    [
        field("t_s", pa.float64(), "s"),
        field(
            "kind",
            STR,
            doc="departure, arrival, los_start, los_end, nmac, collision, "
            "ground_collision, detection, mode_change",
        ),
        field("agent_a", pa.int64()),
        field("agent_b", pa.int64(), doc="-1 when the event involves one agent"),
        pa.field("d_h_m", pa.float64(), metadata={"unit": "m", "doc": "horizontal distance"}),
        pa.field("d_v_m", pa.float64(), metadata={"unit": "m", "doc": "vertical distance"}),
        pa.field("x_m", pa.float64(), metadata={"unit": "m"}),
        pa.field("y_m", pa.float64(), metadata={"unit": "m"}),
        pa.field("z_m", pa.float64(), metadata={"unit": "m"}),
        field("mode", STR, doc="new mode (mode_change events)"),
    ]
)

AGENTS = pa.schema(
    [
        field("agent_id", pa.int64()),
        field("fleet", STR),
        field("aircraft", STR),
        field("guidance", STR),
        field("priority", pa.int8()),
        field("cooperative", pa.bool_()),
        field("t_departure_s", pa.float64(), "s"),
        field("t_end_s", pa.float64(), "s"),
        field("flight_time_s", pa.float64(), "s"),
        field("route_length_m", pa.float64(), "m", "planned 3-D route length"),
        field("flown_m", pa.float64(), "m", "3-D distance flown"),
        pa.field(
            "unimpeded_time_s",
            pa.float64(),
            metadata={
                "unit": "s",
                "doc": "flight time of the same route flown alone by the same aircraft type "
                "with course keeping only, from the same first state (climb, cruise, descent, "
                "approach); null unless the flight arrived, or for mission helicopters",
            },
        ),
        pa.field(
            "unimpeded_distance_m",
            pa.float64(),
            metadata={"unit": "m", "doc": "3-D distance of that unimpeded flight; null as above"},
        ),
        pa.field(
            "extra_distance_m",
            pa.float64(),
            metadata={
                "unit": "m",
                "doc": "flown minus unimpeded_distance_m: the distance the traffic and the "
                "guidance cost; 0 for course keeping in empty airspace; null unless it arrived",
            },
        ),
        pa.field(
            "delay_s",
            pa.float64(),
            metadata={
                "unit": "s",
                "doc": "flight time minus unimpeded_time_s: the time the traffic and the "
                "guidance cost; 0 for course keeping in empty airspace; null unless it arrived",
            },
        ),
        field(
            "time_avoiding_s",
            pa.float64(),
            "s",
            "time in a guidance mode of kind resolution (avoidance or conflict resolution, as "
            "the plugin declares) whose command overrode course keeping",
        ),
        field("time_information_s", pa.float64(), "s",
              "time in modes of kind information (gathering information, e.g. IAFB)"),
        field("time_resolution_s", pa.float64(), "s",
              "time in modes of kind resolution (avoiding or resolving a conflict), whether "
              "or not the command differed from course keeping"),
        field("time_advisory_s", pa.float64(), "s",
              "time in modes of kind advisory (traffic advisories without a manoeuvre)"),
        pa.field(
            "min_separation_m",
            pa.float64(),
            metadata={
                "unit": "m",
                "doc": "3-D distance to the nearest other agent "
                "(within 1 km; null if none came closer)",
            },
        ),
        pa.field(
            "min_clearance_m",
            pa.float64(),
            metadata={
                "unit": "m",
                "doc": "distance from the rotor disc (radius_m, horizontal) to the nearest "
                "building, 0 when it touched one (a collision), measured while within 100 m "
                "above the rooftops within 50 m (null if never that low)",
            },
        ),
        field("arrived", pa.bool_()),
        field("collided", pa.bool_()),
    ]
)

ENCOUNTERS = pa.schema(
    [
        field("agent_a", pa.int64()),
        field("agent_b", pa.int64()),
        field("t_start_s", pa.float64(), "s"),
        field("t_end_s", pa.float64(), "s"),
        field("min_h_sep_m", pa.float64(), "m", "minimum horizontal separation sampled"),
        field("min_v_sep_m", pa.float64(), "m", "minimum vertical separation sampled"),
        field("min_sep_m", pa.float64(), "m", "minimum 3-D separation sampled"),
        field("los", pa.bool_(), doc="became a loss of separation"),
        field("nmac", pa.bool_(), doc="became a near mid-air collision"),
    ]
)


def with_meta(schema: pa.Schema, meta: dict[str, str]) -> pa.Schema:
    """``schema`` with ``airspace.<key>`` schema metadata."""
    return schema.with_metadata({f"airspace.{k}": v for k, v in meta.items()})


def dict_array(codes: np.ndarray, names: list[str]) -> pa.DictionaryArray:
    """Dictionary-encoded strings from int codes into ``names``."""
    return pa.DictionaryArray.from_arrays(pa.array(np.asarray(codes, np.int16)), pa.array(names))


def temp_name(path: Path) -> Path:
    """A temporary name next to ``path``, unique to this writer (process and call)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class AtomicParquet:
    """A Parquet writer to a unique temporary file, renamed to ``path`` by :meth:`close`."""

    def __init__(self, path: Path, schema: pa.Schema) -> None:
        self.path = Path(path)
        self.tmp = temp_name(self.path)
        self.schema = schema
        self.rows = 0
        self._open = True
        self._w = pq.ParquetWriter(
            self.tmp, schema, compression="zstd", use_byte_stream_split=_float_columns(schema)
        )

    def write(self, columns: dict[str, Any]) -> None:
        batch = record_batch(self.schema, columns)
        self._w.write_batch(batch)
        self.rows += batch.num_rows

    def _finish(self) -> None:
        if self._open:
            self._open = False
            self._w.close()

    def close(self) -> None:
        """Finish the file, fsync it and move it into place (atomic on POSIX)."""
        try:
            self._finish()
            _fsync(self.tmp)
            os.replace(self.tmp, self.path)
        except BaseException:
            self.discard()
            raise

    def abort(self) -> Path | None:
        """Close without completing: the data stays as ``name.parquet.partial``, visibly
        incomplete. Returns that path (None when even closing failed, e.g. a full disk)."""
        try:
            self._finish()
            partial = self.path.with_name(self.path.name + ".partial")
            os.replace(self.tmp, partial)
            return partial
        except OSError:
            self.discard()
            return None

    def discard(self) -> None:
        """Close and delete the temporary file (after a write error: free the space)."""
        try:
            self._finish()
        except Exception:
            pass
        Path(self.tmp).unlink(missing_ok=True)


def record_batch(schema: pa.Schema, columns: dict[str, Any]) -> pa.RecordBatch:
    """One record batch of ``schema`` from numpy arrays, lists or Arrow arrays."""
    return pa.record_batch(
        [
            pa.array(columns[f.name], type=f.type)
            if not isinstance(columns[f.name], pa.Array)
            else columns[f.name]
            for f in schema
        ],
        schema=schema,
    )


def to_table(schema: pa.Schema, columns: dict[str, Any]) -> pa.Table:
    """An in-memory table of ``schema`` (what :func:`write_table` would write)."""
    return pa.Table.from_batches([record_batch(schema, columns)], schema=schema)


def table_columns(table: pa.Table) -> dict[str, pa.Array]:
    """``table``'s columns as single Arrow arrays (for :func:`write_table`)."""
    return {f.name: table.column(f.name).combine_chunks() for f in table.schema}


def _float_columns(schema: pa.Schema) -> list[str]:
    return [f.name for f in schema if pa.types.is_floating(f.type)]


def write_table(
    path: Path, schema: pa.Schema, columns: dict[str, Any], *, final: bool = True
) -> int:
    """Write one whole table atomically; return its row count.

    ``final=False`` leaves it as ``name.parquet.partial``: the data of an interrupted run, kept
    but never under a name that looks complete.
    """
    w = AtomicParquet(path, schema)
    try:
        w.write(columns)
    except BaseException:
        w.discard()
        raise
    if final:
        w.close()
    else:
        w.abort()
    return w.rows


def write_json_atomic(path: Path, doc: dict[str, Any]) -> None:
    """``json.dump`` to a unique temporary file, fsync, rename."""
    tmp = temp_name(Path(path))
    try:
        with open(tmp, "w") as fh:
            json.dump(doc, fh, indent=2, sort_keys=True, default=str)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
