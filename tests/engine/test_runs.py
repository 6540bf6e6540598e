"""Whole runs: a golden encounter, determinism, results files and their metadata."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import runner
from airspace.config import schema


def _run(path, out, overrides=()):
    return runner.run(schema.load(path, list(overrides)), out)


def test_golden_head_on_encounter(head_on, tmp_path):
    s = _run(head_on, tmp_path / "out")
    assert s.status == "complete"
    ev = pq.read_table(tmp_path / "out" / "events.parquet").to_pylist()
    # closing at 40 m/s from 2000 m with a 100 m offset: LOS (300 m) starts when
    # |dx| < sqrt(300^2 - 100^2) = 282.84 m, i.e. t = 42.93 s -> first 0.1 s step 43.0 s;
    # NMAC (152.4 m) when |dx| < 115.0 m, t = 47.125 s -> 47.2 s; CPA at t = 50 s, 100 m.
    los = [e for e in ev if e["kind"] == "los_start"]
    nmac = [e for e in ev if e["kind"] == "nmac"]
    assert len(los) == 1 and len(nmac) == 1
    assert los[0]["t_s"] == pytest.approx(43.0)
    assert los[0]["d_h_m"] == pytest.approx(math.hypot(2000 - 40 * 43.0, 100))
    assert nmac[0]["t_s"] == pytest.approx(47.2)
    end = [e for e in ev if e["kind"] == "los_end"]
    assert end[0]["t_s"] == pytest.approx(57.1)  # symmetric: |dx| > 282.84 m again
    enc = pq.read_table(tmp_path / "out" / "encounters.parquet").to_pylist()
    assert len(enc) == 1
    assert enc[0]["min_h_sep_m"] == pytest.approx(100.0, abs=1e-6)
    assert enc[0]["los"] and enc[0]["nmac"]
    # predicted 60 s ahead: the encounter opens at t = 0 (conflict already predicted)
    assert enc[0]["t_start_s"] == pytest.approx(0.0)
    ag = pq.read_table(tmp_path / "out" / "agents.parquet").to_pylist()
    assert [a["min_separation_m"] for a in ag] == pytest.approx([100.0, 100.0], abs=1e-6)
    traj = pq.read_table(tmp_path / "out" / "trajectories.parquet")
    t = traj.column("t_s").to_numpy()
    x = traj.column("x_m").to_numpy()
    fleet = traj.column("fleet").to_pylist()
    east = np.array([f == "east" for f in fleet])
    np.testing.assert_allclose(x[east], -1000 + 20 * t[east], atol=1e-3)  # float32 column


def test_same_seed_same_tables_and_extra_fleet_changes_nothing_else(small_city, tmp_path):
    a = _run(small_city, tmp_path / "a")
    b = _run(small_city, tmp_path / "b")
    assert a.status == b.status == "complete"
    for name in ("trajectories", "events", "agents", "encounters"):
        ta = pq.read_table(tmp_path / "a" / f"{name}.parquet")
        tb = pq.read_table(tmp_path / "b" / f"{name}.parquet")
        assert ta.equals(tb), name
    extra = ["fleets.1.name=extra", "fleets.1.count=4"]
    _run(small_city, tmp_path / "c", extra)
    tc = pq.read_table(tmp_path / "c" / "trajectories.parquet")
    ta = pq.read_table(tmp_path / "a" / "trajectories.parquet")

    def rows(t, fleet):
        keep = np.array([f == fleet for f in t.column("fleet").to_pylist()])
        cols = [t.column(c).to_numpy()[keep] for c in ("t_s", "x_m", "y_m", "z_m")]
        return np.sort(np.rec.fromarrays(cols))

    assert len(rows(tc, "extra")) > 0
    np.testing.assert_array_equal(rows(ta, "traffic"), rows(tc, "traffic"))


def test_results_carry_units_config_and_manifest(small_city, tmp_path):
    s = _run(small_city, tmp_path / "r")
    traj = pq.read_table(tmp_path / "r" / "trajectories.parquet")
    assert traj.schema.field("x_m").metadata[b"unit"] == b"m"
    assert traj.schema.field("vz_mps").metadata[b"unit"] == b"m/s"
    cfg = json.loads(traj.schema.metadata[b"airspace.config"])
    assert cfg["run"]["seed"] == 5
    assert cfg["fleets"][0]["guidance_params"] == {}
    man = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert man["status"] == "complete"
    assert man["seed"] == 5
    assert str(small_city.resolve()) in man["input_sha256"]
    assert man["versions"]["numpy"]
    assert man["config_sha256"] == traj.schema.metadata[b"airspace.config_sha256"].decode()
    ag = pq.read_table(tmp_path / "r" / "agents.parquet")
    assert ag.num_rows == s.agents
    names = set(ag.column_names)
    assert {"flight_time_s", "route_length_m", "flown_m", "delay_s", "min_separation_m"} <= names
    assert not list((tmp_path / "r").glob("*.partial"))


def test_airborne_count_is_kept_by_replacement(small_city, tmp_path):
    s = _run(small_city, tmp_path / "r", ["run.duration_s=200"])
    traj = pq.read_table(tmp_path / "r" / "trajectories.parquet")
    t = traj.column("t_s").to_numpy()
    counts = np.bincount(np.round(t).astype(int))
    assert s.arrivals > 0
    # a landing frees a slot for one step; a replacement that would depart inside another
    # aircraft's separation cylinder waits until it is clear (conflict-free spawning)
    assert counts[1:].max() == 12 and counts[1:].min() >= 9
    assert np.mean(counts[1:] == 12) > 0.8


def test_course_keeping_alone_never_flies_into_buildings(tmp_path):
    # a dense procedural city with tall buildings; departures climb over their point, cruise
    # above the rooftops along the route and descend over the destination
    p = tmp_path / "dense.yaml"
    p.write_text(
        "city: {kind: procedural, seed: 11, extent_m: [2500, 2500],\n"
        "       height: {distribution: uniform, min_m: 20, max_m: 150}}\n"
        "run: {duration_s: 240, seed: 2, record_every_s: 5.0}\n"
        "rates: {sense_every_s: 2.0, detect_every_s: 2.0}\n"
        "fleets:\n  - name: t\n    count: 40\n"
        "    routes: {kind: random, min_length_m: 500, max_length_m: 2500, warm_start: false}\n"
    )
    s = _run(p, tmp_path / "o")
    assert s.arrivals > 10  # flights really took off, cruised and landed
    assert s.collisions == 0


def test_an_overshot_stopping_point_is_still_reached(tmp_path):
    # arrives 40 m past its landing point at 4 m/s, heading away: it must come back and land
    p = tmp_path / "overshoot.yaml"
    p.write_text(
        "city: {kind: none}\n"
        "run: {duration_s: 120, seed: 1}\n"
        "fleets:\n  - name: a\n    count: 1\n    replace_on_arrival: false\n"
        "    routes: {kind: explicit, start_m: [40, 0, 100], start_speed_mps: 4,\n"
        "             start_heading_deg: 0, waypoints: [[0, 0, 100, 0], [0, 0, 0, 0]]}\n"
    )
    s = _run(p, tmp_path / "o")
    assert s.arrivals == 1
    ev = pq.read_table(tmp_path / "o" / "events.parquet").to_pylist()
    arr = next(e for e in ev if e["kind"] == "arrival")
    assert arr["t_s"] < 90.0
    assert math.hypot(arr["x_m"], arr["y_m"]) < 30.0
