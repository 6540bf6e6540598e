"""State generators and slow numpy references for the kernel tests.

Tests reach these through the session fixture ``ref`` (pytest runs with
``--import-mode=importlib``, so test modules cannot import each other). The references work in
``np.longdouble`` (80-bit on x86), straight from the definitions, so they are both independent of
the kernels' formulas and more precise than them.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

R_H, H, LOOK = 150.0, 30.0, 60.0

PAIR_KINDS = (
    "random",
    "integer",
    "identical",
    "tangent",
    "parallel",
    "static",
    "inside",
    "diverging",
    "vertical",
    "huge",
)

#: Hypothesis settings and the (pair kind, seed) strategy shared by the kernel property tests.
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
kinds_and_seeds = st.tuples(st.sampled_from(PAIR_KINDS), st.integers(0, 2**32 - 1))


def draw_pairs(rng: np.random.Generator, kind: str, k: int = 64):
    """Return (p_own, v_own, p_intr, v_intr), each (k, 3), of one adversarial kind."""
    p_own = rng.uniform([-3000, -3000, 100], [3000, 3000, 600], (k, 3))
    v_own = rng.uniform([-70, -70, -5], [70, 70, 5], (k, 3))
    p_intr = rng.uniform([-3000, -3000, 100], [3000, 3000, 600], (k, 3))
    v_intr = rng.uniform([-70, -70, -5], [70, 70, 5], (k, 3))
    if kind == "integer":  # exact arithmetic: exact tangents and exact zeros happen
        p_own, v_own = np.round(p_own / 50) * 50, np.round(v_own / 10) * 10
        p_intr, v_intr = np.round(p_intr / 50) * 50, np.round(v_intr / 10) * 10
        p_intr[::3, 2] = p_own[::3, 2]
    elif kind == "identical":
        p_intr = p_own.copy()
        v_intr[::2] = v_own[::2]
    elif kind == "tangent":  # head-on, offset exactly R_H (or H) at the closest approach
        p_own = np.zeros((k, 3))
        p_own[:, 2] = 300.0
        v_own = np.zeros((k, 3))
        v_own[:, 0] = 20.0
        p_intr = p_own.copy()
        p_intr[:, 0] = 1000.0
        p_intr[0::2, 1] = R_H * rng.choice([1.0, -1.0], (k + 1) // 2)
        p_intr[1::2, 2] += H * rng.choice([1.0, -1.0], k // 2)
        v_intr = -v_own
    elif kind == "parallel":
        v_intr = v_own.copy()
        p_intr = p_own + rng.uniform([-300, -300, -50], [300, 300, 50], (k, 3))
    elif kind == "static":
        v_own[:] = 0.0
        v_intr[:] = 0.0
        p_intr = p_own + rng.uniform([-200, -200, -40], [200, 200, 40], (k, 3))
    elif kind == "inside":
        p_intr = p_own + rng.uniform([-100, -100, -20], [100, 100, 20], (k, 3))
    elif kind == "diverging":
        d = p_intr - p_own
        v_intr = v_own + d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(1, 80, (k, 1))
    elif kind == "vertical":
        p_intr[:, :2] = p_own[:, :2]
        v_own[:, :2] = 0.0
        v_intr[:, :2] = 0.0
        v_intr[:, 2] = rng.uniform(-10, 10, k)
    elif kind == "huge":
        off = rng.choice([1e7, -3e8, 1e9]) * np.array([1.0, -1.0, 0.0])
        p_own, p_intr = p_own + off, p_own + off + rng.uniform(-800, 800, (k, 3))
    return p_own, v_own, p_intr, v_intr


AGENT_KINDS = ("random", "dense", "integer", "duplicates", "line", "huge", "mixed_speed")


def draw_agents(rng: np.random.Generator, kind: str, n: int):
    """Return (pos, vel), each (n, 3), of one adversarial kind."""
    pos = rng.uniform([0, 0, 150], [4000, 4000, 600], (n, 3))
    gs, hdg = rng.uniform(40, 70, n), rng.uniform(0, 2 * np.pi, n)
    vel = np.column_stack([gs * np.sin(hdg), gs * np.cos(hdg), rng.uniform(-3, 3, n)])
    if kind == "dense":
        pos = rng.uniform([0, 0, 150], [600, 600, 250], (n, 3))
    elif kind == "integer":
        pos, vel = np.round(pos / 100) * 100, np.round(vel / 10) * 10
    elif kind == "duplicates":
        src = rng.integers(0, max(1, n // 4), n)
        pos, vel = pos[src], vel[src]
        vel[::2] = 0.0
    elif kind == "line":  # every agent on one east-west line: one row of the grid
        pos[:, 1] = 2000.0
        pos[:, 2] = 300.0
        vel[:, 1:] = 0.0
    elif kind == "huge":
        pos = pos + np.array([3e8, -1e9, 0.0])
    elif kind == "mixed_speed":
        vel[: n // 3] = 0.0
        vel[n // 3 : n // 2] *= 3.0
    return pos, vel


def ld(a):
    return np.asarray(a, dtype=np.longdouble)


def cpa_reference(p_own, v_own, p_intr, v_intr):
    """Horizontal and 3D closest approach from the definition, in long double."""
    r, v = ld(p_intr) - ld(p_own), ld(v_intr) - ld(v_own)

    def closest(r, v):
        vv, rv = (v * v).sum(axis=1), (r * v).sum(axis=1)
        moving = vv > 1e-18
        t = np.where(moving & (rv < 0), -rv / np.where(moving, vv, 1), 0)
        return t, np.sqrt(((r + v * t[:, None]) ** 2).sum(axis=1))

    t_h, d_h = closest(r[:, :2], v[:, :2])
    t_3, d_3 = closest(r, v)
    return t_h, d_h, t_3, d_3, np.abs(r[:, 2] + v[:, 2] * t_h)


def loss_interval_reference(p_own, v_own, p_intr, v_intr, r_h, h):
    """Unclipped (t_in, t_out) of |r_xy + v_xy t| < r_h and |r_z + v_z t| < h, in long double.

    Solves the quadratic a t^2 + 2 b t + c = 0 for the horizontal boundary and the two linear
    crossings for the vertical one; (inf, -inf) when an axis never overlaps.
    """
    r, v = ld(p_intr) - ld(p_own), ld(v_intr) - ld(v_own)
    r_h, h = ld(r_h), ld(h)
    a = v[:, 0] ** 2 + v[:, 1] ** 2
    b = r[:, 0] * v[:, 0] + r[:, 1] * v[:, 1]
    c = r[:, 0] ** 2 + r[:, 1] ** 2 - r_h * r_h
    inf = ld(np.inf)
    moving = a > 1e-18
    disc = b * b - a * c
    sq = np.sqrt(np.maximum(disc, 0))
    a1 = np.where(moving, a, 1)
    h_in = np.where(moving, np.where(disc > 0, (-b - sq) / a1, inf), np.where(c < 0, -inf, inf))
    h_out = np.where(moving, np.where(disc > 0, (-b + sq) / a1, -inf), np.where(c < 0, inf, -inf))
    vz, rz = v[:, 2], r[:, 2]
    climbing = np.abs(vz) > 1e-9
    vz1 = np.where(climbing, vz, 1)
    t1, t2 = (-h - rz) / vz1, (h - rz) / vz1
    inside_z = np.abs(rz) < h
    v_in = np.where(climbing, np.minimum(t1, t2), np.where(inside_z, -inf, inf))
    v_out = np.where(climbing, np.maximum(t1, t2), np.where(inside_z, inf, -inf))
    return np.maximum(h_in, v_in), np.minimum(h_out, v_out)


def conflict_reference(p_own, v_own, p_intr, v_intr, r_h, h, look):
    """Conflict mask and clipped-at-0 (t_in, t_out), in long double."""
    t_in, t_out = loss_interval_reference(p_own, v_own, p_intr, v_intr, r_h, h)
    t_in = np.maximum(t_in, 0)
    return (t_in < t_out) & (t_in <= look), t_in, t_out


@pytest.fixture(scope="session")
def ref():
    """This module: generators, references and constants."""
    return sys.modules[__name__]
