"""Standard TCAS encounters through the real engine (sensing, tracks, coordination, envelope).

Each test writes a small scenario (two aircraft, no buildings), runs it with ``runner.run`` and
checks hand-checkable outcomes in the events (``mode_change``, ``nmac``) and trajectories. The
encounters use the standard TCAS II levels (``sensitivity: standard``: at these heights the RA
thresholds of SL3, ALIM 300 ft = 91.44 m, ZTHR 600 ft, DMOD 0.2 NM, tau 15 s), except where the
urban level is named.
"""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import runner
from airspace.config import schema
from airspace.units import FPM, FT

ALIM = 300 * FT
RATE = 1500 * FPM  # climb / descend RA [m/s]

HEAD = """\
city: {{kind: none, extent_m: [20000, 20000]}}
run: {{duration_s: {duration}, dt_s: 0.25, seed: 1, record_every_s: 0.5}}
rates: {{sense_every_s: 0.5, detect_every_s: 0.5, monitor_every_s: 0.25}}
aircraft_types:
  heli: {{climb_max_mps: 10, descent_max_mps: 10, vz_accel_max_mps2: 3.5,
         sensors: {{cooperative: {{dropout_p: {dropout}}}}}}}
  climber: {{climb_max_mps: {climb}, vz_accel_max_mps2: 3.5,
            sensors: {{cooperative: {{dropout_p: {dropout}}}}}}}
fleets:
"""
FLEET = """\
  - name: {name}
    count: 1
    aircraft: {aircraft}
    guidance: {guidance}
    guidance_params: {params}
    replace_on_arrival: false
    routes:
      kind: explicit
      start_m: [{x}, {y}, {z}]
      start_speed_mps: {v}
      start_heading_deg: {hdg}
      waypoints: [[{wx}, {wy}, {wz}, {v}]]
"""


def _ac(name, x, y, z, hdg, v=40.0, wz=None, guidance="tcas", aircraft="heli", params=None):
    """One aircraft flying straight along ``hdg`` (deg CCW from east) from ``(x, y, z)``."""
    h = np.deg2rad(hdg)
    p = {"sensitivity": "standard"} if params is None else params
    return {
        "name": name, "x": x, "y": y, "z": z, "hdg": hdg, "v": v,
        "wx": round(x + 2e4 * np.cos(h), 3), "wy": round(y + 2e4 * np.sin(h), 3),
        "wz": z if wz is None else wz, "guidance": guidance, "aircraft": aircraft,
        "params": json.dumps(p if guidance == "tcas" else {}),
    }  # fmt: skip


class Run:
    """Events and trajectories of a finished run, per agent (agent ids 0, 1 in fleet order)."""

    def __init__(self, out):
        self.ev = pq.read_table(out / "events.parquet").to_pylist()
        tr = pq.read_table(out / "trajectories.parquet").to_pandas()
        self.tr = {
            a: g.sort_values("t_s").reset_index(drop=True) for a, g in tr.groupby("agent_id")
        }

    def modes(self, a):
        """(t_s, mode) of agent ``a``'s mode changes."""
        return [(e["t_s"], e["mode"]) for e in self.ev
                if e["kind"] == "mode_change" and e["agent_a"] == a]  # fmt: skip

    def ra_onsets(self, a):
        """Times and modes at which agent ``a`` entered an RA from a non-RA mode."""
        out, prev = [], "course"
        for t, m in self.modes(a):
            if m.startswith("ra_") and not prev.startswith("ra_"):
                out.append((t, m))
            prev = m
        return out

    def ra_spans(self, a):
        """(start, end) of agent ``a``'s RAs (end inf if still on)."""
        spans, t0, prev = [], None, "course"
        for t, m in self.modes(a):
            if m.startswith("ra_") and not prev.startswith("ra_"):
                t0 = t
            if prev.startswith("ra_") and not m.startswith("ra_"):
                spans.append((t0, t))
            prev = m
        if prev.startswith("ra_"):
            spans.append((t0, np.inf))
        return spans

    def nmacs(self):
        return [e for e in self.ev if e["kind"] == "nmac"]

    def col(self, a, c):
        return self.tr[a][c].to_numpy()

    def cpa(self):
        """Index (in the trajectories) of the horizontal closest approach."""
        d = np.hypot(
            self.col(0, "x_m") - self.col(1, "x_m"), self.col(0, "y_m") - self.col(1, "y_m")
        )
        return int(d.argmin()), d


def _run(tmp_path, *aircraft, duration=70, dropout=0.0, climb=5.0):
    text = HEAD.format(duration=duration, dropout=dropout, climb=climb)
    text += "".join(FLEET.format(**a) for a in aircraft)
    p = tmp_path / "encounter.yaml"
    p.write_text(text)
    runner.run(schema.load(p), tmp_path / "out")
    return Run(tmp_path / "out")


def test_head_on_against_an_unequipped_intruder(tmp_path):
    # Co-altitude head-on at 400 m (SL3), closing at 80 m/s, CPA at t = 50 s.
    r = _run(tmp_path, _ac("own", -2000, 0, 400, 0), _ac("intruder", 2000, 0, 400, 180,
                                                          guidance="none"))  # fmt: skip
    onsets = r.ra_onsets(0)
    assert len(onsets) == 1
    t_on, mode = onsets[0]
    assert mode == "ra_climb"  # exact tie against an unequipped intruder: climb
    # modified tau 15 s at 80 m/s closure with DMOD 0.2 NM: range ~1305 m, 16.3 s before CPA
    assert 50 - 17.5 <= t_on <= 50 - 15.5
    # Alone, 1500 ft/min after the 5 s delay gives about 74 m by CPA: once the climb has started
    # the RA is strengthened to "increase climb" (2500 ft/min, flown at the 10 m/s envelope).
    ra = [m for _, m in r.modes(0) if m.startswith("ra_")]
    assert ra[:2] == ["ra_climb", "ra_increase_climb"]
    assert set(ra) <= {"ra_climb", "ra_increase_climb", "ra_level_off"}  # then weakened
    assert r.col(0, "vz_mps").max() >= 10.0 - 0.05
    assert (r.col(1, "z_m") == 400).all()
    kc, _ = r.cpa()
    assert r.col(0, "z_m")[kc] - 400 >= ALIM
    assert not r.nmacs()
    ((_t0, t1),) = r.ra_spans(0)
    assert 54 <= t1 <= 55.5  # clear of conflict past CPA (50 s) once beyond DMOD (4.6 s later)


def test_crossing_with_a_climbing_intruder_keeps_the_non_crossing_sense(tmp_path):
    # Own level at 400 m eastbound; the intruder northbound at 3 m/s from 250 m: co-altitude
    # at the CPA (t = 50 s) without an RA. Own is above: the non-crossing sense is up.
    r = _run(tmp_path, _ac("own", -2000, 0, 400, 0),
             _ac("intruder", 0, -2000, 252.5, 90, wz=1000, guidance="none", aircraft="climber"),
             climb=3.0)  # fmt: skip
    onsets = r.ra_onsets(0)
    assert [m for _, m in onsets] == ["ra_climb"]
    kc, _ = r.cpa()
    zi = r.col(1, "z_m")
    assert abs(zi[kc] - 400) < 10  # the intruder did reach the own altitude at CPA
    dz = r.col(0, "z_m") - zi
    assert dz[kc] >= 0.9 * ALIM  # no crossing, ALIM reached within its 10 %
    assert (dz[: kc + 1] > 0).all()
    assert not r.nmacs()


def test_slow_tail_chase_one_ra_cleared_past_dmod(tmp_path):
    # Own overtakes at 50 m/s an intruder flying 40 m/s on the same track and level, from 600 m
    # behind: modified tau 15 s at range ~453 m (t = 14.7 s), CPA at t = 60 s, range back beyond
    # DMOD (370 m) at t = 97 s. One RA, weakened to a level off once ALIM is assured, held past
    # CPA while the intruder is inside DMOD, and clear of conflict right after (not for as long as
    # the pair keeps closing or the range stays small at any vertical separation).
    r = _run(tmp_path, _ac("own", -600, 0, 400, 0, v=50.0),
             _ac("intruder", 0, 0, 400, 0, v=40.0, guidance="none"), duration=110)  # fmt: skip
    ((t0, t1),) = r.ra_spans(0)
    assert 14 <= t0 <= 16
    assert 96 <= t1 <= 99
    assert [m for _, m in r.modes(0) if m.startswith("ra_")][-1] == "ra_level_off"
    kc, _ = r.cpa()
    assert r.col(0, "z_m")[kc] - r.col(1, "z_m")[kc] >= ALIM
    t = r.col(0, "t_s")
    assert np.abs(r.col(0, "vz_mps")[(t > 50) & (t < 96)]).max() < 0.05  # level, no dive back
    assert not r.nmacs()


def test_level_off_stops_a_climb_toward_a_level_intruder(tmp_path):
    # Own climbs at 4 m/s from 149 m toward a level intruder at 400 m, head-on, CPA at t = 50 s
    # where it would be 51 m below (< ALIM). At the RA (16.3 s before CPA) it is 118 m below;
    # levelling off after the 5 s delay keeps ALIM: a "level off" RA.
    r = _run(tmp_path, _ac("own", -2000, 0, 149, 0, wz=1000, aircraft="climber"),
             _ac("intruder", 2000, 0, 400, 180, guidance="none"), climb=4.0)  # fmt: skip
    onsets = r.ra_onsets(0)
    assert [m for _, m in onsets] == ["ra_level_off"]
    t_on = onsets[0][0]
    t = r.col(0, "t_s")
    vz = r.col(0, "vz_mps")
    after = (t >= t_on + 5 + 2) & (t <= 50)  # pilot delay 5 s, then 4 m/s at 0.25 g
    assert np.abs(vz[after]).max() < 0.05
    kc, _ = r.cpa()
    assert r.col(1, "z_m")[kc] - r.col(0, "z_m")[kc] >= ALIM
    assert not r.nmacs()


@pytest.mark.parametrize("reversals", [0, 1])
def test_vertical_chase_with_and_without_reversal(tmp_path, reversals):
    # Same ground track 100 m apart at the same speed; the intruder, 200 m below, climbs at
    # 5 m/s into the own aircraft. Without horizontal closure the RA fires on ZTHR (183 m) and
    # must keep the separation over the whole horizon: the own aircraft climbs away (non-
    # crossing); a reversal would cross the intruder's altitude and is never taken.
    params = {"sensitivity": "standard", "max_reversals": reversals}
    r = _run(tmp_path, _ac("own", 0, 100, 450, 0, params=params),
             _ac("intruder", 0, 0, 250, 0, wz=700, guidance="none", aircraft="climber"),
             duration=40, climb=5.0)  # fmt: skip
    onsets = r.ra_onsets(0)
    assert len(onsets) == 1
    assert onsets[0][1] in ("ra_climb", "ra_level_off")
    dz = r.col(0, "z_m") - r.col(1, "z_m")
    t = r.col(0, "t_s")
    assert abs(dz[t == onsets[0][0]][0]) <= 600 * FT + 2.5  # fired on ZTHR, not earlier
    assert dz.min() >= ALIM
    assert all(not m.endswith("descend") and "descent" not in m for _, m in r.modes(0))
    assert not r.nmacs()


def test_both_equipped_get_complementary_senses(tmp_path):
    # Head-on, own 10 m above: coordination over the link gives complementary senses, the
    # upper aircraft up (non-crossing), and they never keep the same sense.
    r = _run(tmp_path, _ac("a", -2000, 0, 410, 0), _ac("b", 2000, 0, 400, 180))
    oa, ob = r.ra_onsets(0), r.ra_onsets(1)
    assert len(oa) == len(ob) == 1
    assert abs(oa[0][0] - ob[0][0]) <= 0.5
    assert (oa[0][1], ob[0][1]) in {("ra_climb", "ra_descend"), ("ra_climb", "ra_level_off"),
                                    ("ra_level_off", "ra_descend")}  # fmt: skip
    kc, _ = r.cpa()
    assert r.col(0, "z_m")[kc] - r.col(1, "z_m")[kc] >= ALIM
    va, vb = r.col(0, "vz_mps"), r.col(1, "vz_mps")
    assert not ((va > 0.5) & (vb > 0.5)).any()
    assert not ((va < -0.5) & (vb < -0.5)).any()
    assert not r.nmacs()


def test_transponder_at_1hz_seen_visually_at_2hz_flies_one_ra(tmp_path):
    # Default sensors: visual sightings every 0.5 s sensing step, the transponder every 1 s with
    # 5 % dropouts. The track stays cooperative between messages: one RA onset per aircraft, and
    # the RA is flown until the vertical rate reaches the commanded 1500 ft/min.
    r = _run(tmp_path, _ac("a", -2000, 0, 400, 0), _ac("b", 2000, 0, 400, 180), dropout=0.05)
    for a in (0, 1):
        assert len(r.ra_onsets(a)) == 1
        assert len(r.ra_spans(a)) == 1
    assert np.abs(r.col(0, "vz_mps")).max() >= RATE - 0.05
    assert np.abs(r.col(1, "vz_mps")).max() >= RATE - 0.05
    assert not r.nmacs()
    kc, _ = r.cpa()
    assert abs(r.col(0, "z_m")[kc] - r.col(1, "z_m")[kc]) >= ALIM


def test_urban_level_ignores_level_traffic_in_the_adjacent_layer(tmp_path):
    # Head-on 75 m apart vertically (adjacent cruise layers): SL3 (ZTHR 183 m) issues RAs, the
    # urban level (ZTHR 60 m) does not; co-altitude it does, and keeps its ALIM (40 m).
    urban = {"sensitivity": "urban"}
    r = _run(tmp_path, _ac("a", -2000, 0, 475, 0, params=urban),
             _ac("b", 2000, 0, 400, 180, params=urban))  # fmt: skip
    assert not r.ra_onsets(0)
    assert not r.ra_onsets(1)
    r = _run(tmp_path, _ac("a", -2000, 0, 475, 0), _ac("b", 2000, 0, 400, 180))
    assert r.ra_onsets(0)
    assert r.ra_onsets(1)
    r = _run(tmp_path, _ac("a", -2000, 0, 400, 0, params=urban),
             _ac("b", 2000, 0, 400, 180, params=urban))  # fmt: skip
    assert len(r.ra_onsets(0)) == len(r.ra_onsets(1)) == 1
    kc, _ = r.cpa()
    assert abs(r.col(0, "z_m")[kc] - r.col(1, "z_m")[kc]) >= 40.0
