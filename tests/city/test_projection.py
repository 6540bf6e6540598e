"""The city frame's transverse Mercator: round trip, scale, orientation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from airspace.city.geodesy import LocalProjection


def test_round_trip_below_a_millimetre_over_20_km():
    rng = np.random.default_rng(0)
    for lat0, lon0 in [(60.1716, 24.9443), (35.6812, 139.7671), (-33.86, 151.21), (0.0, 0.0),
                       (78.2, 15.6), (40.0, 179.9)]:
        p = LocalProjection(lat0, lon0)
        xy = rng.uniform(-20_000, 20_000, (20_000, 2))
        ll = p.to_latlon(xy[:, 0], xy[:, 1])
        back = p.from_latlon(ll[:, 0], ll[:, 1])
        assert np.abs(back - xy).max() < 1e-3
        np.testing.assert_allclose(p.from_latlon(lat0, lon0), [0, 0], atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(-80, 80), st.floats(-180, 180), st.floats(-0.15, 0.15), st.floats(-0.3, 0.3))
def test_round_trip_latlon(lat0, lon0, dlat, dlon):
    p = LocalProjection(lat0, lon0)
    lat, lon = lat0 + dlat, lon0 + dlon
    xy = p.from_latlon(lat, lon)
    ll = p.to_latlon(xy[0], xy[1])
    assert abs(ll[0] - lat) < 1e-9
    assert abs(((ll[1] - lon) + 180) % 360 - 180) < 1e-9


def test_axes_and_scale():
    p = LocalProjection(60.0, 25.0)
    east = p.from_latlon(60.0, 25.01)
    north = p.from_latlon(60.01, 25.0)
    assert east[0] > 0 and abs(east[1]) < 0.1
    assert north[1] > 0 and north[0] == 0
    # Meridian arc 60.00 -> 60.01 deg N on WGS84: 1113.8 m; parallel arc at 60 N: 557.6 m.
    np.testing.assert_allclose(north[1], 1113.8, atol=0.5)
    np.testing.assert_allclose(east[0], 557.6, atol=0.5)
    # Quarter meridian of WGS84 (10,001,965.729 m) from the equator.
    q = LocalProjection(0.0, 0.0).from_latlon(90.0 - 1e-7, 0.0)
    np.testing.assert_allclose(q[1], 10_001_965.729 - 0.0112, atol=0.01)


def test_city_methods(helsinki):
    ll = helsinki.to_latlon(np.array([0.0, 500.0]), np.array([0.0, -300.0]))
    np.testing.assert_allclose(ll[0], [60.1716, 24.9443])
    np.testing.assert_allclose(helsinki.from_latlon(ll[:, 0], ll[:, 1]), [[0, 0], [500, -300]],
                               atol=1e-6)
