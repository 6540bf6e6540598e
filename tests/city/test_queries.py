"""inside / roof_height / max_height_along against brute force over every building."""

from __future__ import annotations

import numpy as np
import shapely

from airspace.city.build import build_city
from airspace.city.config import parse_city


def brute_corridor(city, a, b, r):
    """Exact highest roof within r of each segment, one shapely distance per building."""
    out = np.full(len(a), city.ground_z_m)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    for poly, h in zip(city.footprints, city.heights_m, strict=True):  # reference only
        near = shapely.distance(lines, poly) <= r
        out[near] = np.maximum(out[near], h)
    return out


def test_inside_matches_brute_force(procedural_embree):
    c = procedural_embree
    rng = np.random.default_rng(10)
    p = np.column_stack([rng.uniform(-2000, 2000, (4000, 2)), rng.uniform(0, 160, 4000)])
    want = np.zeros(len(p), dtype=bool)
    pts = shapely.points(p[:, :2])
    for poly, lo, hi in zip(c.footprints, c.base_m, c.heights_m, strict=True):
        want |= shapely.intersects(pts, poly) & (p[:, 2] >= lo) & (p[:, 2] < hi)
    assert want.sum() > 50
    np.testing.assert_array_equal(c.inside(p), want)


def test_roof_height_matches_brute_force(procedural_embree):
    c = procedural_embree
    rng = np.random.default_rng(11)
    xy = rng.uniform(-2000, 2000, (600, 2))
    for r in (0.0, 12.0):
        want = brute_corridor(c, xy, xy + 1e-9, r)
        np.testing.assert_allclose(c.roof_height(xy, r), want)


def test_max_height_along_exact_and_grid_bounds(procedural_embree):
    c = procedural_embree
    rng = np.random.default_rng(12)
    a = rng.uniform(-2000, 2000, (300, 2))
    b = a + rng.normal(0, 400, (300, 2))
    cell = c.height_grid.cell_m
    for r in (0.0, 20.0):
        exact = brute_corridor(c, a, b, r)
        np.testing.assert_allclose(c.max_height_along(a, b, r, exact=True), exact)
        grid = c.max_height_along(a, b, r)
        # Conservative: never below the exact answer...
        assert np.all(grid >= exact - 1e-9)
        # ...and above it only by buildings within one cell diagonal of the corridor.
        loose = brute_corridor(c, a, b, r + cell * np.sqrt(2.0) + 1e-6)
        assert np.all(grid <= loose + 1e-9)
        assert np.mean(grid == exact) > 0.8


def test_max_height_along_grid_bound_brackets_the_exact_corridor(procedural_embree):
    """The grid answer is an upper bound of the exact one and is explained by buildings within
    about one grid cell of the corridor (the docstring's promise). Speed is a benchmark's job."""
    c = procedural_embree
    rng = np.random.default_rng(13)
    a = rng.uniform(-2000, 2000, (400, 2))
    b = a + rng.uniform(-600, 600, (400, 2))
    cell = c.height_grid.cell_m
    for radius in (0.0, 20.0):
        up = c.max_height_along(a, b, radius)
        exact = c.max_height_along(a, b, radius, exact=True)
        wide = c.max_height_along(a, b, radius + 1.5 * cell, exact=True)
        assert np.all(up >= exact - 1e-9)
        assert np.all(up <= wide + 1e-9)
        assert np.mean(up > exact + 1e-9) < 0.5  # a bound, not a blanket maximum


def test_sample_free_points(procedural_embree):
    c = procedural_embree
    rng = np.random.default_rng(14)
    p = c.sample_free_points(rng, 500, margin_m=5.0)
    assert p.shape == (500, 2)
    assert np.all((p >= c.bounds[0, :2]) & (p <= c.bounds[1, :2]))
    d = shapely.distance(shapely.points(p)[:, None], np.asarray(c.footprints)[None, :]).min(1)
    assert d.min() >= 5.0
    # Same generator state: same points.
    np.testing.assert_array_equal(
        c.sample_free_points(np.random.default_rng(14), 500, margin_m=5.0), p
    )


def test_helipads_and_lookups(procedural_embree):
    c = procedural_embree
    assert len(c.helipads) >= 3
    # Rooftop helipads sit on their hospital's roof.
    np.testing.assert_allclose(c.roof_height(c.helipads[:, :2]), c.helipads[:, 2])
    # An aircraft resting on a rooftop pad is not inside the hospital; 1 cm lower it is.
    assert not c.inside(c.helipads).any()
    assert c.inside(c.helipads - [0, 0, 0.01]).all()
    b = c.building_at(c.helipads[:, :2])
    assert all(c.names[i].startswith("Hospital") for i in b)
    np.testing.assert_array_equal(c.nearest_helipad(c.helipads[:, :2] + 3.0), np.arange(3))


def test_none_world():
    c = build_city(parse_city({"kind": "none", "extent_m": [1000, 500]}))
    assert c.building_count == 0 and c.triangle_count == 0
    a = np.zeros((3, 3))
    b = np.ones((3, 3)) * 100
    assert not c.occluded(a, b).any()
    assert np.all(np.isinf(c.ray_distance(a, b, 1000.0)))
    assert not c.inside(a).any()
    np.testing.assert_array_equal(c.roof_height(a[:, :2], 5.0), 0.0)
    np.testing.assert_array_equal(c.max_height_along(a[:, :2], b[:, :2], 5.0), 0.0)
    np.testing.assert_array_equal(c.bounds[:, :2], [[-500, -250], [500, 250]])
    assert c.sample_free_points(np.random.default_rng(0), 10).shape == (10, 2)
    assert np.all(np.isinf(c.clearance(a, 1.0)))


def test_rotated_boxes_city_against_brute_force():
    """Rotated footprints exercise the separating-axis rasteriser and the prism distance."""
    rng = np.random.default_rng(20)
    lots = np.stack(np.meshgrid(np.arange(-4, 5) * 60.0, np.arange(-4, 5) * 60.0), -1)
    boxes = [
        {"center_m": [float(x), float(y)], "size_m": [float(sx), float(sy)],
         "height_m": float(h), "yaw_deg": float(yaw)}
        for (x, y), sx, sy, h, yaw in zip(
            lots.reshape(-1, 2), rng.uniform(8, 35, 81), rng.uniform(8, 35, 81),
            rng.uniform(5, 80, 81), rng.uniform(0, 90, 81), strict=True)
    ]
    spec = parse_city({"kind": "boxes", "boxes": boxes, "height_grid_cell_m": 4.0})
    c = build_city(spec)
    cn = build_city(spec, backend="numpy")
    a = rng.uniform(-300, 300, (500, 2))
    b = a + rng.normal(0, 150, (500, 2))
    for r in (0.0, 7.0):
        exact = brute_corridor(c, a, b, r)
        grid = c.max_height_along(a, b, r)
        assert np.all(grid >= exact - 1e-9)
        assert np.all(grid <= brute_corridor(c, a, b, r + 4.0 * np.sqrt(2.0) + 1e-6) + 1e-9)
    a3 = np.column_stack([a, rng.uniform(0, 90, 500)])
    b3 = np.column_stack([b, rng.uniform(0, 90, 500)])
    assert np.count_nonzero(c.occluded(a3, b3) != cn.occluded(a3, b3)) <= 1
    fcl_d = c.clearance(a3, 2.0, method="fcl")
    np.testing.assert_allclose(c.clearance(a3, 2.0), fcl_d, atol=1e-4)


def test_height_grid_kernel_visits_exactly_the_cells_within_radius():
    """Against shapely distances from every cell to every segment, on a random grid."""
    from airspace.city.grid import HeightGrid

    rng = np.random.default_rng(30)
    ny, nx, cell = 30, 40, 5.0
    heights = rng.uniform(0, 100, (ny, nx))
    g = HeightGrid(heights, -100.0, -75.0, cell, 0.0)
    jj, ii = np.mgrid[0:ny, 0:nx]
    cells = shapely.box(g.x0 + ii * cell, g.y0 + jj * cell, g.x0 + (ii + 1) * cell,
                        g.y0 + (jj + 1) * cell).ravel()
    a = rng.uniform(-120, 120, (150, 2))
    b = a + rng.normal(0, 40, (150, 2))
    b[:10] = a[:10]  # points
    b[10:20, 1] = a[10:20, 1]  # horizontal
    b[20:30, 0] = a[20:30, 0]  # vertical
    geoms = shapely.linestrings(np.stack([a, b], axis=1))
    geoms[:10] = shapely.points(a[:10])
    dist = shapely.distance(geoms[:, None], cells[None, :])  # (150, cells)
    for r in (0.0, 1.7, 12.3):
        want = np.where(dist <= r, heights.ravel()[None, :], 0.0).max(axis=1)
        np.testing.assert_array_equal(g.max_along(a, b, r), want)


def test_city_arrays_are_read_only(procedural_embree):
    import pytest

    for arr in (procedural_embree.heights_m, procedural_embree.bounds,
                procedural_embree.helipads, procedural_embree.vertices):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0


def test_height_grid_point_lookup_bounds_the_exact_roof(procedural_embree):
    import numpy as np

    rng = np.random.default_rng(5)
    xy = rng.uniform(-2500, 2500, (5000, 2))
    at = procedural_embree.height_grid.at(xy)
    exact = procedural_embree.roof_height(xy)
    assert (at >= exact - 1e-9).all()  # never below the roof at the point: a safe prefilter
    np.testing.assert_array_equal(at, procedural_embree.height_grid.max_along(xy, xy, 0.0))
    far = procedural_embree.height_grid.at(np.array([[1e7, 1e7]]))
    assert far[0] == procedural_embree.ground_z_m
