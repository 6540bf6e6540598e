"""Line-of-sight shortcuts: pair rays prepared in place and segments above every roof.

The plain computation is the one ``City.occluded`` did before the shortcuts: gather the ends,
normalise in numpy, cast every segment longer than 2 END_TOL_M.
"""

from __future__ import annotations

import numpy as np
import pytest

from airspace.city.city import END_TOL_M
from airspace.city.segments import pair_rays


def _plain_occluded(city, a, b):
    """Every segment longer than 2 END_TOL_M cast, none skipped."""
    d = b - a
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    valid = length > 2.0 * END_TOL_M
    out = np.zeros(len(a), bool)
    dv = d[valid] / length[valid, None]
    out[valid] = city._rays.any_hit(a[valid] + END_TOL_M * dv, dv, length[valid] - 2 * END_TOL_M)
    return out


def _traffic(rng, n, city):
    """Points over the city: many below the roofs, many above the highest, some just around
    the skip height (1 m above the highest vertex)."""
    lo, hi = city.bounds[0], city.bounds[1]
    top = float(city.vertices[:, 2].max())
    z = rng.choice([0.5, 1.0, 2.0], n) * top * rng.random(n)
    pos = np.column_stack([rng.uniform(lo[0], hi[0], n), rng.uniform(lo[1], hi[1], n), z])
    near = rng.random(n) < 0.2
    pos[near, 2] = top + rng.choice([0.0, 0.999, 1.0, 1.001, 3.0], near.sum())
    return pos


@pytest.mark.parametrize("backend", ["procedural_embree", "procedural_numpy"])
def test_occluded_pairs_equal_occluded_and_the_plain_test(backend, request):
    city = request.getfixturevalue(backend)
    rng = np.random.default_rng(3)
    pos = _traffic(rng, 400, city)
    p = 6000 if backend == "procedural_embree" else 1500
    i, j = rng.integers(0, 400, p), rng.integers(0, 400, p)
    # near neighbours too (short segments, zero length: i == j)
    i[:200], j[:200] = np.arange(200), np.arange(200)
    pos[300:310] = pos[290:300] + rng.normal(0, 0.004, (10, 3))
    i[200:210], j[200:210] = np.arange(290, 300), np.arange(300, 310)
    ok = rng.random(p) < 0.7
    plain = ok & ~_plain_occluded(city, pos[i], pos[j])
    ref = ok.copy()
    q = np.flatnonzero(ok)
    ref[q] &= ~city.occluded(pos[i[q]], pos[j[q]])
    got = city.occluded_pairs(pos, i, j, ok.copy())
    np.testing.assert_array_equal(got, plain)
    np.testing.assert_array_equal(ref, plain)
    assert 0 < (ok & ~plain).sum() < ok.sum()  # some blocked, some clear
    np.testing.assert_array_equal(city.occluded(pos[i], pos[j]),
                                  _plain_occluded(city, pos[i], pos[j]))  # fmt: skip


def test_pair_rays_are_the_rays_occluded_casts():
    rng = np.random.default_rng(5)
    n, p = 300, 20_000
    pos = rng.normal(0, 1, (n, 3)) * rng.choice([1e-3, 1.0, 3e3, 1e5], (n, 3))
    i, j = rng.integers(0, n, p), rng.integers(0, n, p)
    want = rng.random(p) < 0.8
    o, d, t = np.empty((p, 3)), np.empty((p, 3)), np.empty(p)
    at = np.empty(p, np.int64)
    c = pair_rays(pos, i, j, want, END_TOL_M, np.inf, o, d, t, at)
    a, b = pos[i], pos[j]
    dd = b - a
    length = np.sqrt(np.einsum("ij,ij->i", dd, dd))
    keep = np.flatnonzero(want & (length > 2 * END_TOL_M))
    np.testing.assert_array_equal(at[:c], keep)
    dv = dd[keep] / length[keep, None]
    # bit for bit: the same rays whatever the backend's precision
    np.testing.assert_array_equal(d[:c], dv)
    np.testing.assert_array_equal(o[:c], a[keep] + END_TOL_M * dv)
    np.testing.assert_array_equal(t[:c], length[keep] - 2.0 * END_TOL_M)
    # above the top: left out only when both ends are higher than it
    top = float(np.median(pos[:, 2]))
    c2 = pair_rays(pos, i, j, want, END_TOL_M, top, o, d, t, at)
    low = keep[np.minimum(a[keep, 2], b[keep, 2]) <= top]
    np.testing.assert_array_equal(at[:c2], low)


def test_a_segment_above_every_roof_is_clear_and_one_grazing_the_top_is_tested(two_box):
    # box B's roof is at z = 60: a segment 0.5 m above it is still cast, one 1.5 m above is not
    a = np.array([[40.0, 0.0, 60.5], [40.0, 0.0, 61.5], [40.0, 0.0, 59.5]])
    b = a + np.array([20.0, 0.0, 0.0])
    np.testing.assert_array_equal(two_box.occluded(a, b), [False, False, True])
    ok = np.ones(3, bool)
    got = two_box.occluded_pairs(np.vstack([a, b]), np.arange(3), np.arange(3, 6), ok)
    np.testing.assert_array_equal(got, [True, True, False])
