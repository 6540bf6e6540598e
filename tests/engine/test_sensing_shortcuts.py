"""Sensing shortcuts against the plain computations they replace (identical results)."""

from __future__ import annotations

import math

import numpy as np

from airspace.kernels import sensing


def test_merge_sorted_runs_is_the_stable_argsort():
    rng = np.random.default_rng(2)
    for _ in range(200):
        runs = [np.sort(rng.integers(0, rng.integers(1, 40), rng.integers(0, 30)))
                for _ in range(rng.integers(1, 5))]  # fmt: skip
        keys = np.concatenate(runs).astype(np.int64)
        bounds = np.concatenate([[0], np.cumsum([r.size for r in runs])]).astype(np.int64)
        order = np.empty(keys.size, np.int64)
        assert sensing.merge_sorted_runs(keys, bounds, order)
        np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
    keys = np.array([0, 3, 2, 5], np.int64)  # the first run is not ascending
    assert not sensing.merge_sorted_runs(keys, np.array([0, 3, 4]), np.empty(4, np.int64))


def test_in_view_is_range_and_bearing():
    rng = np.random.default_rng(4)
    n, p = 60, 5000
    pos = rng.uniform(-3000, 3000, (n, 3))
    pos[1] = pos[0]  # coincident: the 1e-9 floor of the horizontal distance
    heading = rng.uniform(-np.pi, np.pi, n)
    owner, other = rng.integers(0, n, p), rng.integers(0, n, p)
    owner[0], other[0] = 0, 1
    dist = np.linalg.norm(pos[other] - pos[owner], axis=1)
    r = rng.choice([0.0, 1500.0, 4000.0], n)
    cos_fov = np.cos(np.deg2rad(rng.choice([90.0, 240.0, 360.0], n) / 2))
    ch, sh = np.cos(heading), np.sin(heading)
    out = np.empty(p, bool)
    sensing.in_view(pos, ch, sh, owner, other, r, cos_fov, dist, out)
    ref = np.empty(p, bool)
    for q in range(p):  # the definition, pair by pair
        a, b = owner[q], other[q]
        dx, dy = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1]
        ca = (dx * ch[a] + dy * sh[a]) / max(math.hypot(dx, dy), 1e-9)
        ref[q] = dist[q] < r[owner[q]] and ca >= cos_fov[a]
    np.testing.assert_array_equal(out, ref)
    assert 0 < out.sum() < p


def test_cell_pairs_key_table_and_binary_search_find_the_same_pairs():
    # 2,000 points over 8 km: a cell of 300 m gives a grid of about 30 x 30 cells (the key
    # table), one of 1 m a grid of millions (the binary searches); both equal brute force.
    from airspace.kernels.api import pairs_within

    rng = np.random.default_rng(8)
    pos = rng.uniform([0, 0, 0], [8000, 8000, 400], (2000, 3))
    pos[1000:1400, :2] = pos[:400, :2] + rng.normal(0, 0.4, (400, 2))  # pairs under 1 m
    for r, dz in ((300.0, 60.0), (1.0, 1e9)):
        i, j = pairs_within(pos, r, horizontal=True, vertical_m=dz)
        d = pos[:, None, :] - pos[None, :, :]
        near = ((d[..., :2] ** 2).sum(-1) < r * r) & (np.abs(d[..., 2]) < dz)
        bi, bj = np.nonzero(np.triu(near, 1))
        assert bi.size > 100
        np.testing.assert_array_equal(i, bi)
        np.testing.assert_array_equal(j, bj)
