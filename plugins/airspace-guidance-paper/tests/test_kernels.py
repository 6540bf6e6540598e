"""The compiled loops of the avoidance law equal, bit for bit, the numpy formulations they
replace."""

from __future__ import annotations

import numpy as np
from airspace_guidance_paper import _kernels
from airspace_guidance_paper.avoidance import (
    min_norm_command,
    min_norm_command_reference,
    risk_constraints,
)
from hypothesis import given, settings
from hypothesis import strategies as st


def _active(rng, m, k, degenerate):
    """``k`` active tracks over ``m`` rows (sorted owners) from random encounters, some with
    parallel, repeated or zero constraint normals and infeasible combinations."""
    owner = np.sort(rng.integers(0, m, k)).astype(np.int64)
    rp, rv = rng.uniform(-150, 150, (k, 2)), rng.uniform(-15, 15, (k, 2))
    rc = risk_constraints(rp, rv, 45.0, "exponential")
    c, d = rc.c.copy(), rc.d.copy()
    if degenerate and k:
        pick = rng.random(k)
        c[pick < 0.15] = 0.0  # no normal: the projection is the origin
        dup = np.flatnonzero((pick > 0.15) & (pick < 0.35))
        c[dup] = c[dup - 1] * rng.choice([1.0, -1.0, 2.0], dup.size)[:, None]  # parallel
        d[dup] = np.where(rng.random(dup.size) < 0.5, d[dup - 1], -np.abs(d[dup]))
        phi = np.where(rng.random(k) < 0.3, 0.75, rc.phi)  # ties in the fallback order
        tcpa = np.where(rng.random(k) < 0.3, 5.0, rc.tcpa)
    else:
        phi, tcpa = rc.phi, rc.tcpa
    return owner, c, d, phi, tcpa


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(1, 12), k=st.integers(0, 40),
       degenerate=st.booleans(), reference=st.booleans())  # fmt: skip
def test_compiled_min_norm_command_is_the_reference_bit_for_bit(seed, m, k, degenerate, reference):
    rng = np.random.default_rng(seed)
    owner, c, d, phi, tcpa = _active(rng, m, k, degenerate)
    a0 = rng.normal(0.0, 1.5, (m, 2)) if reference else None
    got, has = min_norm_command(owner, c, d, phi, tcpa, m, a0)
    want, want_has = min_norm_command_reference(owner, c, d, phi, tcpa, m, a0)
    np.testing.assert_array_equal(has, want_has)
    assert got.tobytes() == want.tobytes()  # the same bits, signed zeros too


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(1, 12), k=st.integers(0, 60))
def test_riskiest_is_a_stable_sort_by_owner_and_risk(seed, m, k):
    rng = np.random.default_rng(seed)
    owner = np.sort(rng.integers(0, m, k)).astype(np.int64)
    phi = rng.choice([0.0, 0.25, 0.5, 0.75, 1.0], k) * (rng.random(k) < 0.8)  # ties and zeros
    tcpa = rng.uniform(-5, 30, k)
    risk_row, tcpa_row = _kernels.riskiest(owner, phi, tcpa, m)
    order = np.lexsort((-phi, owner))
    first = order[np.r_[True, owner[order][1:] != owner[order][:-1]]] if k else order
    want_r, want_t = np.zeros(m), np.zeros(m)
    want_r[owner[first]] = phi[first]
    want_t[owner[first]] = np.where(phi[first] > 0.0, tcpa[first], 0.0)
    assert risk_row.tobytes() == want_r.tobytes() and tcpa_row.tobytes() == want_t.tobytes()


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(0, 50))
def test_compiled_cpa_is_the_reference_bit_for_bit(seed, k):
    """Straight-line CPA, with tracks at rest relative to the owner and on exact collision
    courses (the right-turn normal) among them."""
    from airspace_guidance_paper.avoidance import cpa, cpa_reference

    rng = np.random.default_rng(seed)
    rp, rv = rng.uniform(-150, 150, (k, 2)), rng.uniform(-15, 15, (k, 2))
    kind = rng.integers(0, 4, k)
    rv[kind == 1] = 0.0  # no relative motion
    rp[kind == 2] = -rv[kind == 2] * rng.uniform(0.5, 20, (kind == 2).sum())[:, None]  # head-on
    rv[kind == 3] *= 1e-10  # barely moving
    got, want = cpa(rp, rv), cpa_reference(rp, rv)
    for name in ("tcpa", "rcpa", "unit_c"):
        assert getattr(got, name).tobytes() == getattr(want, name).tobytes(), name


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(1, 10), k=st.integers(0, 60),
       windowed=st.booleans())  # fmt: skip
def test_recognised_tracks_in_the_body_frame_are_the_numpy_gathers(seed, m, k, windowed):
    """The recognised tracks, relative to their owners and turned into the owners' body axes,
    and the per-row any: bit for bit the numpy formulation (gathers, differences,
    ``world_to_body``, ``np.logical_or.at``)."""
    from airspace_guidance_paper.information import world_to_body

    rng = np.random.default_rng(seed)
    owner = np.sort(rng.integers(0, m, k)).astype(np.int64)
    t_pos, t_vel = rng.uniform(-500, 500, (k, 3)), rng.normal(0, 20, (k, 3))
    age = rng.choice([0.0, 0.5, 1.0, 1.5], k)
    pos, vel = rng.uniform(-500, 500, (m, 3)), rng.normal(0, 20, (m, 3))
    psi = rng.uniform(-np.pi, np.pi, m)
    keep, own, rel, rel_v, psi_o = _kernels.recognised_tracks(
        t_pos, t_vel, age, owner, pos, vel, psi, 1.0, 200.0, windowed)  # fmt: skip
    ref_rel = t_pos - pos[owner]
    ok = age <= 1.0
    if windowed:
        ok &= np.abs(ref_rel[:, 2]) <= 200.0
    want = np.flatnonzero(ok)
    np.testing.assert_array_equal(keep, want)
    np.testing.assert_array_equal(own, owner[want])
    assert rel.tobytes() == np.ascontiguousarray(ref_rel[want, :2]).tobytes()
    ref_v = t_vel[want, :2] - vel[owner[want], :2]
    assert rel_v.tobytes() == ref_v.tobytes()
    c, s = np.cos(psi_o), np.sin(psi_o)
    for v in (rel, rel_v):
        assert _kernels.to_body(v, c, s).tobytes() == world_to_body(v, psi_o).tobytes()
    flag = rng.random(own.size) < 0.3
    ref_any = np.zeros(m, bool)
    np.logical_or.at(ref_any, own, flag)
    np.testing.assert_array_equal(_kernels.any_per_row(own, flag, m), ref_any)
