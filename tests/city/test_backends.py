"""Embree and the exact numpy backend agree on random segments and rays."""

from __future__ import annotations

import numpy as np
import pytest

from airspace.city.build import build_city
from airspace.city.config import parse_city
from airspace.city.rays import embree_available


def random_segments(rng, n, half=2000.0, short=False):
    a = np.column_stack([rng.uniform(-half, half, (n, 2)), rng.uniform(0.0, 200.0, n)])
    if short:
        b = a + rng.normal(0.0, 300.0, (n, 3)) * np.array([1, 1, 0.2])
    else:
        b = np.column_stack([rng.uniform(-half, half, (n, 2)), rng.uniform(0.0, 200.0, n)])
    return a, b


def test_embree_is_default(procedural_embree):
    assert embree_available()
    assert procedural_embree.backend == "embree"


def test_occluded_agree_on_random_segments(procedural_embree, procedural_numpy):
    rng = np.random.default_rng(1)
    a1, b1 = random_segments(rng, 2000)
    a2, b2 = random_segments(rng, 1500, short=True)
    a, b = np.concatenate([a1, a2]), np.concatenate([b1, b2])
    e = procedural_embree.occluded(a, b)
    n = procedural_numpy.occluded(a, b)
    assert 0.3 < e.mean() < 0.95  # a meaningful mix of blocked and clear
    # float32 Embree vs float64 numpy may differ only on grazing contacts: none expected here.
    assert np.count_nonzero(e != n) <= 2


def test_ray_distance_agree(procedural_embree, procedural_numpy):
    rng = np.random.default_rng(2)
    o = np.column_stack([rng.uniform(-1900, 1900, (2000, 2)), rng.uniform(1.0, 160.0, 2000)])
    o = o[~procedural_embree.inside(o)]
    d = rng.normal(size=(len(o), 3)) * np.array([1.0, 1.0, 0.3])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    te = procedural_embree.ray_distance(o, d, 300.0)
    tn = procedural_numpy.ray_distance(o, d, 300.0)
    hit = np.isfinite(tn)
    assert 0.1 < hit.mean() < 0.9
    assert np.count_nonzero(np.isfinite(te) != hit) <= 2
    both = hit & np.isfinite(te)
    np.testing.assert_allclose(te[both], tn[both], atol=2e-3)


def test_threaded_batch_matches_single(procedural_embree):
    rng = np.random.default_rng(3)
    a, b = random_segments(rng, 60_000)
    from airspace.city.rays import THREADED_MIN_BATCH

    whole = procedural_embree.occluded(a, b)  # split over two threads
    step = THREADED_MIN_BATCH - 1  # each piece on this thread alone
    parts = np.concatenate([procedural_embree.occluded(a[i : i + step], b[i : i + step])
                            for i in range(0, len(a), step)])  # fmt: skip
    np.testing.assert_array_equal(whole, parts)
    assert 0 < whole.sum() < whole.size
    d = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    np.testing.assert_array_equal(
        procedural_embree.ray_distance(a, d, 500.0)[:100],
        procedural_embree.ray_distance(a[:100], d[:100], 500.0),
    )


def test_polygon_city_backends_agree(helsinki, helsinki_numpy):
    rng = np.random.default_rng(4)
    lo, hi = helsinki.bounds[0], helsinki.bounds[1]
    a = np.column_stack([rng.uniform(lo[:2], hi[:2], (800, 2)), rng.uniform(0, 40, 800)])
    b = np.column_stack([rng.uniform(lo[:2], hi[:2], (800, 2)), rng.uniform(0, 40, 800)])
    e, n = helsinki.occluded(a, b), helsinki_numpy.occluded(a, b)
    assert 0.3 < e.mean() < 0.99
    assert np.count_nonzero(e != n) <= 2


def test_inside_parity_on_mesh_world_matches_footprints(tmp_path, procedural_embree):
    """A mesh world (no footprints, ray parity) agrees with the extruded answer."""
    from airspace.city.cli import export_glb

    small = build_city(parse_city({"kind": "procedural", "seed": 3, "extent_m": [800, 800]}))
    export_glb(small, tmp_path / "c.glb")
    spec = {"kind": "mesh", "path": "c.glb", "up_axis": "y"}
    rng = np.random.default_rng(5)
    p = np.column_stack([rng.uniform(-400, 400, (3000, 2)), rng.uniform(0.5, 155, 3000)])
    want = small.inside(p)
    for backend in ("embree", "numpy"):
        mesh_city = build_city(parse_city(spec), tmp_path, backend=backend)
        assert not mesh_city.extruded
        assert mesh_city.building_count == small.building_count
        assert mesh_city.triangle_count == small.triangle_count
        np.testing.assert_allclose(
            np.sort(mesh_city.heights_m), np.sort(small.heights_m), rtol=1e-6
        )
        assert np.count_nonzero(mesh_city.inside(p) != want) <= 1
        # Mesh worlds answer roof heights from the conservative grid.
        xy = p[:200, :2]
        assert np.all(mesh_city.roof_height(xy) >= small.roof_height(xy) - 1e-4)  # GLB is float32


@pytest.mark.parametrize("backend", ["embree", "numpy"])
def test_numpy_fallback_warns_without_embree(monkeypatch, backend):
    import airspace.city.city as city_mod

    monkeypatch.setattr(city_mod, "embree_available", lambda: False)
    spec = parse_city({"kind": "boxes", "boxes": [{"center_m": [0, 0], "size_m": [5, 5],
                                                    "height_m": 5}]})
    if backend == "embree":
        with pytest.warns(RuntimeWarning, match="embreex"):
            c = build_city(spec, ".", backend=backend)
    else:
        c = build_city(spec, ".", backend=backend)
    assert c.backend == "numpy"
    assert c.occluded(np.array([[-5.0, 0, 1]]), np.array([[5.0, 0, 1]]))[0]


def test_numpy_backend_chunking_does_not_change_answers(procedural_numpy):
    from airspace.city.rays import NumpyRays

    c = procedural_numpy
    small = NumpyRays(c.vertices, c.faces, c.face_building, max_pairs=997)
    rng = np.random.default_rng(6)
    a, b = random_segments(rng, 300)
    d = b - a
    length = np.linalg.norm(d, axis=1)
    d /= length[:, None]
    t_ref, hit_ref = c._rays.first_hit(a, d, length)
    t, hit = small.first_hit(a, d, length)
    np.testing.assert_array_equal(hit, hit_ref)
    np.testing.assert_array_equal(t, t_ref)


def test_queries_do_not_mutate_inputs(procedural_embree):
    rng = np.random.default_rng(7)
    a, b = random_segments(rng, 500)
    a32, b32 = a.astype(np.float32), b.astype(np.float32)
    d = ((b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)).astype(np.float32)
    tmax = np.full(500, 300.0, dtype=np.float32)
    copies = [x.copy() for x in (a32, b32, d, tmax)]
    procedural_embree.occluded(a32, b32)
    procedural_embree.ray_distance(a32, d, tmax)
    procedural_embree._rays.first_hit(a32, d, tmax)
    for x, x0 in zip((a32, b32, d, tmax), copies, strict=True):
        np.testing.assert_array_equal(x, x0)


def test_mesh_world_inside_rule_matches_extruded_on_surfaces(tmp_path):
    """Roof points are outside and floor points inside, for parity as for footprints."""
    from airspace.city.cli import export_glb

    from .conftest import TWO_BOX

    boxes = build_city(parse_city(TWO_BOX))
    export_glb(boxes, tmp_path / "b.glb", y_up=False)
    mesh_city = build_city(parse_city({"kind": "mesh", "path": "b.glb"}), tmp_path)
    p = np.array([[0.0, 0.0, 30.0], [3.0, 1.0, 30.0], [3.0, 1.0, 0.0], [50.0, 0.0, 60.0],
                  [50.0, 0.0, 59.99]])
    np.testing.assert_array_equal(boxes.inside(p), [False, False, True, False, True])
    np.testing.assert_array_equal(mesh_city.inside(p), boxes.inside(p))
