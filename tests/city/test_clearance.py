"""python-fcl clearance and collision against the analytic distance to boxes."""

from __future__ import annotations

import numpy as np
import pytest

from airspace.city.build import build_city
from airspace.city.config import parse_city

from .conftest import TWO_BOX


def box_distance(p, lo, hi):
    """Euclidean distance from points (k, 3) to an axis-aligned box; 0 inside."""
    d = np.maximum(np.maximum(lo - p, 0.0), p - hi)
    return np.linalg.norm(d, axis=1)


def test_clearance_matches_analytic_box_distance():
    c = build_city(parse_city(TWO_BOX))
    boxes = [(np.array([-10, -5, 0.0]), np.array([10, 5, 30.0])),
             (np.array([45, -5, 0.0]), np.array([55, 5, 60.0]))]
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-40, 80, 400), rng.uniform(-30, 30, 400),
                         rng.uniform(0, 90, 400)])
    exact = np.min([box_distance(p, lo, hi) for lo, hi in boxes], axis=0)
    assert np.count_nonzero(exact == 0) > 5
    for method in ("fcl", "auto"):
        for r in (0.0, 2.5):
            want = np.maximum(exact - r, 0.0)
            got = c.clearance(p, r, method=method)
            np.testing.assert_allclose(got, want, atol=1e-4)
            np.testing.assert_array_equal(c.collides(p, r, method=method), want <= 0.0)


@pytest.mark.parametrize("method", ["fcl", "auto"])
def test_inside_counts_as_collision(method):
    c = build_city(parse_city(TWO_BOX))
    p = np.array([[0.0, 0.0, 15.0], [0.0, 0.0, 40.0]])  # deep inside A, above A
    np.testing.assert_array_equal(c.collides(p, 1.0, method=method), [True, False])
    np.testing.assert_allclose(c.clearance(p, 1.0, method=method), [0.0, 9.0], atol=1e-6)


def test_fcl_and_prism_distance_agree_on_city(procedural_embree, helsinki):
    rng = np.random.default_rng(1)
    for c, half, top in ((procedural_embree, 2000, 200), (helsinki, 600, 90)):
        p = np.column_stack([rng.uniform(-half, half, (300, 2)), rng.uniform(0, top, 300)])
        fcl_d = c.clearance(p, 8.0, method="fcl")
        np.testing.assert_allclose(c.clearance(p, 8.0), fcl_d, atol=1e-4)
        np.testing.assert_array_equal(c.collides(p, 8.0, method="fcl"), fcl_d <= 0.0)
        np.testing.assert_array_equal(c.collides(p, 8.0), fcl_d <= 0.0)


def disc_box_distance(p, r, lo, hi):
    """Distance from horizontal discs of radius r centred at p to an axis-aligned box."""
    dxy = np.maximum(np.maximum(lo[:2] - p[:, :2], 0.0), p[:, :2] - hi[:2])
    dz = np.maximum(np.maximum(lo[2] - p[:, 2], 0.0), p[:, 2] - hi[2])
    return np.hypot(np.maximum(np.linalg.norm(dxy, axis=1) - r, 0.0), dz)


@pytest.mark.parametrize("method", ["fcl", "auto"])
def test_rotor_disc_clearance_and_collision_by_hand(method):
    c = build_city(parse_city(TWO_BOX))  # box A: x -10..10, y -5..5, z 0..30
    r = np.array([6.0, 6.0, 6.0, 6.0, 6.0])
    p = np.array([
        [15.3, 0.0, 20.0],  # centre 5.3 m from the wall: the disc cuts it by 0.7 m
        [16.5, 0.0, 20.0],  # 6.5 m from the wall: 0.5 m clear
        [0.0, 0.0, 33.0],  # 3 m above the roof: a sphere of 6 m would touch, the disc does not
        [0.0, 0.0, 30.0],  # resting on the roof: not inside (roofs are not the building)
        [14.0, 0.0, 32.0],  # above and beside the roof edge: hypot(4 - 6 -> 0, 2) = 2
    ])  # fmt: skip
    want = disc_box_distance(p, 6.0, np.array([-10, -5, 0.0]), np.array([10, 5, 30.0]))
    np.testing.assert_allclose(want, [0.0, 0.5, 3.0, 0.0, 2.0])
    np.testing.assert_allclose(c.disc_clearance(p, r, method=method), want, atol=1e-3)
    np.testing.assert_array_equal(c.disc_collides(p, r, method=method),
                                  [True, False, False, False, False])  # fmt: skip


def test_disc_clearance_matches_fcl_on_random_points():
    c = build_city(parse_city(TWO_BOX))
    rng = np.random.default_rng(2)
    p = np.column_stack([rng.uniform(-40, 80, 200), rng.uniform(-30, 30, 200),
                         rng.uniform(0, 90, 200)])  # fmt: skip
    r = rng.uniform(1.0, 8.0, 200)
    boxes = [(np.array([-10, -5, 0.0]), np.array([10, 5, 30.0])),
             (np.array([45, -5, 0.0]), np.array([55, 5, 60.0]))]
    want = np.min([disc_box_distance(p, r, lo, hi) for lo, hi in boxes], axis=0)
    np.testing.assert_allclose(c.disc_clearance(p, r), want, atol=1e-9)
    np.testing.assert_allclose(c.disc_clearance(p, r, method="fcl"), want, atol=1e-3)
