"""Collision avoidance: closed form, risk-rate model, several intruders."""

from __future__ import annotations

import numpy as np
import pytest
from airspace_guidance_paper.avoidance import (
    cpa,
    min_norm_command,
    risk,
    risk_constraints,
    single_command,
)
from airspace_guidance_paper.information import world_to_body
from scipy.optimize import minimize

R0 = 45.0


def _encounters(rng, k):
    """Random encounters with TCPA > 0 and RCPA < R0 (the avoidance domain)."""
    rel_pos = rng.uniform(-150, 150, (50 * k + 200, 2))
    rel_vel = rng.uniform(-15, 15, (50 * k + 200, 2))
    g = cpa(rel_pos, rel_vel)
    keep = np.flatnonzero((g.tcpa > 0.5) & (g.rcpa < R0) & (g.rcpa > 0.5))[:k]
    assert keep.size == k
    return rel_pos[keep], rel_vel[keep]


@pytest.mark.parametrize("form", ["exponential", "gaussian", "cauchy"])
def test_risk_function_normalisation(form):
    phi, dphi = risk(np.array([0.0, R0, 2 * R0]), R0, form)
    assert phi[0] == pytest.approx(1.0)
    assert phi[1] == pytest.approx(0.5)
    assert phi[2] < 0.5
    assert (dphi[1:] < 0).all()
    h = 1e-5
    r = np.array([10.0, 30.0, 60.0])
    fd = (risk(r + h, R0, form)[0] - risk(r - h, R0, form)[0]) / (2 * h)
    np.testing.assert_allclose(risk(r, R0, form)[1], fd, rtol=1e-6)


def test_single_intruder_matches_the_closed_form():
    # exponential risk: a = -(R0 - RCPA) / TCPA^2 * (x_C, y_C) / RCPA (experiments/higuchi2011/EQUATIONS.md Sec. 3)
    rng = np.random.default_rng(0)
    rp, rv = _encounters(rng, 200)
    rc = risk_constraints(rp, rv, R0, "exponential")
    acc, has = min_norm_command(np.arange(len(rp)), rc.c, rc.d, rc.phi, rc.tcpa, len(rp))
    g = cpa(rp, rv)
    want = -((R0 - g.rcpa) / g.tcpa**2)[:, None] * g.unit_c
    assert has.all()
    np.testing.assert_allclose(acc, want, rtol=1e-9, atol=1e-12)


def test_single_intruder_gaussian_closed_form():
    rng = np.random.default_rng(1)
    rp, rv = _encounters(rng, 100)
    rc = risk_constraints(rp, rv, R0, "gaussian")
    g = cpa(rp, rv)
    want = -((R0**2 - g.rcpa**2) / (2 * g.rcpa * g.tcpa**2))[:, None] * g.unit_c
    np.testing.assert_allclose(single_command(rc.c, rc.d), want, rtol=1e-9)


def test_risk_rate_model_matches_finite_differences_in_the_world_frame():
    # dphi/dt = c . a (Eqs. 21-25, c0 = 0): fly the evader with body inputs in the world frame,
    # recompute phi from scratch, and compare the rate; this checks the rotating-frame algebra.
    rng = np.random.default_rng(2)
    k = 40
    pe, psi, v0 = rng.uniform(-50, 50, (k, 2)), rng.uniform(-np.pi, np.pi, k), rng.uniform(3, 12, k)
    pi, vi = rng.uniform(-80, 80, (k, 2)), rng.uniform(-10, 10, (k, 2))
    acc = rng.uniform(-1, 1, (k, 2))

    def phi_at(h):
        v = v0 + acc[:, 0] * h
        ps = psi + acc[:, 1] / v0 * h  # exact to O(h^2), enough for a central difference
        vm, pm = v0 + 0.5 * acc[:, 0] * h, psi + 0.5 * acc[:, 1] / v0 * h
        p = pe + h * vm[:, None] * np.column_stack([np.cos(pm), np.sin(pm)])
        ve = v[:, None] * np.column_stack([np.cos(ps), np.sin(ps)])
        rel_p, rel_v = world_to_body(pi + vi * h - p, ps), world_to_body(vi - ve, ps)
        return risk(cpa(rel_p, rel_v).rcpa, R0)[0]

    rc = risk_constraints(
        world_to_body(pi - pe, psi),
        world_to_body(vi - v0[:, None] * np.column_stack([np.cos(psi), np.sin(psi)]), psi),
        R0,
    )
    h = 1e-4
    fd = (phi_at(h) - phi_at(-h)) / (2 * h)
    np.testing.assert_allclose((rc.c * acc).sum(1), fd, atol=1e-7)


def _brute_min_norm(c, d):
    cons = [
        {"type": "ineq", "fun": lambda a, ci=ci, di=di: di - ci @ a}
        for ci, di in zip(c, d, strict=True)
    ]
    best = None
    for x0 in ([1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]):
        r = minimize(lambda a: a @ a, np.array(x0) * 3, constraints=cons, method="SLSQP",
                     options={"ftol": 1e-14, "maxiter": 500})
        feas = (c @ r.x - d <= 1e-7 * (1 + np.abs(d))).all()
        if r.success and feas and (best is None or r.x @ r.x < best @ best):
            best = r.x
    return best


def test_several_intruders_min_norm_meets_every_constraint_and_is_minimal():
    rng = np.random.default_rng(5)
    sizes = rng.integers(1, 5, 60)
    owner = np.repeat(np.arange(60), sizes)
    rp, rv = _encounters(rng, 400)
    rp, rv = rp[: owner.size], rv[: owner.size]
    rc = risk_constraints(rp, rv, R0)
    acc, has = min_norm_command(owner, rc.c, rc.d, rc.phi, rc.tcpa, 60)
    assert has.all()
    checked = 0
    for r in range(60):  # reference solver loop over test cases
        sel = owner == r
        c, d = rc.c[sel], rc.d[sel]
        best = _brute_min_norm(c, d)
        if best is None:
            continue  # infeasible: covered by the fallback test
        checked += 1
        assert (c @ acc[r] - d <= 1e-8 * (1 + np.abs(d))).all()
        assert acc[r] @ acc[r] <= best @ best * (1 + 1e-5) + 1e-12
    assert checked >= 40


def test_a_dominated_second_intruder_changes_nothing():
    rng = np.random.default_rng(6)
    rp, rv = _encounters(rng, 1)
    rc = risk_constraints(rp, rv, R0)
    # a second constraint that the first's Eq. 22 input already satisfies with margin
    c2, d2 = rc.c * 0.5, rc.d * 0.1
    c, d = np.vstack([rc.c, c2]), np.r_[rc.d, d2]
    acc, _ = min_norm_command(np.zeros(2, np.int64), c, d, np.r_[rc.phi, 0.6], np.r_[1, 1.0], 1)
    np.testing.assert_allclose(acc[0], single_command(rc.c, rc.d)[0], rtol=1e-12)


def test_opposed_intruders_fall_back_to_the_highest_risk():
    c = np.array([[1.0, 0.0], [-1.0, 0.0]])
    d = np.array([-0.2, -0.3])  # a_x <= -0.2 and a_x >= 0.3: no common input
    phi = np.array([0.7, 0.9])
    acc, has = min_norm_command(np.zeros(2, np.int64), c, d, phi, np.array([5.0, 5.0]), 1)
    np.testing.assert_allclose(acc[0], single_command(c[1:], d[1:])[0])
    assert has[0]


def test_owners_are_independent_and_rows_without_tracks_get_zero():
    rng = np.random.default_rng(8)
    rp, rv = _encounters(rng, 6)
    rc = risk_constraints(rp, rv, R0)
    owner = np.array([0, 0, 2, 2, 2, 4])
    acc, has = min_norm_command(owner, rc.c, rc.d, rc.phi, rc.tcpa, 6)
    assert has.tolist() == [True, False, True, False, True, False]
    assert not acc[[1, 3, 5]].any()
    alone, _ = min_norm_command(np.zeros(3, np.int64), rc.c[2:5], rc.d[2:5], rc.phi[2:5],
                                rc.tcpa[2:5], 1)
    np.testing.assert_allclose(acc[2], alone[0])


def test_exact_collision_course_turns_right():
    g = cpa(np.array([[100.0, 0.0]]), np.array([[-20.0, 0.0]]))
    assert g.rcpa[0] == 0.0
    assert g.unit_c[0, 1] > 0
    rc = risk_constraints(np.array([[100.0, 0.0]]), np.array([[-20.0, 0.0]]), R0)
    assert single_command(rc.c, rc.d)[0, 1] < 0  # a_y < 0: right turn
