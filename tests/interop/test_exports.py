"""Geodata exports read back with real readers, and the BlueSky round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace.city.geodesy import LocalProjection
from airspace.results.export import export_run

from .conftest import H0, LAT0, LON0

EPOCH = np.datetime64("2026-01-01T00:00:00", "ms")


def _traj(run_dir):
    t = pq.read_table(run_dir / "trajectories.parquet").to_pandas()
    t = t.sort_values(["agent_id", "t_s"], kind="stable")
    ll = LocalProjection(LAT0, LON0).to_latlon(t.x_m.to_numpy(float), t.y_m.to_numpy(float))
    t["lat"], t["lon"], t["h"] = ll[:, 0], ll[:, 1], t.z_m.to_numpy(float) + H0
    return t


def _cli(*args):
    from .test_scn_import import cli

    return cli(*args)


# ------------------------------------------------------------------ projections


def test_pyproj_and_the_hand_written_projection_agree():
    pytest.importorskip("pyproj")
    from pyproj import Geod

    from airspace.interop.geo import Frame

    rng = np.random.default_rng(1)
    x, y = rng.uniform(-20000, 20000, 500), rng.uniform(-20000, 20000, 500)
    a = Frame(LAT0, LON0, 0.0, use_pyproj=True)
    b = Frame(LAT0, LON0, 0.0, use_pyproj=False)
    lat_a, lon_a = a.latlon(x, y)
    lat_b, lon_b = b.latlon(x, y)
    np.testing.assert_allclose(lat_a, lat_b, atol=1e-11)  # ~1 um
    np.testing.assert_allclose(lon_a, lon_b, atol=1e-11)
    np.testing.assert_allclose(a.convergence_deg(x, y), b.convergence_deg(x, y), atol=1e-6)
    # independent check: the geodesic azimuth of grid north is the convergence
    la2, lo2 = b.latlon(x, y + 1.0)
    az, _, _ = Geod(ellps="WGS84").inv(lon_b, lat_b, lo2, la2)
    np.testing.assert_allclose(az, b.convergence_deg(x, y), atol=1e-4)
    # east of the central meridian in the north, grid north points east of true north
    assert b.convergence_deg(np.array([10000.0]), np.array([0.0]))[0] > 0.1


def test_epsg_3067_reference_point():
    pytest.importorskip("pyproj")
    from airspace.interop.geo import Frame

    e, n = Frame(LAT0, LON0, 0.0).to_crs("EPSG:3067", np.array([60.17]), np.array([24.94]))
    assert e[0] == pytest.approx(385700.42, abs=0.01)
    assert n[0] == pytest.approx(6672126.74, abs=0.01)


# ------------------------------------------------------------------ readers


def test_czml_reads_back_with_czml3(shared_run, tmp_path):
    pytest.importorskip("czml3")
    from czml3 import Document

    _, run_dir = shared_run
    path = export_run(run_dir, "czml", tmp_path / "t.czml")
    doc = Document.model_validate_json(path.read_text())
    t = _traj(run_dir)
    flights = {p.id: p for p in doc.packets if p.id.startswith("agent-")}
    assert len(flights) == t.agent_id.nunique() == 3
    for aid, g in t.groupby("agent_id"):
        raw = flights[f"agent-{aid}"].position.cartographicDegrees
        vals = np.asarray(raw.values if hasattr(raw, "values") else raw, float)
        assert vals.size % 4 == 0
        vals = vals.reshape(-1, 4)
        np.testing.assert_allclose(vals[:, 0], g.t_s, atol=1e-6)
        np.testing.assert_allclose(vals[:, 1], g.lon, atol=1e-9)
        np.testing.assert_allclose(vals[:, 2], g.lat, atol=1e-9)
        np.testing.assert_allclose(vals[:, 3], g.h, atol=1e-6)
    buildings = [p for p in doc.packets if p.id.startswith("building-")]
    assert len(buildings) == 2
    tops = sorted(p.polygon.extrudedHeight for p in buildings)
    assert tops == pytest.approx([60.0 + H0, 120.0 + H0])


def test_kml_reads_back_with_lxml_and_fastkml(shared_run, tmp_path):
    etree = pytest.importorskip("lxml.etree")
    _, run_dir = shared_run
    path = export_run(run_dir, "kml", tmp_path / "t.kml")
    ns = {"k": "http://www.opengis.net/kml/2.2", "gx": "http://www.google.com/kml/ext/2.2"}
    root = etree.parse(str(path))
    tracks = root.findall(".//gx:Track", ns)
    t = _traj(run_dir)
    assert len(tracks) == t.agent_id.nunique()
    names = [pm.findtext("k:name", namespaces=ns) for pm in root.findall(".//k:Placemark", ns)
             if pm.find("gx:Track", ns) is not None]  # fmt: skip
    for (aid, g), trk, name in zip(t.groupby("agent_id"), tracks, names, strict=True):
        assert name.endswith(f" {aid}")
        assert trk.findtext("k:altitudeMode", namespaces=ns) == "absolute"
        when = [np.datetime64(w.text.rstrip("Z"), "ms") for w in trk.findall("k:when", ns)]
        coord = np.array([[float(v) for v in c.text.split()]
                          for c in trk.findall("gx:coord", ns)])  # fmt: skip
        secs = (np.array(when) - EPOCH).astype(float) / 1e3
        np.testing.assert_allclose(secs, g.t_s, atol=1e-3)
        np.testing.assert_allclose(coord[:, 0], g.lon, atol=1e-9)
        np.testing.assert_allclose(coord[:, 1], g.lat, atol=1e-9)
        np.testing.assert_allclose(coord[:, 2], g.h, atol=1e-6)
    fastkml = pytest.importorskip("fastkml")
    k = fastkml.kml.KML.parse(str(path), validate=False)
    assert k is not None


def test_geojson_reads_back_with_shapely(shared_run, tmp_path):
    from shapely.geometry import shape

    _, run_dir = shared_run
    path = export_run(run_dir, "geojson", tmp_path / "t.geojson")
    doc = json.loads(path.read_text())
    t = _traj(run_dir)
    lines = [f for f in doc["features"] if f["geometry"]["type"] == "LineString"]
    assert len(lines) == t.agent_id.nunique()
    for f in lines:
        g = t[t.agent_id == f["properties"]["agent_id"]]
        geom = shape(f["geometry"])
        assert geom.is_valid and geom.has_z
        xyz = np.asarray(geom.coords)
        np.testing.assert_allclose(xyz[:, 0], g.lon, atol=1e-9)
        np.testing.assert_allclose(xyz[:, 1], g.lat, atol=1e-9)
        np.testing.assert_allclose(xyz[:, 2], g.h, atol=1e-6)
        secs = (np.array([np.datetime64(s.rstrip("Z"), "ms") for s in f["properties"]["times"]])
                - EPOCH).astype(float) / 1e3  # fmt: skip
        np.testing.assert_allclose(secs, g.t_s, atol=1e-3)
    points = [f for f in doc["features"] if f["geometry"]["type"] == "Point"]
    ev = pq.read_table(run_dir / "events.parquet")
    assert len(points) == ev.num_rows > 0
    assert {f["properties"]["event"] for f in points} == set(ev.column("kind").to_pylist())


def test_geojson_in_etrs_tm35fin(shared_run, tmp_path):
    pytest.importorskip("pyproj")
    from pyproj import Transformer

    _, run_dir = shared_run
    out = tmp_path / "tm35.geojson"
    p = _cli("export", str(run_dir), "--format", "geojson", "--crs", "EPSG:3067", "-o", str(out))
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    assert doc["crs"]["properties"]["name"] == "EPSG:3067"
    t = _traj(run_dir)
    tr = Transformer.from_crs("EPSG:4326", "EPSG:3067", always_xy=True)
    f = next(f for f in doc["features"] if f["geometry"]["type"] == "LineString")
    g = t[t.agent_id == f["properties"]["agent_id"]]
    e, n = tr.transform(g.lon.to_numpy(), g.lat.to_numpy())
    xyz = np.asarray(f["geometry"]["coordinates"])
    np.testing.assert_allclose(xyz[:, 0], e, atol=1e-3)
    np.testing.assert_allclose(xyz[:, 1], n, atol=1e-3)
    bad = _cli("export", str(run_dir), "--format", "geojson", "--crs", "EPSG:99999999")
    assert bad.returncode == 2 and bad.stderr.startswith("--crs: ")
    bad = _cli("export", str(run_dir), "--format", "shp")
    assert bad.returncode == 2 and "--format: 'shp' is not one of" in bad.stderr


def test_traffic_library_reads_the_default_export(shared_run, tmp_path):
    try:
        from traffic.core import Traffic
    except Exception as exc:
        pytest.skip(f"traffic does not import here: {exc}")
    _, run_dir = shared_run
    path = export_run(run_dir, "traffic", tmp_path / "t.parquet")
    tr = Traffic(pq.read_table(path).to_pandas())
    t = _traj(run_dir)
    assert len(tr) == t.agent_id.nunique()


def test_traffic_track_is_true_north(shared_run, tmp_path):
    _, run_dir = shared_run
    path = export_run(run_dir, "traffic", tmp_path / "t.parquet", crs=None)
    t = pq.read_table(path).to_pandas()
    # the replayed aircraft flies grid bearing atan2(10, 11) east of grid north
    rp = t[t.callsign.str.startswith("BAC")]
    grid = math.degrees(math.atan2(10.0, 11.0))
    conv = LocalProjection(LAT0, LON0).convergence_deg(rp.x_m.to_numpy(float),
                                                       rp.y_m.to_numpy(float))  # fmt: skip
    np.testing.assert_allclose(rp.track, grid + conv, atol=1e-3)
    assert (conv <= 0).all() and conv[0] < -0.005  # west of the central meridian


# ------------------------------------------------------------------ BlueSky out and back in


def test_scn_round_trip_initial_states(shared_run, tmp_path):
    from .test_scn_import import _states_after_one_step

    _, run_dir = shared_run
    scn = tmp_path / "flown.scn"
    p = _cli("export", str(run_dir), "--format", "scn", "-o", str(scn), "--every", "5")
    assert p.returncode == 0, p.stderr
    text = scn.read_text()
    assert text.count(">CRE ") == 3 and text.count(">DEL ") == 3
    out = tmp_path / "back.yaml"
    p = _cli("import-scn", str(scn), "-o", str(out), "--strict")
    assert p.returncode == 0, p.stderr
    states = _states_after_one_step(out, until_s=15.0)
    t = _traj(run_dir)
    from airspace.interop.geo import Frame

    frame = Frame(LAT0, LON0, H0, use_pyproj=False)
    first = t.groupby("agent_id").head(1)
    assert len(states) == len(first) == 3
    for _, row in first.iterrows():
        fid = next(k for k in states if k.endswith(str(row.agent_id)))
        pos, vel, city = states[fid]
        ll = city.to_latlon(pos[:1], pos[1:2])[0]
        assert (ll[0] - row.lat) * 111e3 == pytest.approx(0, abs=0.02)
        assert (ll[1] - row.lon) * 111e3 * math.cos(math.radians(LAT0)) == pytest.approx(
            0, abs=0.02)  # fmt: skip
        assert pos[2] == pytest.approx(row.h, abs=0.05)  # heights above sea level
        assert math.hypot(vel[0], vel[1]) == pytest.approx(math.hypot(row.vx_mps, row.vy_mps),
                                                           abs=0.01)  # fmt: skip
        want = frame.true_track_deg(row.x_m, row.y_m, row.vx_mps, row.vy_mps)
        got = Frame(city.origin[0], city.origin[1], 0.0, use_pyproj=False).true_track_deg(
            pos[0], pos[1], vel[0], vel[1])  # fmt: skip
        assert abs((got - want + 180) % 360 - 180) < 0.01


def test_scn_plan_export_round_trip(tmp_path):
    from .test_scn_import import DATA, _check_states, _cre_lines, _states_after_one_step

    y = tmp_path / "h.yaml"
    assert _cli("import-scn", str(DATA / "headon.scn"), "-o", str(y)).returncode == 0
    from airspace import runner
    from airspace.config import schema

    runner.run(schema.load(y, ["run.duration_s=2"]), tmp_path / "run")
    scn = tmp_path / "plan.scn"
    p = _cli("export", str(tmp_path / "run"), "--format", "scn", "--plan", "-o", str(scn))
    assert p.returncode == 0, p.stderr
    assert "RESO MVP" in scn.read_text()  # the guidance goes out too
    back = tmp_path / "back.yaml"
    p = _cli("import-scn", str(scn), "-o", str(back), "--strict")
    assert p.returncode == 0, p.stderr
    cre = {"EC35HEL1" if k == "HEL1" else "H145HEL2": v for k, v in
           _cre_lines(DATA / "headon.scn").items()}  # fmt: skip
    _check_states(_states_after_one_step(back), cre)
    # the planned waypoints come back at the same places
    a = schema.load(y).scenario.fleets
    b = schema.load(back).scenario.fleets
    wa = np.asarray(a[0].routes.flights[0].waypoints)[0]
    wb = np.asarray(b[0].routes.flights[0].waypoints)[0]
    pa = LocalProjection(*[getattr(schema.load(y).scenario.city.origin, k)
                           for k in ("lat_deg", "lon_deg")]).to_latlon(wa[:1], wa[1:2])  # fmt: skip
    pb = LocalProjection(*[getattr(schema.load(back).scenario.city.origin, k)
                           for k in ("lat_deg", "lon_deg")]).to_latlon(wb[:1], wb[1:2])  # fmt: skip
    np.testing.assert_allclose(pa, pb, atol=1e-7)
    assert wb[2] == pytest.approx(wa[2], abs=0.05) and wb[3] == pytest.approx(wa[3], abs=0.01)
