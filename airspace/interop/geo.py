"""Geodata exports of a run: CZML (CesiumJS), KML (Google Earth), GeoJSON (QGIS, kepler.gl), scn.

Positions are WGS84 latitude/longitude from the city frame's transverse Mercator, through PROJ
(``pyproj``) when it is installed and the hand-written projection of
:mod:`airspace.city.geodesy` otherwise (the two agree to below a micrometre; a test checks it).
Heights are geodetic (ellipsoidal): ``z + city.origin.h_m``. Tracks are true north (grid
azimuth plus the meridian convergence). ``--crs EPSG:xxxx`` gives GeoJSON coordinates in that
frame instead (e.g. EPSG:3067, ETRS-TM35FIN, for Helsinki).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from airspace.errors import AssetError, ConfigError
from airspace.interop.io import atomic_write_text

EPOCH_DEFAULT = "2026-01-01T00:00:00Z"


def have_pyproj() -> bool:
    try:
        import pyproj  # noqa: F401
    except ImportError:
        return False
    return True


class Frame:
    """The run's city frame as a geodetic frame: lat/lon, true-north convergence, EPSG output."""

    def __init__(self, lat0: float, lon0: float, h0: float, *, use_pyproj: bool | None = None):
        from airspace.city.geodesy import LocalProjection

        self.lat0, self.lon0, self.h0 = lat0, lon0, h0
        self.fallback = LocalProjection(lat0, lon0)
        self.pyproj = have_pyproj() if use_pyproj is None else use_pyproj
        if self.pyproj:
            from pyproj import CRS, Proj, Transformer

            self.crs = CRS.from_proj4(f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k=1 "
                                      "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")  # fmt: skip
            self._inv = Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)
            self._proj = Proj(self.crs)

    def latlon(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.pyproj:
            lon, lat = self._inv.transform(np.asarray(x, float), np.asarray(y, float))
            return np.asarray(lat), np.asarray(lon)
        ll = self.fallback.to_latlon(x, y)
        return ll[..., 0], ll[..., 1]

    def convergence_deg(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self.pyproj:
            lat, lon = self.latlon(x, y)
            return np.asarray(self._proj.get_factors(lon, lat).meridian_convergence)
        return self.fallback.convergence_deg(x, y)

    def true_track_deg(self, x, y, vx, vy) -> np.ndarray:
        """Compass track over the ground, degrees from true north, clockwise."""
        grid = np.degrees(np.arctan2(vx, vy))
        return np.mod(grid + self.convergence_deg(x, y), 360.0)

    def to_crs(self, crs: str, lat: np.ndarray, lon: np.ndarray):
        if not self.pyproj:
            raise ConfigError("--crs: needs pyproj (pip install 'airspace[interop]')")
        from pyproj import CRS, Transformer
        from pyproj.exceptions import CRSError

        try:
            tr = Transformer.from_crs("EPSG:4326", CRS.from_user_input(crs), always_xy=True)
        except CRSError as exc:
            raise ConfigError(
                f"--crs: {crs!r} is not a coordinate reference system ({exc})"
            ) from None
        e, n = tr.transform(lon, lat)
        return np.asarray(e), np.asarray(n)


@dataclass
class RunData:
    """A run's trajectories in geodetic terms, grouped by agent (rows sorted by agent, time)."""

    frame: Frame
    t_s: np.ndarray
    agent: np.ndarray
    fleet: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h_m: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    v_h: np.ndarray
    vz: np.ndarray
    track_deg: np.ndarray
    bounds: np.ndarray  # (A + 1,) row offsets per agent
    events: dict
    agents: dict
    manifest: dict
    epoch: np.datetime64

    def iso(self, t: np.ndarray) -> list[str]:
        ts = self.epoch + (np.asarray(t) * 1e6).astype("timedelta64[us]")
        return [str(v) + "Z" for v in ts.astype("datetime64[ms]")]


def load_run(run_dir: Path, epoch_utc: str = EPOCH_DEFAULT, *, use_pyproj=None) -> RunData:
    run_dir = Path(run_dir)
    src = run_dir / "trajectories.parquet"
    mpath = run_dir / "manifest.json"
    if not src.exists() or not mpath.exists():
        raise AssetError(f"{run_dir}: no trajectories.parquet/manifest.json (was the run "
                         "complete?)")  # fmt: skip
    man = json.loads(mpath.read_text())
    org = man["config"]["city"]["origin"]
    frame = Frame(float(org["lat_deg"]), float(org["lon_deg"]), float(org["h_m"]),
                  use_pyproj=use_pyproj)  # fmt: skip
    t = pq.read_table(src).to_pandas()
    t = t.sort_values(["agent_id", "t_s"], kind="stable")
    x, y, z = (t[c].to_numpy(np.float64) for c in ("x_m", "y_m", "z_m"))
    vx, vy, vz = (t[c].to_numpy(np.float64) for c in ("vx_mps", "vy_mps", "vz_mps"))
    lat, lon = frame.latlon(x, y)
    aid = t["agent_id"].to_numpy()
    cut = np.flatnonzero(np.diff(aid)) + 1
    bounds = np.concatenate([[0], cut, [len(aid)]]).astype(np.int64)
    ev = {}
    if (run_dir / "events.parquet").exists():
        e = pq.read_table(run_dir / "events.parquet").to_pandas()
        ev = {c: e[c].to_numpy() for c in e.columns}
        if len(e):
            ev["lat"], ev["lon"] = frame.latlon(e["x_m"].to_numpy(float), e["y_m"].to_numpy(float))
    ag = {}
    if (run_dir / "agents.parquet").exists():
        a = pq.read_table(run_dir / "agents.parquet").to_pandas()
        ag = {c: a[c].to_numpy() for c in a.columns}
    try:
        epoch = np.datetime64(epoch_utc.rstrip("Z"), "us")
    except ValueError:
        raise ConfigError(f"--epoch: {epoch_utc!r} is not an ISO-8601 UTC time") from None
    return RunData(frame, t["t_s"].to_numpy(np.float64), aid,
                   t["fleet"].astype(str).to_numpy(), lat, lon, z + frame.h0, x, y, z,
                   np.hypot(vx, vy), vz, frame.true_track_deg(x, y, vx, vy), bounds, ev, ag,
                   man, epoch)  # fmt: skip


def _groups(d: RunData):
    for a, b in zip(d.bounds[:-1], d.bounds[1:], strict=True):
        if b > a:
            yield int(d.agent[a]), slice(int(a), int(b))


# ------------------------------------------------------------------ CZML


def export_czml(d: RunData, out: Path) -> Path:
    """CesiumJS: one packet per flight with time-tagged cartographic positions; buildings."""
    from datetime import UTC, datetime, timedelta

    from czml3 import CZML_VERSION, Document, Packet
    from czml3.properties import (
        Clock,
        Color,
        Material,
        Point,
        Polygon,
        PolylineMaterial,
        Position,
        PositionList,
        SolidColorMaterial,
    )  # fmt: skip
    from czml3.properties import Path as CPath
    from czml3.types import IntervalValue, TimeInterval

    t0 = datetime.fromisoformat(str(d.epoch.astype("datetime64[us]"))).replace(tzinfo=UTC)
    start = t0 + timedelta(seconds=float(d.t_s.min()) if len(d.t_s) else 0.0)
    end = t0 + timedelta(seconds=float(d.t_s.max()) if len(d.t_s) else 1.0)
    packets = [Packet(id="document", name=d.manifest.get("scenario_file", "airspace run"),
                      version=CZML_VERSION,
                      clock=IntervalValue(start=start, end=end,
                                          value=Clock(currentTime=start,
                                                      multiplier=10)))]  # fmt: skip
    for aid, sl in _groups(d):
        ts = d.t_s[sl]
        flat = np.column_stack([ts, d.lon[sl], d.lat[sl], d.h_m[sl]]).ravel().tolist()
        a = t0 + timedelta(seconds=float(ts[0]))
        b = t0 + timedelta(seconds=float(ts[-1]))
        packets.append(Packet(
            id=f"agent-{aid}", name=f"{d.fleet[sl.start]} {aid}",
            availability=TimeInterval(start=a, end=b),
            position=Position(epoch=t0, cartographicDegrees=flat),
            point=Point(pixelSize=6, color=Color(rgba=[255, 200, 0, 255])),
            path=CPath(leadTime=0, trailTime=60, width=2, material=PolylineMaterial(
                solidColor=SolidColorMaterial(color=Color(rgba=[255, 200, 0, 255])))),
        ))  # fmt: skip
    for i, (ring, top) in enumerate(_building_rings(d)):
        packets.append(Packet(
            id=f"building-{i}",
            polygon=Polygon(positions=PositionList(cartographicDegrees=ring),
                            extrudedHeight=top, height=d.frame.h0,
                            material=Material(solidColor=SolidColorMaterial(
                                color=Color(rgba=[160, 160, 170, 200])))),
        ))  # fmt: skip
    doc = Document(packets=packets)
    return atomic_write_text(out, doc.dumps())


def _building_rings(d: RunData, limit: int = 20000):
    """Footprint rings ``[lon, lat, h, ...]`` and roof heights of the run's city (if any)."""
    try:
        from airspace.city.build import build_city
        from airspace.config.schema import scenario_from_config

        scn = scenario_from_config(d.manifest["config"])
        if scn.city.kind == "none":
            return []
        city = build_city(scn.city, Path(d.manifest["scenario_file"]).parent)
    except Exception:
        return []
    out = []
    for fp, top in list(zip(city.footprints, city.heights_m, strict=True))[:limit]:
        ring = np.asarray(fp.exterior.coords)[:-1]
        lat, lon = d.frame.latlon(ring[:, 0], ring[:, 1])
        flat = np.column_stack([lon, lat, np.full(len(lat), d.frame.h0)]).ravel().tolist()
        out.append((flat, float(top) + d.frame.h0))
    return out


# ------------------------------------------------------------------ KML


def export_kml(d: RunData, out: Path) -> Path:
    """Google Earth: a ``gx:Track`` per flight (absolute heights), events as placemarks."""
    import simplekml

    kml = simplekml.Kml(name=str(d.manifest.get("scenario_file", "airspace run")))
    fol = kml.newfolder(name="flights")
    for aid, sl in _groups(d):
        trk = fol.newgxtrack(name=f"{d.fleet[sl.start]} {aid}")
        trk.altitudemode = simplekml.AltitudeMode.absolute
        trk.newwhen(d.iso(d.t_s[sl]))
        trk.newgxcoord(list(zip(d.lon[sl].tolist(), d.lat[sl].tolist(), d.h_m[sl].tolist(),
                                strict=True)))  # fmt: skip
    ev = d.events
    if ev and len(ev.get("t_s", [])):
        efol = kml.newfolder(name="events")
        kinds = ev["kind"].astype(str)
        when = d.iso(ev["t_s"])
        for i in np.flatnonzero(~np.isin(kinds, ["departure", "arrival", "mode_change",
                                                 "detection", "los_end"])):  # fmt: skip
            p = efol.newpoint(name=f"{kinds[i]} {ev['agent_a'][i]}-{ev['agent_b'][i]}",
                              coords=[(float(ev["lon"][i]), float(ev["lat"][i]),
                                       float(ev["z_m"][i]) + d.frame.h0)])  # fmt: skip
            p.altitudemode = simplekml.AltitudeMode.absolute
            p.timestamp.when = when[i]
    return atomic_write_text(out, kml.kml())


# ------------------------------------------------------------------ GeoJSON


def export_geojson(d: RunData, out: Path, crs: str | None = None) -> Path:
    """A LineString per flight (3-D positions, ``times`` per vertex), events as points."""
    feats = []
    e_all = n_all = None
    if crs:
        e_all, n_all = d.frame.to_crs(crs, d.lat, d.lon)
    for aid, sl in _groups(d):
        if crs:
            xy = np.column_stack([e_all[sl], n_all[sl]])
        else:
            xy = np.column_stack([d.lon[sl], d.lat[sl]])
        coords = np.column_stack([xy, d.h_m[sl]]).tolist()
        geom = ({"type": "LineString", "coordinates": coords} if len(coords) > 1
                else {"type": "Point", "coordinates": coords[0]})  # fmt: skip
        feats.append({"type": "Feature", "geometry": geom, "properties": {
            "agent_id": aid, "fleet": str(d.fleet[sl.start]),
            "times": d.iso(d.t_s[sl]), "t_s": d.t_s[sl].tolist(),
            "track_deg": np.round(d.track_deg[sl], 4).tolist(),
            "groundspeed_mps": np.round(d.v_h[sl], 3).tolist()}})  # fmt: skip
    ev = d.events
    if ev and len(ev.get("t_s", [])):
        if crs:
            ex, ey = d.frame.to_crs(crs, ev["lat"], ev["lon"])
        else:
            ex, ey = ev["lon"], ev["lat"]
        when = d.iso(ev["t_s"])
        for i in range(len(ev["t_s"])):
            feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": [
                float(ex[i]), float(ey[i]), float(ev["z_m"][i]) + d.frame.h0]},
                "properties": {"event": str(ev["kind"][i]), "time": when[i],
                               "t_s": float(ev["t_s"][i]), "agent_a": int(ev["agent_a"][i]),
                               "agent_b": int(ev["agent_b"][i])}})  # fmt: skip
    doc = {"type": "FeatureCollection", "features": feats}
    if crs:  # not RFC 7946 (which is WGS84 only); QGIS and GDAL read the named CRS
        doc["crs"] = {"type": "name", "properties": {"name": crs}}
    return atomic_write_text(out, json.dumps(doc))


# ------------------------------------------------------------------ BlueSky scenario


def export_scn(d: RunData, out: Path, every_s: float = 10.0) -> Path:
    """A BlueSky scenario of the flown trajectories: CRE at the first sample, then an ADDWPT
    per sample every ``every_s`` seconds (and the last), with altitude and speed."""
    from airspace.interop.bluesky import write_scn

    aircraft = {}
    if d.agents:
        aircraft = dict(zip(d.agents["agent_id"].tolist(), d.agents["aircraft"].astype(str),
                            strict=True))  # fmt: skip
    flights = []
    for aid, sl in _groups(d):
        ts = d.t_s[sl]
        keep = np.unique(np.concatenate([
            np.flatnonzero(np.diff(np.floor((ts - ts[0]) / every_s), prepend=-1) > 0),
            [len(ts) - 1]]))  # fmt: skip
        sel = np.arange(sl.start, sl.stop)[keep]
        typ = aircraft.get(aid, "EC35").upper()
        flights.append({"acid": f"{d.fleet[sl.start].upper()[:4]}{aid}", "actype": typ,
                        "t0_s": float(ts[0]), "lat": d.lat[sel], "lon": d.lon[sel],
                        "alt_m": d.h_m[sel], "tas_mps": d.v_h[sel],
                        "hdg_deg": float(d.track_deg[sel[0]]),
                        "t_end_s": float(ts[-1]) + 1e-3})  # fmt: skip
    sep = d.manifest["config"].get("separation")
    return write_scn(out, flights, header=f"airspace run {d.manifest.get('scenario_file', '')}: "
                     "flown trajectories", separation=sep,
                     guidance=_bluesky_guidance(d.manifest))  # fmt: skip


def _bluesky_guidance(man: dict) -> str:
    """``mvp`` when every fleet flies BlueSky's MVP (BlueSky's RESO is global), else none."""
    g = [f.get("guidance") for f in man["config"].get("fleets", [])]
    return "mvp" if g and all(x == "mvp" for x in g) else "none"


def export_plan_scn(run_dir: Path, out: Path) -> Path:
    """A BlueSky scenario of the initial plan: CRE at each planned start, ADDWPT per waypoint.

    Only fixed plans can be written (``flights`` and ``explicit`` routes); random routes are
    drawn during the run, so their flown trajectories are the plan (``--format scn``).
    """
    from airspace.config.schema import ExplicitRoute, FlightList, scenario_from_config
    from airspace.interop.bluesky import write_scn

    run_dir = Path(run_dir)
    mpath = run_dir / "manifest.json"
    if not mpath.exists():
        raise AssetError(f"{run_dir}: no manifest.json; is this an `airspace run` folder?")
    man = json.loads(mpath.read_text())
    scn = scenario_from_config(man["config"])
    org = scn.city.origin
    frame = Frame(org.lat_deg, org.lon_deg, org.h_m)
    flights = []
    for fleet in scn.fleets:
        rt = fleet.routes
        if isinstance(rt, FlightList):
            items = [(f.id, f.t_departure_s, f.start_m, f.start_speed_mps, f.start_heading_deg,
                      f.waypoints, f.t_end_s) for f in rt.flights]  # fmt: skip
        elif isinstance(rt, ExplicitRoute):
            items = [(f"{i}", 0.0, rt.start_m, rt.start_speed_mps, rt.start_heading_deg,
                      rt.waypoints, None) for i in range(fleet.count)]  # fmt: skip
        else:
            raise ConfigError(f"--plan: fleet {fleet.name!r} has {rt.kind} routes, which are "
                              "not a fixed plan; export the flown trajectories (without "
                              "--plan)")  # fmt: skip
        for fid, t0, start, v0, h0, wps, t_end in items:
            w = np.asarray(wps, float)
            x = np.r_[start[0], w[:, 0]]
            y = np.r_[start[1], w[:, 1]]
            z = np.r_[start[2], w[:, 2]]
            v = np.r_[v0, w[:, 3]]
            lat, lon = frame.latlon(x, y)
            h = np.radians(h0)
            trk = frame.true_track_deg(x[:1], y[:1], np.cos([h]), np.sin([h]))[0]
            acid = f"{fleet.name.upper()[:4]}{fid}".replace(" ", "")
            flights.append({"acid": acid, "actype": fleet.aircraft.upper(), "t0_s": t0,
                            "lat": lat, "lon": lon, "alt_m": z + org.h_m, "tas_mps": v,
                            "hdg_deg": float(trk), "t_end_s": t_end})  # fmt: skip
    return write_scn(out, flights, header=f"airspace plan of {man.get('scenario_file', '')}",
                     separation=man["config"].get("separation"),
                     guidance=_bluesky_guidance(man))  # fmt: skip
