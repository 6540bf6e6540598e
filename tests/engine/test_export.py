"""Export to latitude/longitude (traffic / OpenSky conventions)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq

from airspace import runner
from airspace.city.build import build_city
from airspace.config import schema
from airspace.results.export import export_traffic
from airspace.units import FT, KT


def test_export_round_trips_positions_and_converts_units(head_on, tmp_path):
    r = schema.load(head_on, ["run.duration_s=10"])
    runner.run(r, tmp_path / "o")
    city = build_city(r.scenario.city, r.base_dir)
    path = export_traffic(tmp_path / "o", city)
    t = pq.read_table(path)
    xy = city.from_latlon(t.column("latitude").to_numpy(), t.column("longitude").to_numpy())
    np.testing.assert_allclose(xy[:, 0], t.column("x_m").to_numpy(), atol=1e-3)
    np.testing.assert_allclose(xy[:, 1], t.column("y_m").to_numpy(), atol=1e-3)
    np.testing.assert_allclose(t.column("altitude").to_numpy(), 200 / FT, rtol=1e-6)
    np.testing.assert_allclose(t.column("groundspeed").to_numpy(), 20 / KT, rtol=1e-5)
    track = t.column("track").to_numpy()
    fid = t.column("flight_id").to_pylist()
    east = np.array([f == fid[0] for f in fid])
    # true north: within 1 km of the central meridian at 60 N the convergence is < 0.02 deg
    assert np.allclose(track[east], 90.0, atol=0.02) or np.allclose(track[~east], 90.0, atol=0.02)
    assert t.schema.field("altitude").metadata[b"unit"] == b"ft"
    assert str(t.schema.field("timestamp").type) == "timestamp[ns, tz=UTC]"
