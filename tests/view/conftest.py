"""A small real run (city, two fleets, a head-on pair that must lose separation) for the view."""

from __future__ import annotations

from pathlib import Path

import pytest

SCENARIO = """\
description: view test, a small city, random traffic and a head-on pair
city:
  kind: procedural
  seed: 3
  extent_m: [2000, 2000]
  origin: {lat_deg: 60.17, lon_deg: 24.94, h_m: 0}
run: {duration_s: 60, dt_s: 0.1, seed: 5, record_every_s: 1.0}
fleets:
  - name: traffic
    count: 10
    guidance: avoidance
    routes: {kind: random, min_length_m: 500, max_length_m: 1800, cruise_speed_mps: 40}
  - name: east
    count: 1
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [-700, 0, 220]
      start_speed_mps: 40
      start_heading_deg: 0
      waypoints: [[900, 0, 220, 40]]
  - name: west
    count: 1
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [700, 40, 220]
      start_speed_mps: 40
      start_heading_deg: 180
      waypoints: [[-900, 40, 220, 40]]
"""


@pytest.fixture(scope="session")
def small_scenario(tmp_path_factory) -> Path:
    scn = tmp_path_factory.mktemp("viewscn") / "view.yaml"
    scn.write_text(SCENARIO)
    return scn


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory, small_scenario) -> Path:
    from airspace import runner
    from airspace.config import schema

    scn = small_scenario
    out = tmp_path_factory.mktemp("viewrun") / "run"
    runner.run(schema.load(scn, []), out)
    return out


@pytest.fixture(scope="session")
def run_city(run_dir):
    from airspace.cli import _city_of_run

    return _city_of_run(run_dir)
