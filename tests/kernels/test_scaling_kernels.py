"""The kernels that keep the cost per agent flat give exactly the results of the direct ones."""

from __future__ import annotations

import numpy as np
import pytest

from airspace.city import grid as g
from airspace.kernels import api, cpa
from airspace.systems.traffic import spawn_conflicts


def _traffic(rng, n, side, look):
    pos = np.column_stack([rng.uniform(-side / 2, side / 2, (n, 2)), rng.uniform(150, 400, n)])
    hd, sp = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 60, n)
    vz = rng.normal(0, 2, n) * (rng.random(n) < 0.3)
    vel = np.column_stack([sp * np.cos(hd), sp * np.sin(hd), vz])
    vel[: n // 10] = 0.0  # hovering aircraft: boxes of zero extent
    return pos, vel


@pytest.mark.parametrize("seed,n,side,look", [(1, 400, 3000.0, 60.0), (2, 1500, 6000.0, 30.0),
                                              (3, 300, 500.0, 0.0), (4, 2, 100.0, 60.0)])  # fmt: skip
def test_banded_sweep_finds_the_pairs_of_the_plain_sweep(seed, n, side, look):
    rng = np.random.default_rng(seed)
    pos, vel = _traffic(rng, n, side, look)
    pad_h, pad_v = api.conflict_pads(pos, vel, 300.0, 60.0, look)
    cap = n * n
    ref = [np.empty(cap, np.int64), np.empty(cap, np.int64), *(np.empty(cap) for _ in range(4))]
    c = cpa.sweep_conflicts(pos, vel, 300.0, 60.0, look, pad_h, pad_v, *ref)
    order = np.argsort(ref[0][:c] * n + ref[1][:c], kind="stable")
    got = api.detect_conflicts(pos, vel, 300.0, 60.0, look)
    assert len(got.i) == c
    for a, b in zip(got, ref, strict=True):
        assert np.array_equal(a, b[:c][order])  # bit for bit, values too
    if n > 100:
        assert c > 0  # the case exercises the narrow phase


def test_spawn_conflicts_match_the_all_pairs_search():
    rng = np.random.default_rng(7)
    for _ in range(20):
        ne, m, side = int(rng.integers(0, 800)), int(rng.integers(1, 120)), rng.uniform(500, 4000)
        ex = np.column_stack([rng.uniform(0, side, (ne, 2)), rng.uniform(100, 300, ne)])
        new = np.column_stack([rng.uniform(0, side, (m, 2)), rng.uniform(100, 300, m)])
        ev, nv = rng.normal(0, 30, (ne, 3)), rng.normal(0, 30, (m, 3))
        for r, h, look in ((300.0, 60.0, 0.0), (150.0, 30.0, 10.0)):
            got = spawn_conflicts(ex, new, r, h, ev, nv, look)
            c = api.detect_conflicts(np.concatenate([new, ex]), np.concatenate([nv, ev]), r, h, look)
            want = np.zeros(m, bool)
            want[c.j[c.j < m]] = True  # i < j: a new aircraft after another new one
            want[c.i[(c.i < m) & (c.j >= m)]] = True  # a new one against an existing one
            assert np.array_equal(got, want)


def test_pairs_within_vertical_limit_is_the_filtered_search():
    rng = np.random.default_rng(3)
    pos = np.column_stack([rng.uniform(0, 3000, (3000, 2)), rng.uniform(100, 500, 3000)])
    i, j = api.pairs_within(pos, 300.0)
    keep = np.abs(pos[j, 2] - pos[i, 2]) < 60.0
    ci, cj = api.pairs_within(pos, 300.0, vertical_m=60.0)
    assert 0 < len(ci) < len(i)
    assert np.array_equal(ci, i[keep]) and np.array_equal(cj, j[keep])


@pytest.mark.parametrize("radius", [0.0, 3.0, 50.0, 200.0])
def test_block_corridor_maximum_equals_the_cell_scan(radius):
    rng = np.random.default_rng(11)
    ny, nx = 230, 310
    h = np.where(rng.random((ny, nx)) < 0.3, rng.uniform(0, 150, (ny, nx)), -1.0)
    hg = g.HeightGrid(h, -100.0, -50.0, 4.7, -1.0)
    k = 800
    a = np.column_stack([rng.uniform(-300, nx * 4.7, k), rng.uniform(-200, ny * 4.7, k)])
    b = a + rng.normal(0, 400, (k, 2))
    b[:100] = a[:100]  # points
    b[100:150, 1] = a[100:150, 1]  # rows
    want = np.empty(k)
    g._max_along(hg.heights, hg.x0, hg.y0, hg.cell_m, a, b, radius, hg.floor_z, want)
    assert np.array_equal(hg.max_along(a, b, radius), want)
    assert (want > -1.0).sum() > k // 2
    # one radius per segment: each as that radius alone
    radii = rng.uniform(0.0, 2.0 * radius + 1.0, k)
    got = hg.max_along(a, b, radii)
    for r in np.unique(np.round(radii[:40], 6)):  # a sample of the rows, one call per radius
        rows = np.flatnonzero(np.round(radii, 6) == r)
        one = np.empty(rows.size)
        g._max_along(hg.heights, hg.x0, hg.y0, hg.cell_m, a[rows], b[rows], float(radii[rows[0]]),
                     hg.floor_z, one)  # fmt: skip
        assert np.array_equal(got[rows], one)


def test_spawn_conflicts_with_aircraft_far_outside_the_new_ones_grid():
    # existing aircraft beyond every side of the new ones' grid (its cell range is empty)
    new = np.array([[0.0, 0.0, 100.0], [50.0, 0.0, 100.0], [5000.0, 0.0, 100.0]])
    ex = np.array([[x, y, 100.0] for x in (-9e4, 0.0, 9e4) for y in (-9e4, 9e4)] + [[5100.0, 0, 100]])
    got = spawn_conflicts(ex, new, 300.0, 60.0)
    assert got.tolist() == [False, True, True]
