"""One small run shared by the export and replay tests: buildings, paged flights, a replay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from airspace.city.geodesy import LocalProjection
from airspace.units import FT

LAT0, LON0, H0 = 60.1699, 24.9384, 12.0

# a recorded helicopter: 5 s samples flying north-east at 15 m/s, climbing, through a box
REPLAY_T = np.arange(0.0, 61.0, 5.0)
REPLAY_XYZ = np.column_stack([-600 + 10.0 * REPLAY_T, -400 + 11.0 * REPLAY_T, 60 + 0.5 * REPLAY_T])


def replay_csv(path: Path) -> Path:
    """The recording in the traffic/OpenSky columns (lat/lon, altitude in ft above MSL)."""
    ll = LocalProjection(LAT0, LON0).to_latlon(REPLAY_XYZ[:, 0], REPLAY_XYZ[:, 1])
    t0 = np.datetime64("2026-01-01T10:00:00", "s")
    rows = ["timestamp,icao24,callsign,latitude,longitude,altitude,groundspeed"]
    for t, (lat, lon), z in zip(REPLAY_T, ll, REPLAY_XYZ[:, 2], strict=True):
        rows.append(f"{t0 + int(t)}Z,4ca7b1,HEMS01,{lat:.10f},{lon:.10f},{(z + H0) / FT:.6f},29")
    path.write_text("\n".join(rows) + "\n")
    return path


WORLD = f"""\
city:
  kind: boxes
  origin: {{lat_deg: {LAT0}, lon_deg: {LON0}, h_m: {H0}}}
  boxes:
    - {{center_m: [-300, -70], size_m: [60, 60], height_m: 120.0}}
    - {{center_m: [400, 300], size_m: [40, 80], height_m: 60.0}}
  extent_m: [4000, 4000]
run: {{duration_s: 60, dt_s: 0.1, record_every_s: 1.0}}
fleets:
  - name: plan
    routes:
      kind: flights
      flights:
        - id: ZIG
          start_m: [-1000, 0, 150]
          start_speed_mps: 30
          waypoints: {[[-1000 + 120 * i, 30 * (i % 2), 150, 30] for i in range(1, 15)]}
        - id: LATE
          t_departure_s: 12.35
          t_end_s: 40
          start_m: [500, -800, 200]
          start_speed_mps: 20
          start_heading_deg: 90
          waypoints: [[1500, -800, 200, 20]]
  - name: background
    guidance: mvp
    routes: {{kind: replay, path: replay.csv}}
"""


@pytest.fixture(scope="session")
def shared_run(tmp_path_factory):
    """(world yaml, run dir) of one 60 s run."""
    from airspace import runner
    from airspace.config import schema

    d = tmp_path_factory.mktemp("shared")
    replay_csv(d / "replay.csv")
    y = d / "world.yaml"
    y.write_text(WORLD)
    runner.run(schema.load(y), d / "run")
    return y, d / "run"
