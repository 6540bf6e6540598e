"""Small scenario files written into a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest

HEAD_ON = """\
description: two helicopters head-on with a 100 m lateral offset, no buildings
city: {kind: none, extent_m: [12000, 12000]}
run: {duration_s: 60, dt_s: 0.1, seed: 3, record_every_s: 0.5}
rates: {sense_every_s: 0.5, detect_every_s: 0.5, monitor_every_s: 0.1}
separation: {horizontal_m: 300, vertical_m: 60, lookahead_s: 60}
fleets:
  - name: east
    count: 1
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [-1000, 0, 200]
      start_speed_mps: 20
      start_heading_deg: 0
      waypoints: [[5000, 0, 200, 20]]
  - name: west
    count: 1
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [1000, 100, 200]
      start_speed_mps: 20
      start_heading_deg: 180
      waypoints: [[-5000, 100, 200, 20]]
"""

SMALL_CITY = """\
city:
  kind: procedural
  seed: 3
  extent_m: [2000, 2000]
run: {duration_s: 40, dt_s: 0.1, seed: 5, record_every_s: 1.0}
fleets:
  - name: traffic
    count: 12
    routes: {kind: random, min_length_m: 500, max_length_m: 1800, cruise_speed_mps: 40}
"""


@pytest.fixture
def head_on(tmp_path: Path) -> Path:
    p = tmp_path / "head_on.yaml"
    p.write_text(HEAD_ON)
    return p


@pytest.fixture
def small_city(tmp_path: Path) -> Path:
    p = tmp_path / "small_city.yaml"
    p.write_text(SMALL_CITY)
    return p
