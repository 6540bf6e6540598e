"""One separation: the cylinder test, its defaults and the neighbour search the monitors use."""

from __future__ import annotations

import dataclasses

import numpy as np

from airspace.config.schema import Scenario, Separation
from airspace.guidance import SeparationContext
from airspace.kernels.api import conflicts_for_pairs, in_cylinder, nearest_within


def test_cylinder_is_open_and_needs_both_axes():
    dh = np.array([0.0, 299.999, 300.0, 10.0, 10.0, 400.0])
    dv = np.array([0.0, 59.999, 10.0, 60.0, 61.0, 0.0])
    assert in_cylinder(dh, dv, 300.0, 60.0).tolist() == [True, True, False, False, False, False]


def test_one_set_of_defaults_for_scenarios_and_plugins():
    ctx = SeparationContext()
    sep = Separation()
    for f in dataclasses.fields(SeparationContext):
        assert getattr(sep, f.name) == getattr(ctx, f.name), f.name
    assert Scenario().separation == sep
    assert (ctx.horizontal_m, ctx.vertical_m) == (300.0, 60.0)
    # the context's tests are the kernel API's cylinder test with its cylinders
    dh, dv = np.array([100.0, 100.0, 200.0]), np.array([20.0, 40.0, 20.0])
    assert ctx.lost(dh, dv).tolist() == [True, True, True]
    assert ctx.nmac(dh, dv).tolist() == [True, False, False]  # 152.4 m x 30.48 m


def test_loss_interval_is_the_set_of_times_inside_the_cylinder():
    # The conflict kernels' loss interval and the point test agree on sampled straight lines.
    rng = np.random.default_rng(7)
    k = 400
    p_o, p_i = rng.uniform(-800, 800, (2, k, 3))
    p_o[:, 2] = p_i[:, 2] = 0.0
    p_i[:, 2] = rng.uniform(-90, 90, k)
    v_o, v_i = rng.uniform(-40, 40, (2, k, 3))
    v_o[:, 2], v_i[:, 2] = rng.uniform(-3, 3, (2, k))
    r_h, h, look = 300.0, 60.0, 1e4
    c = conflicts_for_pairs(p_o, v_o, p_i, v_i, r_h, h, look)
    t = np.linspace(0.0, 200.0, 4001)
    rel = (p_i - p_o)[:, None, :] + (v_i - v_o)[:, None, :] * t[None, :, None]
    inside = in_cylinder(np.hypot(rel[..., 0], rel[..., 1]), np.abs(rel[..., 2]), r_h, h)
    in_interval = (t[None] > c.t_in_s[:, None] + 1e-6) & (t[None] < c.t_out_s[:, None] - 1e-6)
    out_interval = (t[None] < c.t_in_s[:, None] - 1e-6) | (t[None] > c.t_out_s[:, None] + 1e-6)
    assert inside.any()
    assert (~inside).any()
    assert inside[in_interval].all()
    assert not inside[out_interval].any()


def test_nearest_within_matches_brute_force():
    rng = np.random.default_rng(3)
    for n, k in ((1, 1), (2, 1), (300, 1), (300, 5), (50, 60)):
        pos = np.column_stack([rng.uniform(0, 5000, (n, 2)), rng.uniform(0, 400, n)])
        idx, d = nearest_within(pos, 700.0, k)
        assert idx.shape == d.shape == (n, k)
        full = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
        np.fill_diagonal(full, np.inf)
        full[full >= 700.0] = np.inf
        order = np.lexsort((np.broadcast_to(np.arange(n), (n, n)), full), axis=1)[:, :k]
        want_d = np.take_along_axis(full, order, axis=1)
        want_i = np.where(np.isinf(want_d), -1, order)
        if k > n:
            want_d = np.pad(want_d, ((0, 0), (0, k - want_d.shape[1])), constant_values=np.inf)
            want_i = np.pad(want_i, ((0, 0), (0, k - want_i.shape[1])), constant_values=-1)
        assert np.array_equal(idx, want_i)
        assert np.array_equal(d, want_d)
    idx, d = nearest_within(np.zeros((4, 3)), 0.0, 2)
    assert (idx == -1).all()
    assert np.isinf(d).all()
