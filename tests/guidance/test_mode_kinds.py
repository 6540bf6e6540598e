"""Mode kinds: plugins declare what each mode is; results report time per kind."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from airspace import runner
from airspace.config import schema
from airspace.guidance import registry
from airspace.guidance.protocol import MODE_KINDS
from airspace.systems.record import time_per_mode_kind


def test_first_party_plugins_declare_their_kinds():
    assert registry.mode_kinds(registry.load("iafb")) == ("course", "information", "resolution")
    assert registry.mode_kinds(registry.load("avoidance")) == ("course", "resolution")
    tcas = registry.load("tcas")
    kinds = dict(zip(tcas.modes, registry.mode_kinds(tcas), strict=True))
    assert kinds["ta"] == "advisory" and kinds["course"] == "course"
    assert {k for m, k in kinds.items() if m.startswith("ra_")} == {"resolution"}
    assert set(registry.mode_kinds(registry.load("mvp"))[1:]) == {"resolution"}
    for name in ("iafb", "avoidance", "tcas", "mvp", "none", "climb-away-example"):
        assert not registry.class_problems(registry.load(name)), name


def test_undeclared_kinds_default_and_bad_kinds_are_reported():
    class Plain:
        modes = ("course", "dodge")

    assert registry.mode_kinds(Plain) == ("course", "resolution")

    class Bad:
        modes = ("course", "look")
        mode_kinds = {"look": "staring", "ghost": "advisory", "course": "information"}

    probs = registry._mode_kind_problems(Bad, Bad.modes)
    assert any("unknown kind 'staring'" in p for p in probs)
    assert any("'ghost'" in p and "not one of modes" in p for p in probs)
    assert any("modes[0] is course keeping" in p for p in probs)


def test_time_per_mode_kind_by_hand():
    # two flights; plugin instance 0 has global modes 0 course, 1 info, 2 avoid, 3 ta
    kind = np.array([[0, 1, 2, 3]], np.int8)
    ids = np.array([10, 20])
    # flight 10: departs 0, info at 5, avoid at 7, course at 12, ends 30
    # flight 20: departs 2, ta at 2 (same step as departure), ends 6 (still in ta)
    got = time_per_mode_kind(np.array([10, 10, 10, 20]), np.array([5.0, 7.0, 12.0, 2.0]),
                             np.array([1, 2, 0, 3]), ids, np.array([0, 0]),
                             np.array([0.0, 2.0]), np.array([30.0, 6.0]), kind)  # fmt: skip
    assert MODE_KINDS == ("course", "information", "resolution", "advisory")
    np.testing.assert_allclose(got, [[5 + 18, 2, 5, 0], [0, 0, 0, 4]])


HEAD_ON = """\
city: {kind: none, extent_m: [12000, 12000]}
run: {duration_s: 120, dt_s: 0.1, seed: 3}
fleets:
  - name: east
    count: 1
    guidance: GUIDE
    replace_on_arrival: false
    routes: {kind: explicit, start_m: [-2000, 0, 200], start_speed_mps: 40,
             start_heading_deg: 0, waypoints: [[5000, 0, 200, 40]]}
  - name: west
    count: 1
    guidance: GUIDE
    replace_on_arrival: false
    routes: {kind: explicit, start_m: [2000, 30, 200], start_speed_mps: 40,
             start_heading_deg: 180, waypoints: [[-5000, 30, 200, 40]]}
"""


@pytest.mark.parametrize("guide", ["tcas", "climb-away-example"])
def test_agents_table_has_time_per_kind(tmp_path, guide):
    p = tmp_path / "h.yaml"
    p.write_text(HEAD_ON.replace("GUIDE", guide))
    runner.run(schema.load(p), tmp_path / "o")
    ag = pq.read_table(tmp_path / "o" / "agents.parquet").to_pylist()
    ev = pq.read_table(tmp_path / "o" / "events.parquet").to_pylist()
    for a in ag:
        kinds = a["time_information_s"] + a["time_resolution_s"] + a["time_advisory_s"]
        assert 0.0 <= kinds <= a["flight_time_s"] + 1e-9
        # avoiding counts resolution modes only, and only while they override course keeping
        assert a["time_avoiding_s"] <= a["time_resolution_s"] + 1e-6
        assert a["time_information_s"] == 0.0
        # the time in non-course modes equals what the mode_change events say
        changes = sorted((e["t_s"], e["mode"]) for e in ev
                         if e["kind"] == "mode_change" and e["agent_a"] == a["agent_id"])
        ends = [t for t, _ in changes[1:]] + [a["t_end_s"]]
        busy = sum(e - t for (t, m), e in zip(changes, ends, strict=True) if m != "course")
        assert kinds == pytest.approx(busy, abs=1e-6)
    assert any(a["time_resolution_s"] > 1.0 for a in ag)  # they did manoeuvre
    if guide == "tcas":
        assert any(a["time_advisory_s"] > 0.0 for a in ag)  # a TA comes before the RA
