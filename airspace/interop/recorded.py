"""Recorded trajectories for replay fleets: ``traffic``/OpenSky tables or airspace runs.

Accepted tables (Parquet, or CSV with a header):

* the ``traffic``/OpenSky columns: ``timestamp`` (datetime, or seconds since the epoch),
  ``icao24`` (or ``flight_id``, which wins when both are present), ``latitude``, ``longitude``
  [deg], and ``altitude`` / ``geoaltitude`` / ``baroaltitude`` (the unit is the route's
  ``altitude_unit``: ``traffic`` writes feet, raw OpenSky state vectors metres); heights are
  above mean sea level and become city-frame heights by subtracting ``city.origin.h_m``;
* an airspace ``trajectories.parquet``: ``t_s``, ``agent_id``, ``x_m``, ``y_m``, ``z_m`` (already
  in the city frame; it must be the same city).

Samples are sorted by time per track; rows with a missing coordinate are dropped; a gap longer
than ``max_gap_s`` splits a track; tracks with fewer than two samples are dropped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from airspace.errors import AssetError
from airspace.units import FT


def _read(path: Path) -> pa.Table:
    if not path.exists():
        raise AssetError(f"routes.path: {path}: no such file")
    try:
        if path.suffix.lower() in (".csv", ".txt") or path.name.lower().endswith(".csv.gz"):
            from pyarrow import csv

            return csv.read_csv(path)
        import pyarrow.parquet as pq

        return pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise AssetError(f"routes.path: {path}: cannot read it as a table ({exc})") from None


def _seconds(col: pa.ChunkedArray, start_utc: str | None) -> tuple[np.ndarray, float]:
    """Times in seconds since ``start_utc`` (or since the first sample) and that origin."""
    if pa.types.is_timestamp(col.type):
        ns = pc.cast(col, pa.timestamp("ns", tz=col.type.tz)).to_numpy().astype("datetime64[ns]")
        sec = ns.astype(np.int64) / 1e9
    elif pa.types.is_string(col.type) or pa.types.is_large_string(col.type):
        parsed = pc.strptime(col, format="%Y-%m-%dT%H:%M:%S", unit="ns", error_is_null=True)
        if parsed.null_count == len(col):
            parsed = pc.cast(col, pa.timestamp("ns"))
        sec = parsed.to_numpy(zero_copy_only=False).astype("datetime64[ns]").astype(np.int64) / 1e9
    else:
        sec = col.to_numpy().astype(np.float64)
    if start_utc is not None:
        t0 = np.datetime64(start_utc.rstrip("Z"), "ns").astype(np.int64) / 1e9
    else:
        t0 = float(np.nanmin(sec)) if len(sec) else 0.0
    return sec - t0, t0


def load_tracks(rt, city, city_spec, base_dir: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """The tracks of a replay route: a list of ``(t_s (m,), pos_m (m, 3))``, city frame."""
    path = Path(rt.path)
    if not path.is_absolute():
        path = Path(base_dir) / path
    t = _read(path)
    names = set(t.column_names)
    if {"t_s", "x_m", "y_m", "z_m"} <= names:
        tid = t.column("agent_id" if "agent_id" in names else "flight_id")
        ts = t.column("t_s").to_numpy().astype(np.float64)
        xyz = np.column_stack([t.column(c).to_numpy().astype(np.float64)
                               for c in ("x_m", "y_m", "z_m")])  # fmt: skip
    else:
        need = {"latitude", "longitude"}
        tcol = "timestamp" if "timestamp" in names else ("time" if "time" in names else None)
        idcol = next((c for c in ("flight_id", "icao24", "callsign") if c in names), None)
        alt = rt.altitude_column
        if alt == "auto":
            alt = next((c for c in ("geoaltitude", "altitude", "baroaltitude") if c in names), "")
        missing = sorted((need | {alt}) - names) + ([] if tcol else ["timestamp"])
        missing += [] if idcol else ["icao24"]
        if missing or not alt:
            raise AssetError(f"routes.path: {path}: missing column(s) "
                             f"{', '.join(missing) or 'altitude'}; need timestamp, icao24, "
                             "latitude, longitude and altitude (or t_s, agent_id, x_m, y_m, "
                             "z_m)")  # fmt: skip
        tid = t.column(idcol)
        ts, _ = _seconds(t.column(tcol), rt.start_utc)
        lat = t.column("latitude").to_numpy(zero_copy_only=False).astype(np.float64)
        lon = t.column("longitude").to_numpy(zero_copy_only=False).astype(np.float64)
        h = t.column(alt).to_numpy(zero_copy_only=False).astype(np.float64)
        h = h * (FT if rt.altitude_unit == "ft" else 1.0) - float(city_spec.origin.h_m)
        ok = np.isfinite(lat) & np.isfinite(lon)
        xy = np.full((len(lat), 2), np.nan)
        if ok.any():
            xy[ok] = city.from_latlon(lat[ok], lon[ok])
        xyz = np.column_stack([xy, h])
    ts = ts + rt.time_offset_s
    keys = pc.cast(tid, pa.string()).to_numpy(zero_copy_only=False).astype(str)
    good = np.isfinite(xyz).all(axis=1) & np.isfinite(ts)
    keys, ts, xyz = keys[good], ts[good], xyz[good]
    _, inv = np.unique(keys, return_inverse=True)
    order = np.lexsort((ts, inv))
    inv, ts, xyz = inv[order], ts[order], xyz[order]
    # drop repeated times within a track (keep the first), then split at gaps and id changes
    dup = np.zeros(len(ts), bool)
    dup[1:] = (inv[1:] == inv[:-1]) & (ts[1:] <= ts[:-1])
    inv, ts, xyz = inv[~dup], ts[~dup], xyz[~dup]
    cut = np.flatnonzero((inv[1:] != inv[:-1]) | (np.diff(ts) > rt.max_gap_s)) + 1
    out = []
    for a, b in zip(np.r_[0, cut], np.r_[cut, len(ts)], strict=True):
        if b - a >= 2:
            out.append((ts[a:b].copy(), xyz[a:b].copy()))
    if not out:
        raise AssetError(f"routes.path: {path}: no track with two or more samples")
    return out
