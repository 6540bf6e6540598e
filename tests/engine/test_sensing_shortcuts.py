"""Sensing shortcuts against the plain computations they replace (identical results)."""

from __future__ import annotations

import math

import numpy as np

from airspace.kernels import sensing


def test_stable_counting_order_is_the_stable_argsort():
    rng = np.random.default_rng(2)
    for _ in range(200):
        n = int(rng.integers(0, 300))
        keys = rng.integers(0, rng.integers(1, 2 * n + 2), n).astype(np.int64)  # many ties
        order = np.empty(n, np.int64)
        assert sensing.stable_counting_order(keys, order)
        np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
    for bad in ([0, -1, 2], [0, 10**9]):  # negative, or too large for a count table
        keys = np.array(bad, np.int64)
        assert not sensing.stable_counting_order(keys, np.empty(keys.size, np.int64))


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


def _slots(n, k, ns):
    return [np.full((n, k), -1, np.int64), np.zeros((n, k, 3)), np.zeros((n, k, 3)),
            np.zeros((n, k)), np.zeros((n, k), np.int8), np.zeros((n, k), bool),
            np.zeros((n, k), np.int8), np.zeros((n, k), np.int16),
            np.full((n, k, ns), -np.inf), np.zeros((n, k, ns, 3)), np.zeros((n, k, ns, 3)),
            np.zeros((n, k, ns), np.int8), np.zeros((n, k, ns), np.int16)]  # fmt: skip


def test_merge_index_table_equals_the_bisection():
    """Many sensing steps, two sensors, aircraft reusing an index under a new generation, dead
    aircraft, more candidates than slots: every column equal with and without the table."""
    rng = np.random.default_rng(11)
    for case in range(12):
        n, k, ns = int(rng.integers(1, 6)), int(rng.choice([2, 4, 8])), 2
        pool = rng.choice(40, 16, replace=False) + (rng.integers(0, 3, 16) << 32)
        if case % 3 == 0:  # the same index under two generations, both observed
            pool[1] = (pool[0] & 0xFFFFFFFF) + (int(pool[0] >> 32) + 1 << 32)
        own = rng.uniform(-500, 500, (n, 3))
        timeout = rng.choice([0.4, 1.0, 2.5], (n, ns))
        a, b = _slots(n, k, ns), _slots(n, k, ns)
        for step in range(15):
            t = 0.5 * step
            dead = rng.random(pool.size) < 0.05
            owner, eid, src = [], [], []
            for r in range(n):
                for e in rng.choice(pool[~dead], rng.integers(0, 9)):
                    for bits in ((1,), (2,), (1, 2))[rng.integers(0, 3)]:  # one or both sensors
                        owner.append(r), eid.append(int(e)), src.append(bits)
            m = len(owner)
            order = np.lexsort((np.arange(m), np.asarray(owner)))  # by owner, stable
            ptr = np.zeros(n + 1, np.int64)
            np.cumsum(np.bincount(np.asarray(owner, np.int64), minlength=n), out=ptr[1:])
            obs = (np.asarray(eid, np.int64).reshape(m), np.full(m, t),
                   rng.uniform(-2000, 2000, (m, 3)), rng.normal(0, 30, (m, 3)),
                   np.asarray(src, np.int8).reshape(m), rng.random(m) < 0.5,
                   rng.integers(0, 3, m).astype(np.int8),
                   rng.integers(0, 0x7FFF, m).astype(np.int16))  # fmt: skip
            fresh = []
            for slots, use in ((a, True), (b, False)):
                alive = ~np.isin(slots[0], pool[dead])
                f = np.zeros(m, bool)
                sensing.merge_tracks(t, ptr, order.astype(np.int64), *obs, 3, own, timeout,
                                     alive, *slots, f, use)  # fmt: skip
                fresh.append(f)
            np.testing.assert_array_equal(fresh[0], fresh[1])
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x, y)
        assert (a[0] >= 0).any()
