from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from airspace.errors import CapacityError
from airspace.kernels.api import conflicts_for_pairs, detect_conflicts

R_H, H, LOOK = 150.0, 30.0, 60.0
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
cases = st.tuples(
    st.sampled_from(("random", "dense", "integer", "duplicates", "line", "huge", "mixed_speed")),
    st.integers(0, 300),
    st.integers(0, 2**32 - 1),
)


def all_pairs(pos, vel, r_h=R_H, h=H, look=LOOK):
    """Brute force: the narrow phase on every pair i < j."""
    i, j = np.triu_indices(len(pos), 1)
    res = conflicts_for_pairs(pos[i], vel[i], pos[j], vel[j], r_h, h, look)
    m = res.conflict
    return i[m], j[m], res.t_in_s[m], res.t_out_s[m], res.t_cpa_s[m], res.d_cpa_h_m[m]


@SETTINGS
@given(
    cases,
    st.sampled_from(((R_H, H, LOOK), (1.0, 1.0, 60.0), (2000.0, 5.0, 10.0), (150.0, 30.0, 0.0))),
)
def test_detect_equals_narrow_phase_on_all_pairs(ref, case, sep):
    kind, n, seed = case
    pos, vel = ref.draw_agents(np.random.default_rng(seed), kind, n)
    got = detect_conflicts(pos, vel, *sep)
    for x, y in zip(got, all_pairs(pos, vel, *sep), strict=True):
        np.testing.assert_array_equal(x, y)


@SETTINGS
@given(cases)
def test_detect_does_not_depend_on_agent_order(ref, case):
    kind, n, seed = case
    rng = np.random.default_rng(seed)
    pos, vel = ref.draw_agents(rng, kind, n)
    perm = rng.permutation(n)
    a = detect_conflicts(pos, vel, R_H, H, LOOK)
    b = detect_conflicts(pos[perm], vel[perm], R_H, H, LOOK)
    bi, bj = perm[b.i], perm[b.j]  # back to the original rows
    i, j = np.minimum(bi, bj), np.maximum(bi, bj)
    order = np.lexsort((j, i))
    np.testing.assert_array_equal(a.i, i[order])
    np.testing.assert_array_equal(a.j, j[order])
    for x, y in zip(a[2:], b[2:], strict=True):
        np.testing.assert_array_equal(x, y[order])


def test_output_is_sorted_with_i_below_j(ref):
    pos, vel = ref.draw_agents(np.random.default_rng(3), "dense", 400)
    c = detect_conflicts(pos, vel, R_H, H, LOOK)
    assert len(c.i) > 100
    assert (c.i < c.j).all()
    key = c.i * 400 + c.j
    assert (np.diff(key) > 0).all()


def test_far_pair_closing_fast_is_found():
    # 8.3 km apart, closing at 140 m/s: conflict at 58.2 s, far outside any fixed 2 km range.
    pos = np.array([[0.0, 0, 300], [8300, 0, 300]])
    vel = np.array([[70.0, 0, 0], [-70, 0, 0]])
    c = detect_conflicts(pos, vel, R_H, H, LOOK)
    assert c.i.tolist() == [0]
    assert c.t_in_s[0] == pytest.approx((8300 - 150) / 140)


def test_small_capacity_grows_to_the_right_answer(ref):
    pos, vel = ref.draw_agents(np.random.default_rng(5), "dense", 300)
    full = detect_conflicts(pos, vel, R_H, H, LOOK)
    small = detect_conflicts(pos, vel, R_H, H, LOOK, capacity=1)
    assert len(full.i) > 16
    for x, y in zip(full, small, strict=True):
        np.testing.assert_array_equal(x, y)


def test_too_many_conflicts_raise_capacity_error(ref):
    pos, vel = ref.draw_agents(np.random.default_rng(5), "dense", 300)
    with pytest.raises(CapacityError, match="max_pairs"):
        detect_conflicts(pos, vel, R_H, H, LOOK, capacity=16, max_pairs=20)


def test_fewer_than_two_agents_have_no_conflicts():
    for n in (0, 1):
        c = detect_conflicts(np.zeros((n, 3)), np.zeros((n, 3)), R_H, H, LOOK)
        assert all(len(a) == 0 for a in c)
        assert c.i.dtype == np.int64


def test_mismatched_shapes_raise_value_error():
    with pytest.raises(ValueError, match="rows"):
        detect_conflicts(np.zeros((3, 3)), np.zeros((2, 3)), R_H, H, LOOK)
