"""Helicopter point-mass model: exactness, turns, the flight envelope never left."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from airspace.kernels import dynamics


def _env(n, **kw):
    e = dict(
        accel_max=1.0,
        v_min=0.0,
        v_max=72.0,
        climb_max=7.6,
        descent_max=7.6,
        vz_accel_max=2.0,
        turn_rate_max=np.deg2rad(20.0),
    )
    e.update(kw)
    return {k: np.full(n, float(v)) for k, v in e.items()}


def _step(pos, vel, head, cmd, env, dt, box=False):
    acc = np.zeros_like(cmd)
    n = len(pos)
    dynamics.apply_envelope(
        cmd,
        vel,
        env["accel_max"],
        np.full(n, box),
        env["v_min"],
        env["v_max"],
        env["vz_accel_max"],
        env["turn_rate_max"],
        dt,
        acc,
    )
    flown = np.zeros(n)
    dynamics.integrate(
        pos, vel, head, acc, dt, env["v_max"], env["climb_max"], env["descent_max"], flown
    )
    return acc


def test_straight_flight_at_constant_velocity_is_exact():
    pos = np.array([[0.0, 0.0, 100.0]])
    v = np.array([[30.0, -40.0, 0.0]])
    vel, head = v.copy(), np.array([np.arctan2(-40.0, 30.0)])
    env = _env(1)
    for _ in range(1000):
        _step(pos, vel, head, np.zeros((1, 3)), env, 0.1)
    np.testing.assert_allclose(pos[0], [3000.0, -4000.0, 100.0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(vel[0], v[0], atol=1e-12)


def test_steady_turn_radius_is_v2_over_a():
    v, a, dt = 40.0, 1.0, 0.1
    pos = np.array([[0.0, 0.0, 200.0]])
    vel, head = np.array([[v, 0.0, 0.0]]), np.zeros(1)
    env = _env(1, turn_rate_max=1.0)
    pts = []
    for _ in range(int(2 * np.pi * v / a / dt)):  # one full circle
        _step(pos, vel, head, np.array([[0.0, a, 0.0]]), env, dt)
        pts.append(pos[0, :2].copy())
    pts = np.array(pts)
    centre = np.array([0.0, v * v / a])  # left turn: centre to the left of the start
    radius = np.linalg.norm(pts - centre, axis=1)
    np.testing.assert_allclose(radius, v * v / a, rtol=0.005)
    np.testing.assert_allclose(np.hypot(*vel[0, :2]), v, rtol=1e-12)


def test_box_limit_clips_components_and_norm_limit_scales():
    cmd = np.array([[3.0, -4.0, 9.0]])
    vel = np.array([[10.0, 0.0, 0.0]])
    env = _env(1, turn_rate_max=10.0)
    acc = np.zeros((1, 3))
    dynamics.apply_envelope(
        cmd,
        vel,
        env["accel_max"],
        np.array([True]),
        env["v_min"],
        env["v_max"],
        env["vz_accel_max"],
        env["turn_rate_max"],
        0.1,
        acc,
    )
    np.testing.assert_allclose(acc[0], [1.0, -1.0, 2.0])
    dynamics.apply_envelope(
        cmd,
        vel,
        env["accel_max"],
        np.array([False]),
        env["v_min"],
        env["v_max"],
        env["vz_accel_max"],
        env["turn_rate_max"],
        0.1,
        acc,
    )
    np.testing.assert_allclose(acc[0], [0.6, -0.8, 2.0])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), box=st.booleans())
def test_no_state_ever_leaves_the_envelope(seed, box):
    rng = np.random.default_rng(seed)
    n = 64
    env = _env(n, v_min=rng.uniform(0, 5), v_max=rng.uniform(20, 72))
    pos = rng.uniform(-1000, 1000, (n, 3))
    speed = rng.uniform(env["v_min"][0], env["v_max"][0], n)
    head = rng.uniform(-np.pi, np.pi, n)
    vel = np.column_stack([speed * np.cos(head), speed * np.sin(head), rng.uniform(-7, 7, n)])
    for _ in range(200):
        cmd = rng.normal(0, 5, (n, 3)) * rng.choice([0.1, 1, 10], (n, 1))
        v0 = np.hypot(vel[:, 0], vel[:, 1])
        acc = _step(pos, vel, head, cmd, env, 0.1, box)
        h = np.hypot(acc[:, 0], acc[:, 1])
        lim = env["accel_max"] * (np.sqrt(2) if box else 1.0)
        assert (h <= lim + 1e-9).all()
        moving = v0 > dynamics.V_HOVER
        assert (np.abs(acc[moving, 1]) <= env["turn_rate_max"][moving] * v0[moving] + 1e-9).all()
        speed = np.hypot(vel[:, 0], vel[:, 1])
        assert (speed <= env["v_max"] + 1e-9).all()
        assert (speed[moving] >= env["v_min"][moving] - 1e-9).all()
        assert (vel[:, 2] <= env["climb_max"] + 1e-12).all()
        assert (vel[:, 2] >= -env["descent_max"] - 1e-12).all()
        assert np.isfinite(pos).all()


def test_hover_allows_sideways_acceleration():
    pos, vel, head = np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1)
    env = _env(1)
    for _ in range(4):
        _step(pos, vel, head, np.array([[0.0, 1.0, 0.0]]), env, 0.1)
    np.testing.assert_allclose(vel[0], [0.0, 0.4, 0.0], atol=1e-12)  # to the left (+y)
    np.testing.assert_allclose(pos[0], [0.0, 0.08, 0.0], atol=1e-12)  # a t^2 / 2
    assert head[0] == 0.0  # the heading is held in hover
