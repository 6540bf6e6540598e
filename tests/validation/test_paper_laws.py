"""Standard encounters for the paper's laws (``avoidance``, ``iafb``) through the real engine.

Outside the paper world both plugins take their defaults from the scenario's ``separation``
(R0 = the loss-of-separation radius, the vertical window = its half height, the TCPA horizon =
the look-ahead) and avoid with the progress-keeping command. Each scenario is two helicopters
without buildings (``iafb`` then sees no shadow: I_L = 1 and it never gathers information, so
both plugins behave alike), built here and flown for a few simulated minutes.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import runner
from airspace.config import schema

LAWS = ("avoidance", "iafb")
NMAC_M = 500 * 0.3048

SCENARIO = """\
city: {{kind: none, extent_m: [12000, 12000]}}
run: {{duration_s: {duration}, dt_s: 0.1, seed: 3, record_every_s: 0.5}}
separation: {{horizontal_m: 300, vertical_m: 60, lookahead_s: {lookahead}}}
fleets:
  - name: own
    count: 1
    guidance: {law}
    guidance_params: {params}
    replace_on_arrival: false
    routes: {{kind: explicit, start_m: [{own_start}], start_speed_mps: 40, start_heading_deg: 0,
              waypoints: [[{own_goal}, 40]]}}
  - name: intruder
    count: 1
    guidance: {int_law}
    replace_on_arrival: false
    routes: {{kind: explicit, start_m: [{int_start}], start_speed_mps: {int_speed},
              start_heading_deg: {int_heading}, waypoints: [[{int_goal}, {int_speed}]]}}
"""


def fly(tmp_path, law, params="{}", *, duration=160, lookahead=60, own_start="-1500, 0, 200",
        own_goal="3000, 0, 200", int_start="1500, 30, 200", int_goal="-3000, 30, 200",
        int_speed=40, int_heading=180, int_law="none"):  # fmt: skip
    """Run one encounter; the own aircraft's trajectory rows, events and agents as dicts."""
    text = SCENARIO.format(**locals())
    path = tmp_path / "encounter.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    assert runner.run(schema.load(path), out).status == "complete"
    t = pq.read_table(out / "trajectories.parquet").to_pydict()
    own = np.array(t["fleet"]) == "own"
    traj = {k: np.array(v)[own] for k, v in t.items()}
    events = pq.read_table(out / "events.parquet").to_pylist()
    agents = {a["fleet"]: a for a in pq.read_table(out / "agents.parquet").to_pylist()}
    return traj, events, agents


def kinds(events, kind):
    return [e for e in events if e["kind"] == kind]


# ---- traffic outside the vertical window / beyond the TCPA horizon is ignored ---------------
@pytest.mark.parametrize("law", LAWS)
def test_head_on_outside_the_vertical_window_is_ignored(law, tmp_path):
    # A head-on (30 m lateral offset) 100 m above: outside the scenario's 60 m half height,
    # so the plugin never leaves course keeping; at the same height it avoids (the control).
    traj, events, _ = fly(tmp_path, law, int_start="1500, 30, 300", int_goal="-3000, 30, 300")
    assert set(traj["mode"]) == {"course"}
    assert not kinds(events, "mode_change")
    assert np.allclose(traj["y_m"], 0.0, atol=0.5)  # straight along the route
    traj, _, _ = fly(tmp_path, law)
    assert "avoid" in set(traj["mode"])


@pytest.mark.parametrize("law", LAWS)
def test_paper_defaults_have_no_vertical_window(law, tmp_path):
    # The same encounter 100 m above with ``defaults: paper`` and the scenario's R0: the
    # paper's law is two-dimensional and avoids traffic at any height.
    traj, _, _ = fly(tmp_path, law, "{defaults: paper, r0_m: 300}",
                     int_start="1500, 30, 300", int_goal="-3000, 30, 300")  # fmt: skip
    assert "avoid" in set(traj["mode"])


@pytest.mark.parametrize("law", LAWS)
def test_closest_approach_beyond_the_horizon_is_ignored_until_it_is_within(law, tmp_path):
    # Head-on from 3 km at a closing speed of 80 m/s: TCPA = 37.5 s at t = 0. With a 20 s
    # look-ahead the plugin keeps course until TCPA <= 20 s, i.e. t >= 17.5 s (tracks every
    # 0.5 s), then avoids.
    traj, events, _ = fly(tmp_path, law, duration=60, lookahead=20)
    onsets = [e["t_s"] for e in kinds(events, "mode_change") if e["mode"] == "avoid"]
    assert onsets, "never avoided"
    assert 17.5 - 1e-6 <= onsets[0] <= 18.5
    assert set(traj["mode"][traj["t_s"] < 17.5]) == {"course"}


# ---- avoid mode keeps progress --------------------------------------------------------------
@pytest.mark.parametrize("law", LAWS)
def test_avoid_mode_keeps_progress_where_eq22_would_freeze(law, tmp_path):
    # The own aircraft's goal is 2 km north of east (a course 26.6 deg left of its heading); a
    # slower aircraft 2 km ahead, 100 m to the right, on the same heading: RCPA = 100 m < R0,
    # TCPA = 200 s. With the horizon and window opened (1000 s, 1000 m) it is "risky" from the
    # start. Eq. 22 then asks for (R0 - RCPA) / TCPA^2 = 0.005 m/s^2, about nothing, in place of
    # course keeping: the aircraft flies straight on past its goal (the traffic freeze). The
    # progress command starts from course keeping, which already turns away from the CPA point:
    # the flight turns to its goal and arrives (about 4.5 km at 40 m/s plus the approach).
    geometry = dict(duration=200, own_start="-2000, 0, 200", own_goal="2000, 2000, 200",
                    int_start="0, -100, 200", int_goal="5900, -100, 200", int_speed=30,
                    int_heading=0)  # fmt: skip
    opened = "tcpa_max_s: 1000, vertical_window_m: 1000"
    for command, arrives in (("progress", True), ("paper", False)):
        traj, events, agents = fly(tmp_path, law, f"{{{opened}, avoid_command: {command}}}",
                                   **geometry)  # fmt: skip
        assert traj["mode"][0] == "avoid"
        to_goal = np.array([2000.0, 2000.0]) - np.column_stack([traj["x_m"], traj["y_m"]])
        to_goal /= np.linalg.norm(to_goal, axis=1)[:, None]
        along = (np.column_stack([traj["vx_mps"], traj["vy_mps"]]) * to_goal).sum(1)
        avoiding = traj["mode"] == "avoid"
        assert agents["own"]["arrived"] is arrives, command
        if arrives:
            assert agents["own"]["flight_time_s"] < 140.0
            # along-route speed while avoiding: above half the 40 m/s reference speed
            assert along[avoiding].min() > 20.0
        else:
            assert along[avoiding].min() < 0.0  # flew past its goal, still "avoiding"


@pytest.mark.parametrize("law", LAWS)
def test_head_on_is_resolved_beyond_the_nmac_radius_and_the_flight_arrives(law, tmp_path):
    # Head-on with a 30 m offset against an aircraft that does not avoid: without avoidance
    # the miss is 30 m (an NMAC); with it the own aircraft alone opens the miss to about R0
    # (300 m at the CPA; the law aims exactly at R0, so a loss of separation may be grazed),
    # far outside the 152.4 m NMAC radius, and still arrives with little delay.
    traj, events, agents = fly(tmp_path, law)
    assert not kinds(events, "nmac")
    assert agents["own"]["min_separation_m"] > 250.0
    assert agents["own"]["arrived"]
    assert agents["own"]["flight_time_s"] < 140.0  # 4.5 km at 40 m/s = 112.5 s, then landing
    avoiding = traj["mode"] == "avoid"
    assert avoiding.any()
    assert np.hypot(traj["vx_mps"], traj["vy_mps"])[avoiding].min() >= 20.0  # progress floor
    traj, events, agents = fly(tmp_path, "none")
    assert kinds(events, "nmac")
    # 30 m offset, sampled by the 0.2 s monitor at 80 m/s closing: at most sqrt(30^2 + 8^2)
    assert 30.0 - 1e-3 <= agents["own"]["min_separation_m"] <= 31.1


# ---- hysteresis: one avoid episode per encounter, not a flip per decision -------------------
@pytest.mark.parametrize("law", LAWS)
def test_shallow_crossing_is_one_avoid_episode_with_the_scenario_hysteresis(law, tmp_path):
    # A 20 deg crossing (both at 40 m/s, 40 m offset, CPA at about 37 s): the closing speed is
    # low, so once past the CPA the own aircraft's turn back to its route makes a new CPA
    # ahead. Without hysteresis (exit at phi = 1/2 or on the pass, no minimum time: the
    # control) it flips between avoid and course every second or so; with the scenario
    # defaults (exit at 0.4, a passed intruder kept until its range risk is 0.4, at least 2 s)
    # the encounter is one episode, with the same miss distance, beyond the NMAC radius.
    a = np.deg2rad(20.0)
    sx, sy = -1500 * np.cos(a), -1500 * np.sin(a)
    geometry = dict(int_start=f"{sx:.1f}, {sy + 40:.1f}, 200", int_heading=20,
                    int_goal=f"{-2 * sx:.1f}, {-2 * sy + 40:.1f}, 200")  # fmt: skip

    def changes(params):
        _, events, agents = fly(tmp_path, law, params, **geometry)
        own = [e for e in kinds(events, "mode_change") if e["agent_a"] == 0]
        return own, agents["own"]

    own, agent = changes("{}")
    assert 1 <= len(own) <= 4, [(e["t_s"], e["mode"]) for e in own]
    t = [e["t_s"] for e in own]
    assert all(b - a >= 2.0 for a, b in zip(t, t[1:]))  # no episode shorter than min_avoid_s
    assert agent["min_separation_m"] > NMAC_M and agent["arrived"]
    chatter, control = changes("{exit_risk: 0.5, min_avoid_s: 0}")
    assert len(chatter) >= 12, len(chatter)
    assert agent["min_separation_m"] == pytest.approx(control["min_separation_m"], abs=20.0)
