"""Conflict-free spawning: no flight starts inside another aircraft's separation cylinder."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq

from airspace import runner
from airspace.config import schema
from airspace.systems.traffic import spawn_conflicts


def test_spawn_conflicts_by_hand():
    existing = np.array([[0.0, 0.0, 100.0], [1000.0, 0.0, 100.0]])
    new = np.array([
        [200.0, 0.0, 130.0],  # 200 m / 30 m from the first: inside 300 m x 60 m -> waits
        [200.0, 0.0, 200.0],  # 100 m above the first existing one, 70 m above the first new
        [1000.0, 290.0, 40.0],  # 290 m beside the second but 60 m below (not < 60): clear
        [500.0, 0.0, 100.0],  # clear of existing aircraft (500 m)
        [510.0, 0.0, 100.0],  # 10 m from the previous new one -> waits, the earlier goes
        [3000.0, 0.0, 0.0],  # far from everything
    ])  # fmt: skip
    got = spawn_conflicts(existing, new, 300.0, 60.0)
    np.testing.assert_array_equal(got, [True, False, False, False, True, False])
    assert not spawn_conflicts(np.zeros((0, 3)), new[:1], 300.0, 60.0).any()


def test_dense_initial_traffic_starts_without_losses_of_separation(tmp_path):
    # 30 aircraft already cruising in one layer over 4 km x 4 km: their first random warm-start
    # positions put several pairs inside 300 m x 60 m (8 LoS/NMAC entries in the first step
    # before spawning was conflict-free); spawning picks other points along their legs instead
    p = tmp_path / "dense.yaml"
    p.write_text(
        "city: {kind: none, extent_m: [4000, 4000]}\n"
        "run: {duration_s: 15, seed: 4, record_every_s: 0.1}\n"
        "rates: {monitor_every_s: 0.1}\n"
        "fleets:\n  - name: t\n    count: 30\n"
        "    routes: {kind: random, min_length_m: 400, max_length_m: 3000, cruise_speed_mps: 20,\n"
        "             cruise_alt_min_m: 100, layer_step_m: 0}\n"
    )
    s = runner.run(schema.load(p), tmp_path / "o")
    ev = pq.read_table(tmp_path / "o" / "events.parquet").to_pylist()
    # no loss of separation at the start, and no NMAC within the first seconds: departures are
    # also clear of straight-line NMACs within SPAWN_LOOKAHEAD_S (10 s)
    assert not [e for e in ev if e["kind"] in ("los_start", "nmac") and e["t_s"] <= 0.15]
    assert not [e for e in ev if e["kind"] == "nmac" and e["t_s"] <= 8.0]
    ag = pq.read_table(tmp_path / "o" / "agents.parquet").to_pylist()
    dep0 = [a for a in ag if a["t_departure_s"] == 0.0]
    # nearly all find a clear start along their legs at once; the others wait
    assert len(dep0) >= 27
    assert s.agents == len(ag)
    assert s.waiting_departures == 0  # the others found a clear start later
    # the flights that started at t = 0 are pairwise clear of the separation cylinder
    traj = pq.read_table(tmp_path / "o" / "trajectories.parquet").to_pandas()
    t0 = traj[traj.t_s == traj.t_s.min()]
    xyz = t0[["x_m", "y_m", "z_m"]].to_numpy(float)
    dh = np.hypot(*(xyz[:, None, :2] - xyz[None, :, :2]).transpose(2, 0, 1))
    dv = np.abs(xyz[:, None, 2] - xyz[None, :, 2])
    inside = (dh < 300 - 2 * 2.0) & (dv < 60 - 2 * 0.5)  # one step of motion each
    np.fill_diagonal(inside, False)
    assert not inside.any()


def test_more_aircraft_than_fit_conflict_free_are_reported_waiting(tmp_path):
    # 200 cruising in one layer over 2 km x 2 km with 300 m x 60 m separation: at most a few
    # dozen fit without a loss of separation; the rest wait, and the summary says how many
    p = tmp_path / "crowd.yaml"
    p.write_text(
        "city: {kind: none, extent_m: [2000, 2000]}\n"
        "run: {duration_s: 3, seed: 2}\n"
        "fleets:\n  - name: t\n    count: 200\n"
        "    routes: {kind: random, min_length_m: 400, max_length_m: 1500, cruise_speed_mps: 20,\n"
        "             cruise_alt_min_m: 100, layer_step_m: 0}\n"
    )
    s = runner.run(schema.load(p), tmp_path / "o")
    assert 0 < s.peak_airborne < 100
    assert s.waiting_departures == 200 - s.peak_airborne  # every slot not flying waits
    manifest = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert manifest["summary"]["waiting_departures"] == s.waiting_departures


def test_spawn_waits_for_a_converging_aircraft():
    # an aircraft 500 m away (outside the 300 m cylinder) closing at 50 m/s reaches it in 4 s
    existing, vel = np.array([[500.0, 0.0, 100.0]]), np.array([[-50.0, 0.0, 0.0]])
    new = np.array([[0.0, 0.0, 100.0]])
    assert not spawn_conflicts(existing, new, 300.0, 60.0, vel, None, 0.0)[0]  # not in LoS now
    assert not spawn_conflicts(existing, new, 300.0, 60.0, vel, None, 3.9)[0]
    assert spawn_conflicts(existing, new, 300.0, 60.0, vel, None, 4.1)[0]
    assert not spawn_conflicts(existing, new, 300.0, 60.0, -vel, None, 60.0)[0]  # receding
