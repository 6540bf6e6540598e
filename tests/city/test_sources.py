"""World sources: procedural, GeoJSON, boxes (wall world), mesh, OSM PBF; config errors."""

from __future__ import annotations

import json

import numpy as np
import pydantic
import pytest
import shapely

from airspace.city.build import build_city
from airspace.city.config import ProceduralCity, parse_city
from airspace.city.loader import load_city_spec
from airspace.errors import AssetError, ConfigError


def test_procedural_defaults_are_a_realistic_city(procedural_embree):
    c = procedural_embree
    assert 1800 <= c.building_count <= 2300
    np.testing.assert_array_equal(c.bounds[:, :2], [[-2000, -2000], [2000, 2000]])
    h = c.heights_m
    assert h.min() >= 10.0 and h.max() <= 150.0
    assert len(c.helipads) >= 3 and len(c.helipad_names) == len(c.helipads)
    assert c.mesh.is_watertight


def test_procedural_is_deterministic_and_seeded(procedural_spec, procedural_embree):
    again = build_city(procedural_spec, ".")
    assert again.content_hash == procedural_embree.content_hash
    np.testing.assert_array_equal(again.heights_m, procedural_embree.heights_m)
    other = build_city(parse_city({"kind": "procedural", "seed": 8}))
    assert other.content_hash != procedural_embree.content_hash


def test_procedural_buildings_do_not_overlap(procedural_embree):
    fp = np.asarray(procedural_embree.footprints)
    i, j = shapely.STRtree(fp).query(fp, predicate="intersects")
    assert np.all(i == j)


def test_procedural_options():
    spec = {
        "kind": "procedural",
        "seed": 2,
        "extent_m": [1500, 1000],
        "built_fraction": 1.0,
        "height": {
            "distribution": "lognormal",
            "median_m": 25,
            "min_m": 6,
            "max_m": 90,
            "centre_weight": 1.0,
        },
        "hospitals": [
            {"name": "Meilahti", "center_m": [300, 200], "height_m": 50},
            {"name": "Auto"},
        ],
    }
    c = build_city(parse_city(spec))
    assert c.heights_m.min() >= 6 and c.heights_m.max() <= 90
    assert c.bounds[1, 0] == 750 and c.bounds[1, 1] == 500
    np.testing.assert_allclose(c.helipads[0], [300, 200, 50])
    # Taller towards the centre.
    ctr = np.array([p.centroid.coords[0] for p in c.footprints])
    r = np.hypot(ctr[:, 0], ctr[:, 1])
    assert np.corrcoef(r, c.heights_m)[0, 1] < -0.2
    with pytest.raises(ConfigError, match="overlap"):
        build_city(
            parse_city(
                {
                    "kind": "procedural",
                    "hospitals": [
                        {"name": "A", "center_m": [0, 0]},
                        {"name": "B", "center_m": [10, 0]},
                    ],
                }
            )
        )


def test_wall_world():
    """The paper's wall: x = 0, 0 <= y <= 1000 m, 0.2 m thick, 100 m tall."""
    spec = parse_city(
        {"kind": "boxes", "boxes": [{"center_m": [0, 500], "size_m": [0.2, 1000], "height_m": 100}]}
    )
    c = build_city(spec)
    a = np.array([[-10, 500, 50], [-10, 1001, 50], [-10, -1, 50], [-10, 500, 101], [-10, 0.5, 99]])
    b = a * np.array([-1, 1, 1])
    np.testing.assert_array_equal(c.occluded(a, b), [True, False, False, False, True])
    np.testing.assert_allclose(
        c.ray_distance(a[:1], np.array([[1.0, 0, 0]]), 100.0), [9.9], atol=1e-4
    )


def test_rotated_box():
    spec = parse_city(
        {
            "kind": "boxes",
            "boxes": [{"center_m": [0, 0], "size_m": [40, 2], "height_m": 10, "yaw_deg": 45}],
        }
    )
    c = build_city(spec)
    np.testing.assert_allclose(c.footprints[0].area, 80.0)
    assert c.inside(np.array([[10.0, 10.0, 5.0], [10.0, -10.0, 5.0]])).tolist() == [True, False]


def write_geojson(path, features):
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))


def square(lon, lat, d=0.001, props=None):
    ring = [[lon, lat], [lon + d, lat], [lon + d, lat + d], [lon, lat + d], [lon, lat]]
    return {
        "type": "Feature",
        "properties": props or {},
        "geometry": {"type": "Polygon", "coordinates": [ring]},
    }


def test_geojson_loader_counts_defaults(tmp_path):
    lat0, lon0 = 60.0, 25.0
    feats = [
        square(lon0, lat0, props={"height_m": 20.0, "name": "tall"}),
        square(lon0 + 0.002, lat0, props={"height_m": None}),  # default
        square(lon0 + 0.004, lat0, props={"height_m": "15 m", "min_height_m": 3}),
        square(lon0 + 0.006, lat0, props={}),  # default
        square(lon0, lat0 + 0.002, props={"kind": "building:part", "height_m": 99}),  # filtered
        {
            "type": "Feature",
            "properties": {},
            "geometry": {"type": "Point", "coordinates": [lon0, lat0]},
        },
    ]
    write_geojson(tmp_path / "b.geojson", feats)
    spec = parse_city(
        {
            "kind": "geojson",
            "path": "b.geojson",
            "origin": {"lat_deg": lat0, "lon_deg": lon0, "h_m": 0},
            "default_height_m": 12,
        }
    )
    c = build_city(spec, tmp_path)
    assert c.building_count == 4
    assert c.defaults_applied == 2
    np.testing.assert_allclose(c.heights_m, [20, 12, 15, 12])
    np.testing.assert_allclose(c.base_m, [0, 0, 3, 0])
    assert c.names[0] == "tall"
    # 0.001 deg at 60 N: ~55.8 m east, ~111.4 m north; the first corner is the origin.
    b = c.footprints[0].bounds
    np.testing.assert_allclose(b[:2], [0, 0], atol=1e-6)
    np.testing.assert_allclose(b[2:], [55.8, 111.7], rtol=3e-3)
    assert c.mesh.is_watertight
    assert c.info()["defaults_applied"] == 2


def test_geojson_polygon_with_hole(tmp_path):
    outer = [[25.0, 60.0], [25.002, 60.0], [25.002, 60.001], [25.0, 60.001], [25.0, 60.0]]
    hole = [
        [25.0005, 60.0003],
        [25.0005, 60.0007],
        [25.0015, 60.0007],
        [25.0015, 60.0003],
        [25.0005, 60.0003],
    ]
    feat = {
        "type": "Feature",
        "properties": {"height_m": 10},
        "geometry": {"type": "Polygon", "coordinates": [outer, hole]},
    }
    write_geojson(tmp_path / "h.geojson", [feat])
    c = build_city(
        parse_city(
            {"kind": "geojson", "path": "h.geojson", "origin": {"lat_deg": 60.0, "lon_deg": 25.0}}
        ),
        tmp_path,
    )
    assert c.mesh.is_watertight
    np.testing.assert_allclose(c.mesh.volume, c.footprints[0].area * 10, rtol=1e-9)
    mid = np.array(c.footprints[0].interiors[0].centroid.coords[0])
    assert not c.inside(np.array([[*mid, 5.0]]))[0]
    # A ray down the courtyard reaches the ground; through the roof it stops at 10 m.
    assert np.isinf(c.ray_distance(np.array([[*mid, 50.0]]), np.array([[0, 0, -1.0]]), 49.0))[0]


def test_helsinki_world(helsinki):
    assert helsinki.building_count == 446
    assert helsinki.defaults_applied == 279
    assert helsinki.triangle_count == 25284  # the shared GLB's face count
    assert helsinki.heights_m.max() == 70.0  # Hotelli Torni
    assert len(helsinki.helipads) == 3
    assert not helsinki.inside(helsinki.helipads + [0, 0, 1.0]).any()
    assert helsinki.mesh.is_watertight


def test_geojson_errors(tmp_path):
    spec = parse_city({"kind": "geojson", "path": "missing.geojson"})
    with pytest.raises(AssetError, match="not found"):
        build_city(spec, tmp_path)
    (tmp_path / "bad.geojson").write_text("{not json")
    with pytest.raises(AssetError, match="not readable"):
        build_city(parse_city({"kind": "geojson", "path": "bad.geojson"}), tmp_path)
    (tmp_path / "pt.geojson").write_text(json.dumps({"type": "Point", "coordinates": [0, 0]}))
    with pytest.raises(AssetError, match="FeatureCollection"):
        build_city(parse_city({"kind": "geojson", "path": "pt.geojson"}), tmp_path)


def test_mesh_errors(tmp_path):
    with pytest.raises(AssetError, match="not found"):
        build_city(parse_city({"kind": "mesh", "path": "x.obj"}), tmp_path)
    (tmp_path / "x.obj").write_text("garbage\n")
    with pytest.raises(AssetError):
        build_city(parse_city({"kind": "mesh", "path": "x.obj"}), tmp_path)


def test_mesh_units_and_offset(tmp_path):
    import trimesh

    trimesh.creation.box((10, 20, 30)).export(tmp_path / "b.stl")  # centred on 0
    c = build_city(
        parse_city({"kind": "mesh", "path": "b.stl", "units": 0.5, "offset_m": [100, 0, 7.5]}),
        tmp_path,
    )
    np.testing.assert_allclose(c.mesh.bounds, [[97.5, -5, 0], [102.5, 5, 15]])
    assert c.inside(np.array([[100.0, 0, 1]]))[0]
    assert c.building_count == 1


def test_osm_pbf_without_osmium_is_a_clear_error(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "osmium", None)  # import osmium -> ImportError
    with pytest.raises(ConfigError, match="osmium"):
        build_city(parse_city({"kind": "osm_pbf", "path": "x.osm.pbf"}), tmp_path)


def test_osm_pbf_matches_the_geojson_extract(helsinki):
    pytest.importorskip("osmium")
    from .conftest import WORLDS

    spec = parse_city(
        {
            "kind": "osm_pbf",
            "path": "data/helsinki_center.osm.pbf",
            "origin": {"lat_deg": 60.1716, "lon_deg": 24.9443},
        }
    )
    c = build_city(spec, WORLDS)
    assert c.building_count == 446
    assert c.defaults_applied == helsinki.defaults_applied == 279
    np.testing.assert_allclose(np.sort(c.heights_m), np.sort(helsinki.heights_m))
    assert c.triangle_count == helsinki.triangle_count
    with pytest.raises(AssetError):
        build_city(parse_city({"kind": "osm_pbf", "path": "nope.pbf"}), WORLDS)


def test_config_models_are_strict():
    with pytest.raises(pydantic.ValidationError):
        parse_city({"kind": "procedural", "blok_m": 3})
    with pytest.raises(pydantic.ValidationError):
        parse_city({"kind": "castle"})
    with pytest.raises(pydantic.ValidationError):
        parse_city({"kind": "none", "helipads": [{"name": "x"}]})
    spec = parse_city({"kind": "procedural"})
    assert isinstance(spec, ProceduralCity)
    with pytest.raises(pydantic.ValidationError):
        spec.seed = 3  # frozen


def test_loader_errors_name_file_and_path(tmp_path):
    f = tmp_path / "w.yaml"
    f.write_text("city:\n  kind: procedural\n  seed: x\n  blok_m: 3\n")
    with pytest.raises(ConfigError) as ei:
        load_city_spec(f)
    msg = str(ei.value)
    assert f"{f}:3:3: city.seed:" in msg
    assert f"{f}:4:3: city.blok_m: unknown key; did you mean 'block_m'?" in msg
    f.write_text("run: {}\n")
    with pytest.raises(ConfigError, match="city: missing"):
        load_city_spec(f)
    with pytest.raises(ConfigError, match="cannot read"):
        load_city_spec(tmp_path / "nope.yaml")


def test_every_shipped_world_builds():
    from airspace.city.loader import load_city

    from .conftest import WORLDS

    for f in sorted(WORLDS.glob("*.yaml")):
        c = load_city(f)
        assert c.building_count >= 1, f
        assert np.all(c.bounds[1] > c.bounds[0]), f


def test_hospital_count_shorthand():
    c = build_city(parse_city({"kind": "procedural", "hospitals": 5}))
    assert len(c.helipads) == 5
    assert c.helipad_names[0] == "Hospital 1 helipad"
    assert len(build_city(parse_city({"kind": "procedural", "hospitals": 0})).helipads) == 0


def test_city_has_every_protocol_member(procedural_embree):
    from airspace.city.protocol import Geometry

    members = [m for m in dir(Geometry) if not m.startswith("_")]
    members += list(Geometry.__annotations__)
    for m in members:
        assert hasattr(procedural_embree, m), m
