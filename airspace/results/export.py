"""Export a run's trajectories in the ``traffic`` / OpenSky conventions (latitude, longitude).

``traffic.core.Flight`` reads the result directly: ``timestamp`` (UTC), ``icao24``, ``callsign``,
``flight_id``, ``latitude``/``longitude`` (WGS84 degrees), ``altitude`` and ``geoaltitude`` [ft],
``groundspeed`` [kt], ``track`` [deg from true north, clockwise], ``vertical_rate`` [ft/min]. The SI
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


def _true_track(man: dict, x, y, vx, vy) -> np.ndarray:
    """Compass track [deg] from true north: grid azimuth plus the meridian convergence."""
    from airspace.interop.geo import Frame

    org = man["config"]["city"]["origin"]
    return Frame(float(org["lat_deg"]), float(org["lon_deg"]), 0.0).true_track_deg(x, y, vx, vy)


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
        "track": _true_track(man, x, y, vx, vy),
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


FORMATS = {"traffic": "traffic.parquet", "czml": "traffic.czml", "kml": "traffic.kml",
           "geojson": "traffic.geojson", "scn": "traffic.scn"}  # fmt: skip


def export_run(run_dir: Path, fmt: str, out: Path | None = None, *, epoch: str = EPOCH_DEFAULT,
               crs: str | None = None, every_s: float = 10.0, city=None,
               plan: bool = False) -> Path:  # fmt: skip
    """Write one export format of ``run_dir`` (default file ``RUN_DIR/traffic.<ext>``).

    ``city`` is the run's city, or a callable ``run_dir -> city`` (built only when needed).
    """
    from airspace.errors import ConfigError

    fmt = fmt.lower()
    if fmt not in FORMATS:
        raise ConfigError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    run_dir = Path(run_dir)
    path = Path(out) if out else run_dir / FORMATS[fmt]
    if fmt == "traffic":
        c = city(run_dir) if callable(city) else (city or city_of_run(run_dir))
        p = export_traffic(run_dir, c, path, epoch)
        if crs:
            _add_crs_columns(p, crs)
        return p
    from airspace.interop import geo

    if plan:
        if fmt != "scn":
            raise ConfigError("--plan: only with --format scn")
        return geo.export_plan_scn(run_dir, path)
    d = geo.load_run(run_dir, epoch)
    if fmt == "czml":
        return geo.export_czml(d, path)
    if fmt == "kml":
        return geo.export_kml(d, path)
    if fmt == "geojson":
        return geo.export_geojson(d, path, crs)
    return geo.export_scn(d, path, every_s)


def _add_crs_columns(path: Path, crs: str) -> None:
    """Add ``easting_m``/``northing_m`` in ``crs`` to an exported traffic table."""
    from airspace.interop.geo import Frame

    t = pq.read_table(path)
    lat = t.column("latitude").to_numpy()
    lon = t.column("longitude").to_numpy()
    e, n = Frame(0.0, 0.0, 0.0).to_crs(crs, lat, lon)
    t = t.append_column(pa.field("easting_m", pa.float64(), metadata={"unit": "m", "crs": crs}),
                        pa.array(e))  # fmt: skip
    t = t.append_column(pa.field("northing_m", pa.float64(), metadata={"unit": "m", "crs": crs}),
                        pa.array(n))  # fmt: skip
    w = tables.AtomicParquet(path, t.schema)
    w.write({k: t.column(k).combine_chunks() for k in t.column_names})
    w.close()


def city_of_run(run_dir: Path):
    """The city of a complete results folder, rebuilt from its manifest (located errors)."""
    from pydantic import ValidationError

    from airspace.city.build import build_city
    from airspace.config.schema import scenario_from_config
    from airspace.runner import manifest_status

    run_dir = Path(run_dir)
    mpath = run_dir / "manifest.json"
    if not mpath.is_file():
        raise AssetError(f"{mpath}:1:1: (file): not found; is {run_dir} an `airspace run` "
                         "folder?")  # fmt: skip
    try:
        man = json.loads(mpath.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise AssetError(f"{mpath}:{exc.lineno}:{exc.colno}: (top): not JSON: {exc.msg}") from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise AssetError(f"{mpath}:1:1: (top): not a readable JSON manifest "
                         f"({type(exc).__name__})") from None  # fmt: skip
    if not isinstance(man, dict) or "status" not in man:
        raise AssetError(f"{mpath}:1:1: status: missing; this is not the manifest of an "
                         "`airspace run` folder")  # fmt: skip
    status = manifest_status(run_dir)
    if status != "complete":
        raise AssetError(f"{mpath}:1:1: status: the run is {status}, not complete; its tables "
                         "are missing or partial")  # fmt: skip
    if not isinstance(man, dict) or not isinstance(man.get("config"), dict):
        raise AssetError(f"{mpath}:1:1: config: missing; this is not the manifest of an "
                         "`airspace run` folder")  # fmt: skip
    try:
        scn = scenario_from_config(man["config"])
    except ValidationError as exc:
        raise AssetError(f"{mpath}:1:1: config: does not validate ({exc.error_count()} "
                         "errors); was the manifest edited?") from None  # fmt: skip
    return build_city(scn.city, Path(str(man.get("scenario_file", "."))).parent)

