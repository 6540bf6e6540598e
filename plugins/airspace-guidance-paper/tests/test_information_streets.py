"""I_L between walls (``basis="airspace"``) and fans that follow the flight path's elevation.

Hand-checkable cases against the engine's city (Embree), with closed forms or shapely areas:

* a two-sided street with deep blocks: the paper's basis sees only the street strip of the
  focused triangle (I_L = 3375 / 14400 at x_P = 120 m, walls 15 m to either side), the
  airspace basis sees all the airspace there is (I_L = 1);
* blocks of finite depth (a parallel street behind them): the airspace basis equals the
  visible area over the triangle minus the footprints inside it (shapely);
* the paper's thin wall has no area, so both bases agree;
* a fan tilted down over a flat roof is cut where its plane meets the roof
  (I_L = (s*/x_P)^2, s* = height above the roof / sin|gamma|); a fan tilted up over a roof
  that the horizontal fan hits sees past it.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from airspace_guidance_paper.information import ray_fan_il, ray_fan_info
from shapely.geometry import Polygon

pytest.importorskip("embreex")
from airspace.city.build import build_city
from airspace.city.config import parse_city

TH = np.pi / 4
XP = 120.0


def city(boxes):
    return build_city(parse_city({"kind": "boxes", "boxes": boxes, "extent_m": [3000, 3000]}))


def block(x0, x1, y0, y1, h=40.0):
    return {"center_m": [(x0 + x1) / 2, (y0 + y1) / 2], "size_m": [x1 - x0, y1 - y0],
            "height_m": h}  # fmt: skip


def street(depth):
    return city([block(-1000, 1000, 15, 15 + depth), block(-1000, 1000, -15 - depth, -15)])


def il(c, basis, pos=(0.0, 0.0, 20.0), psi=0.0, gamma=None, xp=XP, n=256):
    p = np.array([pos], float)
    g = None if gamma is None else np.array([gamma])
    return ray_fan_il(c, p, np.array([psi]), np.array([xp]), TH, n, gamma=g, basis=basis)[0]


def test_deep_street_canyon_paper_basis_sees_the_strip_airspace_basis_sees_all():
    c = street(200.0)
    strip = 2 * (0.5 * 15**2 + 15 * (XP - 15))  # street strip inside the focused triangle
    assert il(c, "focus") == pytest.approx(strip / XP**2, abs=2e-3)  # 0.234
    assert il(c, "airspace") == pytest.approx(1.0, abs=2e-3)
    # any heading along the street: the same; above the roofs: nothing hides anything
    assert il(c, "airspace", psi=np.pi) == pytest.approx(1.0, abs=2e-3)
    assert il(c, "focus", pos=(0, 0, 45.0)) == pytest.approx(1.0, abs=1e-12)


def test_blocks_of_finite_depth_hide_the_next_street():
    c = street(60.0)  # blocks 15..75 m, a parallel street beyond them
    tri = Polygon([(0, 0), (XP, XP), (XP, -XP)])
    solid = sum(
        shapely.intersection(tri, shapely.box(-1000, y0, 1000, y1)).area
        for y0, y1 in ((15, 75), (-75, -15))
    )
    visible = il(c, "focus") * tri.area
    want = visible / (tri.area - solid)
    got = il(c, "airspace")
    assert got == pytest.approx(want, abs=3e-3)
    assert 0.5 < got < 0.9  # the parallel streets are airspace the walls hide


def test_thin_wall_both_bases_agree():
    wall = city([{"center_m": [0.0, 500.0], "size_m": [0.2, 1000.0], "height_m": 200.0}])
    for pos in ((-80.0, 0.0, 50.0), (-60.0, -20.0, 50.0), (-100.0, -30.0, 50.0)):
        a, b = il(wall, "focus", pos), il(wall, "airspace", pos)
        assert a < 0.95
        assert b == pytest.approx(a, abs=3e-3)


def test_descending_fan_is_cut_by_the_roof_below():
    # a roof at 30 m under the whole focus; the aircraft 5 m above it, descending at 10 deg
    roof = city([block(-50, 500, -300, 300, h=30.0)])
    g = -np.deg2rad(10.0)
    s_star = 5.0 / np.sin(-g)
    assert il(roof, "focus", pos=(0, 0, 35.0)) == pytest.approx(1.0, abs=1e-12)  # level
    assert il(roof, "focus", pos=(0, 0, 35.0), gamma=g) == pytest.approx(
        (s_star / XP) ** 2, abs=3e-3
    )
    # what lies beyond is the building: no airspace is hidden
    assert il(roof, "airspace", pos=(0, 0, 35.0), gamma=g) == pytest.approx(1.0, abs=3e-3)


def test_climbing_fan_sees_over_a_roof_the_level_fan_hits():
    # a 20 m deep building 60..80 m ahead, roof 30 m; the aircraft at 25 m
    c = city([block(60, 80, -300, 300, h=30.0)])
    level = il(c, "focus", pos=(0, 0, 25.0))
    assert level == pytest.approx((60 / XP) ** 2, abs=3e-3)  # cut by the facade at 60 m
    # climbing at 20 deg the fan is 25 + 60 tan(20) = 47 m high at the facade: above the roof
    assert il(c, "focus", pos=(0, 0, 25.0), gamma=np.deg2rad(20.0)) == pytest.approx(1.0, abs=1e-3)


def test_ray_fan_info_follows_the_vertical_speed():
    roof = city([block(-50, 500, -300, 300, h=30.0)])
    pos, psi, v0 = np.array([[0.0, 0.0, 35.0]]), np.zeros(1), np.array([10.0])
    vz = -10.0 * np.tan(np.deg2rad(10.0))
    flat = ray_fan_info(roof, pos, psi, v0, 12.0, TH, 128, vz=np.zeros(1))
    down = ray_fan_info(roof, pos, psi, v0, 12.0, TH, 128, vz=np.array([vz]))
    assert flat.il[0] == pytest.approx(1.0)
    assert down.il[0] == pytest.approx((5.0 / np.sin(np.deg2rad(10.0)) / 120.0) ** 2, abs=3e-3)
    # I_L = (s*/x_P)^2 with s* = (z - 30) / sin|gamma| and x_P = V dt (gamma held):
    # dI/dt = 2 I (vz / sin|gamma| / s* - dt a_x / x_P), so f0 = 2 I vz / (sin|gamma| s*) and
    # f_x = -2 I dt / x_P (slowing down shrinks the focus and raises I_L)
    g = np.deg2rad(10.0)
    s_star, xp = 5.0 / np.sin(g), 120.0
    i0 = (s_star / xp) ** 2
    assert down.f0[0] == pytest.approx(2 * i0 * vz / (np.sin(g) * s_star), rel=2e-2)
    assert down.fx[0] == pytest.approx(-2 * i0 * 12.0 / xp, rel=2e-2)
