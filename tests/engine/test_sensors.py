"""The sensor seam in runs: a primary radar, drone Remote ID behind buildings, the weather resource.

Each scenario is small and hand-built, so the expected outcomes follow from the geometry: which
aircraft are within range, inside the field of view, behind a building, and at which times.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import airspace
from airspace.components import TrackSlots
from airspace.config import schema
from airspace.errors import ConfigError
from airspace.guidance.protocol import (
    SOURCE_COOPERATIVE,
    SOURCE_RADAR,
    SOURCE_REMOTE_ID,
    SOURCE_VISUAL,
)
from airspace.sensors import Channel, Observations, Weather

RADAR, RID, COOP = 2, 3, 1  # source indices (bit 1 << index)

SEP = "separation: {horizontal_m: 40, vertical_m: 20, nmac_horizontal_m: 10, nmac_vertical_m: 5}"


def _fleet(name, actype, start, heading_deg, speed, *, extra=""):
    """One aircraft flying straight at ``speed`` from ``start`` along ``heading_deg``."""
    h = np.deg2rad(heading_deg)
    end = [round(float(start[0] + 1e5 * np.cos(h)), 3), round(float(start[1] + 1e5 * np.sin(h)), 3),
           start[2], speed]  # fmt: skip
    return (f"  - {{name: {name}, count: 1, aircraft: {actype}, replace_on_arrival: false{extra},"
            f" routes: {{kind: explicit, start_m: {list(start)}, start_speed_mps: {speed},"
            f" start_heading_deg: {heading_deg}, waypoints: [{end}]}}}}\n")  # fmt: skip


def _track_log(tmp_path, text, until_s, every=5):
    """Step the scenario one sensing interval at a time; log the first fleet's tracks.

    Returns a list of ``(t_s, target fleet, source bits, t_src (N_SOURCES,), vel, prio)``, one
    per track and sensing step (``t_s``: the time of that sensing step).
    """
    p = tmp_path / "s.yaml"
    p.write_text(text)
    sim = airspace.Simulation(str(p))
    f = sim.world.fleet
    out = []
    while sim.t_s < until_s - 1e-9:
        t = sim.t_s
        sim.step(every)
        fleet = f.column("agent.fleet")
        fleet_of = dict(zip(f.eid.tolist(), fleet.tolist(), strict=True))
        own = int(np.flatnonzero(fleet == 0)[0])
        tk = f.view(TrackSlots)
        for s in np.flatnonzero(tk.other[own] >= 0):
            row = (t, fleet_of[int(tk.other[own, s])], int(tk.source[own, s]))
            out.append((*row, tk.t_src[own, s].copy(), tk.vel[own, s].copy(), int(tk.prio[own, s])))
    return sim, out


RADAR_WORLD = """\
city: {kind: none}
run: {duration_s: 24, dt_s: 0.1, seed: 4}
rates: {sense_every_s: 0.5}
weather: {visibility_m: 100}
%SEP%
aircraft_types:
  rad:
    sensors:
      visual: {enabled: false}
      cooperative: {transponder: false, receiver: true, dropout_p: 0.0}
      radar: {enabled: true, range_m: 1000, fov_deg: 120, update_every_s: 2.0}
  drone:
    v_max_mps: 20
    sensors: {visual: {enabled: false}, cooperative: {transponder: false, receiver: false}}
fleets:
""".replace("%SEP%", SEP)


def test_radar_tracks_within_range_and_view_at_its_scan_period_without_transponders(tmp_path):
    text = RADAR_WORLD + "".join([
        _fleet("own", "rad", (0, 0, 100), 0, 10),
        _fleet("ahead", "drone", (600, 0, 100), 0, 10, extra=", priority: 5"),  # 600 m ahead
        _fleet("far", "drone", (1500, 100, 100), 0, 10),  # 1,503 m: out of range
        _fleet("behind", "drone", (-400, 0, 100), 0, 10),  # 400 m, outside the 120 deg view
        _fleet("closing", "drone", (1200, 50, 100), 180, 10),  # in range once 1200 - 20 t < 998.7
    ])  # fmt: skip
    _, log = _track_log(tmp_path, text, 24.0)
    by = {}
    for t, fl, src, t_src, vel, prio in log:
        by.setdefault(fl, []).append((t, src, t_src, vel, prio))
    assert set(by) == {1, 4}  # "far" and "behind" are never tracked
    ahead = by[1]
    # only the radar tracks them (no transponders, the receiver hears nothing); no identity
    assert all(src == SOURCE_RADAR and prio == 0 for _, src, _, _, prio in ahead + by[4])
    plots = sorted({float(ts[RADAR]) for _, _, ts, _, _ in ahead})
    assert len(plots) >= 10
    np.testing.assert_allclose(np.diff(plots), 2.0, atol=1e-9)  # one plot per scan
    assert plots[0] <= 4.0 + 1e-9  # reported from the second scan: at most two scans in
    for t, _, ts, vel, _ in ahead:  # velocity from consecutive plots: exact on a straight path
        np.testing.assert_allclose(vel, [10, 0, 0], atol=1e-6)
        assert 0 <= t - ts[RADAR] < 2.0
    closing = sorted({float(ts[RADAR]) for _, _, ts, _, _ in by[4]})
    t_in = (1200 - np.sqrt(1000**2 - 50**2)) / 20  # 10.06 s: enters the 1,000 m range
    assert t_in + 2.0 < closing[0] <= t_in + 4.0 + 1e-9  # second scan in range confirms
    np.testing.assert_allclose(np.diff(closing), 2.0, atol=1e-9)
    np.testing.assert_allclose(by[4][-1][3], [-10, 0, 0], atol=1e-6)


@pytest.mark.parametrize("los", [True, False])
def test_buildings_block_the_radar_beam_unless_told_otherwise(tmp_path, los):
    wall = "{center_m: [300, 0], size_m: [20, 200], height_m: 300}"
    text = RADAR_WORLD.replace("city: {kind: none}", f"city: {{kind: boxes, boxes: [{wall}]}}")
    text = text.replace("update_every_s: 2.0}", f"update_every_s: 2.0, line_of_sight: {los}}}")
    text += _fleet("own", "rad", (0, 0, 100), 0, 10)
    text += _fleet("ahead", "drone", (600, 0, 100), 0, 10)
    _, log = _track_log(tmp_path, text, 8.0)
    assert bool(log) is (not los)


REMOTE_ID_WORLD = """\
city: {kind: boxes, boxes: [{center_m: [100, 0], size_m: [20, 20], height_m: 100}]}
run: {duration_s: 20, dt_s: 0.1, seed: 2}
rates: {sense_every_s: 0.5}
%SEP%
aircraft_types:
  rx:
    sensors:
      visual: {enabled: false}
      cooperative: {transponder: false, receiver: true, dropout_p: 0.0}
      remote_id: {receiver: true, range_m: 300, track_timeout_s: 2}
  drone:
    v_max_mps: 20
    sensors: {visual: {enabled: false}, cooperative: {transponder: false, receiver: false}}
fleets:
""".replace("%SEP%", SEP)


def _remote_id_run(tmp_path, hidden_transponder=False):
    tx = ", transponder: true" if hidden_transponder else ""
    text = REMOTE_ID_WORLD + "".join([
        _fleet("receiver", "rx", (0, 0, 30), 180, 1),  # at (-t, 0)
        # behind the building, flying north at 2 m/s: in the open once the line to the receiver
        # clears the corner (90, 10): 2 t (90 + t) > 10 (200 + t), t > 10.47 s
        _fleet("hidden", "drone", (200, 0, 30), 90, 2, extra=", remote_id: true" + tx),
        _fleet("open", "drone", (-50, -150, 30), 180, 1, extra=", remote_id: true"),
        _fleet("dark", "drone", (-100, 100, 30), 180, 1, extra=", remote_id: false"),
        # out of the 300 m range once (21 t - 20)^2 + 60^2 > 300^2, t > 14.95 s
        _fleet("leaving", "drone", (-20, -60, 30), 0, 20, extra=", remote_id: true"),
    ])  # fmt: skip
    return _track_log(tmp_path, text, 20.0)


def test_remote_id_is_not_received_behind_a_building_and_is_in_the_open(tmp_path):
    _, log = _remote_id_run(tmp_path)
    by = {}
    for t, fl, src, t_src, _, _ in log:
        by.setdefault(fl, []).append((t, src, t_src))
    assert 3 not in by  # the fleet without Remote ID is never received
    hidden = sorted({float(ts[RID]) for _, _, ts in by[1]})
    assert hidden[0] > 10.0  # at t = 10 the line still crosses the building (y = 9.5 m at x = 90)
    assert hidden[0] <= 10.47 + 1.0 + 0.5  # the first broadcast in the open (1 Hz, 0.5 s steps)
    np.testing.assert_allclose(np.diff(hidden), 1.0, atol=1e-9)  # then every broadcast
    assert all(src == SOURCE_REMOTE_ID for _, src, _ in by[1] + by[2])
    in_open = sorted({float(ts[RID]) for _, _, ts in by[2]})
    assert in_open[0] <= 1.0
    assert len(in_open) >= 19
    np.testing.assert_allclose(np.diff(in_open), 1.0, atol=1e-9)
    leaving = sorted({float(ts[RID]) for _, _, ts in by[4]})
    assert 14.0 <= leaving[-1] < 14.95  # its last message in range
    last_held = max(t for t, *_ in by[4])
    assert last_held <= leaving[-1] + 2.0  # then the track goes after the 2 s timeout


def test_the_transponder_is_heard_through_the_same_building(tmp_path):
    _, log = _remote_id_run(tmp_path, hidden_transponder=True)
    hidden = [(t, src, ts) for t, fl, src, ts, _, _ in log if fl == 1]
    coop = sorted({float(ts[COOP]) for _, _, ts in hidden})
    assert coop[0] <= 1.0  # heard from the start, behind the building
    assert len(coop) >= 19
    assert all(ts[RID] == -np.inf for t, _, ts in hidden if t <= 10.0)  # Remote ID is not
    assert any(src == SOURCE_COOPERATIVE | SOURCE_REMOTE_ID for t, src, _ in hidden if t > 12)


def test_the_visual_sensor_reads_the_weather_at_every_step(tmp_path):
    text = f"""\
city: {{kind: none}}
run: {{duration_s: 10, dt_s: 0.1, seed: 1}}
rates: {{sense_every_s: 0.5}}
weather: {{visibility_m: 500}}
{SEP}
aircraft_types:
  eye: {{sensors: {{cooperative: {{transponder: false, receiver: false}}}}}}
fleets:
"""
    text += _fleet("a", "eye", (0, 0, 100), 0, 5) + _fleet("b", "eye", (800, 0, 100), 0, 5)
    p = tmp_path / "w.yaml"
    p.write_text(text)
    sim = airspace.Simulation(str(p))
    sim.step(20)
    assert (sim.world.fleet.view(TrackSlots).other[0] < 0).all()  # 800 m apart in 500 m visibility
    sim.world.resources[Weather].visibility_m = 1000.0
    sim.step(5)  # the next sensing step
    tk = sim.world.fleet.view(TrackSlots)
    assert (tk.source[0][tk.other[0] >= 0] == SOURCE_VISUAL).sum() == 1


def test_observations_are_ordered_whatever_order_the_sensors_ran_in():
    class A(Channel):
        pass

    class B(Channel):
        pass

    res = {A: A(), B: B()}
    buf = Observations({3: A, 0: B})
    z3 = np.zeros((2, 3))
    res[A].put(np.array([1, 0]), np.array([4, 5]), np.array([20.0, 30.0]), 1.0, z3, z3)
    res[B].put(np.array([0, 0]), np.array([6, 5]), np.array([10.0, 30.0]), 1.0, z3, z3)
    out = buf.take(res)
    assert list(zip(out["owner"], out["other"], out["src"], strict=True)) == [
        (0, 6, SOURCE_VISUAL), (0, 5, SOURCE_VISUAL), (0, 5, SOURCE_REMOTE_ID),
        (1, 4, SOURCE_REMOTE_ID)]  # fmt: skip
    assert buf.take(res)["owner"].size == 0  # taken: the channels are empty



def test_ordering_by_candidate_index_is_the_four_key_order():
    # candidates as the search gives them: by owner, distance (with ties), other row
    rng = np.random.default_rng(5)
    owner = np.sort(rng.integers(0, 40, 3000))
    dist = rng.integers(0, 30, 3000).astype(float)  # many exact ties
    other = rng.integers(0, 500, 3000)
    cand = np.lexsort((other, dist, owner))
    owner, dist, other = owner[cand], dist[cand], other[cand]
    keep = np.unique(np.c_[owner, dist, other], axis=0, return_index=True)[1]  # no two alike
    owner, dist, other = owner[np.sort(keep)], dist[np.sort(keep)], other[np.sort(keep)]
    chans = {b: type(f"C{b}", (Channel,), {}) for b in range(3)}
    picks = [np.flatnonzero(rng.random(owner.size) < 0.6) for _ in chans]
    picks[2] = rng.permutation(picks[2])  # a sensor that reorders its pairs (as the radar does)
    outs = []
    for with_cand in (True, False):
        res = {typ: typ() for typ in chans.values()}
        for b, typ in chans.items():
            pick = picks[b]
            z = np.c_[pick, pick, -pick].astype(float)
            res[typ].put(owner[pick], other[pick], dist[pick], 1.0, z, z,
                         cand=pick if with_cand else None)  # fmt: skip
        outs.append(Observations(dict(chans)).take(res))
    assert outs[0]["owner"].size > 3000
    for key in outs[0]:
        assert np.array_equal(outs[0][key], outs[1][key]), key

LINE = re.compile(r"^(?P<file>[^:]+):(?P<line>\d+):(?P<col>\d+): (?P<path>[\w.()]+): (?P<msg>.+)$")


@pytest.mark.parametrize(
    ("patch", "path", "words"),
    [
        ("radar: {enabled: true, update_every_s: 0.2}",
         "aircraft_types.rad.sensors.radar.update_every_s", "shorter than rates.sense_every_s"),
        ("radar: {enabled: true, range_m: 0}", "aircraft_types.rad.sensors.radar.range_m",
         "greater than 0"),
        ("remote_id: {receiver: true, range_m: 50000}",
         "aircraft_types.rad.sensors.remote_id.range_m", "less than or equal to 10000"),
    ],
)  # fmt: skip
def test_sensor_config_errors_name_the_field(tmp_path, patch, path, words):
    text = RADAR_WORLD.replace(
        "radar: {enabled: true, range_m: 1000, fov_deg: 120, update_every_s: 2.0}", patch
    ) + _fleet("own", "rad", (0, 0, 100), 0, 10)
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        schema.load(p)
    m = LINE.match(str(exc.value).splitlines()[0])
    assert m, str(exc.value)
    assert (m["file"], m["path"]) == (str(p), path)
    assert words in m["msg"]
