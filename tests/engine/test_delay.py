"""Delay and extra distance are against the same route flown alone with course keeping."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import runner
from airspace.config import schema

ALONE = """\
city: {{kind: none, extent_m: [6000, 6000]}}
run: {{duration_s: 400, dt_s: 0.1, seed: {seed}}}
fleets:
  - name: a
    count: 1
    aircraft: ec135
    guidance: none
    replace_on_arrival: false
    routes: {{kind: random, min_length_m: 1500, max_length_m: 3000, cruise_speed_mps: 40,
              warm_start: {warm}}}
"""


@pytest.mark.parametrize(("seed", "warm"), [(1, "false"), (2, "true")])
def test_course_keeping_alone_has_no_delay_and_no_extra_distance(tmp_path, seed, warm):
    p = tmp_path / "alone.yaml"
    p.write_text(ALONE.format(seed=seed, warm=warm))
    s = runner.run(schema.load(p), tmp_path / "o")
    assert s.arrivals == 1
    a = pq.read_table(tmp_path / "o" / "agents.parquet").to_pylist()[0]
    assert a["arrived"]
    # the old baseline (route length / cruise speed) ignored climb, descent and approach
    assert a["flight_time_s"] - a["route_length_m"] / 40.0 > 20.0
    assert a["delay_s"] == pytest.approx(0.0, abs=1e-9)
    assert a["extra_distance_m"] == pytest.approx(0.0, abs=1e-6)
    assert a["unimpeded_time_s"] == pytest.approx(a["flight_time_s"], abs=1e-9)


def test_traffic_costs_time_and_unfinished_flights_have_no_delay(tmp_path):
    # two aircraft head-on on the same line; a climb-away law must deviate: extra distance > 0
    p = tmp_path / "pair.yaml"
    p.write_text(
        "city: {kind: none, extent_m: [8000, 8000]}\n"
        "run: {duration_s: 150, seed: 1}\n"
        "fleets:\n"
        "  - {name: e, count: 1, guidance: climb-away-example, replace_on_arrival: false,\n"
        "     routes: {kind: explicit, start_m: [-1500, 0, 200], start_speed_mps: 30,\n"
        "              start_heading_deg: 0, waypoints: [[1500, 0, 200, 30], [1500, 0, 0, 0]]}}\n"
        "  - {name: w, count: 1, guidance: climb-away-example, replace_on_arrival: false,\n"
        "     routes: {kind: explicit, start_m: [1500, 0, 200], start_speed_mps: 30,\n"
        "              start_heading_deg: 180, waypoints: [[-1500, 0, 200, 30],\n"
        "                                               [-1500, 0, 0, 0]]}}\n"
        "  - {name: slow, count: 1, replace_on_arrival: false,\n"
        "     routes: {kind: explicit, start_m: [0, 3000, 200], start_speed_mps: 5,\n"
        "              start_heading_deg: 0, waypoints: [[3000, 3000, 200, 5]]}}\n"
    )
    runner.run(schema.load(p), tmp_path / "o")
    ag = {a["fleet"]: a for a in pq.read_table(tmp_path / "o" / "agents.parquet").to_pylist()}
    assert ag["slow"]["arrived"] is False
    assert ag["slow"]["delay_s"] is None and ag["slow"]["unimpeded_time_s"] is None
    for f in ("e", "w"):  # both climbed away from each other (about 7 s), then landed
        assert ag[f]["arrived"] and ag[f]["time_avoiding_s"] > 1.0
        assert ag[f]["delay_s"] >= -1e-9 and ag[f]["extra_distance_m"] > 1.0
        assert np.isfinite(ag[f]["unimpeded_time_s"])
