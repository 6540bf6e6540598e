from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

import airspace
from airspace.kernels.api import cpa

from .conftest import SETTINGS, kinds_and_seeds


def test_golden_head_on():
    r = airspace.cpa([[0.0, 0, 100]], [[20.0, 0, 0]], [[1000.0, 0, 100]], [[-20.0, 0, 0]])
    assert r.t_cpa_h_s.tolist() == [25.0]
    assert r.d_cpa_h_m.tolist() == [0.0]
    assert r.t_cpa_s.tolist() == [25.0]
    assert r.d_cpa_m.tolist() == [0.0]
    assert r.dz_cpa_m.tolist() == [0.0]


@SETTINGS
@given(kinds_and_seeds)
def test_cpa_matches_long_double_reference(ref, case):
    kind, seed = case
    states = ref.draw_pairs(np.random.default_rng(seed), kind)
    got = cpa(*states)
    t_h, d_h, t_3, d_3, dz = (np.asarray(a, np.float64) for a in ref.cpa_reference(*states))
    scale = np.abs(states[0]).max() + np.abs(states[2]).max()
    atol_d = 1e-9 * 1000 + 8 * np.finfo(float).eps * scale
    np.testing.assert_allclose(got.d_cpa_h_m, d_h, rtol=1e-9, atol=atol_d)
    np.testing.assert_allclose(got.d_cpa_m, d_3, rtol=1e-9, atol=atol_d)
    np.testing.assert_allclose(got.dz_cpa_m, dz, rtol=1e-9, atol=atol_d)
    np.testing.assert_allclose(got.t_cpa_h_s, t_h, rtol=1e-9, atol=1e-9 + atol_d / 1e-3)
    np.testing.assert_allclose(got.t_cpa_s, t_3, rtol=1e-9, atol=1e-9 + atol_d / 1e-3)
    assert (got.t_cpa_h_s >= 0).all()
    assert (got.t_cpa_s >= 0).all()


@settings(max_examples=30, deadline=None)
@given(kinds_and_seeds)
def test_cpa_is_the_minimum_over_sampled_times(ref, case):
    kind, seed = case
    p_o, v_o, p_i, v_i = ref.draw_pairs(np.random.default_rng(seed), kind, 16)
    got = cpa(p_o, v_o, p_i, v_i)
    r, v = p_i - p_o, v_i - v_o
    t = np.concatenate([np.linspace(0, 200, 2001), got.t_cpa_s, got.t_cpa_h_s])
    path = r[:, None, :] + v[:, None, :] * t[None, :, None]  # (k, s, 3)
    slack = 1e-6 + 1e-12 * np.abs(p_o).max()
    assert (got.d_cpa_m[:, None] <= np.linalg.norm(path, axis=2) + slack).all()
    assert (got.d_cpa_h_m[:, None] <= np.linalg.norm(path[..., :2], axis=2) + slack).all()
    at_t = np.linalg.norm(r + v * got.t_cpa_s[:, None], axis=1)
    np.testing.assert_allclose(got.d_cpa_m, at_t, rtol=1e-12, atol=slack)


@SETTINGS
@given(kinds_and_seeds)
def test_swapping_own_and_intruder_gives_identical_results(ref, case):
    kind, seed = case
    p_o, v_o, p_i, v_i = ref.draw_pairs(np.random.default_rng(seed), kind)
    a, b = cpa(p_o, v_o, p_i, v_i), cpa(p_i, v_i, p_o, v_o)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_diverging_pair_has_its_closest_approach_now():
    r = cpa([[0.0, 0, 100]], [[-20.0, 0, 1]], [[1000.0, 0, 100]], [[20.0, 0, -1]])
    assert r.t_cpa_h_s[0] == 0.0
    assert r.t_cpa_s[0] == 0.0
    assert r.d_cpa_h_m[0] == 1000.0
    assert r.d_cpa_m[0] == 1000.0


def test_zero_relative_velocity_clamps_time_to_zero():
    r = cpa([[0.0, 0, 100]], [[30.0, 5, 2]], [[300.0, 400, 100]], [[30.0, 5, 2]])
    assert r.t_cpa_h_s[0] == 0.0
    assert r.t_cpa_s[0] == 0.0
    assert r.d_cpa_h_m[0] == 500.0
    assert r.d_cpa_m[0] == 500.0


def test_purely_vertical_encounter():
    # Same column, closing vertically at 10 m/s from 200 m: horizontal CPA is now, 3D at 20 s.
    r = cpa([[5.0, 5, 100]], [[0.0, 0, 5]], [[5.0, 5, 300]], [[0.0, 0, -5]])
    assert r.t_cpa_h_s[0] == 0.0
    assert r.d_cpa_h_m[0] == 0.0
    assert r.dz_cpa_m[0] == 200.0
    assert r.t_cpa_s[0] == 20.0
    assert r.d_cpa_m[0] == 0.0


def test_crossing_at_huge_coordinates_keeps_metre_precision():
    off = np.array([1e9, -1e9, 0.0])
    p_intr = off + np.array([5000.0, -5000, 0])
    r = cpa([off], [[50.0, 0, 0]], [p_intr], [[0.0, 50, 0]])
    assert r.t_cpa_h_s[0] == pytest.approx(100.0, abs=1e-6)
    assert r.d_cpa_h_m[0] == pytest.approx(0.0, abs=1e-5)


def test_empty_input_gives_empty_output():
    e = np.empty((0, 3))
    assert all(a.shape == (0,) for a in cpa(e, e, e, e))


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros((2, 2)),) * 4, "shape"),
        ((np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((3, 3)), np.zeros((2, 3))), "rows"),
        ((np.full((1, 3), np.nan),) + (np.zeros((1, 3)),) * 3, "NaN"),
    ],
)
def test_bad_input_raises_value_error(args, match):
    with pytest.raises(ValueError, match=match):
        cpa(*args)


def test_api_docstring_examples_run():
    import doctest

    from airspace.kernels import api

    result = doctest.testmod(api)
    assert result.attempted >= 3
    assert result.failed == 0
