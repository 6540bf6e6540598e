"""The building guard (airspace/systems/guard.py): prediction, contact search, selection.

Oracles: the engine's own integrator for the predicted paths; hand-placed walls for the
contact search; scenario runs of one drone whose route goes through a building.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict

import airspace
from airspace.city.build import build_city
from airspace.city.config import parse_city
from airspace.kernels import dynamics
from airspace.systems import guard

pytest.importorskip("embreex")


def _wall_city():
    # a wall across the x axis: x in [100, 110], y in [-500, 500], 40 m tall
    return build_city(parse_city({"kind": "boxes", "extent_m": [2000, 2000], "boxes": [
        {"center_m": [105.0, 0.0], "size_m": [10.0, 1000.0], "height_m": 40.0}]}))  # fmt: skip


@pytest.mark.parametrize("acc", [(0.0, 0.0), (-1.0, 0.0), (0.5, 1.0), (0.0, -2.0), (-1.0, 1.5)])
def test_predicted_path_matches_the_engine_integrator(acc):
    horizon, segs = 6.0, 12
    pos = np.array([[10.0, -5.0, 20.0]])
    vel = np.array([[8.0, 3.0, 0.0]])
    hd = np.array([np.arctan2(3.0, 8.0)])
    a = np.array([[acc]])
    got = guard.predict_paths(pos[:, :2], vel[:, :2], hd, a, np.array([horizon]),
                              np.zeros(1), np.full(1, 30.0), np.full(1, 10.0), segs)  # fmt: skip
    # the engine: many small steps of the same held body command
    p, v, h = pos.copy(), vel.copy(), hd.copy()
    cmd = np.array([[acc[0], acc[1], 0.0]])
    n = 600
    want = [p[0, :2].copy()]
    for i in range(n):  # time steps of the oracle
        dynamics.integrate(p, v, h, cmd, horizon / n, np.full(1, 30.0), np.full(1, 5.0),
                           np.full(1, 5.0), np.zeros(1))  # fmt: skip
        if (i + 1) % (n // segs) == 0:
            want.append(p[0, :2].copy())
    # within half the clearance the guard keeps beyond the rotor radius
    np.testing.assert_allclose(got[0, 0], np.array(want), atol=0.5 * guard.GUARD_MARGIN_M)


def test_compiled_prediction_equals_the_numpy_reference():
    # moving, hovering and starting-from-rest rows; candidates that brake, turn and push past
    # the speed and turn-rate limits
    rng = np.random.default_rng(7)
    m, c = 64, 9
    vel = rng.normal(0.0, 8.0, (m, 2))
    vel[:12] *= 0.03  # below the hover speed
    vel[12:16] = 0.0
    pos = rng.uniform(-500.0, 500.0, (m, 2))
    hd = rng.uniform(-np.pi, np.pi, m)
    acc = rng.normal(0.0, 2.0, (m, c, 2))
    horizon = rng.uniform(3.0, 12.0, m)
    vmin, vmax = rng.uniform(-1.0, 2.0, m), rng.uniform(10.0, 30.0, m)
    wmax = rng.uniform(0.1, 0.6, m)
    got = guard.predict_paths(pos, vel, hd, acc, horizon, vmin, vmax, wmax, 8)
    want = guard.predict_paths_reference(pos, vel, hd, acc, horizon, vmin, vmax, wmax, 8)
    assert got.shape == (m, c, 9, 2)
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-9)


def test_first_contact_is_the_segment_that_reaches_the_wall():
    c = _wall_city()
    # straight east at 10 m/s from x = 0 for 12 s: 8 segments of 15 m; with 2 m clearance the
    # path comes within reach of the facade (x = 100) in the segment ending at 105 -> index 6
    path = np.zeros((1, 2, 9, 2))
    path[0, 0, :, 0] = np.linspace(0.0, 120.0, 9)
    path[0, 1, :, 1] = np.linspace(0.0, 120.0, 9)  # north, parallel to the wall: clear
    first = guard.first_contact(c, path, np.array([20.0]), np.array([2.0]))
    assert first.tolist() == [[6, 8]]
    # 87 m from the facade the centre line ends short of it but the clearance reaches it
    path[0, 0, :, 0] = np.linspace(0.0, 98.5, 9)
    assert guard.first_contact(c, path, np.array([20.0]), np.array([2.0]))[0, 0] == 7
    # above the roof: nothing to meet
    assert guard.first_contact(c, path, np.array([45.0]), np.array([2.0]))[0, 0] == 8
    # parallel to the wall 1.5 m from the facade: a whisker reaches it in the first segment
    path[0, 1, :, 0] = 98.5
    assert guard.first_contact(c, path, np.array([20.0]), np.array([2.0]))[0, 1] == 0
    # ... 2.5 m from it: clear
    path[0, 1, :, 0] = 97.5
    assert guard.first_contact(c, path, np.array([20.0]), np.array([2.0]))[0, 1] == 8


SCENARIO = """\
city:
  kind: boxes
  extent_m: [2000, 2000]
  boxes: [{center_m: [105.0, 0.0], size_m: [10.0, 1000.0], height_m: 40.0}]
run: {duration_s: 50, dt_s: 0.1, seed: 0, record_every_s: 0.5}
aircraft_types:
  drone: {accel_max_mps2: 2.0, v_min_mps: 0.0, v_max_mps: 20.0, turn_rate_max_dps: 90.0,
          radius_m: 1.0}
fleets:
  - name: own
    count: 1
    aircraft: drone
    guidance: none
    building_guard: GUARD
    replace_on_arrival: false
    routes: {kind: explicit, start_m: [-100.0, 0.0, 20.0], start_speed_mps: 10.0,
             start_heading_deg: 0.0, waypoints: [[400.0, 0.0, 20.0, 10.0]]}
"""


@pytest.mark.parametrize("on", [True, False])
def test_a_route_through_a_building_is_stopped_at_the_facade(tmp_path, on):
    path = tmp_path / "wall.yaml"
    path.write_text(SCENARIO.replace("GUARD", "true" if on else "false"))
    res = airspace.run(path)
    kinds = res.events["kind"].to_pylist()
    x = np.asarray(res.trajectories["x_m"])
    if on:
        assert "collision" not in kinds
        # it stays in front of the facade (rotor radius 1 m), and it got close to it
        assert x.max() < 100.0 - 1.0
        assert x.max() > 80.0
    else:
        assert kinds.count("collision") == 1


def test_ray_kernel_matches_the_numpy_rays():
    """The numba-built guard rays give the numpy reference's first contacts, path by path."""
    from airspace.systems import guard

    rng = np.random.default_rng(11)
    m, c = 200, 3
    vel = rng.normal(0.0, 8.0, (m, 2))
    vel[:20] = 0.0  # rows that do not move: no contact
    args = (rng.uniform(-60, 60, (m, 2)), vel, rng.uniform(-3, 3, m), rng.normal(0, 2, (m, c, 2)),
            rng.uniform(3, 12, m), np.zeros(m), np.full(m, 20.0), np.full(m, 2.0))  # fmt: skip
    paths = guard.predict_paths(*args)
    city, z, cl = _wall_city(), rng.uniform(5, 45, m), np.full(m, 2.0)
    a = guard.first_contact(city, paths, z, cl)
    np.testing.assert_array_equal(a, guard.first_contact_reference(city, paths, z, cl))
    assert 0 < (a < guard.GUARD_SEGMENTS).sum() < a.size  # both outcomes occur


def _street_city():
    # a street grid: 30 m blocks of 12, 20 and 35 m height, 14 m streets, over 600 m x 600 m
    boxes = []
    for i, x in enumerate(np.arange(-264.0, 265.0, 44.0)):
        for j, y in enumerate(np.arange(-264.0, 265.0, 44.0)):
            boxes.append({"center_m": [float(x), float(y)], "size_m": [30.0, 30.0],
                          "height_m": [12.0, 20.0, 35.0][(i + 2 * j) % 3]})  # fmt: skip
    return build_city(parse_city({"kind": "boxes", "extent_m": [600, 600], "boxes": boxes}))


def _box_distance(city_boxes, xy, z):
    """Exact horizontal distance from points to the boxes taller than z (inf when none)."""
    out = np.full(len(xy), np.inf)
    for (cx, cy), (sx, sy), h in city_boxes:
        dx = np.maximum(np.abs(xy[:, 0] - cx) - sx / 2, 0.0)
        dy = np.maximum(np.abs(xy[:, 1] - cy) - sy / 2, 0.0)
        d = np.where(z <= h, np.hypot(dx, dy), np.inf)
        out = np.minimum(out, d)
    return out


def test_wall_distance_is_a_lower_bound_of_the_exact_distance(monkeypatch):
    from airspace.city import grid as grid_mod

    monkeypatch.setattr(grid_mod, "WALL_TILE_AFTER", 1)  # build every tile at its first query
    city = _street_city()
    boxes = [((float(x), float(y)), (30.0, 30.0), [12.0, 20.0, 35.0][(i + 2 * j) % 3])
             for i, x in enumerate(np.arange(-264.0, 265.0, 44.0))
             for j, y in enumerate(np.arange(-264.0, 265.0, 44.0))]  # fmt: skip
    rng = np.random.default_rng(5)
    xy = rng.uniform(-320.0, 320.0, (4000, 2))
    z = rng.choice([-1.0, 0.0, 0.5, 3.0, 11.0, 15.0, 25.0, 31.0, 40.0], 4000)
    wd = city.wall_distance
    wd.lower_bound(xy[:, None, :], z)  # first query: tiles built
    got = wd.lower_bound(xy[:, None, :], z)[:, 0]
    exact = _box_distance(boxes, xy, z)
    assert wd.tiles_built > 0
    assert np.all(got <= exact + 1e-9)  # never above the truth
    # ... and tight: against the exact distance to the boxes taller than the level the field
    # reads (the highest level below z), at most the two cells' half diagonals less, up to the
    # cap, in the streets (3 m or more from those walls) below the field's top, inside the grid
    lv = grid_mod.WALL_LEVELS_M[np.searchsorted(grid_mod.WALL_LEVELS_M, z) - 1]
    exact_lv = _box_distance(boxes, xy, lv + 1e-6)
    street = (exact_lv >= 3.0) & (z <= wd.top_m) & (np.abs(xy) < 295.0).all(1)
    loss = np.minimum(exact_lv[street], grid_mod.WALL_CAP_M) - got[street]
    assert street.sum() > 1000
    assert loss.max() <= np.sqrt(2.0) * wd.cell_m * 2 + 1e-6
    # above the street level, outside the grid and for NaN: no shortcut
    assert np.all(wd.lower_bound(xy[:50, None, :], np.full(50, 80.0)) == 0.0)
    assert wd.lower_bound(np.array([[[5000.0, 0.0]]]), np.array([5.0]))[0, 0] == 0.0
    assert wd.lower_bound(np.array([[[0.0, 0.0]]]), np.array([np.nan]))[0, 0] == 0.0


@pytest.mark.parametrize("after", [1, 10**9])
def test_first_contact_with_the_wall_field_equals_tracing_every_ray(monkeypatch, after):
    """The field only skips rays that cannot hit: first contacts equal the all-rays oracle."""
    from airspace.city import grid as grid_mod

    monkeypatch.setattr(grid_mod, "WALL_TILE_AFTER", after)
    city = _street_city()
    rng = np.random.default_rng(3)
    m, c = 400, 4
    # start in the streets and near walls, at street level and above some of the roofs
    pos = rng.uniform(-250.0, 250.0, (m, 2))
    vel = rng.normal(0.0, 6.0, (m, 2))
    args = (pos, vel, rng.uniform(-3, 3, m), rng.normal(0, 2, (m, c, 2)), rng.uniform(3, 12, m),
            np.zeros(m), np.full(m, 20.0), np.full(m, 2.0))  # fmt: skip
    paths = guard.predict_paths(*args)
    z, cl = rng.choice([1.0, 3.0, 9.0, 14.0, 25.0, 33.0], m), rng.uniform(1.0, 3.0, m)
    for _ in range(2):  # the second call reads the tiles the first one built
        got = guard.first_contact(city, paths, z, cl)
    want = guard.first_contact_reference(city, paths, z, cl)
    np.testing.assert_array_equal(got, want)
    assert (want < guard.GUARD_SEGMENTS).sum() > 100  # many paths meet a wall
    assert (want == guard.GUARD_SEGMENTS).sum() > 100  # and many do not


def test_segments_near_walls_cleared_piece_by_piece_have_no_hit(monkeypatch):
    """Street segments a few metres from a facade: the midpoint bound is too small for the
    whole strip of rays, the pieces clear many of them, and none of those has a hit."""
    from airspace.city import grid as grid_mod
    from airspace.kernels import guard as kernel

    monkeypatch.setattr(grid_mod, "WALL_TILE_AFTER", 1)
    city = _street_city()
    rng = np.random.default_rng(8)
    m = 6000
    # along the 14 m streets between the blocks (centre lines at x = -242 + 44 k), 1 to 6 m
    # from the centre line, 6 to 30 m long, at street level
    x = -242.0 + 44.0 * rng.integers(0, 12, m) + rng.uniform(-6.0, 6.0, m)
    y = rng.uniform(-250.0, 250.0, m)
    ln = rng.uniform(6.0, 30.0, m)
    ang = np.pi / 2 + rng.normal(0.0, 0.05, m)
    a = np.stack([x, y], -1)
    b = a + ln[:, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    paths = np.stack([a, b], 1)[:, None]  # (m, 1, 2, 2): one segment each
    z = np.full((m, 1, 2), 6.0)
    cl = np.full(m, 1.5)
    wd = city.wall_distance
    wd.lower_bound(paths.reshape(m, -1, 2), np.full(m, 4.0), build=True)
    need = np.empty((m, 1, 1), np.bool_)
    missing = np.empty((m, 3), np.int64)
    kernel.guard_need_kernel(paths, z, cl, guard._FIELD_TOL_M, *wd.levels(), *wd.kernel_args(),
                             need, missing)  # fmt: skip
    mid = wd.lower_bound(0.5 * (a + b)[:, None, :], np.full(m, 4.5))[:, 0]
    whole = mid > np.sqrt((0.5 * ln + cl) ** 2 + cl**2) + guard._FIELD_TOL_M
    by_pieces = ~need[:, 0, 0] & ~whole
    hit = guard.first_contact_reference(city, paths, z, cl)[:, 0] < 1
    assert by_pieces.sum() > 1000  # the pieces decide most street segments
    assert hit.sum() > 500  # and many segments do meet a wall
    assert not (hit & ~need[:, 0, 0]).any()  # nothing cleared has a hit
    np.testing.assert_array_equal(guard.first_contact(city, paths, z, cl)[:, 0] < 1, hit)


def _street_paths(rng, m: int, c: int) -> tuple[np.ndarray, np.ndarray]:
    """Predicted paths of ``m`` aircraft with ``c`` random inputs each over ``_street_city``,
    and their horizons."""
    horizon = rng.uniform(3, 12, m)
    paths = guard.predict_paths(
        rng.uniform(-250.0, 250.0, (m, 2)), rng.normal(0.0, 6.0, (m, 2)), rng.uniform(-3, 3, m),
        rng.normal(0, 2, (m, c, 2)), horizon, np.zeros(m), np.full(m, 20.0), np.full(m, 2.0),
    )  # fmt: skip
    return paths, horizon


def test_settled_contacts_tell_clear_from_blocked_as_tracing_all():
    """``settle``: every path comes out clear or blocked as with all rays traced, with fewer
    rays; clear paths keep their results exactly."""
    city = _street_city()
    rng = np.random.default_rng(12)
    m = 300
    paths, _ = _street_paths(rng, m, 5)
    z = np.broadcast_to(rng.choice([1.0, 3.0, 9.0, 14.0], m)[:, None, None], paths.shape[:3])
    cl = rng.uniform(1.0, 3.0, m)
    rays = []
    real = city.occluded_prepared

    def counting(o, u, t):
        rays.append(len(o))
        return real(o, u, t)

    city.occluded_prepared = counting
    f_all, t_all = guard.contacts(city, paths, z, cl)
    n_all = sum(rays)
    rays.clear()
    f_set, t_set = guard.contacts(city, paths, z, cl, settle=True)
    n_set = sum(rays)
    blocked = f_all < guard.GUARD_SEGMENTS
    np.testing.assert_array_equal(f_set < guard.GUARD_SEGMENTS, blocked)
    np.testing.assert_array_equal(t_set[~blocked], t_all[~blocked])
    assert (f_set[blocked] >= f_all[blocked]).all() and (t_set <= t_all).all()
    assert blocked.sum() > 100 and (~blocked).sum() > 100
    assert n_set < 0.8 * n_all


ALONG_THE_WALL = SCENARIO.replace(
    "routes: {kind: explicit, start_m: [-100.0, 0.0, 20.0], start_speed_mps: 10.0,\n"
    "             start_heading_deg: 0.0, waypoints: [[400.0, 0.0, 20.0, 10.0]]}",
    "routes: {kind: explicit, start_m: [98.8, -300.0, 20.0], start_speed_mps: 5.0,\n"
    "             start_heading_deg: 90.0, waypoints: [[98.8, 400.0, 20.0, 5.0]]}",
)


def test_an_aircraft_inside_its_clearance_is_taken_out_of_it(tmp_path):
    """Starting 1.2 m from the facade (rotor radius 1 m, clearance 2 m), flying along it: every
    path is in contact from the first segment; the guard takes the one that leaves the wall,
    and the aircraft then keeps about its clearance while course keeping pulls it back."""
    assert "98.8" in ALONG_THE_WALL
    path = tmp_path / "along.yaml"
    path.write_text(ALONG_THE_WALL.replace("GUARD", "true"))
    res = airspace.run(path)
    assert "collision" not in res.events["kind"].to_pylist()
    tr = res.trajectories
    t, x = np.asarray(tr["t_s"]), np.asarray(tr["x_m"])
    gap = 100.0 - x - 1.0  # facade to rotor tip [m]
    assert gap[0] < 0.5
    later = t > 5.0
    assert gap[later].min() > 0.5  # out of the first contact, and never back so close
    assert np.median(gap[later]) > 1.0  # beyond the 1 m margin


class _Diver:
    """Test plugin: course keeping's horizontal command, and a steady descent of 1 m/s^2."""

    name = "diver-test"
    api_version = 1
    summary = "descend at 1 m/s^2 (test plugin)"
    modes = ("course", "descend")
    state_columns: ClassVar[dict] = {}

    class Params(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")

    def __init__(self, params, ctx) -> None:
        pass

    def decide(self, batch, out) -> None:
        out.acc_cmd[:, 2] = -1.0
        out.mode[:] = 1


def test_a_plugin_descent_onto_a_roof_is_held_above_it():
    """At 19 m over a 10 m roof (rotor radius 6 m, clearance 7 m), a plugin commands a steady
    descent; the guard holds the aircraft at its clearance above the roof while the rotor is
    over it, and lets the plugin descend again once it has passed the roof's edge."""
    from airspace.testing import BoxCity, simulate

    city = BoxCity(np.array([[40.0, -20.0, 80.0, 20.0, 10.0]]))
    tr = simulate(_Diver, pos=np.array([[45.0, 0.0, 19.0]]), vel=np.array([[3.0, 0.0, 0.0]]),
                  duration_s=19.0, dt_s=0.1, city=city,
                  envelope={"descent_max": 3.0, "vz_accel_max": 2.0})  # fmt: skip
    x, z = tr.pos[:, 0, 0], tr.pos[:, 0, 2]
    assert np.isfinite(z).all()  # never hit the building (nor the ground)
    over = x < 80.0 + 6.0  # some of the rotor disc over the roof
    assert over.sum() > 100
    assert (z[over] - 10.0).min() > 6.0  # rotor clear of the roof
    assert z.max() < 19.5  # held, not sent up
    assert z[-1] < 10.0  # below the roof's height again, in the street past the edge
    assert (tr.acc_cmd[:, 0, 2] == -1.0).all()  # the plugin kept asking for the descent


def test_climbing_and_descending_paths_meet_the_roofs_they_cross(monkeypatch):
    """Rays along climbing and descending paths: equal to tracing every ray, and a descent
    towards a roof from above it meets the roof though a level path at the start altitude
    does not."""
    from airspace.city import grid as grid_mod

    monkeypatch.setattr(grid_mod, "WALL_TILE_AFTER", 1)
    city = _street_city()
    rng = np.random.default_rng(8)
    m = 300
    paths, horizon = _street_paths(rng, m, 3)
    z0 = rng.uniform(5.0, 40.0, m)
    vz = rng.uniform(-3.0, 3.0, m)
    zk = guard.predict_heights(z0, vz, rng.uniform(-1, 1, (m, 1)), horizon, np.full(m, 3.0),
                               np.full(m, 3.0))  # fmt: skip
    zk = np.broadcast_to(zk, paths.shape[:3])
    cl = np.full(m, 1.5)
    for _ in range(2):
        got = guard.first_contact(city, paths, zk, cl)
    np.testing.assert_array_equal(got, guard.first_contact_reference(city, paths, zk, cl))
    # over the middle of a 12 m block (centre (-264, -264)... the first, (i + 2 j) % 3 == 0)
    path = np.zeros((1, 1, 9, 2))
    path[0, 0, :, 0] = np.linspace(-275.0, -255.0, 9)
    path[0, 0, :, 1] = -264.0
    level = guard.first_contact(city, path, np.array([14.0]), np.array([1.5]))
    down = guard.first_contact(city, path, np.linspace(14.0, 8.0, 9)[None, None, :],
                               np.array([1.5]))  # fmt: skip
    assert level[0, 0] == guard.GUARD_SEGMENTS and down[0, 0] < guard.GUARD_SEGMENTS


def test_compiled_off_route_equals_the_numpy_reference():
    from types import SimpleNamespace

    rng = np.random.default_rng(9)
    n, w = 500, 6
    wp = rng.uniform(-200.0, 200.0, (n, w, 4))
    wp[:20, 1, :2] = wp[:20, 0, :2]  # zero-length legs
    idx = rng.integers(0, w, n).astype(np.int16)
    pos = np.concatenate([wp[np.arange(n), idx, :2] + rng.normal(0.0, 8.0, (n, 2)),
                          rng.uniform(0, 50, (n, 1))], axis=1)  # fmt: skip
    k, r = SimpleNamespace(pos=pos), SimpleNamespace(wp=wp, idx=idx)
    rows = rng.permutation(n)[:400]
    tol = rng.uniform(2.0, 8.0, rows.size)
    got = guard._off_route(k, r, rows, tol)
    want = guard._off_route_reference(k, r, rows, tol)
    np.testing.assert_array_equal(got, want)
    assert 50 < got.sum() < 350


def test_the_vertical_steps_rows_in_one_pass_are_the_masks_of_the_numpy_reference():
    from types import SimpleNamespace

    from airspace.kernels import guard as kernel

    rng = np.random.default_rng(10)
    n, w = 600, 6
    wp = rng.uniform(-200.0, 200.0, (n, w, 4))
    idx = rng.integers(0, w, n).astype(np.int16)
    pos = np.concatenate([wp[np.arange(n), idx, :2] + rng.normal(0.0, 8.0, (n, 2)),
                          rng.uniform(0, 50, (n, 1))], axis=1)  # fmt: skip
    acc_ck = rng.normal(0.0, 1.0, (n, 3))
    acc_cmd = acc_ck.copy()
    own = rng.random(n) < 0.3
    acc_cmd[own, 2] += rng.normal(0.0, 1.0, own.sum())
    acc_cmd[:5, 2] = np.nan  # not a number: not course keeping's either
    guarded, managed = rng.random(n) < 0.9, rng.random(n) < 0.3
    phase = rng.integers(0, 3, n).astype(np.int8)
    radius = rng.uniform(1.0, 6.0, n)
    looked = np.empty(n, np.bool_)
    count = kernel.vertical_rows_kernel(guarded, acc_cmd, acc_ck, managed, phase,
                                        guard._PHASE_DESCENT, wp, idx, pos, radius,
                                        guard.GUARD_MARGIN_M, guard._OFF_ROUTE_M, looked)  # fmt: skip
    # the masks the guard used before: own input, or course keeping's off the route of a free
    # flight away from its terminal descent
    k, r = SimpleNamespace(pos=pos), SimpleNamespace(wp=wp, idx=idx)
    mine = acc_cmd[:, 2] != acc_ck[:, 2]
    rows = np.flatnonzero(guarded & (mine | (~managed & (phase != guard._PHASE_DESCENT))))
    tol = radius[rows] + guard.GUARD_MARGIN_M + guard._OFF_ROUTE_M
    rows = rows[mine[rows] | guard._off_route_reference(k, r, rows, tol)]
    want = np.zeros(n, np.bool_)
    want[rows] = True
    np.testing.assert_array_equal(looked, want)
    assert count == want.sum() and 100 < count < 500
    assert (looked & ~mine).any() and (~looked & guarded & ~mine & ~managed).any()


def test_path_extent_bounds_every_predicted_path():
    """The guard's cheap first test drops rows by how far their paths can get: no predicted
    path under inputs of that norm gets farther (moving, hovering, above v_max, below v_min)."""
    from types import SimpleNamespace

    rng = np.random.default_rng(4)
    m, c = 400, 12
    vel = rng.normal(0.0, 8.0, (m, 2))
    vel[:40] *= 0.02  # hovering
    vmin, vmax = rng.uniform(-1.0, 6.0, m), rng.uniform(8.0, 20.0, m)
    vel[40:80] *= 4.0  # some above v_max
    a = rng.uniform(0.5, 4.0, m)
    ang = rng.uniform(-np.pi, np.pi, (m, c))
    mag = a[:, None] * np.sqrt(rng.uniform(0.0, 1.0, (m, c)))
    mag[:, 0] = a  # full input in some direction
    acc = np.stack([mag * np.cos(ang), mag * np.sin(ang)], -1)
    horizon = rng.uniform(3.0, 12.0, m)
    pos = rng.uniform(-100.0, 100.0, (m, 2))
    paths = guard.predict_paths(pos, vel, np.arctan2(vel[:, 1], vel[:, 0]), acc, horizon,
                                vmin, vmax, np.full(m, 1.0))  # fmt: skip
    far = np.linalg.norm(paths - pos[:, None, None, :], axis=-1).max(axis=(1, 2))
    k = SimpleNamespace(vel=np.column_stack([vel, np.zeros(m)]))
    e = SimpleNamespace(v_min=vmin, v_max=vmax)
    bound = guard._path_extent(k, e, np.arange(m), horizon, a)
    assert np.all(far <= bound + 1e-9)
    assert np.median(far / bound) > 0.5  # and not loose


def test_collision_check_with_the_wall_field_finds_the_same_collisions(tmp_path, monkeypatch):
    """The collision check skips aircraft the wall-distance bound puts beyond their radius from
    every wall: with every tile built at once, the same collisions at the same times."""
    from airspace.city import grid as grid_mod

    path = tmp_path / "wall.yaml"
    path.write_text(SCENARIO.replace("GUARD", "false"))
    runs = []
    for after in (1, 10**9):
        monkeypatch.setattr(grid_mod, "WALL_TILE_AFTER", after)
        ev = airspace.run(path).events
        kinds = np.asarray(ev["kind"].to_pylist())
        runs.append(np.asarray(ev["t_s"])[kinds == "collision"])
    assert len(runs[0]) == 1
    np.testing.assert_array_equal(runs[0], runs[1])


def _rank_oracle(city, paths, dev, zk, clearance):
    """Every candidate traced: the least score of :func:`guard._rank` (ties to the first)."""
    m, nc, k1, _ = paths.shape
    first, touching = guard.contacts(city, paths, np.broadcast_to(zk, (m, nc, k1)), clearance)
    low = zk.min(axis=(1, 2)) - clearance
    far = guard._far(city, paths, low)
    segs = k1 - 1
    score = np.where(first < segs, -1e8 * np.floor(10.0 * far) + 1e6 * (1 + segs - first)
                     + 1e3 * touching + dev, dev)  # fmt: skip
    return np.argmin(score, axis=1), first


@pytest.mark.parametrize("after", [1, 10**9])
def test_ranking_traces_only_what_decides_and_picks_as_tracing_all(monkeypatch, after):
    from airspace.city import grid as grid_mod

    monkeypatch.setattr(grid_mod, "WALL_TILE_AFTER", after)
    city = _street_city()
    rng = np.random.default_rng(8)
    m, nc = 300, 23
    pos = rng.uniform(-250.0, 250.0, (m, 2))
    vel = rng.normal(0.0, 5.0, (m, 2))
    vel[:30] *= 0.05  # hovering next to walls
    acc = rng.normal(0.0, 2.0, (m, nc, 2))
    acc[:, 1] = acc[:, 0]  # a candidate equal to the plugin's command
    paths = guard.predict_paths(pos, vel, rng.uniform(-3, 3, m), acc, rng.uniform(3, 9, m),
                                np.zeros(m), np.full(m, 15.0), np.full(m, 1.5))  # fmt: skip
    dev = np.linalg.norm(acc - acc[:, :1], axis=-1)
    z = rng.choice([1.0, 3.0, 9.0, 14.0, 25.0], m)
    zk = np.broadcast_to(z[:, None, None], (m, 1, paths.shape[2])).copy()
    zk[:50] += np.linspace(0.0, -6.0, paths.shape[2])  # descending rows
    clearance = rng.uniform(1.5, 6.0, m)
    traced = []
    real = guard.contacts

    def counting(city_, p, zz, cl, *settle):
        traced.append(p.shape[0] * p.shape[1])
        return real(city_, p, zz, cl, *settle)

    monkeypatch.setattr(guard, "contacts", counting)
    got = guard._rank(city, paths, dev, zk, clearance)
    n_traced = sum(traced)
    monkeypatch.setattr(guard, "contacts", real)
    want, first = _rank_oracle(city, paths, dev, zk, clearance)
    np.testing.assert_array_equal(got, want)
    clear = first == guard.GUARD_SEGMENTS
    assert clear.any(1).sum() > 50 and (~clear).any(1).sum() > 50  # both outcomes occur
    assert n_traced < 0.9 * m * nc  # and fewer paths were traced than all


def test_floors_at_the_ground_lie_under_the_buildings():
    """The ground-level slice of the wall-distance field serves every building part of the
    shipped kinds of world (extruded footprints have their floors under their roofs); a flat
    plate at the ground with nothing above it does not pass."""
    city = _street_city()
    assert city.above_ground
    plate = build_city(parse_city({"kind": "boxes", "extent_m": [400, 400], "boxes": [
        {"center_m": [0.0, 0.0], "size_m": [20.0, 20.0], "height_m": 10.0}]}))  # fmt: skip
    assert plate.above_ground
    from airspace.city.city import City, CityData

    d = plate._data
    v = np.vstack([d.vertices, [[100.0, 100.0, 0.0], [120.0, 100.0, 0.0], [100.0, 120.0, 0.0]]])
    f = np.vstack([d.faces, [[len(d.vertices), len(d.vertices) + 1, len(d.vertices) + 2]]])
    fields = {k: getattr(d, k) for k in d.__dataclass_fields__}
    fields.update(vertices=v, faces=f)
    assert not City(CityData(**fields)).above_ground


def _fly_route_oracle(pos, vel, hd, wp, n, horizon, steps, env, ck):
    """The engine's kernels stepped on whole-route arrays: course keeping, envelope,
    integration and waypoint switching, in still air; positions after every step."""
    p, v, h = pos.copy(), vel.copy(), hd.copy()
    idx = np.zeros(len(p), np.int16)
    idx[:] = env["idx"]
    nwp = np.asarray(n, np.int16)
    dt = horizon / steps
    acc_ck, acc = np.zeros((len(p), 3)), np.zeros((len(p), 3))
    done = np.zeros(len(p), bool)
    out = [p[:, :2].copy()]
    for _ in range(steps):  # time steps of the oracle
        live = np.flatnonzero(~done)
        for r in live:  # one row at a time: each its own dt
            s = slice(r, r + 1)
            dynamics.course_keeping(p[s], v[s], h[s], wp[s], idx[s], nwp[s], env["a"][s],
                                    env["climb"][s], env["descent"][s], *ck[:5], ck[5],
                                    acc_ck[s], np.zeros(1), np.zeros(1), np.zeros((1, 3)))
            dynamics.apply_envelope(acc_ck[s], v[s], env["a"][s], env["box"][s], env["vmin"][s],
                                    env["vmax"][s], env["vza"][s], env["w"][s], dt[r], acc[s])
            dynamics.integrate(p[s], v[s], h[s], acc[s], dt[r], env["vmax"][s], env["climb"][s],
                               env["descent"][s], np.zeros(1))
            arrived = np.zeros(1, bool)
            dynamics.advance_routes(p[s], wp[s], idx[s], nwp[s], ck[6], ck[7], ck[5], ck[8],
                                    arrived)
            done[r] = arrived[0]
        out.append(p[:, :2].copy())
    return np.stack(out, axis=1)


def test_route_prediction_is_the_engine_flying_course_keeping():
    """The guard's flight along the route equals the engine's own kernels stepped on the whole
    route, for a route held in its window and for the same route paged from a waypoint list."""
    from airspace.kernels import guard as kernel

    rng = np.random.default_rng(3)
    m, k = 24, 8
    # zig-zag street routes at 10 m with a hover point and a landing at the end
    wp = np.zeros((m, k, 4))
    for i in range(m):  # building the fixture
        xy = np.cumsum(rng.uniform(-60.0, 60.0, (k, 2)), axis=0)
        wp[i, :, :2] = xy
        wp[i, :, 2] = 10.0 + rng.integers(0, 3, k) * 3.0
        wp[i, :, 3] = rng.uniform(5.0, 15.0, k)
    wp[:, -2, :2] = wp[:, -1, :2]  # the last leg is vertical: a hover point, then the landing
    wp[:, -1, 2], wp[:, -1, 3] = 0.0, 0.0
    n = np.full(m, k)
    n[:4] = rng.integers(2, k, 4)
    idx = np.minimum(rng.integers(0, 4, m), n - 1)
    start = wp[np.arange(m), np.maximum(idx - 1, 0), :3] + rng.normal(0, 3.0, (m, 3))
    hd = rng.uniform(-np.pi, np.pi, m)
    spd = rng.uniform(0.0, 14.0, m)
    vel = np.stack([spd * np.cos(hd), spd * np.sin(hd), rng.normal(0.0, 1.0, m)], axis=1)
    env = {"a": np.full(m, 3.0), "box": rng.random(m) < 0.5, "vmin": np.zeros(m),
           "vmax": np.full(m, 15.0), "vza": np.full(m, 2.0), "w": np.full(m, 1.5),
           "climb": np.full(m, 3.0), "descent": np.full(m, 2.0), "idx": idx}  # fmt: skip
    ck = (1.0, 1.0, 0.2, 1.0, 0.3, 3.0, 2.0, 10.0, 2.0)
    horizon = rng.uniform(3.0, 12.0, m)
    segs, sub = 8, 4
    want = _fly_route_oracle(start, vel, hd, wp.copy(), n, horizon, segs * sub, env, ck)
    want = want[:, ::sub]

    def fly(wp_rows, idx_rows, n_rows, store, ptr, cnt, base):
        out = np.empty((m, segs + 1, 2))
        kernel.predict_route_paths_kernel(
            start, vel, hd, wp_rows, idx_rows.astype(np.int16), n_rows.astype(np.int16), store,
            ptr, cnt, base, env["a"], env["box"], env["vmin"], env["vmax"], env["vza"],
            env["w"], env["climb"], env["descent"], np.array(ck), horizon, segs, sub, out)
        return out

    zeros = np.zeros(m, np.int64)
    windowed = fly(wp, idx, n, np.zeros((1, 4)), zeros, zeros, zeros)
    np.testing.assert_allclose(windowed, want, rtol=0.0, atol=1e-9)
    # the same routes in one list, each window starting two waypoints before the present one
    store = np.concatenate([np.zeros((5, 4))] + [wp[i, : n[i]] for i in range(m)])
    ptr = 5 + np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int64)
    base = np.minimum(idx, 2).astype(np.int64)
    win = np.zeros_like(wp)  # the window as paging leaves it: from base on
    for i in range(m):  # building the fixture
        w = wp[i, base[i]: n[i]]
        win[i, : len(w)] = w
    paged = fly(win, idx - base, n - base, store, ptr, n.astype(np.int64), base)
    np.testing.assert_allclose(paged, want, rtol=0.0, atol=1e-9)
    # the paths go somewhere: most rows move, some reach their landing and stay
    moved = np.hypot(*(want[:, -1] - want[:, 0]).T)
    assert (moved > 10.0).sum() > m // 2



def test_course_keeping_along_helsinki_streets_is_left_alone():
    """In Helsinki's street traffic without avoidance, course keeping flies every street route
    clear of the walls; flown along the route, its command is seen to be clear (held, its turn
    input toward the next leg would circle on into a facade), so the guard changes nothing:
    the same tables as without the guard, and no building collision either way."""
    pytest.importorskip("osmium")
    from airspace.config import schema

    root = Path(__file__).resolve().parents[2]
    runs = {}
    for on in (True, False):
        res = schema.load(root / "worlds" / "helsinki_streets.yaml", [
            "fleets.0.count=150", "fleets.0.guidance=none", "run.duration_s=20",
            f"fleets.0.building_guard={str(on).lower()}"])  # fmt: skip
        runs[on] = airspace.run(res)
    for res in runs.values():
        assert "collision" not in res.events["kind"].to_pylist()
    assert runs[True].trajectories.equals(runs[False].trajectories)
    assert runs[True].events.equals(runs[False].events)
    assert runs[True].trajectories.num_rows >= 150 * 20


def _street_fleet(rng, n):
    """``n`` aircraft over the street grid, from street level to above the roofs, at rest to
    fast, with random commands, as the guard's column views."""
    from types import SimpleNamespace

    z = np.concatenate([rng.uniform(0.5, 12.0, n // 3), rng.uniform(12.0, 60.0, n - n // 3)])
    pos = np.column_stack([rng.uniform(-300, 300, (n, 2)), rng.permutation(z)])
    vel = rng.normal(0.0, 6.0, (n, 3)) * (rng.random((n, 1)) < 0.8)  # a fifth at rest
    k = SimpleNamespace(pos=pos, vel=vel)
    e = SimpleNamespace(accel_max=rng.uniform(1.0, 4.0, n), accel_box=rng.random(n) < 0.4,
                        v_min=rng.choice([0.0, 5.0], n), v_max=rng.uniform(10.0, 40.0, n),
                        radius=rng.uniform(0.5, 6.0, n), vz_accel_max=rng.uniform(0.5, 3.0, n),
                        climb_max=rng.uniform(2.0, 8.0, n),
                        descent_max=rng.uniform(2.0, 6.0, n))  # fmt: skip
    c = SimpleNamespace(acc_cmd=rng.normal(0.0, 1.5, (n, 3)) * (rng.random((n, 1)) < 0.7))
    return k, e, c


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_guards_row_filters_in_one_pass_are_the_numpy_reference(seed):
    """Steps 1 and 2 of the guard choose their rows, horizons, clearances and altitudes along
    the path in compiled passes: bit for bit the numpy formulation, over a street grid with
    aircraft from street level to above the roofs, climbing, descending and at rest."""
    city = _street_city()
    rng = np.random.default_rng(seed)
    n = 500
    k, e, c = _street_fleet(rng, n)
    guarded, sloped, looked = (rng.random(n) < p for p in (0.9, 0.3, 0.5))
    got = guard._horizontal_rows(city, k, e, c, guarded, sloped)
    want = guard._horizontal_rows_reference(city, k, e, c, guarded, sloped)
    for g, w in zip(got, want, strict=True):
        assert g.shape == w.shape and g.tobytes() == w.tobytes()
    assert 20 < got[0].size < guarded.sum()  # some rows go on, some are dropped
    got = guard._descent_rows(city, k, e, c, looked)
    want = guard._descent_rows_reference(city, k, e, c, looked)
    for g, w in zip(got, want, strict=True):
        assert g.shape == w.shape and g.tobytes() == w.tobytes()
    assert 5 < got[0].size < looked.sum()
