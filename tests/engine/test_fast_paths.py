"""The engine's shortcuts give exactly what the plain computations give.

Waiting departures keep their drawn plans and their known conflicts between steps, the
collision filter reads a dilated height grid, ``none`` skips its batch: each is checked here
against the computation it replaces (same tables, same flags), on cases where it is used.
"""

from __future__ import annotations

import numpy as np
import pytest

from airspace import runner
from airspace.city.grid import HeightGrid
from airspace.config import schema
from airspace.systems import traffic
from airspace.systems.resources import Demand, RunStats


def test_roof_bound_is_never_below_the_corridor_query():
    rng = np.random.default_rng(3)
    heights = np.where(rng.random((60, 80)) < 0.3, rng.uniform(10, 150, (60, 80)), 0.0)
    grid = HeightGrid(heights, x0=-200.0, y0=100.0, cell_m=5.0, floor_z=0.0)
    # inside the grid, on cell edges, and outside it on every side
    pts = np.column_stack([rng.uniform(-260, 260, 4000), rng.uniform(40, 460, 4000),
                           np.zeros(4000)])  # fmt: skip
    pts[:50, 0] = -200.0 + 5.0 * rng.integers(0, 80, 50)
    for r in (0.0, 2.5, 6.0, 12.0):
        exact = grid.max_along(pts[:, :2], pts[:, :2], r)
        bound = traffic.roof_bound(grid, pts, r, exact=True)
        assert (bound >= exact).all()
        assert bound.max() <= heights.max()
        # at altitudes above the blocks the bound may be the blocks' maximum: the points at or
        # below it are the same (the collision filter's use), and it still bounds the corridor
        alt = pts.copy()
        alt[:, 2] = rng.uniform(-10, 170, len(alt))
        alt[:20, 2] = bound[:20]  # exactly at the bound: selected either way
        coarse = traffic.roof_bound(grid, alt, r)
        assert (coarse >= bound).all() and (coarse > bound).any()
        assert np.array_equal(alt[:, 2] <= coarse, alt[:, 2] <= bound)
    # far from every building the bound is the floor
    far = np.array([[-1000.0, -1000.0, 0.0]])
    assert traffic.roof_bound(grid, far, 6.0)[0] == 0.0


def test_departure_conflicts_is_the_union_of_the_two_spawn_tests():
    from airspace.config.schema import Separation

    sep = Separation()
    rng = np.random.default_rng(5)
    for _ in range(20):
        ex = np.column_stack([rng.uniform(0, 3000, (80, 2)), rng.uniform(0, 200, 80)])
        ev = rng.normal(0, 25, (80, 3))
        new = np.column_stack([rng.uniform(0, 3000, (40, 2)), rng.uniform(0, 200, 40)])
        nv = rng.normal(0, 10, (40, 3)) * (rng.random((40, 1)) < 0.5)
        want = traffic.spawn_conflicts(ex, new, sep.horizontal_m, sep.vertical_m) | (
            traffic.spawn_conflicts(ex, new, sep.nmac_horizontal_m, sep.nmac_vertical_m, ev,
                                    nv, traffic.SPAWN_LOOKAHEAD_S))  # fmt: skip
        blk = np.full(40, -1, np.int64)
        got = traffic.departure_conflicts(ex, ev, new, nv, sep, blocker=blk)
        np.testing.assert_array_equal(got, want)
        # every blocker found is a real loss of separation now, with an earlier new aircraft
        # or an aircraft flying
        allpos = np.concatenate([new, ex])
        for q in np.flatnonzero(blk >= 0):
            e = blk[q]
            assert e >= 40 or e < q
            d = allpos[e] - new[q]
            assert np.hypot(d[0], d[1]) < sep.horizontal_m
            assert abs(d[2]) < sep.vertical_m
        # rows given as known are not tested again, and change nothing when they are right
        known = (blk >= 0) & (blk < 40)
        again = traffic.departure_conflicts(ex, ev, new, nv, sep, known=known,
                                            blocker=blk.copy())  # fmt: skip
        np.testing.assert_array_equal(again, want)


DENSE = """\
city: {kind: none, extent_m: [2500, 2500]}
run: {duration_s: 20, dt_s: 0.1, seed: 2, record_every_s: 0.5}
fleets:
  - name: a
    count: 260
    guidance: none
    routes: {kind: random, min_length_m: 300, max_length_m: 1500, cruise_speed_mps: 30,
             cruise_alt_min_m: 100, layer_step_m: 0}
  - name: b
    count: 60
    guidance: none
    routes: {kind: random, min_length_m: 300, max_length_m: 1500, cruise_speed_mps: 25,
             cruise_alt_min_m: 100, layer_step_m: 0}
"""


def _flown(path, monkeypatch=None, plain=False):
    if plain:  # the plain computations: every plan drawn again, every departure tested
        monkeypatch.setattr(traffic, "random_plans", traffic.plan_random)
        monkeypatch.setattr(traffic, "_known_blocked", lambda d, g, s, p, o: (
            np.zeros(g.size, bool), np.full(g.size, -1, np.int64)))  # fmt: skip
    w = runner.build_world(schema.load(path))
    known = 0
    for _ in range(120):
        if not plain:
            d = w.resources[Demand]
            known += int((d.blocked[1] >= 0).sum())
        w.step()
    f = w.fleet
    cols = {k: f.column(k).copy() for k in ("kinematics.pos", "kinematics.vel", "agent.slot",
                                            "agent.flight", "route.wp")}  # fmt: skip
    return f.eid.copy(), cols, dict(w.resources[RunStats]), known


def test_waiting_departures_fly_as_if_planned_and_tested_at_every_step(tmp_path, monkeypatch):
    # 320 aircraft over 2.5 km x 2.5 km in one layer: many departures wait, some behind other
    # waiting departures at the same origin; two fleets, so the keys and orders span fleets
    p = tmp_path / "dense.yaml"
    p.write_text(DENSE)
    eid, cols, stats, known = _flown(p)
    assert stats["spawn_waits"] > 1000  # the shortcuts were taken
    assert known > 0
    with monkeypatch.context() as m:
        eid0, cols0, stats0, _ = _flown(p, m, plain=True)
    assert stats == stats0
    np.testing.assert_array_equal(eid, eid0)
    for k in cols:
        np.testing.assert_array_equal(cols[k], cols0[k], err_msg=k)


@pytest.mark.parametrize("n", [1, 2])
def test_none_plugin_rows_follow_course_keeping(tmp_path, n):
    # one or several `none` shares: the command is course keeping's, mode 0, not overriding
    p = tmp_path / "none.yaml"
    shares = "none" if n == 1 else "[{plugin: none, fraction: 0.5}, {plugin: none, fraction: 0.5}]"
    p.write_text(DENSE.replace("guidance: none", f"guidance: {shares}", 1))
    w = runner.build_world(schema.load(p))
    for _ in range(30):
        w.step()
    f = w.fleet
    np.testing.assert_array_equal(f.column("control.acc_cmd"), f.column("control.acc_ck"))
    assert not f.column("agent.overriding").any()
    assert not f.column("agent.mode").any()
