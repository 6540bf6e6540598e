"""Building collisions are the rotor disc touching a building, not only its centre inside."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest

from airspace import runner
from airspace.config import schema

WALL = """\
city:
  kind: boxes
  boxes: [{{center_m: [0, 0], size_m: [200, 10], height_m: 60}}]  # wall y in [-5, 5]
run: {{duration_s: 30, dt_s: 0.1, seed: 1}}
fleets:
  - name: a
    count: 1
    aircraft: ec135
    replace_on_arrival: false
    building_guard: false  # the collision detector is under test, not the guard
    routes:
      kind: explicit
      start_m: [-300, {y}, 30]
      start_speed_mps: 20
      start_heading_deg: 0
      waypoints: [[300, {y}, 30, 20]]
"""


@pytest.mark.parametrize(("offset_m", "collides"), [(5.3, True), (6.5, False)])
def test_rotor_disc_cutting_a_wall_is_a_collision(tmp_path, offset_m, collides):
    # ec135: rotor radius 6 m. Flying level along the wall with the centre 5.3 m from it, the
    # disc cuts the wall by 0.7 m (the centre is never inside); at 6.5 m it clears it by 0.5 m.
    p = tmp_path / "wall.yaml"
    p.write_text(WALL.format(y=5.0 + offset_m))
    res = schema.load(p)
    assert res.scenario.aircraft_types["ec135"].radius_m == 6.0
    s = runner.run(res, tmp_path / "o")
    ev = pq.read_table(tmp_path / "o" / "events.parquet").to_pylist()
    hits = [e for e in ev if e["kind"] == "collision"]
    ag = pq.read_table(tmp_path / "o" / "agents.parquet").to_pylist()[0]
    if collides:
        assert s.collisions == 1 and len(hits) == 1
        # the first step whose position is along the wall: x within the wall's 100 m half length
        # plus the rotor radius
        assert -106.5 <= hits[0]["x_m"] <= -100.0
        assert ag["collided"] and ag["min_clearance_m"] == 0.0
    else:
        assert s.collisions == 0 and not hits and not ag["collided"]
        assert ag["min_clearance_m"] == pytest.approx(0.5, abs=0.05)
