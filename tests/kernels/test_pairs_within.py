from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from airspace.errors import CapacityError
from airspace.kernels.api import pairs_within

SETTINGS = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
cases = st.tuples(
    st.sampled_from(("random", "dense", "integer", "duplicates", "line", "huge", "mixed_speed")),
    st.integers(0, 400),
    st.sampled_from((1e-3, 1.0, 100.0, 250.0, 1000.0, 3000.0, 1e5)),
    st.booleans(),
    st.integers(0, 2**32 - 1),
)


def brute_force(pos, r, horizontal):
    d = pos[:, None, :] - pos[None, :, :]
    if horizontal:
        d = d[..., :2]
    i, j = np.nonzero(np.triu((d * d).sum(axis=2) < r * r, 1))
    return i, j


@SETTINGS
@given(cases)
def test_pairs_within_equals_brute_force(ref, case):
    kind, n, r, horizontal, seed = case
    pos, _ = ref.draw_agents(np.random.default_rng(seed), kind, n)
    i, j = pairs_within(pos, r, horizontal=horizontal)
    bi, bj = brute_force(pos, r, horizontal)
    np.testing.assert_array_equal(i, bi)
    np.testing.assert_array_equal(j, bj)
    assert i.dtype == j.dtype == np.int64


def test_dense_5x5_stencil_path_equals_brute_force():
    # About 135 points per cell of edge r: takes the 5 x 5 stencil of r / 2 cells.
    pos = np.random.default_rng(1).uniform(0, 1000, (1500, 3))
    for horizontal in (True, False):
        i, j = pairs_within(pos, 300.0, horizontal=horizontal)
        bi, bj = brute_force(pos, 300.0, horizontal)
        np.testing.assert_array_equal(i, bi)
        np.testing.assert_array_equal(j, bj)


def test_pairs_within_does_not_depend_on_order():
    rng = np.random.default_rng(2)
    pos = rng.uniform(0, 5000, (700, 3))
    perm = rng.permutation(700)
    i, j = pairs_within(pos, 400.0)
    pi, pj = pairs_within(pos[perm], 400.0)
    a, b = np.minimum(perm[pi], perm[pj]), np.maximum(perm[pi], perm[pj])
    order = np.lexsort((b, a))
    np.testing.assert_array_equal(i, a[order])
    np.testing.assert_array_equal(j, b[order])


def test_distance_exactly_r_is_excluded():
    i, j = pairs_within([[0.0, 0, 0], [100, 0, 0], [0, 99.5, 0]], 100.0)
    assert (i.tolist(), j.tolist()) == ([0], [2])


def test_3d_range_drops_vertically_separated_pairs():
    pos = [[0.0, 0, 0], [50, 0, 900]]
    assert pairs_within(pos, 100.0)[0].tolist() == [0]
    assert pairs_within(pos, 100.0, horizontal=False)[0].tolist() == []


def test_clustered_points_regrow_the_buffer():
    # Uniform-density estimate is far too small for a tight cluster inside a wide box.
    pos = np.zeros((600, 3))
    pos[:500, :2] = np.random.default_rng(3).uniform(0, 10, (500, 2))
    pos[500:, :2] = np.random.default_rng(4).uniform(0, 1e5, (100, 2))
    i, j = pairs_within(pos, 20.0)
    bi, bj = brute_force(pos, 20.0, True)
    np.testing.assert_array_equal(i, bi)
    np.testing.assert_array_equal(j, bj)
    np.testing.assert_array_equal(pairs_within(pos, 20.0, capacity=1)[1], bj)


def test_too_many_pairs_raise_capacity_error():
    with pytest.raises(CapacityError, match="max_pairs"):
        pairs_within(np.zeros((100, 3)), 1.0, capacity=16, max_pairs=1000)


@pytest.mark.parametrize("r", [-1.0, np.inf, np.nan])
def test_bad_range_raises_value_error(r):
    with pytest.raises(ValueError, match="r_m"):
        pairs_within(np.zeros((3, 3)), r)


def test_sparse_huge_extent_caps_the_grid_and_stays_exact():
    # 1e12 m across with a 1 m range: cells are enlarged so the int64 cell key cannot overflow.
    rng = np.random.default_rng(6)
    centres = rng.uniform(-5e11, 5e11, (100, 3))
    pos = np.concatenate([centres, centres + rng.uniform(-0.8, 0.8, (100, 3))])
    for horizontal in (True, False):
        i, j = pairs_within(pos, 1.0, horizontal=horizontal)
        bi, bj = brute_force(pos, 1.0, horizontal)
        assert len(bi) >= 50
        np.testing.assert_array_equal(i, bi)
        np.testing.assert_array_equal(j, bj)


def test_out_buffers_are_reused_when_large_enough_and_regrown_when_not():
    pos = np.random.default_rng(7).uniform(0, 3000, (500, 3))
    want = pairs_within(pos, 300.0)
    big = (np.empty(len(want[0]) + 5, np.int64), np.empty(len(want[0]) + 5, np.int64))
    got = pairs_within(pos, 300.0, out=big)
    assert np.shares_memory(got[0], big[0])
    assert np.shares_memory(got[1], big[1])
    small = (np.empty(3, np.int64), np.empty(3, np.int64))
    regrown = pairs_within(pos, 300.0, out=small)
    for g, r, w in zip(got, regrown, want, strict=True):
        np.testing.assert_array_equal(g, w)
        np.testing.assert_array_equal(r, w)
    with pytest.raises(ValueError, match="out must be"):
        pairs_within(pos, 300.0, out=(np.empty(9), np.empty(9)))
