"""The paper's claims (experiments/higuchi2011/EQUATIONS.md Section 8) on the reference simulator.

The reference simulator drives the plugin classes through GuidanceBatch/Tracks, with the
paper's analytic wall-corner information model; each study (5 initial conditions in one
batch, 2001 steps) takes about a second.
"""

from __future__ import annotations

import numpy as np
import pytest
from airspace_guidance_paper.reference import literal, simulate


@pytest.fixture(scope="module")
def runs():
    return {g: {r["y0_m"]: r for r in simulate(g).summary} for g in ("iafb", "avoidance")}


@pytest.fixture(scope="module")
def literal_runs():
    return {g: simulate(g, scenario=literal()) for g in ("iafb", "avoidance")}


def test_il_stays_at_or_above_ir_before_detection_with_iafb(runs):
    for r in runs["iafb"].values():
        assert np.isfinite(r["t_detect_s"])
        # ZOH inputs over 0.02 s let I_L dip below I_R by O(dt * k_E * overshoot) at most
        assert r["min_il_before_detect"] >= 0.9 - 1e-3, r


def test_without_iafb_il_falls_below_ir_before_detection(runs):
    worst = min(r["min_il_before_detect"] for r in runs["avoidance"].values())
    assert worst < 0.6


def test_iafb_at_least_doubles_the_worst_case_minimum_distance(runs):
    worst_y0 = min(runs["avoidance"], key=lambda y: runs["avoidance"][y]["min_distance_m"])
    assert worst_y0 == 0.0
    assert runs["iafb"][0.0]["min_distance_m"] >= 2.0 * runs["avoidance"][0.0]["min_distance_m"]


def test_iafb_detects_the_intruder_long_before_the_closest_approach(runs):
    lead = {g: runs[g][0.0]["t_min_s"] - runs[g][0.0]["t_detect_s"] for g in runs}
    assert lead["avoidance"] < 5.0  # seen only seconds before the CPA
    assert lead["iafb"] > 3.0 * lead["avoidance"]


def test_group_split_with_iafb(runs):
    groups = [runs["iafb"][y]["group"] for y in (0.0, -10.0, -20.0, -30.0, -40.0)]
    turns = [runs["iafb"][y]["turn_at_cpa"] for y in (0.0, -10.0, -20.0, -30.0, -40.0)]
    assert "".join(groups) == "AAABB"
    assert turns == ["left", "left", "left", "right", "right"]


def test_group_a_ends_after_25_s(runs):
    assert all(runs["iafb"][y]["t_min_s"] > 25.0 for y in (0.0, -10.0, -20.0))


def test_literal_intruder_never_triggers_avoidance(literal_runs):
    for run in literal_runs.values():
        assert all(r["avoid_time_s"] == 0.0 for r in run.summary)
        d = [r["min_distance_m"] for r in run.summary]
        assert min(d) >= 70.0
        assert max(d) <= 115.0
        # straight flight without avoidance: RCPA0 = (140 + y0) / sqrt(2) (D1)
    straight = [r["min_distance_m"] for r in literal_runs["avoidance"].summary]
    y0 = np.array([0.0, -10.0, -20.0, -30.0, -40.0])
    np.testing.assert_allclose(straight, (140 + y0) / np.sqrt(2), atol=0.05)


def test_reference_matches_the_specification_numbers(runs):
    # experiments/higuchi2011/EQUATIONS.md D7 / Sec. 4: y0 = 0 with IAFB: t_min = 34.5 s, min distance 43.5 m over
    # 40 s, minimum speed 1.94 m/s.
    r = runs["iafb"][0.0]
    assert r["t_min_s"] == pytest.approx(34.5, abs=0.1)
    assert r["min_distance_m"] == pytest.approx(43.5, abs=0.1)
    assert r["min_speed_mps"] == pytest.approx(1.94, abs=0.01)
