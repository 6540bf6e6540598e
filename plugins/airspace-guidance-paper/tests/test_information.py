"""Information of localization: analytic trapezoid, ray fan, exact polygon areas (shapely).

Tolerances (n_rays = 128, theta_P = 45 deg):

* ray-fan I_L vs the exact polygon: 2e-3. One wedge is 1/128 of the fan, i.e. up to
  ``Delta alpha / (2 T cos^2 theta_P) = 0.012`` of the focused area; silhouettes are located by
  bisection, so what remains is the midpoint error of walls seen at grazing incidence, O(n^-2):
  observed max 4e-4 over 200 random states, 3.5e-3 at n = 64, 7e-6 at n = 256.
* ray-fan rate coefficients vs the closed forms: 1e-3 1/s or 1 % (the finite differences are
  O(h^2) with h = 0.05 s; observed relative error <= 3e-4 except near u -> 0).
"""

from __future__ import annotations

import numpy as np
import pytest
from airspace_guidance_paper.information import (
    exact_wall_fy,
    predict_states,
    ray_fan_il,
    ray_fan_info,
    trapezoid_info,
    wall_corner_info,
)
from airspace_guidance_paper.wallworld import WallGeometry
from shapely.geometry import Polygon

TH = np.pi / 4
DT = 12.0
WALL = WallGeometry.paper_wall()


def _tri(p, psi, xp, th=TH):
    t = np.tan(th)
    rot = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
    return Polygon([p, p + rot @ [xp, t * xp], p + rot @ [xp, -t * xp]])


def _shadow(p, a, b, far=1e5):
    ua, ub = (a - p) / np.linalg.norm(a - p), (b - p) / np.linalg.norm(b - p)
    return Polygon([a, b, b + far * ub, a + far * ua]).buffer(0)


def exact_il(p, psi, xp, walls):
    """Visible share of the focused triangle behind 2-D wall segments, by polygon algebra."""
    tri = _tri(p, psi, xp)
    vis = tri
    for a, b in walls:
        vis = vis.difference(_shadow(p, np.asarray(a, float), np.asarray(b, float)))
    return vis.area / tri.area


def _random_states(rng, k):
    p = np.column_stack([rng.uniform(-120, -5, k), rng.uniform(-60, 40, k)])
    return p, rng.uniform(-0.8, 0.8, k), rng.uniform(2, 10, k)


def test_trapezoid_matches_polygon_area_of_model_shadow():
    # The paper's model wall: perpendicular to x_B, from A towards +y_B (body frame, apex at 0).
    rng = np.random.default_rng(3)
    k = 300
    x_a, y_a, v0 = rng.uniform(-20, 140, k), rng.uniform(-150, 150, k), rng.uniform(1, 10, k)
    x_a = np.where(np.abs(x_a) < 0.5, 1.0, x_a)  # corner at the apex: polygon degenerate
    got = trapezoid_info(x_a, y_a, v0, DT, 1.0).il
    want = np.ones(k)
    for i in range(k):  # reference loop over test cases, not over agents of a batch
        if x_a[i] > 0:
            a = np.array([x_a[i], y_a[i]])
            want[i] = exact_il(np.zeros(2), 0.0, v0[i] * DT, [(a, a + np.array([0.0, 1e4]))])
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_trapezoid_rate_equals_finite_difference_of_its_own_il():
    # Eq. 9 (with the branches of A-3) against d/dt of I_L along predicted states, 4 inputs.
    rng = np.random.default_rng(4)
    p, psi, v0 = _random_states(rng, 60)
    pos = np.column_stack([p, np.zeros(len(p))])
    h = 1e-4
    info = wall_corner_info(p, psi, v0, np.zeros(2), np.array([0.0, 1.0]), DT, TH)
    for acc in ([0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-0.7, -0.4]):
        a = np.tile(acc, (len(p), 1))
        ip, im = (
            wall_corner_info(q[:, :2], s, v, np.zeros(2), np.array([0.0, 1.0]), DT, TH).il
            for q, s, v in (predict_states(pos, psi, v0, a, hh) for hh in (h, -h))
        )
        fd = (ip - im) / (2 * h)
        model = info.f0 + info.fx * acc[0] + info.fy * acc[1]
        np.testing.assert_allclose(model, fd, atol=2e-6)


def test_trapezoid_closed_form_of_the_interior_branch():
    # experiments/higuchi2011/EQUATIONS.md Sec. 1 closed form with u = x_A/x_P, tau = y_A/x_A, q = tau/T (T = 1).
    x_a, y_a, v0 = np.array([40.0, 90.0]), np.array([-10.0, 20.0]), np.array([8.0, 10.0])
    r = trapezoid_info(x_a, y_a, v0, DT, 1.0)
    x_p = v0 * DT
    u, tau = x_a / x_p, y_a / x_a
    np.testing.assert_allclose(r.il, 1 - 0.5 * (1 - u**2) * (1 - tau))
    np.testing.assert_allclose(
        r.f0, -(v0 / x_p) * u * (1 - tau) + v0 * tau * (1 - u**2) / (2 * x_a)
    )
    np.testing.assert_allclose(r.fx, -(DT / x_p) * u**2 * (1 - tau))
    np.testing.assert_allclose(r.fy, (u**2 * tau * (1 - tau) - (1 - u**2) * (1 + tau**2) / 2) / v0)


def test_wall_corner_mirrors_a_wall_that_extends_to_the_right():
    p, psi, v0 = np.array([[-60.0, 10.0]]), np.array([0.1]), np.array([7.0])
    left = wall_corner_info(p, psi, v0, np.zeros(2), np.array([0.0, 1.0]), DT, TH)
    mirrored = wall_corner_info(
        p * [1, -1], -psi, v0, np.zeros(2), np.array([0.0, -1.0]), DT, TH
    )
    np.testing.assert_allclose([mirrored.il, mirrored.f0, mirrored.fx], [left.il, left.f0, left.fx])
    np.testing.assert_allclose(mirrored.fy, -left.fy)


def test_ray_fan_matches_exact_polygon_area_any_heading():
    rng = np.random.default_rng(1)
    p, psi, v0 = _random_states(rng, 120)
    pos = np.column_stack([p, np.full(len(p), 50.0)])
    got = ray_fan_il(WALL, pos, psi, v0 * DT, TH, 128)
    want = np.array([exact_il(p[i], psi[i], v0[i] * DT, [((0, 0), (0, 1000))]) for i in range(120)])
    np.testing.assert_allclose(got, want, atol=2e-3)


def test_ray_fan_matches_polygon_area_with_several_walls():
    walls = [((0, 0), (0, 1000)), ((30, -80), (60, -20)), ((-40, 30), (10, 45))]
    geo = WallGeometry(
        np.array([w[0] for w in walls], float), np.array([w[1] for w in walls], float), [80.0] * 3
    )
    rng = np.random.default_rng(7)
    p, psi, v0 = _random_states(rng, 60)
    p[:, 1] = np.minimum(p[:, 1], 20.0)  # keep the apex off the walls
    pos = np.column_stack([p, np.full(len(p), 50.0)])
    got = ray_fan_il(geo, pos, psi, v0 * DT, TH, 128)
    want = np.array([exact_il(p[i], psi[i], v0[i] * DT, walls) for i in range(60)])
    np.testing.assert_allclose(got, want, atol=2e-3)


def test_ray_fan_sees_only_buildings_taller_than_the_aircraft():
    low = WallGeometry(np.array([[0.0, 0.0]]), np.array([[0.0, 1000.0]]), np.array([40.0]))
    pos = np.array([[-80.0, 0.0, 50.0], [-80.0, 0.0, 30.0]])
    il = ray_fan_il(low, pos, np.zeros(2), np.full(2, 120.0), TH, 128)
    assert il[0] == pytest.approx(1.0, abs=1e-12)
    assert il[1] == pytest.approx(1 - 0.5 * (1 - (80 / 120) ** 2), abs=2e-3)


def test_ray_fan_without_geometry_is_fully_informed():
    r = ray_fan_info(None, np.zeros((3, 3)), np.zeros(3), np.full(3, 5.0), DT, TH)
    assert (r.il == 1).all()
    assert not (r.f0.any())
    assert not (r.fx.any())
    assert not (r.fy.any())


@pytest.mark.parametrize(
    ("x", "y", "v"), [(-80, 0, 10), (-50, -10, 6), (-30, -20, 4), (-100, -30, 10), (-60, -70, 8)]
)
def test_ray_fan_rates_agree_with_analytic_on_the_paper_wall(x, y, v):
    # At psi = 0 the paper's wall is perpendicular to x_B: the trapezoid is the exact shadow,
    # so I_L, f0 and f_x must agree; f_y must agree with the exact-wall f_y (experiments/higuchi2011/EQUATIONS.md Sec. 1:
    # the trapezoid omits the rotation of the wall in the body frame).
    pos, psi, v0 = np.array([[x, y, 50.0]]), np.zeros(1), np.array([float(v)])
    a = wall_corner_info(pos[:, :2], psi, v0, np.zeros(2), np.array([0.0, 1.0]), DT, TH)
    r = ray_fan_info(WALL, pos, psi, v0, DT, TH, 128, 0.05)
    fy_exact = exact_wall_fy(np.array([-x]), np.array([-y]), v0, DT, 1.0)
    np.testing.assert_allclose(r.il, a.il, atol=2e-3)
    for got, want in ((r.f0, a.f0), (r.fx, a.fx), (r.fy, fy_exact)):
        np.testing.assert_allclose(got, want, rtol=1e-2, atol=1e-3)


def test_ray_fan_works_against_an_embree_mesh():
    trimesh = pytest.importorskip("trimesh")
    pytest.importorskip("embreex")
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    box = trimesh.creation.box(extents=[20.0, 30.0, 100.0])
    box.apply_translation([10.0, 15.0, 50.0])  # building x in [0, 20], y in [0, 30]

    class MeshCity:
        def __init__(self, mesh):
            self.rays = RayMeshIntersector(mesh)

        def ray_distance(self, origins, dirs, tmax):
            loc, idx, _ = self.rays.intersects_location(origins, dirs, multiple_hits=False)
            d = np.full(len(origins), np.inf)
            d[idx] = np.linalg.norm(loc - origins[idx], axis=1)
            return np.where(d <= tmax, d, np.inf)

    corners = [(0, 0), (20, 0), (20, 30), (0, 30)]
    edges = [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    p = np.array([[-60.0, -20.0], [-40.0, 10.0], [-70.0, -45.0]])
    psi = np.array([0.2, 0.0, 0.6])
    xp = np.array([100.0, 90.0, 120.0])
    got = ray_fan_il(MeshCity(box), np.column_stack([p, np.full(3, 40.0)]), psi, xp, TH, 128)
    # the shadows of the box's edges also cover the box itself
    want = np.array([exact_il(p[i], psi[i], xp[i], edges) for i in range(3)])
    np.testing.assert_allclose(got, want, atol=2e-3)
