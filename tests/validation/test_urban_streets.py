"""Below the rooftops: the building guard and IAFB between walls, in hand-checkable streets.

* Street canyon (``scenarios/street_canyon.yaml``): two drones head-on in a 30 m wide street,
  separation radius 45 m. Without the guard ``avoidance`` turns both into the facades; with it
  (the default) no plugin hits a building.
* The same street flown alone: with the paper's rule (I_L over the whole focused triangle) IAFB
  can never see the 90 % it requires between walls and crawls at about 2 m/s; measured against
  the airspace of the triangle (the scenario default) there is nothing hidden in a straight
  canyon with deep blocks, and it flies its route speed.
* Street corner (``scenarios/street_corner.yaml``): a non-cooperative drone comes out of a side
  street; IAFB's worst-case miss distance over the offsets stays well above ``avoidance``'s.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "urban_cases", Path(__file__).with_name("urban_cases.py")
)
u = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("urban_cases", u)
_spec.loader.exec_module(u)

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore")]


def test_canyon_avoidance_flies_into_the_facades_without_the_guard():
    o = u.canyon("avoidance", 2.0, guard=False)
    assert o.collisions == 2


@pytest.mark.parametrize("plugin", u.PLUGINS)
def test_canyon_no_plugin_hits_a_building_with_the_guard(plugin):
    o = u.canyon(plugin, 2.0)
    assert o.collisions == 0
    # below the roofs (40 m) it stays in the street: rotor disc (1 m) inside the facades at
    # +-15 m (mvp resolves vertically as well, and may cross over a block above its roof)
    low = o.own_z_m < 40.0
    assert low.any()
    assert np.abs(o.own_y_m[low]).max() < 14.0


def test_canyon_guarded_avoidance_still_passes_and_arrives():
    o = u.canyon("avoidance", 0.0)
    assert o.collisions == 0
    assert o.arrived == 2
    # head-on on the centre line: they pass each other with the street's width between them,
    # not through each other (none: 0 m)
    assert 15.0 < o.min_distance_m < 30.0


def test_iafb_no_longer_crawls_between_walls():
    paper = u.canyon("iafb", 0.0, solo=True, duration_s=40, params="{info_basis: focus}")
    street = u.canyon("iafb", 0.0, solo=True, duration_s=40)
    late = slice(len(paper.own_speed_mps) // 2, None)  # the second half of the run
    assert paper.own_speed_mps[late].max() < 2.5  # the crawl, with the paper's rule
    assert street.own_speed_mps.min() > 9.5  # route speed 10 m/s throughout
    assert street.modes == ("course",)


def test_corner_iafb_keeps_its_gain_over_avoidance():
    worst = {
        p: min(u.corner(p, y0).min_distance_m for y0 in u.CORNER_Y0_M)
        for p in ("avoidance", "iafb")
    }
    assert worst["avoidance"] < 20.0
    assert worst["iafb"] > 1.4 * worst["avoidance"]
