"""Tests of the example plugin: the conformance suite and one encounter."""

from __future__ import annotations

import numpy as np
from airspace_guidance_example import ClimbAway

from airspace.testing import check_guidance, simulate


def test_conformance():
    check_guidance(ClimbAway)


def test_climbs_away_from_close_traffic_only():
    pos = np.array([[0.0, 0.0, 200.0], [1500.0, 0.0, 200.0], [0.0, 5000.0, 200.0]])
    vel = np.array([[30.0, 0.0, 0.0], [-30.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    traj = simulate(ClimbAway, pos=pos, vel=vel, duration_s=30.0, dt_s=0.5)
    assert (traj.mode[:, :2] == 1).any(axis=0).all()
    assert (traj.mode[:, 2] == 0).all()  # the far aircraft keeps course
    assert traj.pos[-1, :2, 2].min() > 210.0


def test_entry_point_resolves_to_the_class():
    from importlib.metadata import entry_points

    import pytest

    from airspace.guidance import load

    if not [ep for ep in entry_points(group="airspace.guidance") if ep.name == ClimbAway.name]:
        pytest.skip("airspace-guidance-example is not installed (pip install -e plugins/...)")
    assert load(ClimbAway.name) is ClimbAway
