from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import airspace
from airspace.kernels.api import conflicts_for_pairs

from .conftest import LOOK, R_H, SETTINGS, H, kinds_and_seeds


def one(p_o, v_o, p_i, v_i, r_h=100.0, h=30.0, look=60.0):
    out = conflicts_for_pairs([p_o], [v_o], [p_i], [v_i], r_h, h, look)
    return tuple(a[0] for a in out)


def test_golden_head_on():
    c = airspace.detect_conflicts(
        [[0.0, 0, 100], [1000, 0, 100]], [[20.0, 0, 0], [-20, 0, 0]], 100.0, 30.0, 60.0
    )
    assert (c.i.tolist(), c.j.tolist()) == ([0], [1])
    assert c.t_in_s.tolist() == [22.5]
    assert c.t_out_s.tolist() == [27.5]
    assert c.t_cpa_s.tolist() == [25.0]
    assert c.d_cpa_h_m.tolist() == [0.0]
    assert one([0, 0, 100], [20, 0, 0], [1000, 0, 100], [-20, 0, 0]) == (True, 22.5, 27.5, 25, 0)


@SETTINGS
@given(kinds_and_seeds)
def test_conflicts_are_bracketed_by_the_reference(ref, case):
    """Shrinking or growing the zone by 1e-6 must bracket the kernel: robust at tangency."""
    kind, seed = case
    states = ref.draw_pairs(np.random.default_rng(seed), kind)
    got = conflicts_for_pairs(*states, R_H, H, LOOK)
    e = 1e-6
    tight = ref.conflict_reference(*states, R_H * (1 - e), H * (1 - e), LOOK * (1 - e))
    loose = ref.conflict_reference(*states, R_H * (1 + e), H * (1 + e), LOOK * (1 + e))
    assert not (tight[0] & ~got.conflict).any(), "missed a clear conflict"
    assert not (got.conflict & ~loose[0]).any(), "invented a conflict"
    slack = 1e-9
    m = tight[0]
    assert (loose[1][m] - slack <= got.t_in_s[m]).all()
    assert (got.t_in_s[m] <= tight[1][m] + slack).all()
    assert (tight[2][m] - slack <= got.t_out_s[m]).all()
    assert (got.t_out_s[m] <= loose[2][m] + slack).all()
    assert (got.t_in_s[got.conflict] >= 0).all()
    assert (got.t_in_s[got.conflict] <= LOOK).all()
    assert np.isinf(got.t_in_s[~got.conflict]).all()
    assert np.isinf(got.t_out_s[~got.conflict]).all()


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_loss_time_matches_sampling(seed):
    rng = np.random.default_rng(seed)
    k, steps = 150, 6_001
    p_o, p_i = rng.uniform(-1500, 1500, (2, k, 3))
    p_o[:, 2], p_i[:, 2] = rng.uniform(100, 200, (2, k))
    v_o, v_i = rng.uniform(-40, 40, (2, k, 3))
    v_o[:, 2], v_i[:, 2] = rng.uniform(-3, 3, (2, k))
    got = conflicts_for_pairs(p_o, v_o, p_i, v_i, R_H, H, LOOK)
    t = np.linspace(0.0, LOOK, steps)
    r = (p_i - p_o)[:, None] + t[None, :, None] * (v_i - v_o)[:, None]
    inside = (np.hypot(r[..., 0], r[..., 1]) < R_H) & (np.abs(r[..., 2]) < H)
    sampled = inside.any(axis=1)
    first = np.where(sampled, t[inside.argmax(axis=1)], np.inf)
    dt = LOOK / (steps - 1)
    assert not (sampled & ~got.conflict).any()
    both = sampled & got.conflict
    assert (got.t_in_s[both] <= first[both] + 1e-9).all()
    assert (first[both] - got.t_in_s[both] <= dt + 1e-9).all()
    assert (got.conflict & ~sampled).sum() <= 1  # only grazes shorter than a sample


@SETTINGS
@given(kinds_and_seeds)
def test_swapping_own_and_intruder_gives_identical_results(ref, case):
    kind, seed = case
    p_o, v_o, p_i, v_i = ref.draw_pairs(np.random.default_rng(seed), kind)
    a = conflicts_for_pairs(p_o, v_o, p_i, v_i, R_H, H, LOOK)
    b = conflicts_for_pairs(p_i, v_i, p_o, v_o, R_H, H, LOOK)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_exactly_tangent_is_not_a_conflict_and_just_inside_is():
    assert not one([0, 0, 100], [20, 0, 0], [1000, 100, 100], [-20, 0, 0])[0]
    assert not one([0, 0, 100], [20, 0, 0], [1000, 0, 130], [-20, 0, 0])[0]
    assert one([0, 0, 100], [20, 0, 0], [1000, 99.99, 100], [-20, 0, 0])[0]
    assert one([0, 0, 100], [20, 0, 0], [1000, 0, 129.99], [-20, 0, 0])[0]


def test_already_in_loss_of_separation_starts_now():
    conflict, t_in, t_out, t_cpa, _ = one([0, 0, 100], [20, 0, 0], [50, 0, 110], [-20, 0, 0])
    assert conflict
    assert t_in == 0.0
    assert t_cpa == 1.25
    assert t_out == pytest.approx(1.25 + 2.5)


def test_parallel_tracks_inside_never_separate():
    conflict, t_in, t_out, t_cpa, d = one([0, 0, 100], [30, 10, 1], [60, 0, 90], [30, 10, 1])
    assert conflict
    assert t_in == 0.0
    assert t_out == np.inf
    assert t_cpa == 0.0
    assert d == 60.0
    assert not one([0, 0, 100], [30, 10, 1], [160, 0, 100], [30, 10, 1])[0]


def test_identical_states_are_a_conflict_for_ever():
    assert one([1, 2, 3], [4, 5, 6], [1, 2, 3], [4, 5, 6])[:3] == (True, 0.0, np.inf)


def test_diverging_pair_outside_the_zone_is_no_conflict():
    assert not one([0, 0, 100], [-20, 0, 0], [300, 0, 100], [20, 0, 0])[0]


def test_purely_vertical_encounter():
    # Same column, 200 m apart, closing at 10 m/s: inside |dz| < 30 from 17 s to 23 s.
    conflict, t_in, t_out, t_cpa, d = one([5, 5, 100], [0, 0, 5], [5, 5, 300], [0, 0, -5])
    assert conflict
    assert t_in == pytest.approx(17.0)
    assert t_out == pytest.approx(23.0)
    assert t_cpa == 0.0
    assert d == 0.0


def test_lookahead_boundary_is_inclusive():
    # t_in = 22.5 s exactly.
    assert one([0, 0, 100], [20, 0, 0], [1000, 0, 100], [-20, 0, 0], look=22.5)[0]
    assert not one([0, 0, 100], [20, 0, 0], [1000, 0, 100], [-20, 0, 0], look=22.4)[0]
    assert one([0, 0, 100], [20, 0, 0], [50, 0, 100], [-20, 0, 0], look=0.0)[0]


@pytest.mark.parametrize(
    ("r_h", "h", "look"), [(0.0, 30.0, 60.0), (150.0, -1.0, 60.0), (150.0, 30.0, np.nan)]
)
def test_bad_separation_parameters_raise_value_error(r_h, h, look):
    z = np.zeros((1, 3))
    with pytest.raises(ValueError, match="must be finite"):
        conflicts_for_pairs(z, z, z, z, r_h, h, look)
