"""Hand-checked answers on a city of two boxes, for both ray backends."""

from __future__ import annotations

import numpy as np
import pytest


def seg(*rows):
    a = np.array([r[0] for r in rows], dtype=float)
    b = np.array([r[1] for r in rows], dtype=float)
    return a, b


def test_occluded_hand_values(two_box):
    a, b = seg(
        ((-20, 0, 10), (20, 0, 10)),  # through A
        ((-20, 0, 31), (20, 0, 31)),  # above A
        ((-20, 0, 30.001), (20, 0, 30.001)),  # grazing just above A's roof
        ((-20, 0, 29.999), (20, 0, 29.999)),  # grazing just below A's roof
        ((0, 0, 10), (0, 0, 10)),  # zero length (inside A): never occluded
        ((-20, 0, 10), (-10.01, 0, 10)),  # stops short of A
        ((-20, 0, 10), (-9.9, 0, 10)),  # reaches 10 cm into A
        ((15, 0, 10), (40, 0, 10)),  # between the boxes
        ((100, 0, 50), (-100, 0, 50)),  # above A, through B
        ((0, -20, 45), (0, 20, 45)),  # above A only
        ((50, 0, 100), (50, 0, 61)),  # vertical, stops above B
        ((50, 0, 100), (50, 0, 59)),  # vertical, into B's roof
        ((0, 0, 30), (0, 100, 80)),  # from a point resting on A's roof, up and away
        ((0, 0, 80), (0, 0, 30)),  # straight down onto A's roof
        ((0, 0, 30), (100, 0, 80)),  # from A's roof, but through B (z = 52.5 at x = 45)
        ((-10, 0, 10), (-30, 0, 10)),  # from A's wall, away
    )
    want = [True, False, False, True, False, False, True, False, True, False, False, True,
            False, False, True, False]
    np.testing.assert_array_equal(two_box.occluded(a, b), want)


def test_ray_distance_hand_values(two_box):
    o = np.array([[-20, 0, 10], [100, 0, 50], [0, 0, 100], [-20, 0, 10], [30, 0, 10], [0, 0, 10]],
                 float)
    d = np.array([[1, 0, 0], [-1, 0, 0], [0, 0, -1], [1, 0, 0], [0, 1, 0], [0, 0, 0]], float)
    tmax = np.array([100, 1000, 1000, 5, 1000, 10])
    got = two_box.ray_distance(o, d, tmax)
    want = [10.0, 45.0, 70.0, np.inf, np.inf, np.inf]
    np.testing.assert_allclose(got, want, atol=1e-4)
    # Unnormalised directions are normalised; scalar tmax broadcasts.
    np.testing.assert_allclose(two_box.ray_distance(o[:1], 3 * d[:1], 100.0), [10.0], atol=1e-4)


def test_inside_hand_values(two_box):
    p = np.array(
        [[0, 0, 10], [0, 0, 31], [12, 0, 10], [50, 0, 59], [50, 0, 61], [0, 0, 30], [30, 0, 1]],
        float,
    )
    # (0, 0, 30) rests on A's roof: not inside.
    np.testing.assert_array_equal(two_box.inside(p), [True, False, False, True, False, False, False])


def test_roof_height_hand_values(two_box):
    xy = np.array([[0, 0], [50, 0], [30, 0], [30, 0], [30, 0], [-12, 0]], float)
    r = [0.0, 0.0, 0.0, 14.9, 15.1, 0.0]
    got = np.array([two_box.roof_height(xy[i : i + 1], r[i])[0] for i in range(len(r))])
    np.testing.assert_allclose(got, [30, 60, 0, 30 * 0, 60, 0])
    np.testing.assert_allclose(two_box.roof_height(np.array([[30.0, 0]]), 20.1), [60])


@pytest.mark.parametrize("exact", [True, False])
def test_max_height_along_hand_values(two_box, exact):
    a = np.array([[-20, 20], [-20, 0], [-20, 0], [-20, 20], [30, 0]], float)
    b = np.array([[100, 20], [100, 0], [20, 0], [100, 20], [30, 0]], float)
    got0 = two_box.max_height_along(a[:3], b[:3], 0.0, exact=exact)
    np.testing.assert_allclose(got0, [0, 60, 30])
    np.testing.assert_allclose(two_box.max_height_along(a[3:4], b[3:4], 16.0, exact=exact), [60])
    # 9 m from y = 20 reaches y = 11: no cell touching either box (5 m cells on a 5 m lattice).
    np.testing.assert_allclose(two_box.max_height_along(a[3:4], b[3:4], 9.0, exact=exact), [0])
    # A zero-length corridor is a disc: same as roof_height.
    np.testing.assert_allclose(two_box.max_height_along(a[4:], b[4:], 16.0, exact=exact), [60])


def test_counts_and_info(two_box):
    assert two_box.building_count == 2
    assert two_box.triangle_count == 24
    info = two_box.info()
    assert info["height_m"]["max"] == 60
    assert info["defaults_applied"] == 0
    assert len(info["content_hash"]) == 64
    assert two_box.mesh.is_watertight
    np.testing.assert_allclose(two_box.mesh.volume, 20 * 10 * 30 + 10 * 10 * 60)
