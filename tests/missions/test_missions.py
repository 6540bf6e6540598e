"""Doctor-heli missions: phase order, response time by hand, Poisson dispatch, priority, metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace.config import schema
from airspace.errors import ConfigError
from airspace.missions.controller import STAGES
from airspace.missions.dispatch import poisson_times
from airspace.runner import build_world, run
from airspace.systems.resources import rng_stream
from airspace.missions.controller import MissionState
from airspace.systems.resources import PhaseNames
from airspace.systems.slots import GuidanceSlots

ONE_MISSION = """\
description: one Doctor-heli mission in an empty city
city:
  kind: none
  extent_m: [6000, 6000]
  helipads:
    - {name: Base, xy_m: [-1500, 0], z_m: 0}
    - {name: Hospital, xy_m: [1500, 1500], z_m: 0}
run: {duration_s: 700, dt_s: 0.1, seed: 3, record_every_s: 1.0}
aircraft_types:
  bk117: {accel_max_mps2: 2.0, v_max_mps: 70.0}
fleets:
  - {name: doctor_heli, count: 0, aircraft: bk117, guidance: none, priority: 10,
     replace_on_arrival: false}
missions:
  fleet: doctor_heli
  bases: [{helipad: Base}]
  receiving: [Hospital]
  dispatch_rate_per_h: 0
  dispatches: [{t_s: 10, site_m: [1500, 0]}]
  liftoff_delay_s: 60
  on_scene_s: 30
  handover_s: 20
  cruise_speed_mps: 60
  cruise_agl_m: 300
"""

TRAFFIC = """\
city:
  kind: none
  extent_m: [6000, 6000]
  helipads: [{name: Base, xy_m: [0, 0], z_m: 0}]
run: {duration_s: 30, dt_s: 0.1, seed: 5}
fleets:
  - {name: doctor_heli, count: 0, guidance: none, priority: 7, replace_on_arrival: false}
  - name: others
    count: 3
    guidance: mvp
    routes: {kind: random, min_length_m: 1000, max_length_m: 3000}
  - {name: loops, count: 0, guidance: none, replace_on_arrival: false}
missions:
  bases: [{helipad: Base}]
  dispatch_rate_per_h: 0
  dispatches: [{t_s: 0, site_m: [2000, 0]}]
  liftoff_delay_s: 0
  loops: [{fleet: loops, count: 4, radius_min_m: 400, radius_max_m: 600}]
"""


def _write(tmp_path: Path, text: str, name: str = "scn.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def one_mission(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("one")
    path = _write(tmp, ONE_MISSION)
    summary = run(schema.load(path), tmp / "out")
    return tmp / "out", summary


def test_phases_happen_in_order(one_mission):
    out, summary = one_mission
    traj = pq.read_table(out / "trajectories.parquet").to_pandas()
    traj = traj[traj.fleet == "doctor_heli"].sort_values("t_s")
    phases = traj.phase.astype(str).to_numpy()
    runs = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert runs == [s for s in STAGES if s != "loop"]
    m = pq.read_table(out / "missions.parquet").to_pandas().iloc[0]
    assert m.status == "done"
    t = [m.t_dispatch_s, m.t_assigned_s, m.t_liftoff_s, m.t_on_scene_s, m.t_leave_scene_s,
         m.t_at_hospital_s, m.t_leave_hospital_s, m.t_end_s]  # fmt: skip
    assert np.all(np.diff(t) >= 0)
    assert m.t_liftoff_s - m.t_dispatch_s == pytest.approx(60.0, abs=0.11)  # lift-off delay
    assert m.t_leave_scene_s - m.t_on_scene_s == pytest.approx(30.0, abs=0.11)
    assert m.t_leave_hospital_s - m.t_at_hospital_s == pytest.approx(20.0, abs=0.11)
    # the landed helicopter stands on the site, 1 m above ground (pad clearance)
    on = traj[traj.phase == "dh_on_scene"]
    assert np.abs(on.x_m.iloc[-1] - 1500) < 1.0
    assert np.abs(on.y_m.iloc[-1]) < 1.0
    assert on.z_m.iloc[-1] == pytest.approx(1.0, abs=0.5)
    assert summary.missions["on_scene"] == 1
    assert summary.missions["completed"] == 1


def test_response_time_by_hand(one_mission):
    """Response = lift-off delay + climb + cruise + descent, checked against a hand estimate.

    Hand estimate: climb and descent of 300 m at 7.6 m/s (39.5 s each), cruise 3000 m at 60 m/s
    (50 s) plus the acceleration (v / 2a = 15 s at 2 m/s^2) and braking (v / 2b = 25 s at
    b = 0.6 a) overheads: 60 + 39.5 + 90 + 39.5 = 229 s. Tolerance 10 % of the 169 s flight:
    the altitude loop's exponential tails (+6.7 s per end), the overlap of the climb tail with the
    acceleration and of the descent with the last 60 m of approach (about -5 s per end), the
    10 m vertical and 30 m horizontal landing switch (-1.5 s), and the speed loop's lag behind
    the braking curve (a few seconds) stay well inside it.
    """
    out, _ = one_mission
    m = pq.read_table(out / "missions.parquet").to_pandas().iloc[0]
    v, a, climb = 60.0, 2.0, 7.6
    flight = 300 / climb + (3000 / v + v / (2 * a) + v / (2 * 0.6 * a)) + 300 / climb
    assert m.response_time_s == pytest.approx(60.0 + flight, rel=0.1 * flight / (60 + flight))
    assert m.flight_to_scene_s == pytest.approx(m.nominal_to_scene_s, rel=0.1)
    assert m.distance_to_scene_m == pytest.approx(3000.0)
    assert m.wait_s == 0.0
    assert m.time_avoiding_s == 0.0


def test_metrics_columns_have_units(one_mission):
    out, _ = one_mission
    sch = pq.read_schema(out / "missions.parquet")
    need = {"response_time_s", "time_avoiding_s", "los_events", "nmac_events", "airborne_s",
            "delay_to_scene_s", "los_drone_events", "t_dispatch_s", "site_x_m"}  # fmt: skip
    assert need <= set(sch.names)
    for f in sch:
        unit = (f.metadata or {}).get(b"unit")
        if f.name.endswith("_s"):
            assert unit == b"s", f.name
        if f.name.endswith("_m"):
            assert unit == b"m", f.name
    assert b"airspace.config_sha256" in sch.metadata or b"config_sha256" in str(
        sch.metadata).encode()  # fmt: skip
    summ = (out / "missions_summary.json").read_text()
    for k in ("response_time_mean_s", "los_per_flight_hour", "nmac_per_flight_hour",
              "doctor_heli_flight_hours"):  # fmt: skip
        assert k in summ


def test_poisson_dispatch_deterministic_and_mean():
    a = poisson_times(rng_stream(4, "missions", "dispatch"), 12.0, 3600.0)
    b = poisson_times(rng_stream(4, "missions", "dispatch"), 12.0, 3600.0)
    np.testing.assert_array_equal(a, b)
    assert np.all(np.diff(a) >= 0)
    assert (a.size == 0 or (a[0] >= 0 and a[-1] < 3600))
    counts = np.array([poisson_times(rng_stream(s, "missions", "dispatch"), 12.0, 3600.0).size
                       for s in range(2000)])  # fmt: skip
    # mean 12, sd of the mean sqrt(12 / 2000) = 0.077: 5 sd
    assert abs(counts.mean() - 12.0) < 5 * np.sqrt(12.0 / 2000)
    assert abs(counts.var() - 12.0) < 1.5  # Poisson: variance = mean
    gaps = np.diff(poisson_times(rng_stream(9, "missions", "dispatch"), 3600.0, 3600.0))
    assert abs(gaps.mean() - 1.0) < 0.1  # exponential inter-arrival times, mean 1 / rate


def test_world_dispatches_are_deterministic(tmp_path):
    text = ONE_MISSION.replace("dispatch_rate_per_h: 0", "dispatch_rate_per_h: 30")
    path = _write(tmp_path, text)
    s1 = build_world(schema.load(path)).resources[MissionState]
    s2 = build_world(schema.load(path)).resources[MissionState]
    np.testing.assert_array_equal(s1.t_dispatch, s2.t_dispatch)
    np.testing.assert_array_equal(s1.site, s2.site)
    s3 = build_world(schema.load(path, ["run.seed=4"])).resources[MissionState]
    assert s3.t_dispatch.size != s1.t_dispatch.size or not np.allclose(s3.t_dispatch, s1.t_dispatch)
    assert s1.t_dispatch[0] == 10.0  # the scheduled dispatch comes first, Poisson ones follow


def test_priority_is_carried_into_batches(tmp_path):
    world = build_world(schema.load(_write(tmp_path, TRAFFIC)))
    slots = world.resources[GuidanceSlots]
    seen: dict[str, list] = {"own": [], "tracks": []}
    dh = slots.plugins[world.resources[MissionState].slot].plugin
    other = slots.plugins[1].plugin
    orig_dh, orig_o = dh.decide, other.decide

    def spy_dh(batch, out):
        seen["own"].append(batch.priority.copy())
        orig_dh(batch, out)

    def spy_o(batch, out):
        seen["tracks"].append(batch.tracks.priority.copy())
        orig_o(batch, out)

    dh.decide, other.decide = spy_dh, spy_o
    for _ in range(40):
        world.step()
    own = np.concatenate(seen["own"])
    assert own.size
    assert np.all(own == 7)
    assert 7 in np.concatenate(seen["tracks"])  # the others see the Doctor-heli's priority
    pri = world.fleet.column("agent.priority")
    fleet = world.fleet.column("agent.fleet")
    assert np.all(pri[fleet == 0] == 7)
    assert np.all(pri[fleet != 0] == 0)


def test_loops_keep_flying(tmp_path):
    world = build_world(schema.load(_write(tmp_path, TRAFFIC)))
    for _ in range(300):
        world.step()
    f = world.fleet
    loop = f.column("missions.loop") >= 0
    assert loop.sum() == 4
    r = f.column("route.idx")[loop]
    assert np.all((r >= 1) & (r <= 3))  # the target never becomes the last waypoint
    assert np.all(np.hypot(*f.column("kinematics.vel")[loop, :2].T) > 20.0)
    phases = world.resources[PhaseNames]
    assert np.all(f.column("agent.phase")[loop] == phases.index("loop"))


def test_config_errors(tmp_path):
    bad = ONE_MISSION.replace("fleet: doctor_heli\n", "fleet: medevac\n")
    with pytest.raises(ConfigError, match="medevac"):
        build_world(schema.load(_write(tmp_path, bad, "a.yaml")))
    bad = ONE_MISSION.replace("helipad: Base", "helipad: Nowhere")
    with pytest.raises(ConfigError, match="Nowhere"):
        build_world(schema.load(_write(tmp_path, bad, "b.yaml")))
    bad = ONE_MISSION.replace("on_scene_s: 30", "on_scene_minutes: 30")
    with pytest.raises(ConfigError, match="on_scene_minutes"):
        schema.load(_write(tmp_path, bad, "c.yaml"))


def test_study_quick_mode_end_to_end(tmp_path):
    """The study's quick mode: 1 world, 2 plugins, densities 0 and 4, 1 seed, 150 s."""
    import importlib.util

    root = Path(__file__).resolve().parents[2]
    spec = importlib.util.spec_from_file_location(
        "doctor_heli_study", root / "experiments/doctor_heli/study.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    assert study.main(["--quick", "--out", str(tmp_path), "--workers", "1"]) == 0
    for name in ("runs.csv", "missions.csv", "summary.csv", "findings.md", "doctor_heli_sweep.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    import pandas as pd

    s = pd.read_csv(tmp_path / "summary.csv")
    assert len(s) == 4
    assert set(s.plugin) == {"none", "mvp"}
    assert set(s.density) == {0, 4}
    assert {"los_per_fh", "los_per_fh_lo", "los_per_fh_hi", "response_time_mean_s",
            "resp_vs_none_s"} <= set(s.columns)  # fmt: skip
    assert (s.on_scene >= 1).all()  # the scheduled dispatch at t = 0 reaches its scene
    # resumable: a second call finds every run complete and only re-summarises
    assert study.main(["--quick", "--out", str(tmp_path), "--workers", "1"]) == 0
