"""Explicit timed flights (paged routes, departures, ends) and replayed recorded traffic."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import runner
from airspace.components import ROUTE_K, Agent, TrackSlots
from airspace.config import schema
from airspace.errors import ConfigError

from .conftest import REPLAY_T, REPLAY_XYZ, WORLD, replay_csv


def _tables(run_dir):
    tr = pq.read_table(run_dir / "trajectories.parquet").to_pandas()
    ag = pq.read_table(run_dir / "agents.parquet").to_pandas()
    ev = pq.read_table(run_dir / "events.parquet").to_pandas()
    return tr, ag, ev


def test_long_routes_are_paged_and_flown_to_the_end(shared_run):
    world, run_dir = shared_run
    tr, ag, _ = _tables(run_dir)
    res = schema.load(world)
    zig = res.scenario.fleets[0].routes.flights[0]
    assert len(zig.waypoints) > ROUTE_K  # more than one route window
    a = ag[(ag.fleet == "plan") & (ag.t_departure_s == 0.0)].iloc[0]
    assert a.arrived  # the last waypoint (beyond the first window) was reached
    path = tr[tr.agent_id == a.agent_id]
    for w in zig.waypoints:  # every waypoint was passed within the switch radius
        assert np.hypot(path.x_m - w[0], path.y_m - w[1]).min() < 65.0


def test_departure_and_end_times(shared_run):
    _, run_dir = shared_run
    _, ag, _ = _tables(run_dir)
    late = ag[(ag.fleet == "plan") & (ag.t_departure_s > 0)].iloc[0]
    assert late.t_departure_s == pytest.approx(12.4, abs=1e-6)  # first step at or after 12.35
    assert late.t_end_s == pytest.approx(40.1, abs=1e-6)  # removed at 40 s, after that step
    assert not late.arrived and not late.collided


def test_replay_follows_the_recording_and_never_collides(shared_run):
    _, run_dir = shared_run
    tr, ag, ev = _tables(run_dir)
    rp = tr[tr.fleet == "background"].sort_values("t_s")
    want = np.column_stack([np.interp(rp.t_s, REPLAY_T, REPLAY_XYZ[:, i]) for i in range(3)])
    got = rp[["x_m", "y_m", "z_m"]].to_numpy(np.float64)
    # float32 columns; the recording is in feet and degrees, read back through the projection
    np.testing.assert_allclose(got, want, atol=2e-3)
    np.testing.assert_allclose(rp.vx_mps, 10.0, atol=1e-3)
    np.testing.assert_allclose(rp.vz_mps, 0.5, atol=1e-3)
    # it flies through the 120 m box at (-300, -70) (t = 30 s, z = 75 m) and is not removed
    inside = (np.abs(want[:, 0] + 300) < 30) & (np.abs(want[:, 1] + 70) < 30)
    assert inside.any()
    a = ag[ag.fleet == "background"].iloc[0]
    assert not a.collided
    assert not ev[ev.agent_a == a.agent_id].kind.isin(["collision", "ground_collision"]).any()
    # it runs the mvp plugin, which changes nothing (the recording is imposed)
    assert set(rp.guidance) == {"mvp"}


def test_replay_is_seen_by_the_other_aircraft(tmp_path):
    replay_csv(tmp_path / "replay.csv")
    y = tmp_path / "world.yaml"
    y.write_text(WORLD)
    world = runner.build_world(schema.load(y))
    seen = False
    for _ in range(60):  # 6 s
        world.step()
        f = world.fleet
        a = f.view(Agent)
        rp_eid = f.eid[a.fleet == 1]
        others = f.view(TrackSlots).other[a.fleet == 0]
        seen |= bool(np.isin(rp_eid, others).any())
    assert seen


def test_replay_of_a_previous_run(shared_run, tmp_path):
    """A run's own trajectories.parquet as background traffic reproduces its positions."""
    _, run_dir = shared_run
    doc = f"""\
city: {{kind: none, origin: {{lat_deg: 60.1699, lon_deg: 24.9384, h_m: 12.0}},
        extent_m: [4000, 4000]}}
run: {{duration_s: 50, dt_s: 0.1, record_every_s: 1.0}}
fleets:
  - name: again
    routes: {{kind: replay, path: {run_dir / "trajectories.parquet"}}}
"""
    y = tmp_path / "again.yaml"
    y.write_text(doc)
    runner.run(schema.load(y), tmp_path / "again")
    old = pq.read_table(run_dir / "trajectories.parquet").to_pandas()
    new = pq.read_table(tmp_path / "again" / "trajectories.parquet").to_pandas()
    assert new.agent_id.nunique() == old.agent_id.nunique()
    # match by position at a common time: every old aircraft airborne at 20 s is replayed there
    o = old[old.t_s == 20.0][["x_m", "y_m", "z_m"]].to_numpy(float)
    n = new[new.t_s == 20.0][["x_m", "y_m", "z_m"]].to_numpy(float)
    assert len(o) == len(n) == 3
    d = np.linalg.norm(o[:, None, :] - n[None, :, :], axis=2).min(axis=1)
    assert d.max() < 0.05


def test_replay_input_errors(tmp_path):
    y = tmp_path / "w.yaml"
    y.write_text("city: {kind: none, extent_m: [1000, 1000]}\n"
                 "fleets: [{name: r, routes: {kind: replay, path: missing.csv}}]\n")  # fmt: skip
    with pytest.raises(Exception, match=r"missing\.csv: no such file"):
        runner.build_world(schema.load(y))
    (tmp_path / "bad.csv").write_text("timestamp,latitude\n1,60\n")
    y.write_text("city: {kind: none, extent_m: [1000, 1000]}\n"
                 "fleets: [{name: r, routes: {kind: replay, path: bad.csv}}]\n")  # fmt: skip
    with pytest.raises(Exception, match="missing column"):
        runner.build_world(schema.load(y))
    y.write_text("city: {kind: none, extent_m: [1000, 1000]}\n"
                 "fleets: [{name: f, count: 3, routes: {kind: flights, flights: "
                 "[{start_m: [0, 0, 100], waypoints: [[100, 0, 100, 10]]}]}}]\n")  # fmt: skip
    with pytest.raises(ConfigError, match=r"fleets\.0\.count: a 'flights' fleet flies"):
        schema.load(y)


def test_replay_of_a_traffic_export(shared_run, tmp_path):
    """The traffic/OpenSky Parquet export (feet, UTC timestamps) replays at the same places."""
    from airspace.results.export import export_run

    _, run_dir = shared_run
    src = export_run(run_dir, "traffic", tmp_path / "traffic.parquet")
    y = tmp_path / "w.yaml"
    y.write_text(f"""\
city: {{kind: none, origin: {{lat_deg: 60.1699, lon_deg: 24.9384, h_m: 12.0}},
        extent_m: [4000, 4000]}}
run: {{duration_s: 30, dt_s: 0.1, record_every_s: 1.0}}
fleets:
  - name: rec
    routes: {{kind: replay, path: {src}, start_utc: "2026-01-01T00:00:00Z"}}
""")
    runner.run(schema.load(y), tmp_path / "o")
    old = pq.read_table(run_dir / "trajectories.parquet").to_pandas()
    new = pq.read_table(tmp_path / "o" / "trajectories.parquet").to_pandas()
    for t in (5.0, 20.0):
        o = old[old.t_s == t][["x_m", "y_m", "z_m"]].to_numpy(float)
        n = new[new.t_s == t][["x_m", "y_m", "z_m"]].to_numpy(float)
        assert len(o) == len(n) > 0
        d = np.linalg.norm(o[:, None, :] - n[None, :, :], axis=2).min(axis=1)
        assert d.max() < 0.05
