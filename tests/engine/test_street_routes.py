"""Street routes: never through a building, layered by heading below the street's roofs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pytest
import shapely

import airspace
from airspace import runner
from airspace.config import schema
from airspace.errors import ConfigError
from airspace.city.city import City
from airspace.config.schema import Resolved
from airspace.systems.streets import StreetTraffic

ROOT = Path(__file__).resolve().parents[2]

DRONE = """\
aircraft_types:
  drone:
    accel_max_mps2: 3.0
    v_max_mps: 20.0
    climb_max_mps: 3.0
    descent_max_mps: 2.0
    vz_accel_max_mps2: 2.0
    turn_rate_max_dps: 120.0
    radius_m: 0.5
    sensors:
      visual: {range_m: 150.0}
      cooperative: {transponder: false, receiver: false}
course_keeping: {switch_radius_m: 2, arrive_radius_m: 3, k_psi_per_s: 1.0, k_v_per_s: 1.0,
                 decel_fraction: 0.3}
separation: {horizontal_m: 15, vertical_m: 1.5, lookahead_s: 10, nmac_horizontal_m: 5,
             nmac_vertical_m: 1}
"""

GRID = """\
city:
  kind: procedural
  seed: 11
  extent_m: [1200, 1200]
  hospitals: 1
  height: {distribution: uniform, min_m: 10, max_m: 60}
run: {duration_s: DURATION, dt_s: 0.1, seed: 2, record_every_s: 1.0}
""" + DRONE + """\
fleets:
  - name: d
    count: COUNT
    aircraft: drone
    routes: {kind: streets, min_length_m: 300, max_length_m: 1200, cruise_speed_mps: 10,
             layer_base_m: 3, layer_step_m: 2, roof_margin_m: 1}
"""


def grid(tmp_path, count=60, duration=60.0) -> Path:
    p = tmp_path / "grid_streets.yaml"
    p.write_text(GRID.replace("COUNT", str(count)).replace("DURATION", str(duration)))
    return p


def planned_routes(sim: airspace.Simulation, fi: int = 0):
    """Whole waypoint lists of every flight planned so far: list of (m, 4) arrays."""
    st = sim.world.resources[StreetTraffic]
    _, ptr, cnt = st.cache[fi]
    return [st.wp[p : p + c] for p, c in zip(ptr, cnt, strict=True)]


def check_routes(sim: airspace.Simulation, routes) -> int:
    """Every segment against the city's geometry; every leg against its street and layer.

    Returns the number of level street legs checked against the layer of their heading.
    """
    scn = sim.world.resources[Resolved].scenario
    city = sim.world.resources[City]
    rt = scn.fleets[0].routes
    radius = scn.aircraft_types[scn.fleets[0].aircraft].radius_m
    ground = city.ground_z_m
    a = np.concatenate([r[:-1, :3] for r in routes])
    b = np.concatenate([r[1:, :3] for r in routes])
    # no segment crosses a building surface (Embree / numpy rays)
    assert not city.occluded(a, b).any()
    # every point of every segment keeps the wall clearance from the rotor disc (exact prisms)
    t = np.linspace(0.0, 1.0, 11)[None, :, None]
    pts = (a[:, None, :] * (1 - t) + b[:, None, :] * t).reshape(-1, 3)
    assert not city.inside(pts).any()
    clear = city.disc_clearance(pts, radius)
    assert clear.min() >= rt.wall_clearance_m - 1e-6
    # street legs: below the rooftop height of their street (median roof within the corridor,
    # recomputed here from the footprints), at or below the layer of their heading
    horiz = np.hypot(*(b[:, :2] - a[:, :2]).T) > 1e-6
    a, b = a[horiz], b[horiz]
    lines = shapely.linestrings(np.stack([a[:, :2], b[:, :2]], axis=1))
    tree = shapely.STRtree(np.asarray(city.footprints, dtype=object))
    li, bi = tree.query(lines, predicate="dwithin", distance=rt.corridor_m)
    roof = np.full(len(a), np.inf)
    for i in np.unique(li):  # a test oracle, not the engine
        roof[i] = np.median(city.heights_m[bi[li == i]])
    top = np.maximum(a[:, 2], b[:, 2])
    assert np.all(top + rt.roof_margin_m <= roof + 1e-9)
    # the layer of each leg's heading: sectors of 360 / layers deg centred on east, north, ...
    hd = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
    w = 2 * np.pi / rt.layers
    sector = np.floor(np.mod(hd + w / 2, 2 * np.pi) / w).astype(int) % rt.layers
    layer = ground + np.asarray(rt.layer_z())[sector]
    # legs of at least 3 m (shorter ones may join two street segments where a node waypoint
    # within a metre of the previous one was left out)
    whole = np.hypot(*(b[:, :2] - a[:, :2]).T) >= 3.0
    assert whole.mean() > 0.8
    assert np.all(top[whole] <= layer[whole] + 1e-9)
    level = whole & (np.abs(a[:, 2] - b[:, 2]) < 1e-9)
    np.testing.assert_allclose(a[level, 2], layer[level])  # a level leg flies its layer
    assert np.isfinite(roof).mean() > 0.5  # most legs do run between buildings
    return int(level.sum())


def test_grid_routes_never_touch_a_building_and_fly_their_layer(tmp_path):
    sim = airspace.Simulation(schema.load(grid(tmp_path, count=150)))
    sim.step(1)
    routes = planned_routes(sim)
    assert len(routes) == 150
    assert check_routes(sim, routes) > 1000
    # layers by heading: all four sectors are flown, each at its own altitude
    zs = np.unique(np.round(np.concatenate([r[1:-1, 2] for r in routes]), 6))
    assert set(zs.tolist()) <= {3.0, 5.0, 7.0, 9.0} and len(zs) == 4
    # initial traffic starts in the air on its route (warm start)
    z = sim.states()["z_m"].to_numpy()
    assert np.median(z) >= 3.0


def test_helsinki_osm_routes_never_touch_a_building(tmp_path):
    pytest.importorskip("osmium")
    res = schema.load(ROOT / "worlds" / "helsinki_streets.yaml", ["fleets.0.count=200"])
    sim = airspace.Simulation(res)
    sim.step(1)
    routes = planned_routes(sim)
    assert len(routes) == 200
    assert check_routes(sim, routes) > 1000
    g = sim.world.resources[StreetTraffic].graphs[0]
    assert g.endpoints.size > 1000  # most of the centre's streets are connected


def test_street_traffic_flies_without_building_collisions_and_arrives(tmp_path):
    p = grid(tmp_path, count=60, duration=150.0)
    res = airspace.run(schema.load(p))
    ev = res.events
    kinds = ev["kind"].to_pylist()
    assert kinds.count("collision") == 0 and kinds.count("ground_collision") == 0
    assert res.summary.arrivals >= 20
    # course keeping alone along a paged street route: the unimpeded flight is the flight
    ag = res.agents.to_pandas()
    alone = ag[ag.arrived & (ag.min_separation_m.isna() | (ag.time_avoiding_s == 0))]
    assert len(alone) >= 20
    np.testing.assert_allclose(alone.delay_s, 0.0, atol=1e-9)
    # every sample in cruise is at a layer altitude or between two (never above the top one)
    tr = res.trajectories.filter(pc.equal(res.trajectories["phase"], "cruise")).to_pandas()
    assert tr.z_m.max() <= 9.0 + 0.5
    # same seed, same tables
    again = airspace.run(schema.load(p))
    assert again.agents.equals(res.agents)


def test_without_osmium_one_located_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "osmium", None)  # import osmium raises ImportError
    res = schema.load(ROOT / "worlds" / "helsinki_streets.yaml", ["fleets.0.count=5"])
    with pytest.raises(ConfigError) as exc:
        runner.run(res, None)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"{ROOT / 'worlds' / 'helsinki_streets.yaml'}:")
    assert "fleets.0.routes.path" in msg and "pip install 'airspace[osm]'" in msg


@pytest.mark.parametrize(
    ("override", "where", "text"),
    [
        ("fleets.0.routes.network=osm_pbf", "fleets.0.routes", "needs a path"),
        ("fleets.0.routes.turn_speed_mps=30", "fleets.0.routes", "turn_speed_mps"),
        ("fleets.0.routes.layers=0", "fleets.0.routes.layers", "greater than or equal to 1"),
        ("fleets.0.routes.cruise_speed_mps=25", "fleets.0.routes.cruise_speed_mps", "v_max"),
    ],
)
def test_schema_errors(tmp_path, override, where, text):
    with pytest.raises(ConfigError) as exc:
        schema.load(grid(tmp_path), [override])
    assert where in str(exc.value) and text in str(exc.value)


def test_the_grid_needs_a_procedural_city(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("city: {kind: none, extent_m: [1000, 1000]}\n" + DRONE +
                 "fleets:\n  - {name: d, count: 2, aircraft: drone, routes: {kind: streets}}\n")
    with pytest.raises(ConfigError) as exc:
        runner.run(schema.load(p), None)
    assert str(exc.value).startswith(f"{p}:")
    assert "fleets.0.routes.network" in str(exc.value) and "procedural" in str(exc.value)


def test_no_open_street_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError) as exc:
        runner.run(schema.load(grid(tmp_path), ["fleets.0.routes.layer_base_m=80",
                                                   "fleets.0.routes.corridor_m=100"]), None)
    assert "no street" in str(exc.value) and "fleets.0.routes" in str(exc.value)
