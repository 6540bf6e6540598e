"""Standard encounters for ``mvp`` through the real engine: a pair and four converging aircraft.

Every aircraft flies MVP (each resolves the whole intrusion, as in BlueSky), with the protected
zone taken from the scenario's ``separation`` (300 m, +-60 m, 60 s look-ahead). The outcome is
checked against the same traffic under ``none``, and the resolved speed against the floor
``max(v_min, min(min_speed_mps, v_ref)) = min(15, 40) = 15 m/s``.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import runner
from airspace.config import schema

R_H_M = 300.0
FLOOR_MPS = 15.0  # the plugin's default min_speed_mps, below the 40 m/s reference speed

HEAD = """\
city: {{kind: none, extent_m: [12000, 12000]}}
run: {{duration_s: {duration}, dt_s: 0.1, seed: 4, record_every_s: 0.5}}
separation: {{horizontal_m: 300, vertical_m: 60, lookahead_s: 60}}
fleets:
"""
FLEET = """\
  - name: a{i}
    count: 1
    guidance: {law}
    guidance_params: {params}
    replace_on_arrival: false
    routes: {{kind: explicit, start_m: [{x0}, {y0}, 200], start_speed_mps: 40,
              start_heading_deg: {hdg}, waypoints: [[{x1}, {y1}, 200, 40]]}}
"""


def fly(tmp_path, law, starts, params="{}", duration=120):
    """Fly straight-line routes ``(x0, y0, heading_deg)`` through 4 km; tables as numpy/dicts."""
    text = HEAD.format(duration=duration)
    for i, (x0, y0, hdg) in enumerate(starts):
        h = np.deg2rad(hdg)
        x1, y1 = x0 + 4000.0 * np.cos(h), y0 + 4000.0 * np.sin(h)
        text += FLEET.format(i=i, law=law, params=params, x0=x0, y0=y0, hdg=hdg,
                             x1=round(x1, 3), y1=round(y1, 3))  # fmt: skip
    path = tmp_path / f"{law}.yaml"
    path.write_text(text)
    out = tmp_path / law
    assert runner.run(schema.load(path), out).status == "complete"
    traj = {k: np.array(v) for k, v in pq.read_table(out / "trajectories.parquet").to_pydict().items()}
    events = pq.read_table(out / "events.parquet").to_pylist()
    agents = pq.read_table(out / "agents.parquet").to_pylist()
    return traj, events, agents


def los(events):
    return [e for e in events if e["kind"] == "los_start"]


PAIR = [(-2000.0, 0.0, 0.0), (2000.0, 30.0, 180.0)]  # head-on, 30 m offset, same altitude
FOUR = [(-2000.0, 0.0, 0.0), (0.0, -2000.0, 90.0), (2000.0, 10.0, 180.0), (10.0, 2000.0, 270.0)]
VARIANTS = [pytest.param("{}", id="bluesky-horizontal"),
            pytest.param("{vertical: true}", id="with-vertical")]  # fmt: skip


@pytest.mark.parametrize("params", VARIANTS)
@pytest.mark.parametrize("starts", [pytest.param(PAIR, id="pair"), pytest.param(FOUR, id="four")])
def test_conflicts_are_resolved_and_the_speed_stays_above_the_floor(tmp_path, starts, params):
    # Under `none` they meet at the origin after 50 s (pair: 30 m miss; four: all within 30 m).
    _, events, agents = fly(tmp_path, "none", starts)
    pairs = {tuple(sorted((e["agent_a"], e["agent_b"]))) for e in los(events)}
    assert len(pairs) == len(starts) * (len(starts) - 1) // 2  # every pair loses separation
    assert min(a["min_separation_m"] for a in agents) < 35.0
    traj, events, agents = fly(tmp_path, "mvp", starts, params)
    assert los(events) == []
    assert not [e for e in events if e["kind"] == "nmac"]
    if "vertical" not in params:  # horizontal only: the miss distance itself is the zone
        assert min(a["min_separation_m"] for a in agents) >= R_H_M
    resolving = traj["mode"] == "resolve"
    assert resolving.any()
    speed = np.hypot(traj["vx_mps"], traj["vy_mps"])
    assert speed[traj["mode"] != "course"].min() >= FLOOR_MPS - 1e-3
    assert all(a["arrived"] for a in agents)  # 4 km at 40 m/s and the approach: within 120 s


def test_aircraft_pushed_off_its_landing_point_flies_back_and_lands():
    # What a resolution during the landing leaves behind: the aircraft hovers at cruise height
    # 500 m from its landing point, already on the vertical (landing) leg, whose own speed is 0.
    # Course keeping must bring it back (at most the previous leg's 40 m/s, slowing to stop
    # over the point), then land it: about 500 m / 24 m/s + the stop + 300 m / 7.6 m/s.
    from airspace.kernels import dynamics

    wp = np.zeros((1, 4, 4))
    wp[0, :3] = [[0.0, 0.0, 300.0, 0.0], [0.0, 0.0, 300.0, 40.0], [0.0, 0.0, 0.0, 0.0]]
    idx, nwp = np.array([2], np.int16), np.array([3], np.int16)
    pos, vel, head = np.array([[500.0, 0.0, 300.0]]), np.zeros((1, 3)), np.array([0.3])
    one = np.ones(1)
    acc_ck, psi_ref, v_ref, acc = np.zeros((1, 3)), np.zeros(1), np.zeros(1), np.zeros((1, 3))
    arrived, flown = np.zeros(1, bool), np.zeros(1)
    dt, t = 0.1, 0.0
    while not arrived[0] and t < 300.0:
        dynamics.course_keeping(pos, vel, head, wp, idx, nwp, one, 7.6 * one, 7.6 * one, 0.2,
                                0.2, 0.2, 1.0, 0.6, 30.0, acc_ck, psi_ref, v_ref,
                                np.zeros((1, 3)))  # fmt: skip
        dynamics.apply_envelope(acc_ck, vel, one, np.zeros(1, bool), 0 * one, 72 * one,
                                2 * one, np.deg2rad(20) * one, dt, acc)  # fmt: skip
        dynamics.integrate(pos, vel, head, acc, dt, 72 * one, 7.6 * one, 7.6 * one, flown)
        dynamics.advance_routes(pos, wp, idx, nwp, 60.0, 10.0, 30.0, 2.0, arrived)
        t += dt
    assert arrived[0], f"still at {pos[0]} after {t:.0f} s"
    assert t < 150.0


def test_shallow_crossing_is_one_resolution_episode_per_aircraft(tmp_path):
    # Two MVP aircraft on a 20 deg crossing (40 m miss unmitigated): the resolution puts the
    # CPA just on the zone edge, where (without hysteresis) the conflict disappears and comes
    # back step after step. With the defaults (a pair stays resolved until its CPA clears
    # 1.2 x the zone or it is past CPA, at least 5 s) each aircraft makes one episode (course
    # -> resolve -> course, at most a hold in between); the control without them chatters.
    a = np.deg2rad(20.0)
    starts = [(-2000.0, 0.0, 0.0), (-2000.0 * np.cos(a), -2000.0 * np.sin(a) + 40.0, 20.0)]

    def changes(params):
        _, events, agents = fly(tmp_path, "mvp", starts, params)
        per = np.bincount([e["agent_a"] for e in events if e["kind"] == "mode_change"],
                          minlength=2)  # fmt: skip
        return per, agents

    per, agents = changes("{}")
    assert (per >= 2).all() and (per <= 4).all(), per
    assert all(x["arrived"] for x in agents)
    assert min(x["min_separation_m"] for x in agents) >= R_H_M
    control, _ = changes("{clear_factor: 1.0, min_resolve_s: 0}")
    assert control.max() >= 2 * per.max(), (control, per)
