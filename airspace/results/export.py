"""Export a run's trajectories in the ``traffic`` / OpenSky conventions (latitude, longitude).

``traffic.core.Flight`` reads the result directly: ``timestamp`` (UTC), ``icao24``, ``callsign``,
``flight_id``, ``latitude``/``longitude`` (WGS84 degrees), ``altitude`` and ``geoaltitude`` [ft],
``groundspeed`` [kt], ``track`` [deg from north, clockwise], ``vertical_rate`` [ft/min]. The SI
simulation columns (``t_s``, ``x_m`` ...) are kept alongside. Heights are above the city frame's
origin height (``city.origin.h_m`` is added), not above the geoid.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from airspace.errors import AssetError
from airspace.results import tables
from airspace.units import FPM, FT, KT

EPOCH_DEFAULT = "2026-01-01T00:00:00Z"


def export_traffic(
    run_dir: Path, city, out: Path | None = None, epoch_utc: str = EPOCH_DEFAULT
) -> Path:
    """Write ``run_dir/traffic.parquet`` (or ``out``); return its path."""
    run_dir = Path(run_dir)
    src = run_dir / "trajectories.parquet"
    if not src.exists():
        raise AssetError(f"{src}:1:1: (file): not found (was the run complete?)")
    try:
        t = pq.read_table(src)
    except (OSError, ValueError) as exc:  # truncated or not Parquet (pyarrow's ArrowInvalid)
        raise AssetError(f"{src}:1:1: (file): not readable as Parquet: "
                         f"{str(exc).splitlines()[0][:200]}") from None  # fmt: skip
    man = json.loads((run_dir / "manifest.json").read_text())
    h0 = float(man["config"]["city"]["origin"]["h_m"])
    x, y, z = (t.column(c).to_numpy().astype(np.float64) for c in ("x_m", "y_m", "z_m"))
    vx, vy, vz = (t.column(c).to_numpy().astype(np.float64) for c in ("vx_mps", "vy_mps", "vz_mps"))
    ll = city.to_latlon(x, y)
    aid = t.column("agent_id").to_numpy()
    epoch = np.datetime64(epoch_utc.rstrip("Z"), "ns")
    ts = epoch + (t.column("t_s").to_numpy() * 1e9).astype("timedelta64[ns]")
    # one ICAO address and callsign per flight (entity id, generation included)
    with np.errstate(over="ignore"):
        h = ((aid.astype(np.uint64) + np.uint64(1)) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(
            40
        )
    icao = np.char.mod("%06x", h.astype(np.int64))
    fleet = pc.cast(t.column("fleet"), pa.string()).to_numpy(zero_copy_only=False)
    prefix = np.char.upper(np.char.replace(fleet.astype(str), "_", ""))
    callsign = np.char.add(np.char.ljust(np.char.ljust(prefix, 3).astype("<U3"), 3),
                           np.char.mod("%04d", (h % np.uint64(10000)).astype(np.int64)))  # fmt: skip
    alt_ft = (z + h0) / FT
    cols = {
        "timestamp": pa.array(ts, pa.timestamp("ns", tz="UTC")),
        "icao24": icao,
        "callsign": callsign,
        "flight_id": np.char.mod("%d", aid),
        "latitude": ll[:, 0],
        "longitude": ll[:, 1],
        "altitude": alt_ft,
        "geoaltitude": alt_ft,
        "groundspeed": np.hypot(vx, vy) / KT,
        "track": np.mod(np.degrees(np.arctan2(vx, vy)), 360.0),
        "vertical_rate": vz / FPM,
        "t_s": t.column("t_s"),
        "agent_id": t.column("agent_id"),
        "x_m": x,
        "y_m": y,
        "z_m": z,
        "guidance": t.column("guidance"),
        "mode": t.column("mode"),
    }
    units = {
        "latitude": "deg",
        "longitude": "deg",
        "altitude": "ft",
        "geoaltitude": "ft",
        "groundspeed": "kt",
        "track": "deg",
        "vertical_rate": "ft/min",
        "t_s": "s",
        "x_m": "m",
        "y_m": "m",
        "z_m": "m",
    }
    arrays = {
        k: v if isinstance(v, (pa.Array, pa.ChunkedArray)) else pa.array(v) for k, v in cols.items()
    }
    schema = pa.schema(
        [
            pa.field(k, a.type, metadata={"unit": units[k]} if k in units else None)
            for k, a in arrays.items()
        ]
    )
    meta = {
        "source_run": str(run_dir),
        "epoch_utc": epoch_utc,
        "config_sha256": man.get("config_sha256", ""),
    }
    path = Path(out) if out else run_dir / "traffic.parquet"
    w = tables.AtomicParquet(path, tables.with_meta(schema, meta))
    w.write(
        {
            k: (a.combine_chunks() if isinstance(a, pa.ChunkedArray) else a)
            for k, a in arrays.items()
        }
    )
    w.close()
    return path
