"""The BlueSky comparison's sample: the ``.scn`` and the airspace world fly the same aircraft.

``tools/bench_bluesky.py`` writes one generated sample twice, as a BlueSky scenario (lat/lon,
feet, knots CAS, headings from north) and as an airspace ``flights`` fleet (city frame, SI). Read
back through airspace's own BlueSky importer, the scenario must give the world's start states and
destinations, and the world must be a valid scenario over the sample's square.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from airspace.city.geodesy import LocalProjection
from airspace.config import schema
from airspace.interop.bluesky import to_scenario

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location(
        "bench_bluesky", ROOT / "tools" / "bench_bluesky.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sample_is_the_same_in_both_simulators(bench, tmp_path):
    n, box = 60, bench.box_m(2000, bench.DENSITY)  # the 2,000 case's square, fewer aircraft
    tr = bench.traffic(n, 3, box)
    # the sample: inside the square, legs of at least MIN_LEG_M, the quadrantal altitude layers
    assert np.all(np.abs(tr["start"][:, :2]) <= box / 2)
    assert np.all(np.abs(tr["dest"]) <= box / 2)
    assert np.all(np.linalg.norm(tr["dest"] - tr["start"][:, :2], axis=1) >= bench.MIN_LEG_M)
    quadrant = np.floor(np.mod(tr["course"], 2 * np.pi) / (np.pi / 2)) % 4
    band = tr["start"][:, 2] - bench.ALT_BASE_M - bench.LAYER_M * quadrant
    assert np.all((band >= 0) & (band <= bench.ALT_JITTER_M))

    scn, world = tmp_path / "s.scn", tmp_path / "s.yaml"
    bench.write_scn(tr, scn)
    bench.write_world(tr, world, 5.0, box)
    resolved = schema.load(world)
    sc = resolved.scenario
    assert list(sc.city.extent_m) == [box, box]
    fleet = sc.fleets[0]
    assert fleet.guidance == "mvp"
    assert len(fleet.routes.flights) == n
    own = {f.id: f for f in fleet.routes.flights}

    imp = to_scenario(scn)
    assert imp.n_aircraft == n
    # the only remark: airspace detects with its own CPA, not BlueSky's named method
    assert all("CDMETHOD" in line for line in imp.report)
    sep = imp.scenario["separation"]
    assert sep["horizontal_m"] == pytest.approx(sc.separation.horizontal_m, abs=1e-3)
    assert sep["vertical_m"] == pytest.approx(sc.separation.vertical_m, abs=1e-3)
    assert sep["lookahead_s"] == pytest.approx(sc.separation.lookahead_s)
    # the importer has its own frame: map its positions to the world's through lat/lon
    org = imp.scenario["city"]["origin"]
    theirs = LocalProjection(org["lat_deg"], org["lon_deg"])
    city = LocalProjection(sc.city.origin.lat_deg, sc.city.origin.lon_deg)
    flights = [f for fl in imp.scenario["fleets"] for f in fl["routes"]["flights"]]

    def to_world(xy):
        ll = theirs.to_latlon(np.array([xy[0]]), np.array([xy[1]]))
        return city.from_latlon(ll[:, 0], ll[:, 1])[0]

    for f in flights:
        mine = own[f["id"]]
        assert np.allclose(to_world(f["start_m"][:2]), mine.start_m[:2], atol=0.05)
        assert f["start_m"][2] == pytest.approx(mine.start_m[2], abs=0.05)
        assert f["start_speed_mps"] == pytest.approx(mine.start_speed_mps, abs=0.01)  # TAS
        turn = (f["start_heading_deg"] - mine.start_heading_deg + 180.0) % 360.0 - 180.0
        assert abs(turn) < 0.1  # degrees, CCW from east in both
        dest = f["waypoints"][0]  # then BlueSky flies on along its heading
        assert np.allclose(to_world(dest[:2]), mine.waypoints[0][:2], atol=0.05)
        assert dest[2] == pytest.approx(mine.waypoints[0][2], abs=0.05)


def test_too_small_a_square_is_refused(bench):
    with pytest.raises(ValueError, match="shorter than"):
        bench.traffic(10, 1, 1000.0)  # no two points of a 1 km square are 1.5 km apart
