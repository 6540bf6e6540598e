"""Kaplan-Meier and the restricted mean against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from airspace.results import survival

# times 2, 3, 3+, 5, 7+, 8 (+: censored). By hand:
#   t=2: 6 at risk, 1 arrival -> S = 5/6
#   t=3: 5 at risk (the censored 3 is still at risk), 1 arrival -> S = 5/6 * 4/5 = 2/3
#   t=5: 3 at risk (5, 7, 8), 1 arrival -> S = 2/3 * 2/3 = 4/9
#   t=8: 1 at risk, 1 arrival -> S = 0
T = np.array([2.0, 3.0, 3.0, 5.0, 7.0, 8.0])
E = np.array([True, True, False, True, False, True])


def test_kaplan_meier_matches_the_hand_computed_curve():
    tj, s = survival.kaplan_meier(T, E)
    np.testing.assert_allclose(tj, [2, 3, 5, 8])
    np.testing.assert_allclose(s, [5 / 6, 2 / 3, 4 / 9, 0.0])


def test_median_and_restricted_mean_by_hand():
    assert survival.km_median(T, E) == 5.0  # first S <= 0.5
    # integral of S to tau = 10: 2*1 + 1*5/6 + 2*2/3 + 3*4/9 + 2*0 = 5.5
    assert survival.restricted_mean(T, E, 10.0) == pytest.approx(5.5)
    # to tau = 4: 2*1 + 1*5/6 + 1*2/3
    assert survival.restricted_mean(T, E, 4.0) == pytest.approx(2 + 5 / 6 + 2 / 3)


def test_without_censoring_it_is_the_sample_mean_and_median():
    rng = np.random.default_rng(3)
    t = rng.exponential(100.0, 51)
    e = np.ones(t.size, bool)
    assert survival.restricted_mean(t, e, t.max() + 1) == pytest.approx(t.mean())
    assert survival.km_median(t, e) == pytest.approx(np.median(t))


def test_censoring_never_lowers_the_estimate_below_dropping_those_flights():
    # a law that stops flights: dropping the unfinished ones makes it look fast
    t = np.array([100.0, 110.0, 120.0, 500.0, 500.0, 500.0])
    e = np.array([True, True, True, False, False, False])
    assert survival.restricted_mean(t, e, 500.0) > t[e].mean()
    assert np.isnan(survival.km_median(t, e[::-1] & False))  # nobody arrived: no median
    assert survival.km_median(t, e) == 120.0  # S(120) = 0.5
